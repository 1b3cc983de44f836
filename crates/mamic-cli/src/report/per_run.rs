//! The report's tables of single runs: each run's course (when it first reached 0.5 and
//! 0.9, its best, its last ten epochs, its wall-clock), and each stage of a MaMiC run
//! (its epochs, and where its goal stood when it handed on).
use super::runs::{EpochRow, Run};
use super::summary::{duration_text, LEARNT};

/// The success at which a run counts as having converged, for the per-run table (the
/// learner issue's push target).
pub const CONVERGED: f64 = 0.9;
/// The per-run table's "last epochs" window.
pub const LAST_EPOCHS: usize = 10;

/// `17 (41 min)`: the first epoch at or above `level`, with the wall-clock there
/// where the metrics have it; `never`.
fn first_at(run: &Run, level: f64) -> String {
    match run.first_reaching(level) {
        None => "never".into(),
        Some(EpochRow { epoch, wall_seconds: Some(wall), .. }) => {
            format!("{epoch} ({})", duration_text(*wall))
        }
        Some(row) => row.epoch.to_string(),
    }
}

/// `1.00 (epoch 25)`: the best test success and the first epoch that had it.
fn best(run: &Run) -> String {
    let top = run.best();
    let at = run.rows.iter().find(|r| r.test_success == top).map_or(0, |r| r.epoch);
    format!("{top:.2} (epoch {at})")
}

/// `0.96-1.00`: the lowest and highest test success over the last [`LAST_EPOCHS`] epochs.
fn last_range(run: &Run) -> String {
    let tail = &run.rows[run.rows.len().saturating_sub(LAST_EPOCHS)..];
    let lo = tail.iter().map(|r| r.test_success).fold(f64::INFINITY, f64::min);
    let hi = tail.iter().map(|r| r.test_success).fold(f64::NEG_INFINITY, f64::max);
    if format!("{lo:.2}") == format!("{hi:.2}") {
        format!("{lo:.2}")
    } else {
        format!("{lo:.2}-{hi:.2}")
    }
}

/// A line per run, in name order.
pub fn runs_table(runs: &[Run]) -> String {
    let mut s = format!(
        "| run | epochs | first epoch at {LEARNT} (wall-clock) | first epoch at {CONVERGED} (wall-clock) | best | last {LAST_EPOCHS} epochs | wall-clock |\n\
         |---|---|---|---|---|---|---|\n"
    );
    for run in runs {
        let epochs = match run.budget {
            Some(budget) if run.is_partial() => format!("{} of {budget}", run.epochs()),
            _ => run.epochs().to_string(),
        };
        let wall = run.rows.last().and_then(|r| r.wall_seconds).map_or("-".into(), duration_text);
        s.push_str(&format!(
            "| {} | {epochs} | {} | {} | {} | {} | {wall} |\n",
            run.name,
            first_at(run, LEARNT),
            first_at(run, CONVERGED),
            best(run),
            last_range(run),
        ));
    }
    s
}

/// One stage of a MaMiC run: the epochs that trained in it, in order.
struct Stage<'a> {
    number: usize,
    rows: &'a [EpochRow],
}

/// The run's epochs cut where the stage column changes (none if it has no stages).
fn stages(run: &Run) -> Vec<Stage<'_>> {
    let mut out: Vec<Stage> = Vec::new();
    let mut start = 0;
    for i in 1..=run.rows.len() {
        let here = run.rows[start].stage;
        if i == run.rows.len() || run.rows[i].stage != here {
            if let Some(number) = here {
                out.push(Stage { number, rows: &run.rows[start..i] });
            }
            start = i;
        }
    }
    out
}

fn share(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.2}"))
}

/// A line per stage of each run that has stages (MaMiC's), or None where no run has.
/// A stage's goal is sub-goal k for k up to the run's K (its `subgoal_<k>` columns) and
/// the task's goal after; "reached" is the share of the test episodes, which go
/// through every stage, that reached it.
pub fn stages_table(runs: &[Run]) -> Option<String> {
    let mut s = String::from(
        "| run | stage | its goal | epochs | test episodes reaching it, at its first / last epoch | train success at its last epoch | alpha at its last epoch |\n\
         |---|---|---|---|---|---|---|\n",
    );
    let mut any = false;
    for run in runs {
        for stage in stages(run) {
            any = true;
            let k = stage.rows[0].subgoals_reached.len();
            let reached = |row: &EpochRow| {
                if stage.number <= k {
                    row.subgoals_reached[stage.number - 1]
                } else {
                    Some(row.test_success)
                }
            };
            let (first, last) = (&stage.rows[0], &stage.rows[stage.rows.len() - 1]);
            let goal = if stage.number <= k { format!("sub-goal {}", stage.number) } else { "the task's goal".into() };
            let epochs = if first.epoch == last.epoch {
                first.epoch.to_string()
            } else {
                format!("{}-{}", first.epoch, last.epoch)
            };
            s.push_str(&format!(
                "| {} | {} | {goal} | {epochs} | {} / {} | {} | {} |\n",
                run.name,
                stage.number,
                share(reached(first)),
                share(reached(last)),
                share(last.train_success),
                last.alpha.map_or("-".into(), |a| format!("{a:.1}")),
            ));
        }
    }
    any.then_some(s)
}
