//! The numbers of a report: per task and method, over its seeds.
use super::runs::Run;
use mamic_core::Algo;
use std::collections::BTreeMap;

/// The success at or above which a run counts as having learnt the task.
pub const LEARNT: f64 = 0.5;
/// A run whose final success is below this has failed (issue 16's definition).
pub const FAILED_BELOW: f64 = 0.2;

/// Mean and sample standard deviation (n - 1; None for one value) of some values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    pub mean: f64,
    pub sd: Option<f64>,
}

impl Spread {
    pub fn of(values: &[f64]) -> Option<Spread> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let sd = (values.len() > 1).then(|| {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        });
        Some(Spread { mean, sd })
    }
}

/// One task's runs of one method.
///
/// Its numbers are those of the seeds that ran their whole budget. A seed that stopped
/// short of it has no final success yet, and counting its last epoch as one would make
/// a claim flip with every half-done run committed: such a seed is set aside in
/// `unfinished` (drawn, listed, not judged). Only where no seed has finished are the
/// unfinished ones judged, and then everything said of them says "so far".
#[derive(Clone, Debug)]
pub struct Group<'a> {
    /// The scene, with the variant if there is one.
    pub task: String,
    pub algo: Algo,
    /// The seeds its numbers are of, in seed order.
    pub runs: Vec<&'a Run>,
    /// Seeds short of their budget while other seeds finished theirs, in seed order.
    pub unfinished: Vec<&'a Run>,
}

impl Group<'_> {
    pub fn seeds(&self) -> usize {
        self.runs.len()
    }

    /// Each seed's first epoch with test success >= `level`, None where it never got there.
    pub fn first_reaching(&self, level: f64) -> Vec<Option<usize>> {
        self.runs
            .iter()
            .map(|r| r.first_reaching(level).map(|row| row.epoch))
            .collect()
    }

    /// The mean first epoch at `level` over the seeds that got there.
    pub fn first_reaching_mean(&self, level: f64) -> Option<f64> {
        let reached: Vec<f64> = self.first_reaching(level).into_iter().flatten().map(|e| e as f64).collect();
        Spread::of(&reached).map(|s| s.mean)
    }

    /// How many seeds reached `level`.
    pub fn seeds_reaching(&self, level: f64) -> usize {
        self.first_reaching(level).iter().filter(|e| e.is_some()).count()
    }

    /// How many seeds reached [`LEARNT`].
    pub fn seeds_learnt(&self) -> usize {
        self.seeds_reaching(LEARNT)
    }

    pub fn all_learnt(&self) -> bool {
        self.seeds_learnt() == self.seeds()
    }

    pub fn best(&self) -> Vec<f64> {
        self.runs
            .iter()
            .map(|r| r.best())
            .collect()
    }

    /// Each seed's test success at its last epoch.
    pub fn last(&self) -> Vec<f64> {
        self.runs.iter().map(|r| r.rows.last().map_or(0.0, |row| row.test_success)).collect()
    }

    /// The share of seeds whose final success is below [`FAILED_BELOW`].
    pub fn failed_share(&self) -> f64 {
        let failed = self.last().iter().filter(|&&s| s < FAILED_BELOW).count();
        failed as f64 / self.seeds() as f64
    }

    /// Mean wall-clock of the runs (s), to their last epoch, over the runs whose metrics
    /// have it.
    pub fn wall_seconds(&self) -> Option<f64> {
        let walls: Vec<f64> = self.runs.iter().filter_map(|r| r.rows.last()?.wall_seconds).collect();
        Spread::of(&walls).map(|s| s.mean)
    }

    pub fn any_partial(&self) -> bool {
        self.runs.iter().any(|r| r.is_partial())
    }

    /// The epochs the runs got to, `29` or `20-40`, with `of B` where a run stopped before
    /// its budget B.
    pub fn epochs_text(&self) -> String {
        epochs_text(&self.runs)
    }

    /// The seeds column: `3`, or `2 (+1 unfinished)`.
    pub fn seeds_text(&self) -> String {
        match self.unfinished.len() {
            0 => self.seeds().to_string(),
            n => format!("{} (+{n} unfinished)", self.seeds()),
        }
    }

    /// The seeds set aside, with the epochs each got to: `seed 2 at 12 of 40 epochs`;
    /// None where there are none.
    pub fn unfinished_text(&self) -> Option<String> {
        if self.unfinished.is_empty() {
            return None;
        }
        let each: Vec<String> = self
            .unfinished
            .iter()
            .map(|r| format!("seed {} at {} epochs", r.name.seed, epochs_text(&[r])))
            .collect();
        Some(each.join(", "))
    }
}

/// The epochs `runs` got to, `29` or `20-40`, with `of B` where one stopped before its
/// budget B.
fn epochs_text(runs: &[&Run]) -> String {
    let done: Vec<usize> = runs.iter().map(|r| r.epochs()).collect();
    let (lo, hi) = (done.iter().min().copied().unwrap_or(0), done.iter().max().copied().unwrap_or(0));
    let mut text = if lo == hi { lo.to_string() } else { format!("{lo}-{hi}") };
    if runs.iter().any(|r| r.is_partial()) {
        let budget = runs.iter().filter_map(|r| r.budget).max().unwrap_or(hi);
        text.push_str(&format!(" of {budget}"));
    }
    text
}

/// The runs grouped by task, then method (in `Algo::ALL` order), then seed; each group's
/// unfinished seeds set aside where another seed finished (see [`Group`]).
pub fn groups(runs: &[Run]) -> BTreeMap<String, Vec<Group<'_>>> {
    let mut by_key: BTreeMap<(String, Algo), Vec<&Run>> = BTreeMap::new();
    for run in runs {
        by_key.entry((run.name.task(), run.name.algo)).or_default().push(run);
    }
    let mut tasks: BTreeMap<String, Vec<Group>> = BTreeMap::new();
    for ((task, algo), mut runs) in by_key {
        runs.sort_by_key(|r| r.name.seed);
        let (finished, unfinished): (Vec<&Run>, Vec<&Run>) = runs.iter().partition(|r| !r.is_partial());
        let (runs, unfinished) = if finished.is_empty() { (unfinished, Vec::new()) } else { (finished, unfinished) };
        tasks.entry(task.clone()).or_default().push(Group { task, algo, runs, unfinished });
    }
    tasks
}

/// `0.62 ± 0.05`, or `0.62` for one seed.
pub fn share_text(spread: Option<Spread>) -> String {
    match spread {
        None => "-".into(),
        Some(Spread { mean, sd: None }) => format!("{mean:.2}"),
        Some(Spread { mean, sd: Some(sd) }) => format!("{mean:.2} ± {sd:.2}"),
    }
}

/// `1 h 05 min` or `12 min`.
pub fn duration_text(seconds: f64) -> String {
    let minutes = (seconds / 60.0).round() as u64;
    if minutes >= 60 {
        format!("{} h {:02} min", minutes / 60, minutes % 60)
    } else {
        format!("{minutes} min")
    }
}

/// The results table (markdown): a line per task and method.
pub fn results_table(tasks: &BTreeMap<String, Vec<Group>>) -> String {
    let mut s = String::from(
        "| task | method | seeds | epochs | first epoch at 0.5 | best success | final success | failed seeds | wall-clock |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for groups in tasks.values() {
        for g in groups {
            let reached = g.seeds_learnt();
            let first = match g.first_reaching_mean(LEARNT) {
                Some(mean) => format!("{mean:.1} ({reached} of {})", g.seeds()),
                None => format!("never (0 of {})", g.seeds()),
            };
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {:.0} % | {} |\n",
                g.task,
                g.algo.name(),
                g.seeds_text(),
                g.epochs_text(),
                first,
                share_text(Spread::of(&g.best())),
                share_text(Spread::of(&g.last())),
                100.0 * g.failed_share(),
                g.wall_seconds().map_or("-".into(), duration_text),
            ));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spread_is_the_sample_standard_deviation() {
        let s = Spread::of(&[0.2, 0.4, 0.9]).unwrap();
        assert!((s.mean - 0.5).abs() < 1e-12);
        // Deviations -0.3, -0.1, 0.4: squares 0.26, over n - 1 = 2.
        assert!((s.sd.unwrap() - 0.13f64.sqrt()).abs() < 1e-12);
        assert_eq!(Spread::of(&[0.3]).unwrap().sd, None);
        assert_eq!(Spread::of(&[]), None);
    }

    #[test]
    fn durations_read_as_hours_and_minutes() {
        assert_eq!(duration_text(59.0), "1 min");
        assert_eq!(duration_text(3900.0), "1 h 05 min");
    }
}
