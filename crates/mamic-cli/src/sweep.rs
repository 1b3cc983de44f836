//! `mamic sweep <spec.toml>`: every point of a grid of scenes x algos x seeds x named
//! config-override sets, each an ordinary run directory trained by its own `mamic train`
//! child process, N at a time.
//!
//! The pieces a cluster driver (Ray) needs are public and free of scheduling:
//! [`read_spec`], [`expand`] (points with their run directory, their `mamic train`
//! arguments and their resolved config) and [`status`] (new, partial or done, and a
//! directory holding another point's run refused). `mamic sweep --dry-run --json` prints
//! the same for a driver that is not Rust.
//!
//! A point's run is exactly `mamic train` with its arguments, run by hand: the child is
//! this same binary (`std::env::current_exe`), its config is resolved by the train verb's
//! own code (the arguments are parsed as a `train` command line and given to
//! `train::resolve_config`), and the sweep adds nothing to it. Finished points are
//! skipped and interrupted ones continued with `mamic train --resume DIR --epochs N`, so a
//! sweep killed at any moment and started again ends with the metrics of one that never
//! stopped; with a spec's `epochs` raised, its finished points go on to the new budget.
use anyhow::{anyhow, bail, Context, Result};
use clap::{Args, Parser};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use mamic_core::run::{CONFIG_FILE, METRICS_FILE};
use mamic_core::{Algo, TrainConfig};
use mamic_util::atomic::is_temp_file_of;
use serde::Deserialize;
use std::collections::HashMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct SweepArgs {
    /// The sweep spec (TOML; see benchmarks/sweeps/).
    spec: PathBuf,
    /// Runs at a time (default: the spec's `jobs`, else as many as the cores hold at each
    /// run's `run.torch_threads`, at least 1).
    #[arg(long)]
    jobs: Option<usize>,
    /// List the points, their run directories and status (new, partial, done); run nothing.
    #[arg(long)]
    dry_run: bool,
    /// With --dry-run: print the points as one JSON object (for scripts and cluster drivers).
    #[arg(long, requires = "dry_run")]
    json: bool,
    /// Only this point (by name, as --dry-run lists them; repeatable).
    #[arg(long, value_name = "POINT")]
    only: Vec<String>,
    /// Run the points as Ray Tune trials on a Ray cluster: `auto` (the cluster this node
    /// belongs to), `HOST:PORT` (its head), or `local` (a Ray started for this sweep).
    /// Runs the Python package's driver (`pip install mamic[ray]`; its Python is
    /// `$MAMIC_PYTHON`, else `python3`), which runs each point with this binary.
    #[arg(long, value_name = "ADDRESS", conflicts_with = "dry_run")]
    ray: Option<String>,
}

/// A spec as written. Paths in it (the root, and any in config overrides) are relative to
/// the working directory, as `mamic train`'s are.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    /// Where the points' run directories go.
    root: PathBuf,
    /// Each point's epoch budget (`mamic train --epochs`), unless its grid says otherwise.
    epochs: usize,
    /// Runs at a time (`--jobs` overrides it).
    jobs: Option<usize>,
    /// Overrides for every point, `section.field = value` as `mamic train --set` takes them.
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    grid: Vec<GridFile>,
}

/// One `[[grid]]`: its points are scenes x algos x seeds x override sets.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridFile {
    scenes: Vec<String>,
    algos: Vec<String>,
    seeds: Vec<u64>,
    epochs: Option<usize>,
    /// Overrides for every point of this grid (after the spec's own `set`); not part of
    /// the points' names.
    #[serde(default)]
    set: toml::Table,
    /// Named override sets, each a table of overrides (after `set`); the name goes into
    /// the point's name. None: one unnamed set.
    #[serde(default)]
    overrides: toml::Table,
}

/// A parsed spec.
pub struct Spec {
    /// The spec's file, quoted in errors.
    pub origin: String,
    /// Runs at a time, if the spec says.
    pub jobs: Option<usize>,
    pub root: PathBuf,
    file: SpecFile,
}

/// One point of a sweep: one run directory and the `mamic train` that makes it.
#[derive(Clone, Debug)]
pub struct Point {
    /// `<scene>-<algo>[-<override set>]-seed<S>`, the run directory's name under the root.
    pub name: String,
    /// The `[[grid]]` it comes from, counted from 1.
    pub grid: usize,
    pub dir: PathBuf,
    /// The arguments of the `mamic train` that makes this run (without the program name).
    pub train_args: Vec<String>,
    /// The config that `mamic train` with `train_args` resolves, validated; MaMiC's
    /// `stages.subgoal_model` is still empty where the run prepares F itself.
    pub config: TrainConfig,
}

impl Point {
    /// The arguments that continue this point's run from its latest checkpoint to the
    /// point's epoch budget (which may extend a run made with a smaller one).
    pub fn resume_args(&self) -> Vec<String> {
        vec![
            "train".into(),
            "--resume".into(),
            self.dir.display().to_string(),
            "--epochs".into(),
            self.config.schedule.epochs.to_string(),
        ]
    }
}

/// Where a point's run stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// No run yet (no directory, or an empty one).
    New,
    /// A run of this point with this many epochs of its budget done: continued with
    /// `--resume`.
    Partial(usize),
    /// Every epoch done.
    Done,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::New => "new",
            Status::Partial(_) => "partial",
            Status::Done => "done",
        }
    }

    fn epochs_done(self, budget: usize) -> usize {
        match self {
            Status::New => 0,
            Status::Partial(done) => done,
            Status::Done => budget,
        }
    }
}

/// Fields that are a grid's axes (or its epoch budget): set there, not in overrides, so
/// that a point's name says what it runs.
const AXIS_FIELDS: [(&str, &str); 4] = [
    ("scene.name", "scenes"),
    ("algo", "algos"),
    ("run.seed", "seeds"),
    ("schedule.epochs", "epochs"),
];

/// Reads and parses a spec; nothing in it is run or resolved yet.
pub fn read_spec(path: &Path) -> Result<Spec> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).with_context(|| format!("reading sweep spec {origin}"))?;
    parse_spec(&text, &origin)
}

/// Parses a spec's text; `origin` names it in errors.
pub fn parse_spec(text: &str, origin: &str) -> Result<Spec> {
    let file: SpecFile = toml::from_str(text).map_err(|e| {
        // toml's message spans lines (the source line, a caret): one line here.
        let message = e.to_string().split_whitespace().collect::<Vec<_>>().join(" ");
        anyhow!("{origin}: {message}")
    })?;
    if file.grid.is_empty() {
        bail!("{origin}: no [[grid]]: nothing to run");
    }
    if file.jobs == Some(0) {
        bail!("{origin}: `jobs` must be at least 1");
    }
    if file.root.as_os_str().is_empty() {
        bail!("{origin}: `root` is empty");
    }
    Ok(Spec {
        origin: origin.to_string(),
        jobs: file.jobs,
        root: file.root.clone(),
        file,
    })
}

/// Every point of the spec, each with its config resolved and validated exactly as
/// `mamic train` with its arguments resolves it: the first point that `mamic train`
/// would refuse (an unknown scene, algo or field, a value out of range) is an error
/// naming the point and the train verb's own message; so are two points with one run
/// directory. Points come seed by seed (every point's first seed before any second
/// seed), then in spec order, so that a sweep stopped early has whole figures at fewer
/// seeds.
pub fn expand(spec: &Spec) -> Result<Vec<Point>> {
    let origin = &spec.origin;
    let common = assignments(&spec.file.set, &format!("{origin}: [set]"))?;
    let mut points: Vec<(usize, Point)> = Vec::new();
    for (g, grid) in spec.file.grid.iter().enumerate() {
        let grid_number = g + 1;
        let at = format!("{origin}: grid {grid_number}");
        for (axis, values) in [
            ("scenes", grid.scenes.len()),
            ("algos", grid.algos.len()),
            ("seeds", grid.seeds.len()),
        ] {
            if values == 0 {
                bail!("{at}: `{axis}` is empty: the grid has no points");
            }
        }
        let epochs = grid.epochs.unwrap_or(spec.file.epochs);
        let grid_set = assignments(&grid.set, &format!("{at}, set"))?;
        let mut sets: Vec<(Option<&str>, Vec<String>)> = Vec::new();
        for (name, table) in &grid.overrides {
            check_set_name(name).map_err(|why| anyhow!("{at}: override set {name:?}: {why}"))?;
            let toml::Value::Table(table) = table else {
                bail!("{at}: override set {name:?} must be a table of section.field = value");
            };
            sets.push((
                Some(name),
                assignments(table, &format!("{at}, override set {name:?}"))?,
            ));
        }
        if sets.is_empty() {
            sets.push((None, Vec::new()));
        }
        for (seed_index, seed) in grid.seeds.iter().enumerate() {
            for scene in &grid.scenes {
                for algo in &grid.algos {
                    for (set_name, set) in &sets {
                        let name = match set_name {
                            Some(s) => format!("{scene}-{algo}-{s}-seed{seed}"),
                            None => format!("{scene}-{algo}-seed{seed}"),
                        };
                        let dir = spec.root.join(&name);
                        let mut args: Vec<String> = vec![
                            "train".into(),
                            scene.clone(),
                            "--algo".into(),
                            algo.clone(),
                            "--seed".into(),
                            seed.to_string(),
                            "--epochs".into(),
                            epochs.to_string(),
                        ];
                        for assignment in common.iter().chain(&grid_set).chain(set) {
                            args.push("--set".into());
                            args.push(assignment.clone());
                        }
                        args.push("--out".into());
                        args.push(dir.display().to_string());
                        let config = resolve(&args)
                            .with_context(|| format!("{at}: point {name}"))?;
                        let point = Point {
                            name,
                            grid: grid_number,
                            dir,
                            train_args: args,
                            config,
                        };
                        points.push((seed_index, point));
                    }
                }
            }
        }
    }
    points.sort_by_key(|(seed_index, _)| *seed_index); // stable: spec order within a seed
    let points: Vec<Point> = points.into_iter().map(|(_, p)| p).collect();
    let mut seen: HashMap<&Path, &Point> = HashMap::new();
    for point in &points {
        if let Some(first) = seen.insert(&point.dir, point) {
            bail!(
                "{origin}: point {} (grid {}) and point {} (grid {}) have one run directory, {}: \
                 each point needs its own (name an override set, or remove one of them)",
                first.name,
                first.grid,
                point.name,
                point.grid,
                point.dir.display()
            );
        }
    }
    Ok(points)
}

/// The spec's overrides as `--set` assignments (`section.field=value`, the value in TOML
/// syntax, which `--set` reads back to the same value), in the table's order. Nested
/// tables (`[set.ddpg]`, or unquoted dotted keys) are flattened into dotted paths.
fn assignments(table: &toml::Table, at: &str) -> Result<Vec<String>> {
    fn flatten(table: &toml::Table, prefix: &str, out: &mut Vec<(String, toml::Value)>) {
        for (key, value) in table {
            let path = if prefix.is_empty() {
                key.clone()
            } else {
                format!("{prefix}.{key}")
            };
            match value {
                toml::Value::Table(inner) => flatten(inner, &path, out),
                value => out.push((path, value.clone())),
            }
        }
    }
    let mut flat = Vec::new();
    flatten(table, "", &mut flat);
    flat.into_iter()
        .map(|(path, value)| {
            if let Some((_, axis)) = AXIS_FIELDS.iter().find(|(field, _)| *field == path) {
                bail!("{at}: `{path}` is given by the grid's `{axis}`, not by an override");
            }
            Ok(format!("{path}={value}"))
        })
        .collect()
}

/// An override set's name goes into a directory name.
fn check_set_name(name: &str) -> std::result::Result<(), &'static str> {
    let allowed = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.';
    if name.is_empty() || name.starts_with('.') || !name.chars().all(allowed) {
        return Err("a name is letters, digits, '_', '-' and '.' (not first)");
    }
    Ok(())
}

/// The config `mamic <args>` (a `train` command line) would train: the arguments parsed
/// by the `mamic` parser itself and resolved by the train verb's own function.
fn resolve(args: &[String]) -> Result<TrainConfig> {
    let line = std::iter::once("mamic".to_string()).chain(args.iter().cloned());
    let cli = crate::Cli::try_parse_from(line).map_err(|e| {
        let first = e.to_string().lines().next().unwrap_or_default().to_string();
        anyhow!("not a valid `mamic train` command line: {first}")
    })?;
    match &cli.command {
        crate::Command::Train(train) => crate::train::resolve_config(train),
        _ => bail!("not a `mamic train` command line"),
    }
}

/// Where a point's run stands, read from its directory (nothing is written). A directory
/// that holds a run of another config, or files that are not a run's, is an error naming
/// the directory (and the first differing field): it is never overwritten.
pub fn status(point: &Point) -> Result<Status> {
    let dir = &point.dir;
    let config_path = dir.join(CONFIG_FILE);
    if !config_path.exists() {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return Ok(Status::New);
        };
        for entry in entries {
            let name = entry?.file_name().to_string_lossy().into_owned();
            // What a run killed while writing its config.toml leaves (mamic_util's atomic
            // writes): removed before the run starts.
            if !is_temp_file_of(&name, CONFIG_FILE) {
                bail!(
                    "point {}: {} is not empty and holds no mamic run (no {CONFIG_FILE}): \
                     nothing in it is overwritten; move it away or change the spec's root",
                    point.name,
                    dir.display()
                );
            }
        }
        return Ok(Status::New);
    }
    let origin = config_path.display().to_string();
    let text = std::fs::read_to_string(&config_path).with_context(|| format!("reading {origin}"))?;
    let recorded = TrainConfig::from_toml(&text, &origin)
        .with_context(|| format!("point {}: {} holds a run", point.name, dir.display()))?;
    let mut expected = point.config.clone();
    // A MaMiC run without a given F prepares it and records its file: F is made from
    // the [stages] settings compared here, so the file's path says nothing more.
    if expected.algo == Algo::Mamic && expected.stages.subgoal_model.is_empty() {
        expected.stages.subgoal_model = recorded.stages.subgoal_model.clone();
    }
    // The budget only says where the run stops: a run of a smaller one is this point's,
    // continued to the point's budget (`resume_args`).
    let budget = expected.schedule.epochs;
    expected.schedule.epochs = recorded.schedule.epochs;
    if let Some((field, there, here)) = first_difference(&recorded, &expected) {
        bail!(
            "point {}: {} holds a run of another point: its {CONFIG_FILE} has `{field}` = {there}, \
             the point has {here}; nothing is overwritten (move the directory away, or change the spec's root)",
            point.name,
            dir.display()
        );
    }
    let (epochs_done, _) = metrics_progress(dir);
    Ok(if epochs_done >= budget {
        Status::Done
    } else {
        Status::Partial(epochs_done)
    })
}

/// The first field (a dotted path) where two configs differ, with both values.
fn first_difference(there: &TrainConfig, here: &TrainConfig) -> Option<(String, String, String)> {
    fn walk(a: &toml::Value, b: &toml::Value, path: &str) -> Option<(String, String, String)> {
        match (a, b) {
            (toml::Value::Table(ta), toml::Value::Table(tb)) => {
                for (key, va) in ta {
                    let sub = if path.is_empty() {
                        key.clone()
                    } else {
                        format!("{path}.{key}")
                    };
                    match tb.get(key) {
                        Some(vb) => {
                            if let Some(d) = walk(va, vb, &sub) {
                                return Some(d);
                            }
                        }
                        None => return Some((sub, va.to_string(), "nothing".into())),
                    }
                }
                tb.keys()
                    .find(|k| !ta.contains_key(*k))
                    .map(|k| {
                        let sub = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                        (sub, "nothing".into(), tb[k].to_string())
                    })
            }
            _ if a == b => None,
            _ => Some((path.to_string(), a.to_string(), b.to_string())),
        }
    }
    if there == here {
        return None;
    }
    // A config TOML cannot hold is refused by validation long before: no difference
    // found is then reported as the whole config.
    match (toml::Value::try_from(there), toml::Value::try_from(here)) {
        (Ok(a), Ok(b)) => walk(&a, &b, "").or_else(|| Some(("(config)".into(), "?".into(), "?".into()))),
        _ => Some(("(config)".into(), "?".into(), "?".into())),
    }
}

/// Epochs in a run directory's metrics.csv and the last epoch's test success (0 and
/// None without a file). The file is written atomically, so it is always whole.
fn metrics_progress(dir: &Path) -> (usize, Option<f64>) {
    let Ok(text) = std::fs::read_to_string(dir.join(METRICS_FILE)) else {
        return (0, None);
    };
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let Some(header) = lines.next() else {
        return (0, None);
    };
    let column = header.split(',').position(|c| c == "test_success");
    let rows: Vec<&str> = lines.collect();
    let last = rows.last().and_then(|row| {
        let value = row.split(',').nth(column?)?;
        value.parse::<f64>().ok()
    });
    (rows.len(), last)
}

/// Runs at a time: `--jobs`, else the spec's, else as many runs as the cores hold at
/// the largest `run.torch_threads` of the points to run (each run's libtorch threads
/// are what it keeps busy between rollouts), at least 1.
fn jobs_for(args_jobs: Option<usize>, spec: &Spec, points: &[&Point]) -> Result<usize> {
    if let Some(jobs) = args_jobs.or(spec.jobs) {
        if jobs == 0 {
            bail!("--jobs must be at least 1");
        }
        return Ok(jobs);
    }
    let threads = points
        .iter()
        .map(|p| p.config.run.torch_threads)
        .max()
        .unwrap_or(1)
        .max(1);
    Ok((mamic_util::available_cores() / threads).max(1))
}

pub fn sweep_verb(args: SweepArgs) -> Result<()> {
    let spec = read_spec(&args.spec)?;
    let mut points = expand(&spec)?;
    if !args.only.is_empty() {
        for name in &args.only {
            if !points.iter().any(|p| &p.name == name) {
                bail!("--only {name}: no such point in {} (see --dry-run)", spec.origin);
            }
        }
        points.retain(|p| args.only.contains(&p.name));
    }
    // Every directory is looked at before anything runs: a foreign one stops the sweep
    // before any run starts.
    let statuses: Vec<Status> = points.iter().map(status).collect::<Result<_>>()?;
    let to_run: Vec<&Point> = points
        .iter()
        .zip(&statuses)
        .filter(|(_, s)| **s != Status::Done)
        .map(|(p, _)| p)
        .collect();
    let jobs = jobs_for(args.jobs, &spec, &to_run)?;
    if let Some(address) = &args.ray {
        return sweep_on_ray(&args.spec, address, args.jobs, &args.only);
    }
    if args.dry_run {
        print_points(&spec, &points, &statuses, jobs, args.json);
        return Ok(());
    }
    run_points(&spec, &points, &statuses, jobs)
}

/// `--ray`: the Python driver (`mamic._sweep`) with this binary as every trial's
/// `mamic`; the spec has been read and checked here first, so a bad one is refused the
/// same way as locally.
fn sweep_on_ray(spec: &Path, address: &str, jobs: Option<usize>, only: &[String]) -> Result<()> {
    let python = std::env::var_os("MAMIC_PYTHON").unwrap_or_else(|| "python3".into());
    let exe = std::env::current_exe().context("cannot find this binary's path for the trials")?;
    let mut command = Command::new(&python);
    command.args(["-m", "mamic._sweep"]).arg(spec).args(["--address", address]);
    if let Some(jobs) = jobs {
        command.args(["--jobs", &jobs.to_string()]);
    }
    for point in only {
        command.args(["--only", point]);
    }
    let status = command.env("MAMIC_BIN", &exe).status().map_err(|e| {
        anyhow!(
            "--ray: cannot start {} ({e}): set MAMIC_PYTHON to a Python that has `pip install mamic[ray]`",
            python.to_string_lossy()
        )
    })?;
    if !status.success() {
        bail!(
            "--ray {address}: the Ray driver ({} -m mamic._sweep) failed ({status}); its message is above",
            python.to_string_lossy()
        );
    }
    Ok(())
}

fn print_points(spec: &Spec, points: &[Point], statuses: &[Status], jobs: usize, json: bool) {
    if json {
        let list: Vec<serde_json::Value> = points
            .iter()
            .zip(statuses)
            .map(|(p, s)| {
                serde_json::json!({
                    "name": p.name,
                    "grid": p.grid,
                    "dir": p.dir.display().to_string(),
                    "scene": p.config.scene.name,
                    "algo": p.config.algo.name(),
                    "seed": p.config.run.seed,
                    "epochs": p.config.schedule.epochs,
                    "torch_threads": p.config.run.torch_threads,
                    "status": s.name(),
                    "epochs_done": s.epochs_done(p.config.schedule.epochs),
                    "train_args": p.train_args,
                    "resume_args": p.resume_args(),
                })
            })
            .collect();
        let summary = serde_json::json!({
            "spec": spec.origin,
            "root": spec.root.display().to_string(),
            "jobs": jobs,
            "points": list,
        });
        println!("{summary}");
        return;
    }
    println!(
        "{}: {} points under {}, {jobs} at a time",
        spec.origin,
        points.len(),
        spec.root.display()
    );
    let width = points.iter().map(|p| p.name.len()).max().unwrap_or(0);
    for (p, s) in points.iter().zip(statuses) {
        let budget = p.config.schedule.epochs;
        println!(
            "  {:7} {:>4}/{budget:<4} {:width$}  {}",
            s.name(),
            s.epochs_done(budget),
            p.name,
            p.dir.display()
        );
    }
}

/// A point's child process.
struct Running {
    point: usize,
    child: Child,
    bar: ProgressBar,
}

/// The log of a point's children (stdout and stderr, appended run after run), beside its
/// run directory: a new run needs an empty directory.
fn log_path(point: &Point) -> PathBuf {
    point.dir.with_file_name(format!("{}.log", point.name))
}

fn run_points(spec: &Spec, points: &[Point], statuses: &[Status], jobs: usize) -> Result<()> {
    let todo: Vec<usize> = (0..points.len())
        .filter(|&i| statuses[i] != Status::Done)
        .collect();
    let skipped = points.len() - todo.len();
    if todo.is_empty() {
        println!(
            "{}: all {} points done under {}; nothing to run",
            spec.origin,
            points.len(),
            spec.root.display()
        );
        return Ok(());
    }
    std::fs::create_dir_all(&spec.root)
        .with_context(|| format!("creating the sweep's root {}", spec.root.display()))?;
    let exe = std::env::current_exe().context("finding the mamic binary to run the points")?;
    let multi = MultiProgress::new();
    let total = multi.add(ProgressBar::new(points.len() as u64));
    total.set_style(
        ProgressStyle::with_template("sweep {bar:30} {pos}/{len} done {msg} [{elapsed_precise}]")
            .expect("valid template"),
    );
    total.set_position(skipped as u64);
    let point_style = ProgressStyle::with_template("  {prefix} {msg} [{elapsed}]")
        .expect("valid template");
    let say = |line: String| multi.suspend(|| eprintln!("{line}"));
    if skipped > 0 {
        say(format!("{skipped} of {} points already done: skipped", points.len()));
    }
    let mut next = 0;
    let mut running: Vec<Running> = Vec::new();
    let mut failed: Vec<(usize, String)> = Vec::new();
    let mut finished = 0;
    let mut last_poll = Instant::now() - Duration::from_secs(10);
    loop {
        while running.len() < jobs && next < todo.len() {
            let i = todo[next];
            next += 1;
            let point = &points[i];
            let resumed = statuses[i] != Status::New;
            match start(&exe, point, resumed) {
                Ok(child) => {
                    let bar = multi.add(ProgressBar::new_spinner());
                    bar.set_style(point_style.clone());
                    bar.set_prefix(point.name.clone());
                    bar.set_message(format!("epoch {}/{}", statuses[i].epochs_done(point.config.schedule.epochs), point.config.schedule.epochs));
                    let how = if resumed { "resumed" } else { "started" };
                    say(format!("{how} {} (log {})", point.name, log_path(point).display()));
                    running.push(Running {
                        point: i,
                        child,
                        bar,
                    });
                }
                Err(e) => failed.push((i, format!("{e:#}"))),
            }
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
        let poll = last_poll.elapsed() >= Duration::from_secs(1);
        if poll {
            last_poll = Instant::now();
        }
        let mut still = Vec::with_capacity(running.len());
        for mut r in running {
            let point = &points[r.point];
            let budget = point.config.schedule.epochs;
            match r.child.try_wait() {
                Ok(None) => {
                    if poll {
                        let (epochs, success) = metrics_progress(&point.dir);
                        let success = success.map_or("-".into(), |s| format!("{s:.3}"));
                        r.bar.set_message(format!("epoch {epochs}/{budget} test success {success}"));
                    }
                    still.push(r);
                }
                Ok(Some(exit)) => {
                    multi.remove(&r.bar);
                    let (epochs, success) = metrics_progress(&point.dir);
                    if exit.success() && epochs >= budget {
                        finished += 1;
                        total.inc(1);
                        let success = success.map_or("-".into(), |s| format!("{s:.3}"));
                        say(format!("done {}: {epochs} epochs, last test success {success}", point.name));
                    } else {
                        let why = last_error_line(&log_path(point)).unwrap_or_else(|| format!("{exit}"));
                        say(format!("FAILED {}: {why}", point.name));
                        failed.push((r.point, why));
                    }
                }
                Err(e) => {
                    multi.remove(&r.bar);
                    failed.push((r.point, format!("waiting for its process: {e}")));
                }
            }
        }
        running = still;
        let left = todo.len() - next;
        let failures = if failed.is_empty() {
            String::new()
        } else {
            format!(", {} failed", failed.len())
        };
        total.set_message(format!("{} running, {left} left{failures}", running.len()));
    }
    total.finish_and_clear();
    if !failed.is_empty() {
        for (i, why) in &failed {
            eprintln!(
                "point {} failed: {why} (log {})",
                points[*i].name,
                log_path(&points[*i]).display()
            );
        }
        bail!(
            "{} of {} points failed (the others are done); run the sweep again to retry them",
            failed.len(),
            todo.len()
        );
    }
    println!(
        "{}: {} points done under {} ({finished} run now, {skipped} done before)",
        spec.origin,
        points.len(),
        spec.root.display()
    );
    Ok(())
}

/// Starts a point's `mamic train` (or `train --resume`), its output into its log.
fn start(exe: &Path, point: &Point, resume: bool) -> Result<Child> {
    if !resume && point.dir.is_dir() {
        // What a run killed while writing its config.toml left (status() allowed only that).
        mamic_util::atomic::remove_stale_temp_files(&point.dir, &[CONFIG_FILE])
            .with_context(|| format!("cleaning {}", point.dir.display()))?;
    }
    let args = if resume {
        point.resume_args()
    } else {
        point.train_args.clone()
    };
    let log = log_path(point);
    let mut out = File::options()
        .create(true)
        .append(true)
        .open(&log)
        .with_context(|| format!("opening the log {}", log.display()))?;
    writeln!(out, "== mamic {}", args.join(" ")).with_context(|| format!("writing {}", log.display()))?;
    let err = out.try_clone().with_context(|| format!("opening the log {}", log.display()))?;
    let mut command = Command::new(exe);
    command
        .args(&args)
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err);
    die_with_the_sweep(&mut command);
    command
        .spawn()
        .with_context(|| format!("starting {} for point {}", exe.display(), point.name))
}

/// The last `error:` line of a log (what `mamic` prints when it fails).
fn last_error_line(log: &Path) -> Option<String> {
    let text = std::fs::read_to_string(log).ok()?;
    text.lines()
        .rev()
        .find(|l| l.starts_with("error:"))
        .map(str::to_string)
}

/// On Linux a point's process is killed when the sweep dies (kill -9 included): left
/// running, it would still be writing its run directory when the sweep is started again
/// and resumes that same run beside it. Children are started from the main thread only,
/// which lives as long as the sweep (the signal follows the thread that started them).
#[cfg(target_os = "linux")]
fn die_with_the_sweep(command: &mut Command) {
    use std::os::unix::process::CommandExt;
    let sweep = std::process::id() as libc::pid_t;
    // SAFETY: between fork and exec only two system calls run, no allocation.
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The sweep died before the call: nothing would stop this child.
            if libc::getppid() != sweep {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
fn die_with_the_sweep(_command: &mut Command) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_become_set_assignments_that_read_back_to_their_values() {
        let table: toml::Table = toml::from_str(
            "\"scene.air_goals\" = \"always\"\nddpg.batch_size = 512\n[curriculum]\nalpha_threshold = 0.125\n",
        )
        .unwrap();
        let got = assignments(&table, "t").unwrap();
        let mut want = vec![
            "scene.air_goals=\"always\"".to_string(),
            "ddpg.batch_size=512".to_string(),
            "curriculum.alpha_threshold=0.125".to_string(),
        ];
        let mut sorted = got.clone();
        sorted.sort();
        want.sort();
        assert_eq!(sorted, want);
        let mut config = TrainConfig::for_scene("pick_and_place");
        for a in &got {
            config.set(a).unwrap();
        }
        assert_eq!(config.scene.air_goals, "always");
        assert_eq!(config.ddpg.batch_size, 512);
        assert_eq!(config.curriculum.alpha_threshold, 0.125);
    }

    #[test]
    fn axis_fields_are_refused_in_overrides() {
        let table: toml::Table = toml::from_str("run.seed = 4").unwrap();
        let err = assignments(&table, "spec").unwrap_err().to_string();
        assert!(err.contains("`run.seed`") && err.contains("`seeds`"), "{err}");
    }

    #[test]
    fn the_first_differing_field_is_named() {
        let a = TrainConfig::for_scene("push");
        let mut b = a.clone();
        assert!(first_difference(&a, &b).is_none());
        b.ddpg.batch_size = 7;
        let (field, there, here) = first_difference(&a, &b).unwrap();
        assert_eq!(field, "ddpg.batch_size");
        assert_eq!((there, here), (a.ddpg.batch_size.to_string(), "7".to_string()));
    }
}
