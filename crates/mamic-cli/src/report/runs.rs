//! Finding the runs a report is made of, and reading them.
//!
//! A run is found either as a run directory (a folder holding `metrics.csv`, as
//! `mamic train` and `mamic sweep` write them) or as a CSV file (a run's metrics.csv
//! committed under another name, as in `benchmarks/results/`). Either way its name says
//! what it is: `<scene>-<algo>[-<variant>]-seed<S>`, the name `mamic sweep` gives its
//! points (the variant is the point's override set, e.g. `air`). A run's config, where
//! there is one (`config.toml` in a run directory, `<name>.toml` beside a CSV), gives its
//! epoch budget and must agree with its name.
//!
//! Beside runs, the sub-goal extraction's tables (`<scene>-f_error.csv`,
//! `<scene>-subgoal_stats.csv`, `<scene>-fig4_signals.csv`, as `mamic extract` writes
//! them and `benchmarks/results/extraction/` holds them; read by `super::extraction`)
//! feed Fig. 4, the extraction table and the claims about Fig. 4.
use super::extraction::{self, ExtractionError, Signals, SubgoalStats};
use anyhow::{anyhow, bail, Context, Result};
use mamic_core::run::{CONFIG_FILE, METRICS_FILE};
use mamic_core::Algo;
use mamic_sim::SceneKind;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a run is: the grouping key of the report and a seed.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct RunName {
    pub scene: String,
    /// The override set of the sweep point, e.g. `air`; None for the scene's own task.
    pub variant: Option<String>,
    pub algo: Algo,
    pub seed: u64,
}

impl RunName {
    /// Reads `<scene>-<algo>[-<variant>]-seed<S>`; None for any other name. Scene names
    /// hold no `-`, and the algo is the longest algo name that the rest starts with
    /// (`micro-g-air` is micro-g with variant `air`).
    pub fn parse(name: &str) -> Option<RunName> {
        let (rest, seed) = name.rsplit_once("-seed")?;
        if seed.is_empty() || !seed.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        let seed = seed.parse().ok()?;
        let (scene, rest) = rest.split_once('-')?;
        SceneKind::from_name(scene).ok()?;
        let (algo, variant) = Algo::ALL
            .iter()
            .filter_map(|&algo| {
                let tail = rest.strip_prefix(algo.name())?;
                match tail.strip_prefix('-') {
                    None if tail.is_empty() => Some((algo, None)),
                    Some(variant) if !variant.is_empty() => {
                        Some((algo, Some(variant.to_string())))
                    }
                    _ => None,
                }
            })
            .max_by_key(|(algo, _)| algo.name().len())?;
        Some(RunName {
            scene: scene.to_string(),
            variant,
            algo,
            seed,
        })
    }

    /// The task: the scene, with the variant if there is one (`pick_and_place-air`).
    pub fn task(&self) -> String {
        match &self.variant {
            Some(v) => format!("{}-{v}", self.scene),
            None => self.scene.clone(),
        }
    }
}

impl std::fmt::Display for RunName {
    /// The name it was read from: `<scene>-<algo>[-<variant>]-seed<S>`.
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{}-{}", self.scene, self.algo.name())?;
        if let Some(v) = &self.variant {
            write!(f, "-{v}")?;
        }
        write!(f, "-seed{}", self.seed)
    }
}

/// One epoch of a run, the columns a report uses. Only `epoch` and `test_success` must
/// be there: metrics.csv of the learner before its `wall_seconds` column, and of a run
/// without a curriculum or stages, lack the others.
#[derive(Clone, Debug, PartialEq)]
pub struct EpochRow {
    pub epoch: usize,
    pub test_success: f64,
    /// Seconds since the run began, at the epoch's end.
    pub wall_seconds: Option<f64>,
    /// Success of the epoch's training episodes on their behaviour goals.
    pub train_success: Option<f64>,
    /// The micro curriculum's alpha (NaN, read as None, for runs without one).
    pub alpha: Option<f64>,
    /// The MaMiC stage the epoch trained in (1-based).
    pub stage: Option<usize>,
    /// The share of the epoch's test episodes that reached sub-goal k (`subgoal_<k>`, k
    /// from 1), for a MaMiC run (None where the epoch had no test: NaN in the file).
    pub subgoals_reached: Vec<Option<f64>>,
}

/// A run as read.
#[derive(Clone, Debug)]
pub struct Run {
    pub name: RunName,
    /// Where its metrics were read from.
    pub source: PathBuf,
    pub rows: Vec<EpochRow>,
    /// `schedule.epochs` of its config, where it has one.
    pub budget: Option<usize>,
}

impl Run {
    pub fn epochs(&self) -> usize {
        self.rows.last().map_or(0, |r| r.epoch)
    }

    /// The first epoch with test success >= `level`, None where it never got there.
    pub fn first_reaching(&self, level: f64) -> Option<&EpochRow> {
        self.rows.iter().find(|row| row.test_success >= level)
    }

    /// The best test success over its epochs.
    pub fn best(&self) -> f64 {
        self.rows.iter().map(|row| row.test_success).fold(0.0, f64::max)
    }

    /// Stopped before its budget (unknown budgets count as finished).
    pub fn is_partial(&self) -> bool {
        self.budget.is_some_and(|b| self.epochs() < b)
    }
}

/// Everything found under a report's inputs.
#[derive(Debug, Default)]
pub struct Found {
    /// Sorted by name.
    pub runs: Vec<Run>,
    /// F's error tables, sorted by scene.
    pub extraction: Vec<ExtractionError>,
    /// Sub-goal statistics, sorted by scene.
    pub subgoal_stats: Vec<SubgoalStats>,
    /// Fig. 4's signals, sorted by scene.
    pub signals: Vec<Signals>,
    /// CSV files and folders that are neither (with the reason), for the user to see.
    pub ignored: Vec<(PathBuf, String)>,
}

impl Found {
    /// How many extraction tables (of every kind) were read.
    pub fn extraction_tables(&self) -> usize {
        self.extraction.len() + self.subgoal_stats.len() + self.signals.len()
    }
}

/// Walks every input (a run directory, a folder of runs or CSVs, or one CSV file) in
/// name order, and reads what it finds. Two runs of the same name are refused.
pub fn find(inputs: &[PathBuf]) -> Result<Found> {
    let mut found = Found::default();
    let mut by_name: BTreeMap<RunName, Run> = BTreeMap::new();
    let mut tables = Tables::default();
    for input in inputs {
        if !input.exists() {
            bail!("{}: no such file or folder", input.display());
        }
        walk(input, &mut |path| visit(path, &mut by_name, &mut tables, &mut found))?;
    }
    found.runs = by_name.into_values().collect();
    found.extraction = tables.errors.into_values().collect();
    found.subgoal_stats = tables.stats.into_values().collect();
    found.signals = tables.signals.into_values().collect();
    Ok(found)
}

/// Calls `each` with every run directory and every file under `path` (itself included),
/// in name order, without entering run directories.
fn walk(path: &Path, each: &mut dyn FnMut(&Path) -> Result<()>) -> Result<()> {
    if path.is_dir() && !path.join(METRICS_FILE).is_file() {
        let mut entries = std::fs::read_dir(path)
            .with_context(|| format!("{}: cannot list", path.display()))?
            .map(|e| e.map(|e| e.path()))
            .collect::<std::io::Result<Vec<_>>>()
            .with_context(|| format!("{}: cannot list", path.display()))?;
        entries.sort();
        for entry in entries {
            walk(&entry, each)?;
        }
        Ok(())
    } else {
        each(path)
    }
}

/// The extraction's tables found so far, by scene (two of one kind for one scene are
/// refused, as two runs of one name are).
#[derive(Default)]
struct Tables {
    errors: BTreeMap<String, ExtractionError>,
    stats: BTreeMap<String, SubgoalStats>,
    signals: BTreeMap<String, Signals>,
}

fn visit(
    path: &Path,
    runs: &mut BTreeMap<RunName, Run>,
    tables: &mut Tables,
    found: &mut Found,
) -> Result<()> {
    let file_name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let (metrics, config, name) = if path.is_dir() {
        (path.join(METRICS_FILE), path.join(CONFIG_FILE), file_name)
    } else if let Some(stem) = file_name.strip_suffix(".csv") {
        if let Some(scene) = stem.strip_suffix(extraction::F_ERROR) {
            let table = extraction::read_f_error(path, scene)?;
            return insert_once(&mut tables.errors, scene, table, path, |t| &t.source);
        }
        if let Some(scene) = stem.strip_suffix(extraction::SUBGOAL_STATS) {
            let table = extraction::read_subgoal_stats(path, scene)?;
            return insert_once(&mut tables.stats, scene, table, path, |t| &t.source);
        }
        if let Some(scene) = stem.strip_suffix(extraction::SIGNALS) {
            let table = extraction::read_signals(path, scene)?;
            return insert_once(&mut tables.signals, scene, table, path, |t| &t.source);
        }
        (path.to_path_buf(), path.with_extension("toml"), stem)
    } else {
        // Configs beside CSVs, pictures, logs: read with their run or not at all.
        return Ok(());
    };
    let Some(run_name) = RunName::parse(name) else {
        found.ignored.push((
            path.to_path_buf(),
            "its name is not <scene>-<algo>[-<variant>]-seed<S>".into(),
        ));
        return Ok(());
    };
    let rows = read_metrics(&metrics)?;
    let budget = if config.is_file() {
        Some(read_budget(&config, &run_name)?)
    } else {
        None
    };
    let run = Run {
        name: run_name.clone(),
        source: metrics,
        rows,
        budget,
    };
    if let Some(other) = runs.get(&run_name) {
        bail!(
            "two runs named {name}: {} and {}; give the report one of them",
            other.source.display(),
            run.source.display()
        );
    }
    runs.insert(run_name, run);
    Ok(())
}

/// Keeps a scene's table, refusing a second one of the same kind.
fn insert_once<T>(
    tables: &mut BTreeMap<String, T>,
    scene: &str,
    table: T,
    path: &Path,
    source: impl Fn(&T) -> &PathBuf,
) -> Result<()> {
    if let Some(other) = tables.get(scene) {
        bail!(
            "two tables of this kind for scene {scene}: {} and {}; give the report one of them",
            source(other).display(),
            path.display()
        );
    }
    tables.insert(scene.to_string(), table);
    Ok(())
}

/// A CSV with a header line: its column names, the column index of each wanted name,
/// and the data lines (with their line numbers) split into fields.
pub(super) struct Csv {
    header: Vec<String>,
    pub(super) columns: Vec<usize>,
    pub(super) lines: Vec<(usize, Vec<String>)>,
}

pub(super) fn read_csv(path: &Path, wanted: &[&str]) -> Result<Csv> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .ok_or_else(|| anyhow!("{}: empty, no header line", path.display()))?;
    let header: Vec<String> = header.split(',').map(|h| h.trim().to_string()).collect();
    let columns = wanted
        .iter()
        .map(|w| {
            header.iter().position(|h| h == w).ok_or_else(|| {
                anyhow!("{}: line 1: no column `{w}` in the header", path.display())
            })
        })
        .collect::<Result<_>>()?;
    let lines = lines
        .map(|(i, l)| (i + 1, l.split(',').map(|f| f.trim().to_string()).collect()))
        .collect();
    Ok(Csv { header, columns, lines })
}

impl Csv {
    /// Field `k` of the wanted columns on a line, parsed.
    pub(super) fn field<T: std::str::FromStr>(
        &self,
        path: &Path,
        line: &(usize, Vec<String>),
        k: usize,
        name: &str,
    ) -> Result<T> {
        Self::parse(path, line, self.columns[k], name)
    }

    /// The column `name` where the header has it.
    pub(super) fn optional(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    pub(super) fn parse<T: std::str::FromStr>(
        path: &Path,
        line: &(usize, Vec<String>),
        column: usize,
        name: &str,
    ) -> Result<T> {
        let text = line.1.get(column).ok_or_else(|| {
            anyhow!("{}: line {}: no `{name}` field (too few fields)", path.display(), line.0)
        })?;
        text.parse().map_err(|_| {
            anyhow!("{}: line {}: `{name}` is {text:?}, not a number", path.display(), line.0)
        })
    }
}

/// A run's metrics: epochs counted 1, 2, 3, ... in order, success in [0, 1].
pub fn read_metrics(path: &Path) -> Result<Vec<EpochRow>> {
    let names = ["epoch", "test_success"];
    let csv = read_csv(path, &names)?;
    let optional = |name: &str| csv.optional(name).map(|column| (column, name.to_string()));
    let wall = optional("wall_seconds");
    let train = optional("train_success");
    let alpha = optional("alpha");
    let stage = optional("stage");
    // subgoal_1, subgoal_2, ... while the header has them.
    let subgoals: Vec<(usize, String)> =
        (1..).map_while(|k| optional(&format!("subgoal_{k}"))).collect();
    // A number of an optional column; NaN (the learner's "none") reads as None.
    let number = |line: &(usize, Vec<String>), column: Option<&(usize, String)>| -> Result<Option<f64>> {
        column
            .map(|(c, name)| Csv::parse::<f64>(path, line, *c, name))
            .transpose()
            .map(|v| v.filter(|x| !x.is_nan()))
    };
    let mut rows = Vec::with_capacity(csv.lines.len());
    for line in &csv.lines {
        // A stage is a whole number from 1; NaN (no stage) reads as none.
        let stage_number = match number(line, stage.as_ref())? {
            None => None,
            Some(v) if v >= 1.0 && v.fract() == 0.0 => Some(v as usize),
            Some(v) => bail!("{}: line {}: stage {v} is not a stage number (1, 2, ...)", path.display(), line.0),
        };
        let row = EpochRow {
            epoch: csv.field(path, line, 0, names[0])?,
            test_success: csv.field(path, line, 1, names[1])?,
            wall_seconds: number(line, wall.as_ref())?,
            train_success: number(line, train.as_ref())?,
            alpha: number(line, alpha.as_ref())?,
            stage: stage_number,
            subgoals_reached: subgoals
                .iter()
                .map(|column| number(line, Some(column)))
                .collect::<Result<_>>()?,
        };
        if row.epoch != rows.len() + 1 {
            bail!(
                "{}: line {}: epoch {} where epoch {} was due",
                path.display(),
                line.0,
                row.epoch,
                rows.len() + 1
            );
        }
        if !(0.0..=1.0).contains(&row.test_success) {
            bail!(
                "{}: line {}: test_success {} is not a share in [0, 1]",
                path.display(),
                line.0,
                row.test_success
            );
        }
        rows.push(row);
    }
    if rows.is_empty() {
        bail!("{}: no epochs", path.display());
    }
    Ok(rows)
}

/// `schedule.epochs` of a run's config, after checking that the config is the run's
/// (its scene, algo and seed are those of the name).
fn read_budget(path: &Path, name: &RunName) -> Result<usize> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let table: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}: not a TOML config", path.display()))?;
    let get = |section: &str, field: &str| {
        table
            .get(section)
            .and_then(|s| if field.is_empty() { Some(s) } else { s.get(field) })
            .ok_or_else(|| {
                let at = if field.is_empty() { section.to_string() } else { format!("{section}.{field}") };
                anyhow!("{}: no `{at}`", path.display())
            })
    };
    let mismatch = |field: &str, there: String, named: String| {
        anyhow!(
            "{}: `{field}` is {there}, but the run is named for {named}",
            path.display()
        )
    };
    let scene = get("scene", "name")?.as_str().unwrap_or_default();
    if scene != name.scene {
        return Err(mismatch("scene.name", format!("{scene:?}"), format!("{:?}", name.scene)));
    }
    let algo = get("algo", "")?.as_str().unwrap_or_default();
    if algo != name.algo.name() {
        return Err(mismatch("algo", format!("{algo:?}"), format!("{:?}", name.algo.name())));
    }
    let seed = get("run", "seed")?.as_integer();
    if seed != Some(name.seed as i64) {
        return Err(mismatch("run.seed", format!("{seed:?}"), format!("seed {}", name.seed)));
    }
    let epochs = get("schedule", "epochs")?
        .as_integer()
        .filter(|&e| e > 0)
        .ok_or_else(|| anyhow!("{}: `schedule.epochs` is not a positive integer", path.display()))?;
    Ok(epochs as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_names_read_back_to_scene_algo_variant_and_seed() {
        let name = RunName::parse("pick_and_place-micro-g-air-seed12").unwrap();
        assert_eq!(name.scene, "pick_and_place");
        assert_eq!(name.algo, Algo::MicroG);
        assert_eq!(name.variant.as_deref(), Some("air"));
        assert_eq!(name.seed, 12);
        assert_eq!(name.task(), "pick_and_place-air");
        let name = RunName::parse("receptor-mamic-seed0").unwrap();
        assert_eq!((name.algo, name.variant, name.seed), (Algo::Mamic, None, 0));
        let name = RunName::parse("push_hard-micro-sg-seed3").unwrap();
        assert_eq!((name.algo, name.variant.clone()), (Algo::MicroSg, None));
        for text in ["push_hard-micro-sg-seed3", "pick_and_place-micro-g-air-seed12", "push-her-w8_b2048_hostB-seed0"] {
            assert_eq!(RunName::parse(text).unwrap().to_string(), text);
        }
    }

    #[test]
    fn other_names_are_not_runs() {
        for name in [
            "push-her-seed",
            "push-her-seed0-hostB",
            "push-her",
            "nowhere-her-seed0",
            "push-sac-seed0",
            "push-her--seed0",
            "push-microg-seed0",
        ] {
            assert_eq!(RunName::parse(name), None, "{name}");
        }
    }
}
