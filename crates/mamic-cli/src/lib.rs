//! The `mamic` command line, as a library so that end-to-end tests can drive it in-process.
//!
//! A front end: it parses arguments, shows progress and prints results, and calls
//! mamic-core (train, eval, bench learner), mamic-sim (scenes, experts, bench sim),
//! mamic-io (render, record, demo) and mamic-subgoals (extract, and the cache of the
//! sub-goal extractor F that MaMiC training uses: [`extract::prepare_subgoal_model`]).
//! It holds no learning or physics logic of its own.
use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use mamic_io::render::{write_gif, write_png, RenderOptions};
use mamic_sim::expert::{expert_for, run_episode};
use mamic_sim::snapshot::SceneSnapshot;
use mamic_sim::vec_env::VecEnv;
use mamic_sim::{AirGoals, FetchEnv, GoalEnv, SceneConfig, SceneKind};
use mamic_util::rng::Rng;
use std::path::{Path, PathBuf};
use std::time::Instant;

mod bench;
pub mod extract;
mod live;
pub mod report;
pub mod sweep;
mod train;

#[derive(Parser)]
#[command(
    name = "mamic",
    version,
    about = "Goal-conditioned robot learning with curricula (MaMiC) on a Rapier Fetch-like arm"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the scenes.
    Scenes,
    /// Run the scripted expert and write state-only demonstrations to MCAP.
    Demo {
        #[command(flatten)]
        scene: SceneArgs,
        /// Number of episodes.
        #[arg(long, default_value_t = 100)]
        episodes: u64,
        /// Seed of the first episode; episode i uses seed + i.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output file (.mcap).
        #[arg(short, long)]
        out: PathBuf,
    },
    /// Draw a frame (.png) or an animated episode (.gif), headless.
    Render {
        #[command(flatten)]
        episode: EpisodeChoice,
        /// Output file: .png for the first frame, .gif for the whole episode.
        #[arg(short, long)]
        out: PathBuf,
        #[arg(long, default_value_t = 640)]
        width: u32,
        #[arg(long, default_value_t = 480)]
        height: u32,
    },
    /// Record an episode for Foxglove's 3-D panel (MCAP, foxglove.SceneUpdate + FrameTransforms),
    /// or show it live (--live), or both.
    Record {
        #[command(flatten)]
        episode: EpisodeChoice,
        /// Output file (.mcap).
        #[arg(short, long, required_unless_present = "live")]
        out: Option<PathBuf>,
        #[command(flatten)]
        live: live::LiveArgs,
    },
    /// Extract sub-goals from demonstrations (gradient-ratio peaks), train the sub-goal
    /// extractor F on them, and write F, statistics, F's held-out error and Fig. 4.
    Extract(extract::ExtractArgs),
    /// Train a policy (DDPG + HER by default) and write a run directory.
    Train(train::TrainArgs),
    /// Evaluate a trained policy on deterministic episodes.
    Eval(train::EvalArgs),
    /// Train every point of a sweep spec (scenes x algos x seeds x override sets), each
    /// its own `mamic train`, N at a time; finished points are skipped, interrupted ones
    /// resumed.
    Sweep(sweep::SweepArgs),
    /// Regenerate the paper's figures, a results table and a table of the paper's claims
    /// from runs' metrics.csv (run directories or committed CSVs) and the extraction's
    /// tables: DIR/results.md and DIR/figures/*.svg.
    Report(report::ReportArgs),
    /// Measure speed.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
}

#[derive(Subcommand)]
enum BenchWhat {
    /// Env steps per second with random actions, on one thread and on N threads.
    Sim {
        #[command(flatten)]
        scene: SceneArgs,
        /// Seconds per measurement.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// Measurements per setting; the median is reported.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Threads for the vectorised measurement (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Learner throughput: updates/s against the matrix-multiply limit, and training env steps/s.
    Learner(bench::LearnerArgs),
    /// The physics soak: random actions and resets in every scene, checking every step
    /// (finite observations, no object under the table or out of the world, bounded
    /// speeds) and replaying the first episodes bit for bit. Exits 1 on a violation.
    Soak {
        /// Steps per scene.
        #[arg(long, default_value_t = 100_000)]
        steps: u64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Success rate of the scripted expert of every scene (success at the last step).
    Experts {
        /// Episodes per scene (seeds FIRST_SEED..FIRST_SEED+N).
        #[arg(long, default_value_t = 200)]
        episodes: u64,
        /// Seed of the first episode: e.g. 1000 measures on seeds the experts were not
        /// tuned on (they were tuned on 0..200).
        #[arg(long, default_value_t = 0)]
        first_seed: u64,
    },
}

#[derive(Args, Clone)]
struct SceneArgs {
    /// Scene name (see `mamic scenes`).
    scene: String,
    /// Pick-and-place goals in the air: half (Fetch's default) or always (the paper's 'uniform').
    #[arg(long, default_value = "half")]
    air_goals: String,
}

/// One episode of a scene, acted by the expert or at random.
#[derive(Args, Clone)]
struct EpisodeChoice {
    #[command(flatten)]
    scene: SceneArgs,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Act with the scripted expert (default: random actions).
    #[arg(long)]
    expert: bool,
}

impl SceneArgs {
    fn config(&self) -> Result<SceneConfig> {
        Ok(SceneConfig::from_name(&self.scene)?
            .with_air_goals(AirGoals::from_name(&self.air_goals)?))
    }
}

/// Parses `args` (the first is the program name) and runs the command.
pub fn run_args<I, T>(args: I) -> Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    run(Cli::try_parse_from(args)?)
}

/// Runs a parsed command.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Scenes => {
            for kind in SceneKind::ALL {
                println!(
                    "{:16} observation {:2}, goal 3, action 4",
                    kind.name(),
                    FetchEnv::observation_size_for(kind)
                );
            }
            Ok(())
        }
        Command::Demo {
            scene,
            episodes,
            seed,
            out,
        } => demo(&scene.config()?, episodes, seed, &out),
        Command::Render {
            episode: e,
            out,
            width,
            height,
        } => {
            let options = RenderOptions {
                width,
                height,
                ..RenderOptions::default()
            };
            render(&e.scene.config()?, e.seed, e.expert, &out, &options)
        }
        Command::Record {
            episode: e,
            out,
            live,
        } => record(&e.scene.config()?, e.seed, e.expert, out.as_deref(), &live),
        Command::Bench {
            what:
                BenchWhat::Sim {
                    scene,
                    seconds,
                    repeats,
                    threads,
                },
        } => {
            let threads = threads.unwrap_or_else(mamic_util::available_cores);
            bench::sim(&scene.config()?, seconds, repeats, threads)
        }
        Command::Bench {
            what:
                BenchWhat::Experts {
                    episodes,
                    first_seed,
                },
        } => bench::experts(episodes, first_seed),
        Command::Bench {
            what: BenchWhat::Learner(args),
        } => bench::learner(args),
        Command::Bench {
            what: BenchWhat::Soak { steps, seed },
        } => bench::soak(steps, seed),
        Command::Extract(args) => extract::extract_verb(args),
        Command::Train(args) => train::train(args),
        Command::Eval(args) => train::eval(args),
        Command::Sweep(args) => sweep::sweep_verb(args),
        Command::Report(args) => report::report_verb(args),
    }
}

fn progress(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{what} {{bar:40}} {{pos}}/{{len}} {{msg}} [{{elapsed_precise}}, {{per_sec}}]"
        ))
        .expect("valid progress template"),
    );
    bar
}

fn demo(config: &SceneConfig, episodes: u64, seed: u64, out: &Path) -> Result<()> {
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    check_output("-o", out, &[&MCAP], &[])?;
    let demos = expert_demos(config, episodes, seed, true)?;
    let successes = demos.iter().filter(|t| t.succeeded()).count();
    mamic_io::demo_io::write_demos(out, &demos)
        .with_context(|| format!("writing demonstrations to {}", out.display()))?;
    println!(
        "{}: {} episodes, expert success rate {:.3} ({successes}/{episodes}), written to {}",
        config.label(),
        episodes,
        successes as f64 / episodes as f64,
        out.display()
    );
    Ok(())
}

/// The scripted expert's episodes of seeds `seed..seed + episodes`, with a progress bar
/// (and the success rate so far) where `show_progress`.
pub(crate) fn expert_demos(
    config: &SceneConfig,
    episodes: u64,
    seed: u64,
    show_progress: bool,
) -> Result<Vec<mamic_sim::Trajectory>> {
    let mut env = FetchEnv::new(config.clone());
    let mut expert = expert_for(config.kind);
    let bar = if show_progress {
        progress(episodes, "demo")
    } else {
        ProgressBar::hidden()
    };
    let mut demos = Vec::with_capacity(episodes as usize);
    let mut successes = 0;
    for i in 0..episodes {
        let t = run_episode(&mut env, expert.as_mut(), seed + i)?;
        successes += t.succeeded() as u64;
        demos.push(t);
        bar.inc(1);
        bar.set_message(format!("success {:.3}", successes as f64 / (i + 1) as f64));
    }
    bar.finish();
    Ok(demos)
}

/// Runs one episode and returns a snapshot after reset and after every step.
fn episode_frames(
    config: &SceneConfig,
    seed: u64,
    use_expert: bool,
) -> Result<(Vec<SceneSnapshot>, bool)> {
    let mut env = FetchEnv::new(config.clone());
    let mut expert = expert_for(config.kind);
    expert.reset();
    let mut rng = Rng::new(seed ^ 0xA5A5_5A5A);
    let mut obs = env.reset(Some(seed));
    let mut frames = vec![env.snapshot()];
    loop {
        let action = if use_expert {
            expert.act(&obs)
        } else {
            std::array::from_fn(|_| rng.uniform(-1.0, 1.0))
        };
        let step = env.step(&action)?;
        frames.push(env.snapshot());
        if step.truncated {
            return Ok((frames, step.info.is_success));
        }
        obs = step.obs;
    }
}

fn render(
    config: &SceneConfig,
    seed: u64,
    use_expert: bool,
    out: &Path,
    options: &RenderOptions,
) -> Result<()> {
    check_output("-o", out, &[&PNG, &GIF], &[])?;
    if let Some(why) = options.size_problem() {
        bail!("--width/--height: {why}");
    }
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "png" => {
            let mut env = FetchEnv::new(config.clone());
            env.reset(Some(seed));
            write_png(out, &env.snapshot(), options)?;
        }
        "gif" => {
            let (frames, success) = episode_frames(config, seed, use_expert)?;
            write_gif(out, &frames, options, 40)?;
            println!("episode success at the last step: {success}");
        }
        _ => bail!("{}: output must end in .png or .gif", out.display()),
    }
    println!("wrote {}", out.display());
    Ok(())
}

fn record(
    config: &SceneConfig,
    seed: u64,
    use_expert: bool,
    out: Option<&Path>,
    live: &live::LiveArgs,
) -> Result<()> {
    if let Some(out) = out {
        check_output("-o", out, &[&MCAP], &[])?;
    }
    // Before the episode: a port in use fails at once.
    let view = live.start()?;
    let (frames, success) = episode_frames(config, seed, use_expert)?;
    if let Some(out) = out {
        let (label, seed_text) = (config.label(), seed.to_string());
        write_frames_mcap(
            out,
            &frames,
            &[("scene", label.as_str()), ("seed", seed_text.as_str())],
        )?;
        println!(
            "wrote {} ({} frames, success at the last step: {success})",
            out.display(),
            frames.len()
        );
    }
    if let Some(view) = &view {
        live::play(view, &frames);
    }
    live::stop(view);
    Ok(())
}

/// The kinds of file the commands write, by extension and leading bytes.
pub(crate) const MCAP: OutputKind = OutputKind {
    extensions: &["mcap"],
    magic: b"\x89MCAP0\r\n",
};
pub(crate) const PNG: OutputKind = OutputKind {
    extensions: &["png"],
    magic: b"\x89PNG\r\n\x1a\n",
};
pub(crate) const GIF: OutputKind = OutputKind {
    extensions: &["gif"],
    magic: b"GIF8",
};

pub(crate) struct OutputKind {
    extensions: &'static [&'static str],
    magic: &'static [u8],
}

/// Checks an output before any work is done: its extension, its directory, that it is
/// none of the command's `inputs`, and that a file already there is of the same kind
/// (it is replaced atomically; anything else is left alone).
pub(crate) fn check_output(
    flag: &str,
    out: &Path,
    kinds: &[&OutputKind],
    inputs: &[&Path],
) -> Result<()> {
    let extension = out
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .unwrap_or_default();
    let Some(kind) = kinds
        .iter()
        .find(|k| k.extensions.contains(&extension.as_str()))
    else {
        let wanted: Vec<String> = kinds
            .iter()
            .flat_map(|k| k.extensions)
            .map(|e| format!(".{e}"))
            .collect();
        bail!(
            "{flag} {}: the file must end in {}",
            out.display(),
            wanted.join(" or ")
        );
    };
    let dir = mamic_util::atomic::directory_of(out);
    if !dir.is_dir() {
        bail!("{flag} {}: no directory {}", out.display(), dir.display());
    }
    if let Ok(existing) = out.canonicalize() {
        for input in inputs {
            if input.canonicalize().is_ok_and(|i| i == existing) {
                bail!(
                    "{flag} {}: that is this command's input; not overwritten",
                    out.display()
                );
            }
        }
        let mut head = vec![0u8; kind.magic.len()];
        let same_kind = std::fs::File::open(out)
            .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut head))
            .is_ok_and(|()| head == kind.magic);
        if !same_kind {
            bail!(
                "{flag} {}: a file that is not .{extension} content is already there; not overwritten (remove it or choose another name)",
                out.display()
            );
        }
    }
    Ok(())
}

/// Writes snapshots as a Foxglove MCAP recording, with metadata.
pub(crate) fn write_frames_mcap(
    out: &Path,
    frames: &[SceneSnapshot],
    meta: &[(&str, &str)],
) -> Result<()> {
    let mut recorder = mamic_io::record::EpisodeRecorder::create_with_metadata(out, meta)?;
    for frame in frames {
        recorder.write_frame(frame)?;
    }
    recorder.finish()?;
    Ok(())
}

/// Steps `env` with random actions for about `seconds`, resetting at truncation; returns steps/s.
pub fn random_steps_per_second(env: &mut FetchEnv, seconds: f64, seed: u64) -> Result<f64> {
    let mut rng = Rng::new(seed);
    env.reset(Some(seed));
    let start = Instant::now();
    let mut steps = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        for _ in 0..50 {
            let a: [f64; 4] = std::array::from_fn(|_| rng.uniform(-1.0, 1.0));
            if env.step(&a)?.truncated {
                env.reset(None);
            }
            steps += 1;
        }
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// Steps a vectorised env with random actions, resetting truncated envs on the threads
/// (as a rollout worker does); returns total env steps/s.
pub fn vec_steps_per_second(envs: &mut VecEnv, seconds: f64, seed: u64) -> Result<f64> {
    let mut rng = Rng::new(seed);
    envs.reset(Some(seed));
    let start = Instant::now();
    let mut steps = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        for _ in 0..50 {
            let actions: Vec<[f64; 4]> = (0..envs.len())
                .map(|_| std::array::from_fn(|_| rng.uniform(-1.0, 1.0)))
                .collect();
            let truncated: Vec<bool> = envs.step(&actions)?.iter().map(|r| r.truncated).collect();
            envs.reset_where(&truncated);
            steps += envs.len() as u64;
        }
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}
