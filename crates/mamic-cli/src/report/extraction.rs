//! The sub-goal extraction's part of a report (the paper's Fig. 4): the tables `mamic
//! extract` writes, read back (`<scene>-f_error.csv`, `<scene>-subgoal_stats.csv` and
//! `<scene>-fig4_signals.csv`, as `benchmarks/results/extraction/` holds them), a table
//! per scene, and Fig. 4 drawn again from the signals.
use super::runs::{read_csv, Csv};
use anyhow::{anyhow, bail, Result};
use mamic_core::metrics::{svg_begin, xml_escape as escape};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The file name endings of the extraction's tables, after `<scene>-`.
pub const F_ERROR: &str = "-f_error";
pub const SUBGOAL_STATS: &str = "-subgoal_stats";
pub const SIGNALS: &str = "-fig4_signals";

/// F's held-out error (m) against the number of training demonstrations, of one scene.
#[derive(Clone, Debug)]
pub struct ExtractionError {
    pub scene: String,
    pub source: PathBuf,
    /// The demonstrations F's error was measured on (the same set for every line).
    pub held_out: usize,
    /// (training demonstrations, mean held-out error, each sub-goal's), in the file's
    /// order.
    pub errors: Vec<(usize, f64, Vec<f64>)>,
}

impl ExtractionError {
    /// The line of the largest training set.
    pub fn most(&self) -> Option<&(usize, f64, Vec<f64>)> {
        self.errors.iter().max_by_key(|(n, _, _)| *n)
    }

    pub fn at(&self, demos: usize) -> Option<&(usize, f64, Vec<f64>)> {
        self.errors.iter().find(|(n, _, _)| *n == demos)
    }
}

/// One sub-goal index's statistics over the demonstrations.
#[derive(Clone, Debug)]
pub struct SubgoalRow {
    /// The goal space F predicts it in (`gripper` or `object`).
    pub space: String,
    /// The share of demonstrations in which it was found.
    pub found: f64,
    /// Of those, the share whose sub-goal lay in F's space.
    pub in_space: f64,
}

/// A scene's sub-goal statistics (`subgoal_stats.csv`).
#[derive(Clone, Debug)]
pub struct SubgoalStats {
    pub scene: String,
    pub source: PathBuf,
    /// Sub-goal 1, 2, ...
    pub subgoals: Vec<SubgoalRow>,
    /// The share of demonstrations with some sub-goal within 5 cm of the receptor
    /// (receptor's file only).
    pub receptor_share: Option<f64>,
}

/// One demonstration's signals, state by state.
#[derive(Clone, Debug)]
pub struct DemoSignals {
    pub seed: u64,
    /// -||achieved - desired||^2, its step difference, the normalised gradient ratio.
    pub signals: [Vec<f64>; 3],
    /// The states of the chosen peaks.
    pub peaks: Vec<usize>,
}

/// A scene's `fig4_signals.csv`.
#[derive(Clone, Debug)]
pub struct Signals {
    pub scene: String,
    pub source: PathBuf,
    pub demos: Vec<DemoSignals>,
}

const SIGNAL_NAMES: [&str; 3] = ["dense reward", "reward gradient", "gradient ratio (normalised)"];

pub fn read_f_error(path: &Path, scene: &str) -> Result<ExtractionError> {
    let names = ["train_demos", "held_out_demos", "mean_error_m"];
    let csv = read_csv(path, &names)?;
    let per_subgoal: Vec<(usize, String)> = (1..)
        .map_while(|k| {
            let name = format!("subgoal_{k}_error_m");
            csv.optional(&name).map(|c| (c, name))
        })
        .collect();
    let mut held_out = None;
    let mut errors = Vec::new();
    for line in &csv.lines {
        let here: usize = csv.field(path, line, 1, names[1])?;
        if held_out.is_some_and(|h| h != here) {
            bail!("{}: line {}: held_out_demos {here}, where earlier lines have {}", path.display(), line.0, held_out.unwrap_or(0));
        }
        held_out = Some(here);
        errors.push((
            csv.field(path, line, 0, names[0])?,
            csv.field(path, line, 2, names[2])?,
            per_subgoal.iter().map(|(c, name)| Csv::parse(path, line, *c, name)).collect::<Result<_>>()?,
        ));
    }
    Ok(ExtractionError {
        scene: scene.to_string(),
        source: path.to_path_buf(),
        held_out: held_out.ok_or_else(|| anyhow!("{}: no lines", path.display()))?,
        errors,
    })
}

pub fn read_subgoal_stats(path: &Path, scene: &str) -> Result<SubgoalStats> {
    let names = ["subgoal", "f_space", "found_share", "gripper_share", "object_share"];
    let csv = read_csv(path, &names)?;
    let receptor = csv.optional("receptor_5cm_share");
    let text = |line: &(usize, Vec<String>), k: usize| line.1.get(csv.columns[k]).cloned().unwrap_or_default();
    let mut subgoals = Vec::new();
    let mut receptor_share = None;
    for line in &csv.lines {
        if text(line, 0) == "any" {
            if let Some(c) = receptor {
                receptor_share = Some(Csv::parse(path, line, c, "receptor_5cm_share")?);
            }
            continue;
        }
        if text(line, 0) != (subgoals.len() + 1).to_string() {
            bail!("{}: line {}: subgoal {:?} where {} was due", path.display(), line.0, text(line, 0), subgoals.len() + 1);
        }
        let space = text(line, 1);
        let in_space = match space.as_str() {
            "gripper" => csv.field(path, line, 3, names[3])?,
            "object" => csv.field(path, line, 4, names[4])?,
            other => bail!("{}: line {}: f_space {other:?} is neither gripper nor object", path.display(), line.0),
        };
        subgoals.push(SubgoalRow { space, found: csv.field(path, line, 2, names[2])?, in_space });
    }
    if subgoals.is_empty() {
        bail!("{}: no sub-goal lines (1, 2, ...)", path.display());
    }
    Ok(SubgoalStats { scene: scene.to_string(), source: path.to_path_buf(), subgoals, receptor_share })
}

pub fn read_signals(path: &Path, scene: &str) -> Result<Signals> {
    let names = ["demo_seed", "state", "dense_reward", "reward_gradient", "gradient_ratio", "chosen_peak"];
    let csv = read_csv(path, &names)?;
    let mut demos: Vec<DemoSignals> = Vec::new();
    for line in &csv.lines {
        let seed: u64 = csv.field(path, line, 0, names[0])?;
        let state: usize = csv.field(path, line, 1, names[1])?;
        if demos.last().is_none_or(|d| d.seed != seed) {
            if demos.iter().any(|d| d.seed == seed) {
                bail!("{}: line {}: demonstration {seed} again, after another one", path.display(), line.0);
            }
            demos.push(DemoSignals { seed, signals: Default::default(), peaks: Vec::new() });
        }
        let demo = demos.last_mut().expect("pushed above");
        if state != demo.signals[0].len() {
            bail!("{}: line {}: state {state} of demonstration {seed} where {} was due", path.display(), line.0, demo.signals[0].len());
        }
        for (k, signal) in demo.signals.iter_mut().enumerate() {
            let value: f64 = csv.field(path, line, 2 + k, names[2 + k])?;
            if !value.is_finite() {
                bail!("{}: line {}: `{}` is {value}, not a finite number", path.display(), line.0, names[2 + k]);
            }
            signal.push(value);
        }
        match csv.field::<u8>(path, line, 5, names[5])? {
            0 => {}
            1 => demo.peaks.push(state),
            other => bail!("{}: line {}: `chosen_peak` is {other}, not 0 or 1", path.display(), line.0),
        }
    }
    if demos.is_empty() {
        bail!("{}: no demonstrations", path.display());
    }
    Ok(Signals { scene: scene.to_string(), source: path.to_path_buf(), demos })
}

fn cm(error: f64) -> String {
    format!("{:.2}", 100.0 * error)
}

/// The extraction table (markdown): a line per scene with any of the tables.
pub fn extraction_table(errors: &[ExtractionError], stats: &[SubgoalStats]) -> String {
    let mut scenes: Vec<&str> = errors.iter().map(|e| e.scene.as_str()).chain(stats.iter().map(|s| s.scene.as_str())).collect();
    scenes.sort();
    scenes.dedup();
    let mut s = String::from(
        "| scene | K | sub-goal k: share of demonstrations found, F's space (share of those in it) | a sub-goal within 5 cm of the receptor | F's held-out error (cm), trained on 200 / on the most demonstrations (per sub-goal) | 200 vs the most |\n\
         |---|---|---|---|---|---|\n",
    );
    for scene in scenes {
        let stat = stats.iter().find(|s| s.scene == scene);
        let error = errors.iter().find(|e| e.scene == scene);
        let k = stat
            .map(|s| s.subgoals.len())
            .filter(|&k| k > 0)
            .or_else(|| error.and_then(|e| e.most()).map(|m| m.2.len()).filter(|&k| k > 0));
        let found = stat.map_or("-".into(), |st| {
            st.subgoals
                .iter()
                .enumerate()
                .map(|(i, g)| format!("{}: {:.1} %, {} ({:.0} %)", i + 1, 100.0 * g.found, g.space, 100.0 * g.in_space))
                .collect::<Vec<_>>()
                .join("; ")
        });
        let receptor = stat.and_then(|s| s.receptor_share).map_or("-".into(), |r| format!("{:.1} %", 100.0 * r));
        let (error_cell, ratio) = match error.and_then(|e| Some((e, e.most()?))) {
            None => ("-".to_string(), "-".to_string()),
            Some((e, (n, most, most_each))) => {
                let at_200 = e.at(200).filter(|_| *n > 200);
                let mean = match at_200 {
                    Some((_, m, _)) => format!("{} / {}", cm(*m), cm(*most)),
                    None => format!("- / {}", cm(*most)),
                };
                let each = if most_each.len() > 1 {
                    let parts: Vec<String> = most_each
                        .iter()
                        .enumerate()
                        .map(|(i, m)| match at_200 {
                            Some((_, _, at)) => format!("{}: {} / {}", i + 1, cm(at[i]), cm(*m)),
                            None => format!("{}: - / {}", i + 1, cm(*m)),
                        })
                        .collect();
                    format!("; {}", parts.join(", "))
                } else {
                    String::new()
                };
                let ratio = at_200.map_or("-".into(), |(_, m, _)| format!("{:.2}x", m / most));
                (format!("{mean} ({n} trained, {} held out{each})", e.held_out), ratio)
            }
        };
        let _ = writeln!(
            s,
            "| {scene} | {} | {found} | {receptor} | {error_cell} | {ratio} |",
            k.map_or("-".into(), |k| k.to_string())
        );
    }
    s
}

const PANEL_W: f64 = 380.0;
const PANEL_H: f64 = 200.0;
const LEFT: f64 = 64.0;
const RIGHT: f64 = 12.0;
const TOP: f64 = 28.0;
const BOTTOM: f64 = 34.0;
const HEADER: f64 = 44.0;
const PEAK_COLOUR: &str = "#d62728";

/// Fig. 4 of one scene: a column per demonstration, a row per signal, the chosen peaks
/// as red lines.
pub fn fig4_svg(signals: &Signals) -> String {
    let columns = signals.demos.len();
    let title = format!("Fig. 4: sub-goal extraction, {} (red: the chosen peaks)", signals.scene);
    let mut s = svg_begin(PANEL_W * columns as f64, HEADER + 3.0 * PANEL_H, &title);
    for (column, demo) in signals.demos.iter().enumerate() {
        for (row, values) in demo.signals.iter().enumerate() {
            let label = format!("{}, demonstration {}", SIGNAL_NAMES[row], demo.seed);
            signal_panel(&mut s, column as f64 * PANEL_W, HEADER + row as f64 * PANEL_H, &label, values, &demo.peaks);
        }
    }
    s.push_str("</svg>\n");
    s
}

fn signal_panel(s: &mut String, x0: f64, y0: f64, label: &str, values: &[f64], peaks: &[usize]) {
    let plot_w = PANEL_W - LEFT - RIGHT;
    let plot_h = PANEL_H - TOP - BOTTOM;
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if hi > lo { (lo, hi) } else { (lo - 0.5, lo + 0.5) };
    let last = values.len().saturating_sub(1).max(1) as f64;
    let x = |state: f64| x0 + LEFT + plot_w * state / last;
    let y = |v: f64| y0 + TOP + plot_h * (hi - v) / (hi - lo);
    let _ = write!(
        s,
        r##"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="12">{}</text><rect x="{:.1}" y="{:.1}" width="{plot_w:.1}" height="{plot_h:.1}" fill="none" stroke="#333"/>"##,
        x0 + LEFT + plot_w / 2.0,
        y0 + 18.0,
        escape(label),
        x0 + LEFT,
        y0 + TOP
    );
    // The axis's ends: plain decimals where they read well, else in e-notation (a
    // dense reward's maximum is a few 1e-7 from 0).
    let plain = |v: f64| v == 0.0 || (0.01..1e4).contains(&v.abs());
    for v in [lo, hi] {
        let text = if plain(v) { format!("{v:.3}") } else { format!("{v:.1e}") };
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end" font-size="10">{text}</text>"#,
            x0 + LEFT - 4.0,
            y(v) + 4.0
        );
    }
    let _ = write!(
        s,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="10">state (0 to {})</text>"#,
        x0 + LEFT + plot_w / 2.0,
        y0 + PANEL_H - 12.0,
        values.len().saturating_sub(1)
    );
    for &peak in peaks.iter().filter(|&&p| p < values.len()) {
        let _ = write!(
            s,
            r#"<line class="peak" x1="{px:.1}" y1="{:.1}" x2="{px:.1}" y2="{:.1}" stroke="{PEAK_COLOUR}" stroke-width="1.5"/>"#,
            y0 + TOP,
            y0 + TOP + plot_h,
            px = x(peak as f64)
        );
    }
    let points: Vec<String> =
        values.iter().enumerate().map(|(i, &v)| format!("{:.1},{:.1}", x(i as f64), y(v))).collect();
    let _ = write!(
        s,
        r##"<polyline class="signal" fill="none" stroke="#1f77b4" stroke-width="1.5" points="{}"/>"##,
        points.join(" ")
    );
}
