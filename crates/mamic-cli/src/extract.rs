//! `mamic extract`: sub-goals from demonstrations and the regressor F (the paper's
//! Method 1 and Fig. 4), and the cache of F per scene that MaMiC training uses
//! ([`prepare_subgoal_model`]).
//!
//! The work is mamic-subgoals' (extraction, F) and mamic-io's (demo files, pictures);
//! this module reads the demonstrations, picks the goal space of each sub-goal index,
//! splits off the held-out demonstrations and writes the directory:
//!
//! - `subgoals.safetensors`: F and what its outputs mean ([`SubgoalModel`]), written last
//!   so that its presence means a complete extraction;
//! - `subgoal_stats.csv`: per sub-goal index, how often it was found, in which space, at
//!   which step, where (and, for receptor demonstrations, how often near the receptor);
//! - `f_error.csv`: F's held-out error against the number of training demonstrations;
//! - `fig4.png`: the paper's Fig. 4 for the first three demonstrations, and
//!   `fig4_signals.csv`, its numbers (for `mamic report`, which draws it again from a
//!   committed copy).
use anyhow::{bail, Context, Result};
use clap::Args;
use mamic_sim::env::goal_distance;
use mamic_sim::{FetchEnv, SceneConfig, SceneKind, Trajectory};
use mamic_subgoals::{
    extract, Demonstration, Extraction, ExtractionConfig, ModelInfo, RegressorConfig, SubgoalError,
    SubgoalModel, SubgoalRegressor, SubgoalSpace, MODEL_FORMAT,
};
use mamic_util::atomic::write_bytes_atomically;
use std::fmt::Write as _;
use std::ops::Range;
use std::path::{Path, PathBuf};
use tch::Device;

/// F's file in an extraction directory.
pub const MODEL_FILE: &str = "subgoals.safetensors";
pub const STATS_FILE: &str = "subgoal_stats.csv";
pub const ERROR_FILE: &str = "f_error.csv";
pub const FIGURE_FILE: &str = "fig4.png";
pub const SIGNALS_FILE: &str = "fig4_signals.csv";
/// The demonstrations [`prepare_subgoal_model`] generates, in its cache directory.
pub const DEMOS_FILE: &str = "demos.mcap";
/// Where MaMiC training caches F by default, relative to the working directory (the
/// repository's root under `cargo run`); ignored by git.
pub const DEFAULT_CACHE_DIR: &str = "data/subgoals";

/// The gripper's position in an observation (mamic-sim's `GoalSpace::Gripper`): the
/// second goal space a sub-goal may live in.
const GRIPPER_COLUMNS: Range<usize> = 0..3;
/// The receptor's position in a receptor observation (after Fetch's 25 values; the
/// activation flag follows).
const RECEPTOR_COLUMNS: Range<usize> = 25..28;
/// "Near the receptor", for the statistics: the 5 cm.
const RECEPTOR_RADIUS: f64 = 0.05;
/// The most demonstrations held out for F's error, and the training-set sizes its error
/// is measured at (below the number of training demonstrations, which is measured too).
const MAX_HELD_OUT: usize = 200;
const TRAIN_SIZES: [usize; 7] = [10, 20, 50, 100, 200, 500, 1000];
/// Demonstrations drawn in `fig4.png` (and written to `fig4_signals.csv`).
const FIGURE_DEMOS: usize = 3;
/// Bumped when the cache's contents change meaning (part of its key).
const CACHE_VERSION: u32 = 1;

#[derive(Args)]
pub struct ExtractArgs {
    /// The demonstrations: an MCAP file written by `mamic demo`.
    pub demos: PathBuf,
    /// K: the sub-goals taken from each demonstration (the highest peaks of its
    /// gradient ratio, in time order).
    #[arg(long, default_value_t = 1)]
    pub subgoals: usize,
    /// Seed of F's initial weights and batches.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output directory (created if missing).
    #[arg(short, long)]
    pub out: PathBuf,
    /// Replace an extraction already in the output directory.
    #[arg(long)]
    pub force: bool,
}

/// (training demonstrations, F's mean held-out error per sub-goal), smallest first.
pub type ErrorsBySize = Vec<(usize, Vec<f64>)>;

/// What one extraction wrote and measured.
#[derive(Clone, Debug)]
pub struct ExtractSummary {
    pub model: PathBuf,
    pub demos: usize,
    /// Demonstrations with all K sub-goals (F's training and held-out pairs).
    pub complete: usize,
    pub held_out: usize,
    pub errors: ErrorsBySize,
    /// Receptor demonstrations: the share in which some sub-goal lies within 5 cm of the
    /// receptor.
    pub receptor_share: Option<f64>,
}

/// `mamic extract`.
pub fn extract_verb(args: ExtractArgs) -> Result<()> {
    if args.subgoals == 0 {
        bail!("--subgoals 0: at least one sub-goal per demonstration");
    }
    let demos = mamic_io::demo_io::read_demos(&args.demos).context("the demonstrations")?;
    check_out_dir(&args.out, args.force)?;
    let extraction = ExtractionConfig {
        num_subgoals: args.subgoals,
        ..ExtractionConfig::default()
    };
    let source = serde_json::json!({
        "demos_file": args.demos.display().to_string(),
        "seed": args.seed,
    });
    let summary = extract_into(
        &demos,
        &args.out,
        &extraction,
        &RegressorConfig::default(),
        args.seed,
        source,
        true,
    )?;
    print_summary(&summary);
    Ok(())
}

fn print_summary(s: &ExtractSummary) {
    println!(
        "{} demonstrations, {} with all sub-goals ({} held out); wrote {} ({}, {}, {}, {})",
        s.demos,
        s.complete,
        s.held_out,
        s.model.display(),
        STATS_FILE,
        ERROR_FILE,
        FIGURE_FILE,
        SIGNALS_FILE
    );
    for (n, errors) in &s.errors {
        let each: Vec<String> = errors.iter().map(|e| format!("{e:.4}")).collect();
        println!(
            "F from {n} demonstrations: held-out error {} m",
            each.join(", ")
        );
    }
    if let Some(share) = s.receptor_share {
        println!(
            "a sub-goal within 5 cm of the receptor in {:.1} % of the demonstrations",
            100.0 * share
        );
    }
}

/// Refuses an output that is a file, or a directory holding an extraction (without
/// `force`), before any work; `extract_into` creates a missing one once it has
/// something to write.
fn check_out_dir(dir: &Path, force: bool) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        bail!("-o {}: not a directory", dir.display());
    }
    let ours = [MODEL_FILE, STATS_FILE, ERROR_FILE, FIGURE_FILE, SIGNALS_FILE];
    if let Some(found) = ours.iter().find(|f| dir.join(f).exists()) {
        if !force {
            bail!(
                "-o {}: already holds an extraction ({found}); pass --force to replace it",
                dir.display()
            );
        }
    }
    Ok(())
}

/// One demonstration's extraction and its F inputs.
struct Extracted {
    demo: Demonstration,
    extraction: Extraction,
}

/// The goal space names F's outputs are in, mamic-sim's (and the learner's) names.
fn space_name(kind: SceneKind, space: SubgoalSpace) -> &'static str {
    match space {
        SubgoalSpace::Other => "gripper",
        SubgoalSpace::Achieved if kind.has_object() => "object",
        SubgoalSpace::Achieved => "gripper",
    }
}

/// The peak's value in `space`.
fn value_in(peak: &mamic_subgoals::Peak, space: SubgoalSpace) -> &[f64] {
    match (space, &peak.other) {
        (SubgoalSpace::Other, Some(other)) => other,
        _ => &peak.achieved,
    }
}

/// Extracts the sub-goals of `demos`, trains F on those with all K, measures it on
/// held-out ones, and writes the extraction directory `dir` (created if missing; nothing
/// is written for input it refuses). The last demonstrations with all K sub-goals (a
/// fifth, at most 200) are held out; F is trained on the others and its error measured
/// with fewer of them too; the F written is the one trained on all of them.
/// Deterministic for fixed demonstrations, settings and seed.
pub fn extract_into(
    demos: &[Trajectory],
    dir: &Path,
    extraction: &ExtractionConfig,
    regressor: &RegressorConfig,
    seed: u64,
    source: serde_json::Value,
    progress: bool,
) -> Result<ExtractSummary> {
    let k = extraction.num_subgoals;
    extraction.validate().map_err(|e| match &e {
        SubgoalError::Config { field, .. } if field == "num_subgoals" => {
            anyhow::anyhow!("--subgoals {k}: {e}")
        }
        _ => anyhow::anyhow!("the extraction settings: {e}"),
    })?;
    let Some(first) = demos.first() else {
        bail!("no demonstrations to extract from");
    };
    let kind = SceneKind::from_name(&first.scene)
        .with_context(|| format!("the demonstrations' scene `{}`", first.scene))?;
    let observation_size = first.observations.first().map_or(0, Vec::len);
    for (i, t) in demos.iter().enumerate() {
        if t.scene != first.scene {
            bail!(
                "demonstration {i} is of scene `{}`, demonstration 0 of `{}`: one scene per extraction",
                t.scene,
                first.scene
            );
        }
        if t.observations.iter().any(|o| o.len() != observation_size) {
            bail!("demonstration {i} has observations of another size than {observation_size}");
        }
    }
    let longest = demos
        .iter()
        .map(|t| t.observations.len())
        .max()
        .unwrap_or(0);
    let most_peaks = if longest > 2 {
        (longest - 3) / extraction.min_separation + 1
    } else {
        0
    };
    if k > most_peaks {
        bail!(
            "--subgoals {k}: a demonstration of {} states has at most {most_peaks} peaks {} steps apart",
            longest,
            extraction.min_separation
        );
    }

    if progress {
        eprintln!(
            "extract: {} {} demonstrations, K = {k}",
            demos.len(),
            first.scene
        );
    }
    let extracted = demos
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let demo = Demonstration::from_rows(
                &t.observations,
                &t.achieved_goals,
                &t.desired_goals,
                Some(GRIPPER_COLUMNS),
            )
            .and_then(|demo| {
                let extraction = extract(extraction, &demo.trajectory())?;
                Ok(Extracted { demo, extraction })
            });
            demo.with_context(|| format!("demonstration {i} (seed {})", t.seed))
        })
        .collect::<Result<Vec<_>>>()?;

    let complete: Vec<&Extracted> = extracted
        .iter()
        .filter(|e| e.extraction.is_complete())
        .collect();
    if complete.len() < 2 {
        bail!(
            "--subgoals {k}: only {} of {} demonstrations have {k} sub-goals; F needs at least 2 \
             (fewer sub-goals, or more demonstrations)",
            complete.len(),
            demos.len()
        );
    }
    // Each index's space: the one most complete demonstrations have there (a tie: the
    // gripper's, "the gripper before the object moves").
    let spaces: Vec<SubgoalSpace> = (0..k)
        .map(|i| {
            let achieved = complete
                .iter()
                .filter(|e| e.extraction.peaks[i].space == SubgoalSpace::Achieved)
                .count();
            if 2 * achieved > complete.len() {
                SubgoalSpace::Achieved
            } else {
                SubgoalSpace::Other
            }
        })
        .collect();
    let (mut starts, mut targets) = (Vec::new(), Vec::new());
    for e in &complete {
        starts.extend_from_slice(e.demo.start_state());
        for (peak, &space) in e.extraction.peaks.iter().zip(&spaces) {
            targets.extend(value_in(peak, space).iter().map(|&v| v as f32));
        }
    }
    // F's input: the observation and the desired goal (3 values in every scene).
    let input = observation_size + 3;
    let n = complete.len();
    let held_out = (n / 5).clamp(1, MAX_HELD_OUT);
    let train = n - held_out;
    let (train_x, test_x) = starts.split_at(train * input);
    let (train_y, test_y) = targets.split_at(train * k * 3);
    let sizes: Vec<usize> = TRAIN_SIZES
        .iter()
        .copied()
        .filter(|&s| s < train)
        .chain([train])
        .collect();

    // One libtorch thread while F trains: the same bits on any machine, and F is too
    // small to gain from more. The caller's setting is restored after.
    let threads = tch::get_num_threads();
    tch::set_num_threads(1);
    let trained = train_sizes(
        regressor, input, k, seed, &sizes, train_x, train_y, test_x, test_y, progress,
    );
    tch::set_num_threads(threads);
    let (errors, f) = trained?;

    let receptor = (kind == SceneKind::Receptor
        && observation_size == FetchEnv::observation_size_for(SceneKind::Receptor))
    .then(|| {
        demos
            .iter()
            .map(|t| {
                let r = &t.observations[0][RECEPTOR_COLUMNS];
                [r[0], r[1], r[2]]
            })
            .collect::<Vec<_>>()
    });
    let rows = extracted.iter().map(|e| &e.extraction).collect::<Vec<_>>();
    let (stats, receptor_share) = stats_csv(kind, &rows, &spaces, receptor.as_deref());
    let figure = figure(&first.scene, demos, &rows);
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    write_bytes_atomically(&dir.join(STATS_FILE), stats.as_bytes())
        .with_context(|| format!("writing {}", dir.join(STATS_FILE).display()))?;
    write_bytes_atomically(
        &dir.join(ERROR_FILE),
        error_csv(k, held_out, &errors).as_bytes(),
    )
    .with_context(|| format!("writing {}", dir.join(ERROR_FILE).display()))?;
    mamic_io::write_png_image(&dir.join(FIGURE_FILE), &figure)?;
    write_bytes_atomically(&dir.join(SIGNALS_FILE), signals_csv(demos, &rows).as_bytes())
        .with_context(|| format!("writing {}", dir.join(SIGNALS_FILE).display()))?;

    let held_out_error = errors.last().map(|(_, e)| e.clone()).unwrap_or_default();
    let info = ModelInfo {
        format: MODEL_FORMAT.into(),
        scene: first.scene.clone(),
        space_names: spaces.iter().map(|&s| space_name(kind, s).into()).collect(),
        spaces,
        observation_size,
        extraction: extraction.clone(),
        demos: demos.len(),
        complete_demos: n,
        train_demos: train,
        held_out_demos: held_out,
        held_out_error,
        source,
    };
    let model = SubgoalModel::new(f, info).map_err(|e| anyhow::anyhow!("F: {e}"))?;
    let model_path = dir.join(MODEL_FILE);
    model.save(&model_path)?;
    Ok(ExtractSummary {
        model: model_path,
        demos: demos.len(),
        complete: n,
        held_out,
        errors,
        receptor_share,
    })
}

/// Trains one F per training-set size (the first `size` training pairs, the same seed)
/// and measures each on the held-out pairs; returns the errors and the last F.
#[allow(clippy::too_many_arguments)]
fn train_sizes(
    config: &RegressorConfig,
    input: usize,
    k: usize,
    seed: u64,
    sizes: &[usize],
    train_x: &[f32],
    train_y: &[f32],
    test_x: &[f32],
    test_y: &[f32],
    progress: bool,
) -> Result<(ErrorsBySize, SubgoalRegressor)> {
    let mut errors = Vec::new();
    let mut last = None;
    for &size in sizes {
        let mut f = SubgoalRegressor::new(config, input, k, 3, seed, Device::Cpu)
            .map_err(|e| anyhow::anyhow!("F: {e}"))?;
        f.train(&train_x[..size * input], &train_y[..size * k * 3])
            .map_err(|e| anyhow::anyhow!("training F on {size} demonstrations: {e}"))?;
        let error = f
            .mean_distance_per_subgoal(test_x, test_y)
            .map_err(|e| anyhow::anyhow!("F's held-out error: {e}"))?;
        if progress {
            let mean = error.iter().sum::<f64>() / k as f64;
            eprintln!("extract: F from {size} demonstrations: held-out error {mean:.4} m");
        }
        errors.push((size, error));
        last = Some(f);
    }
    Ok((errors, last.expect("at least one size")))
}

/// `subgoal_stats.csv` and, for receptor demonstrations, the share in which some
/// sub-goal lies within 5 cm of the receptor. One row per sub-goal index (1..=K): F's
/// space there; the share of demonstrations with that sub-goal; among those, the shares
/// in the gripper's and the object's space, the mean spike step, the mean and the
/// standard deviation of the sub-goal's position (in its own space); for receptor
/// demonstrations the share of all of them with that sub-goal within 5 cm of the
/// receptor. Then a row `any`: the shares with at least one sub-goal (and one near the
/// receptor).
fn stats_csv(
    kind: SceneKind,
    rows: &[&Extraction],
    spaces: &[SubgoalSpace],
    receptors: Option<&[[f64; 3]]>,
) -> (String, Option<f64>) {
    let n = rows.len() as f64;
    let mut csv = String::from(
        "subgoal,f_space,found_share,gripper_share,object_share,mean_step,\
         mean_x,mean_y,mean_z,std_x,std_y,std_z",
    );
    if receptors.is_some() {
        csv.push_str(",receptor_5cm_share");
    }
    csv.push('\n');
    let near = |d: usize, peak: &mamic_subgoals::Peak| {
        receptors.is_some_and(|r| goal_distance(&peak.subgoal, &r[d]) < RECEPTOR_RADIUS)
    };
    for (i, &space) in spaces.iter().enumerate() {
        let found: Vec<(usize, &mamic_subgoals::Peak)> = rows
            .iter()
            .enumerate()
            .filter_map(|(d, e)| e.peaks.get(i).map(|p| (d, p)))
            .collect();
        let m = found.len() as f64;
        let share = |count: usize| if m > 0.0 { count as f64 / m } else { 0.0 };
        let gripper = found
            .iter()
            .filter(|(_, p)| space_name(kind, p.space) == "gripper")
            .count();
        let mean_step = found.iter().map(|(_, p)| p.step as f64).sum::<f64>() / m.max(1.0);
        let mean: Vec<f64> = (0..3)
            .map(|a| found.iter().map(|(_, p)| p.subgoal[a]).sum::<f64>() / m.max(1.0))
            .collect();
        let std: Vec<f64> = (0..3)
            .map(|a| {
                let var = found
                    .iter()
                    .map(|(_, p)| (p.subgoal[a] - mean[a]).powi(2))
                    .sum::<f64>()
                    / m.max(1.0);
                var.sqrt()
            })
            .collect();
        let _ = write!(
            csv,
            "{},{},{:.4},{:.4},{:.4},{:.2},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4}",
            i + 1,
            space_name(kind, space),
            m / n,
            share(gripper),
            share(found.len() - gripper),
            mean_step,
            mean[0],
            mean[1],
            mean[2],
            std[0],
            std[1],
            std[2]
        );
        if receptors.is_some() {
            let close = found.iter().filter(|(d, p)| near(*d, p)).count();
            let _ = write!(csv, ",{:.4}", close as f64 / n);
        }
        csv.push('\n');
    }
    let any = rows.iter().filter(|e| !e.peaks.is_empty()).count() as f64 / n;
    let _ = write!(csv, "any,,{any:.4},,,,,,,,,");
    let receptor_share = receptors.map(|_| {
        rows.iter()
            .enumerate()
            .filter(|(d, e)| e.peaks.iter().any(|p| near(*d, p)))
            .count() as f64
            / n
    });
    if let Some(share) = receptor_share {
        let _ = write!(csv, ",{share:.4}");
    }
    csv.push('\n');
    (csv, receptor_share)
}

/// `f_error.csv`: per training-set size, F's mean held-out error over the sub-goals and
/// per sub-goal (metres).
fn error_csv(k: usize, held_out: usize, errors: &[(usize, Vec<f64>)]) -> String {
    let mut csv = String::from("train_demos,held_out_demos,mean_error_m");
    for i in 1..=k {
        let _ = write!(csv, ",subgoal_{i}_error_m");
    }
    csv.push('\n');
    for (size, error) in errors {
        let mean = error.iter().sum::<f64>() / k as f64;
        let _ = write!(csv, "{size},{held_out},{mean:.5}");
        for e in error {
            let _ = write!(csv, ",{e:.5}");
        }
        csv.push('\n');
    }
    csv
}

/// `fig4_signals.csv`: the numbers of `fig4.png`, a line per drawn demonstration and
/// state: the dense reward -||achieved - desired||^2, its step difference, the
/// normalised gradient ratio p, and whether the state is a chosen peak's spike.
fn signals_csv(demos: &[Trajectory], rows: &[&Extraction]) -> String {
    let mut csv =
        String::from("demo_seed,state,dense_reward,reward_gradient,gradient_ratio,chosen_peak\n");
    for (t, e) in demos.iter().zip(rows).take(FIGURE_DEMOS) {
        let peaks = e.peak_steps();
        for state in 0..e.r_dense.len() {
            let _ = writeln!(
                csv,
                "{},{state},{:.6e},{:.6e},{:.6},{}",
                t.seed,
                // 0 - x, not -x: a zero gradient is written 0, not -0.
                0.0 - e.r_dense[state],
                0.0 - e.r_grad[state],
                e.p[state],
                u8::from(peaks.contains(&state))
            );
        }
    }
    csv
}

/// The paper's Fig. 4 for the first demonstrations: per demonstration (a column) the
/// dense reward -||achieved - desired||^2, its step difference, and the normalised
/// gradient ratio p, with the chosen peaks marked.
fn figure(scene: &str, demos: &[Trajectory], rows: &[&Extraction]) -> mamic_io::RgbImage {
    use mamic_io::signal_plot::{draw_signal_grid, SignalPanel};
    let shown = demos.len().min(FIGURE_DEMOS);
    let mut series: Vec<(String, Vec<f64>, Vec<usize>)> = Vec::new();
    for (row, name) in [
        (0, "DENSE REWARD"),
        (1, "REWARD GRADIENT"),
        (2, "GRADIENT RATIO"),
    ] {
        for (t, e) in demos.iter().zip(rows).take(shown) {
            let values = match row {
                0 => e.r_dense.iter().map(|v| -v).collect(),
                1 => e.r_grad.iter().map(|v| -v).collect(),
                _ => e.p.clone(),
            };
            series.push((format!("{name}, SEED {}", t.seed), values, e.peak_steps()));
        }
    }
    let panels: Vec<SignalPanel> = series
        .iter()
        .map(|(title, values, marks)| SignalPanel {
            title,
            values,
            marks,
        })
        .collect();
    let caption = format!(
        "{}: SUB-GOAL EXTRACTION OF {shown} DEMONSTRATIONS (RED: THE CHOSEN PEAKS)",
        scene.to_ascii_uppercase()
    );
    draw_signal_grid(
        &panels,
        shown.max(1),
        &caption,
        400 * shown.max(1) as u32,
        900,
    )
}

// ---------------------------------------------------------------------------------------
// The cache of F per scene.
// ---------------------------------------------------------------------------------------

/// What identifies a cached F: the scene (with its options), the scripted expert's
/// demonstrations (how many, from which seed: seeds `seed..seed + demos`), F's seed (the
/// same), and every setting of the extraction and of F.
#[derive(Clone, Debug)]
pub struct SubgoalSpec {
    pub scene: SceneConfig,
    pub demos: usize,
    pub seed: u64,
    pub extraction: ExtractionConfig,
    pub regressor: RegressorConfig,
}

impl SubgoalSpec {
    /// K sub-goals from `demos` expert demonstrations, default settings otherwise.
    pub fn new(scene: SceneConfig, num_subgoals: usize, demos: usize, seed: u64) -> Self {
        SubgoalSpec {
            scene,
            demos,
            seed,
            extraction: ExtractionConfig {
                num_subgoals,
                ..ExtractionConfig::default()
            },
            regressor: RegressorConfig::default(),
        }
    }

    /// The key stored with the cached F; a cached F with another key is not reused.
    pub fn key(&self) -> serde_json::Value {
        serde_json::json!({
            "version": CACHE_VERSION,
            "scene": self.scene.label(),
            "demos": self.demos,
            "seed": self.seed,
            "extraction": self.extraction,
            "regressor": self.regressor,
        })
    }

    /// The cache directory's name: `<scene>-k<K>-n<N>-seed<S>-<digest>`, the digest (8
    /// hex digits, FNV-1a of the key) telling apart caches of other settings.
    pub fn dir_name(&self) -> String {
        let scene: String = self
            .scene
            .label()
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' {
                    c
                } else {
                    '-'
                }
            })
            .collect();
        let scene = scene.trim_end_matches('-');
        let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
        for byte in self.key().to_string().bytes() {
            hash = (hash ^ byte as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
        format!(
            "{scene}-k{}-n{}-seed{}-{:08x}",
            self.extraction.num_subgoals, self.demos, self.seed, hash as u32
        )
    }
}

/// What [`prepare_subgoal_model_with`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Prepared {
    /// F's file.
    pub model: PathBuf,
    /// Whether the demonstrations were generated (not found in the cache).
    pub generated_demos: bool,
    /// Whether F was extracted and trained (not found in the cache).
    pub trained: bool,
}

/// The path of F for `scene` with K sub-goals, from `demos` scripted-expert
/// demonstrations (seeds `seed..seed + demos`) and F seeded with `seed`, default
/// extraction and F settings: taken from the cache under `cache_root`
/// (`<cache_root>/<scene>-k<K>-n<N>-seed<S>-<digest>/subgoals.safetensors`), made there
/// first if missing (with a progress bar on stderr where `progress`). A second call
/// with the same arguments does no work. Load it with `SubgoalModel::load`.
pub fn prepare_subgoal_model(
    scene: &SceneConfig,
    num_subgoals: usize,
    cache_root: &Path,
    demos: usize,
    seed: u64,
    progress: bool,
) -> Result<PathBuf> {
    let spec = SubgoalSpec::new(scene.clone(), num_subgoals, demos, seed);
    Ok(prepare_subgoal_model_with(&spec, cache_root, progress)?.model)
}

/// [`prepare_subgoal_model`] for any settings, saying what it had to do. The cache
/// directory holds `demos.mcap` (the demonstrations, reused if F must be retrained) and
/// an extraction as `mamic extract` writes it; F's file is written last, so an
/// interrupted preparation is redone on the next call. Concurrent calls for one spec
/// write the same bytes (everything is deterministic), each file atomically.
pub fn prepare_subgoal_model_with(
    spec: &SubgoalSpec,
    cache_root: &Path,
    progress: bool,
) -> Result<Prepared> {
    if spec.demos == 0 {
        bail!("sub-goal cache: 0 demonstrations asked for");
    }
    if spec.extraction.num_subgoals == 0 {
        bail!("sub-goal cache: 0 sub-goals asked for");
    }
    let dir = cache_root.join(spec.dir_name());
    let model = dir.join(MODEL_FILE);
    let key = spec.key();
    if model.exists() {
        match SubgoalModel::load(&model, Device::Cpu) {
            Ok(m) if m.info.source.get("cache_key") == Some(&key) => {
                return Ok(Prepared {
                    model,
                    generated_demos: false,
                    trained: false,
                });
            }
            Ok(_) => {
                if progress {
                    eprintln!(
                        "sub-goal cache {}: made with other settings; made again",
                        model.display()
                    );
                }
            }
            Err(e) => {
                if progress {
                    eprintln!("sub-goal cache: {e}; made again");
                }
            }
        }
    }
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("sub-goal cache: cannot create {}", dir.display()))?;
    let demos_path = dir.join(DEMOS_FILE);
    let cached = cached_demos(&demos_path, spec);
    let generated_demos = cached.is_none();
    let demos = match cached {
        Some(demos) => demos,
        None => {
            if progress {
                eprintln!(
                    "sub-goal cache: {} scripted-expert demonstrations of {} into {}",
                    spec.demos,
                    spec.scene.label(),
                    demos_path.display()
                );
            }
            let demos = crate::expert_demos(&spec.scene, spec.demos as u64, spec.seed, progress)?;
            mamic_io::demo_io::write_demos(&demos_path, &demos)
                .with_context(|| format!("writing demonstrations to {}", demos_path.display()))?;
            demos
        }
    };
    let source = serde_json::json!({ "cache_key": key });
    extract_into(
        &demos,
        &dir,
        &spec.extraction,
        &spec.regressor,
        spec.seed,
        source,
        progress,
    )
    .with_context(|| format!("sub-goal cache {}", dir.display()))?;
    Ok(Prepared {
        model,
        generated_demos,
        trained: true,
    })
}

/// The cache's demonstrations, if they are the spec's (scene, count, seeds).
fn cached_demos(path: &Path, spec: &SubgoalSpec) -> Option<Vec<Trajectory>> {
    let demos = mamic_io::demo_io::read_demos(path).ok()?;
    let name = spec.scene.kind.name();
    let seeds_ok = demos
        .iter()
        .enumerate()
        .all(|(i, t)| t.seed == spec.seed + i as u64 && t.scene == name);
    (demos.len() == spec.demos && seeds_ok).then_some(demos)
}
