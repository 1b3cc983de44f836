//! `mamic train` and `mamic eval`: front ends over mamic-core's run loop.
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use mamic_core::run::{self, RunDir, RunEvent};
use mamic_core::trainer::Trainer;
use mamic_core::{Algo, TrainConfig};
use mamic_sim::snapshot::SceneSnapshot;
use mamic_sim::vec_env::VecEnv;
use mamic_sim::FetchEnv;
use mamic_util::rng::derive_seed;
use mamic_util::rng::Rng;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Args)]
pub struct TrainArgs {
    /// Scene name (see `mamic scenes`); not needed with --resume.
    scene: Option<String>,
    /// her (DDPG + HER), ddpg (plain DDPG, no relabelling), micro-g or micro-sg (the
    /// micro curriculum: goals from a GAN, relabelled with HER and generated or desired
    /// goals), alpha-mix (its GAN-free control), or mamic (sub-goals from
    /// demonstrations learnt in stages, with micro-g inside each; the config's [stages]
    /// section); the curriculum's settings are the config's [curriculum] section.
    #[arg(long)]
    algo: Option<String>,
    /// The epochs to train; with --resume, the epoch count to continue to (a finished
    /// run is extended: the run then equals one started with this budget).
    #[arg(long)]
    epochs: Option<usize>,
    #[arg(long)]
    seed: Option<u64>,
    /// Rollout workers (default: the scene's preset, 8; never the core count).
    #[arg(long)]
    workers: Option<usize>,
    /// cpu, cuda or cuda:N.
    #[arg(long)]
    device: Option<String>,
    /// A TOML file with any part of the config tree (see a run's config.toml); the fields
    /// it leaves out keep the built-in defaults. Without it the scene's preset
    /// (assets/presets/<scene>.toml) is used.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override one config field, e.g. --set ddpg.batch_size=512 (repeatable; applied last).
    #[arg(long = "set", value_name = "SECTION.FIELD=VALUE")]
    set: Vec<String>,
    /// Run directory (default: runs/<scene>-<algo>-seed<S>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in this directory from its latest checkpoint, with its own config
    /// (to its config.toml's epoch count, or to --epochs).
    #[arg(long, conflicts_with_all = ["scene", "algo", "seed", "workers", "config", "set", "out", "device"])]
    resume: Option<PathBuf>,
    /// Show the training rollouts (the first worker's episodes) live in Foxglove.
    #[command(flatten)]
    live: crate::live::LiveArgs,
}

/// The config `mamic train` with these arguments trains (also `mamic sweep`'s points').
pub(crate) fn resolve_config(args: &TrainArgs) -> Result<TrainConfig> {
    let Some(scene) = &args.scene else {
        bail!("train: name a scene (see `mamic scenes`), or give --resume DIR")
    };
    let mut config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading config {}", path.display()))?;
            TrainConfig::from_toml(&text, &path.display().to_string())?
        }
        None => mamic_core::presets::preset(scene)?,
    };
    config.scene.name = scene.clone();
    if let Some(algo) = &args.algo {
        config.algo = Algo::from_name(algo).map_err(|e| anyhow::anyhow!("--algo: {e}"))?;
    }
    if let Some(e) = args.epochs {
        config.schedule.epochs = e;
    }
    if let Some(s) = args.seed {
        config.run.seed = s;
    }
    if let Some(w) = args.workers {
        config.run.workers = w;
    }
    if let Some(d) = &args.device {
        config.run.device = d.clone();
    }
    for assignment in &args.set {
        config.set(assignment)?;
    }
    config.validate("command line")?;
    Ok(config)
}

/// MaMiC without a given F (`stages.subgoal_model` empty, as in the receptor preset):
/// F from the cache (`stages.cache_dir`), made there first from
/// `stages.demos` scripted demonstrations (seeds 0.., F seeded 0: one F per scene and
/// setting, shared by every seed of a comparison) if missing; the run's config.toml
/// then names the file.
fn prepare_subgoals(config: &mut TrainConfig) -> Result<()> {
    if config.algo != Algo::Mamic || !config.stages.subgoal_model.is_empty() {
        return Ok(());
    }
    let path = crate::extract::prepare_subgoal_model(
        &config.scene_config(),
        config.stages.subgoals,
        Path::new(&config.stages.cache_dir),
        config.stages.demos,
        0,
        true,
    )?;
    config.stages.subgoal_model = path.display().to_string();
    Ok(())
}

fn progress_bar(epochs: usize, done: usize) -> ProgressBar {
    let bar = ProgressBar::new(epochs as u64);
    bar.set_style(
        ProgressStyle::with_template("epoch {pos}/{len} {bar:30} {msg} [{elapsed_precise}]")
            .expect("valid template"),
    );
    bar.set_position(done as u64);
    bar
}

pub fn train(args: TrainArgs) -> Result<()> {
    // First: a port in use fails before a run directory exists.
    let view = args.live.start()?;
    let (mut trainer, dir) = match &args.resume {
        Some(dir) => {
            // The budget to train to: --epochs, else config.toml's (open_for_resume).
            let (mut trainer, recorded_budget) = match run::open_for_resume(dir)? {
                run::Resume::Checkpoint(config, ck, path) => {
                    let envs = run::scene_envs(&config)?;
                    (Trainer::from_checkpoint(&ck, &path, envs)?, config.schedule.epochs)
                }
                run::Resume::Start(config) => {
                    println!(
                        "{} stopped before its first epoch finished: starting it again from its {}",
                        dir.display(),
                        run::CONFIG_FILE
                    );
                    let envs = run::scene_envs(&config)?;
                    let budget = config.schedule.epochs;
                    (Trainer::new(config, envs)?, budget)
                }
            };
            let budget = args.epochs.unwrap_or(recorded_budget);
            trainer.set_epoch_budget(budget).with_context(|| match args.epochs {
                Some(epochs) => format!("--resume {} --epochs {epochs}", dir.display()),
                None => dir.join(run::CONFIG_FILE).display().to_string(),
            })?;
            let reopened = RunDir::reopen(dir)?;
            if args.epochs.is_some() {
                // Before any epoch: a run killed from here on resumes to the new budget.
                reopened.write_config(trainer.config())?;
            }
            println!(
                "resuming {} at epoch {} of {}",
                dir.display(),
                trainer.progress().epochs_done,
                trainer.config().schedule.epochs
            );
            remove_stale_goal_pictures(dir)?;
            (trainer, reopened)
        }
        None => {
            let mut config = resolve_config(&args)?;
            prepare_subgoals(&mut config)?;
            let algo = config.algo.name();
            let out = args.out.clone().unwrap_or_else(|| {
                PathBuf::from(format!(
                    "runs/{}-{algo}-seed{}",
                    config.scene.name, config.run.seed
                ))
            });
            RunDir::check_free(&out)?;
            // The trainer before anything is written: a run directory of a run that
            // cannot start (no such device, say) would only be in the way of the
            // corrected command.
            let envs = run::scene_envs(&config)?;
            let trainer = Trainer::new(config, envs)?;
            let dir = RunDir::create(&out)?;
            dir.write_config(trainer.config())?;
            (trainer, dir)
        }
    };
    let config = trainer.config().clone();
    println!(
        "training {} on {} with {} workers, seed {}, {} epochs x {} cycles; run directory {}",
        trainer.algo_name(),
        config.scene_config().label(),
        config.run.workers,
        config.run.seed,
        config.schedule.epochs,
        config.schedule.cycles_per_epoch,
        dir.path.display()
    );
    if let Some(view) = &view {
        let view = Arc::clone(view);
        let mut warned = false;
        trainer.set_rollout_observer(Some(Box::new(move |envs: &VecEnv<FetchEnv>| {
            // The snapshot only when someone watches: an unwatched view costs this check.
            if view.is_watched() {
                crate::live::show(&view, &envs.envs()[0].snapshot(), &mut warned);
            }
        })));
    }
    let bar = progress_bar(config.schedule.epochs, trainer.progress().epochs_done);
    let mut last_success = trainer.progress().metrics.last().map(|r| r.test_success);
    let run_path = dir.path.clone();
    // Each epoch's pictures of the curriculum's goals, drawn before its checkpoint.
    let mut pics = |trainer: &Trainer<FetchEnv>| write_goal_pictures(trainer, &run_path);
    let result = run::train_with(&mut trainer, &dir, &mut pics, &mut |event| match event {
        RunEvent::Cycle(c) => {
            let speed = if c.seconds_in_epoch > 0.0 {
                (c.cycle
                    * config.schedule.episodes_per_worker
                    * config.run.workers
                    * mamic_sim::env::MAX_EPISODE_STEPS) as f64
                    / c.seconds_in_epoch
            } else {
                0.0
            };
            let success = last_success.map_or("-".to_string(), |s| format!("{s:.3}"));
            let alpha = c.alpha.map_or(String::new(), |a| format!(" alpha {a:.2}"));
            let stage = c
                .stage
                .map_or(String::new(), |s| format!(" stage {}", s + 1));
            bar.set_message(format!(
                "cycle {}/{} test success {success}{stage}{alpha} {speed:.0} env steps/s",
                c.cycle, c.cycles
            ));
        }
        RunEvent::Epoch(row) => {
            last_success = Some(row.test_success);
            bar.set_position(row.epoch as u64);
            // Printed (not bar.println) so that logs without a terminal keep the epoch lines.
            // A curriculum's columns after the others, e.g. `alpha 0.10  gen_success 0.812`.
            let curriculum: String = row
                .curriculum
                .iter()
                .map(|c| format!("  {} {:.3}", c.name, c.value.unwrap_or(f64::NAN)))
                .collect();
            bar.suspend(|| {
                println!(
                    "epoch {:3}  test success {:.3}  train success {:.3}  Q {:7.3}  critic loss {:.4}{curriculum}  {:.1}s",
                    row.epoch, row.test_success, row.train_success, row.mean_q, row.critic_loss, row.epoch_seconds
                )
            });
        }
    });
    bar.finish_and_clear();
    trainer.set_rollout_observer(None);
    crate::live::stop(view);
    result?;
    let p = trainer.progress();
    println!(
        "done: {} epochs, {} env steps, {} updates, best test success {:.3}, {:.0} s; files in {}",
        p.epochs_done,
        p.env_steps,
        p.updates,
        p.best_test_success.unwrap_or(f64::NAN),
        p.wall_seconds,
        dir.path.display()
    );
    Ok(())
}

/// A curriculum run's pictures of its goals: `goals/epoch_0001.png`, ... (one an epoch),
/// and their animation `goals.gif`, both in the run directory.
pub const GOALS_DIR: &str = "goals";
pub const GOALS_GIF: &str = "goals.gif";
/// Two views of about 460 x 420 pixels side by side, captions at twice the font size.
const GOALS_PICTURE_SIZE: (u32, u32) = (960, 480);
const GOALS_FRAME_MS: u16 = 400;

fn goals_picture_name(epoch: usize) -> String {
    format!("epoch_{epoch:04}.png")
}

/// The epoch's picture of the curriculum's goals (`Curriculum::goals_to_draw`: nothing
/// for HER), and the animation of every epoch's picture so far, rewritten each epoch so
/// that a run stopped at any point has one up to its last epoch. Called before the
/// epoch's checkpoint (`run::train_with`); it only reads the trainer.
fn write_goal_pictures(trainer: &Trainer<FetchEnv>, run_dir: &Path) -> mamic_core::Result<()> {
    use mamic_io::goal_plot::{draw_goals, read_png_image, GoalSets, PlotArea};
    use mamic_io::render::{write_gif_images, write_png_image};
    let Some(goals) = trainer.curriculum().goals_to_draw() else {
        return Ok(());
    };
    let io_error = |path: &Path| {
        let path = path.to_path_buf();
        move |source| mamic_core::CoreError::Io { path, source }
    };
    let render_error =
        |e: mamic_io::render::RenderError| mamic_core::CoreError::Invalid(e.to_string());
    let dir = run_dir.join(GOALS_DIR);
    std::fs::create_dir_all(&dir).map_err(io_error(&dir))?;
    let config = trainer.config();
    let epoch = trainer.progress().epochs_done;
    let (lo, hi) = (goals.region.lo, goals.region.hi);
    // 10 cm around the region, and 30 cm above its floor: room for goals in the air.
    let area = PlotArea::around(lo, hi, 0.1, 0.3);
    let sets = GoalSets {
        desired: &goals.desired,
        achieved: &goals.achieved,
        generated: &goals.generated,
        region: Some((lo, hi)),
        table_top: None,
    };
    // MaMiC: the stage the pictured goals belong to, the epoch's `stage` column (the
    // stage learnt in it).
    let stage = trainer.curriculum().stage_spaces().and_then(|subgoals| {
        let row = trainer.progress().metrics.iter().rfind(|row| row.epoch == epoch)?;
        let stage = row.curriculum.iter().find(|c| c.name == "stage")?.value?;
        Some((stage as usize, subgoals.len() + 1))
    });
    let caption = goals_caption(&config.scene.name, config.algo.name(), epoch, goals.alpha, stage);
    let (width, height) = GOALS_PICTURE_SIZE;
    let picture = draw_goals(&area, &sets, &caption, width, height);
    write_png_image(&dir.join(goals_picture_name(epoch)), &picture).map_err(render_error)?;
    // The earlier epochs from their files: a resumed run's process never drew them.
    let mut frames = Vec::with_capacity(epoch);
    for earlier in 1..epoch {
        let path = dir.join(goals_picture_name(earlier));
        if !path.exists() {
            continue; // an epoch of a run made before there were pictures
        }
        let frame = read_png_image(&path).map_err(io_error(&path))?;
        if (frame.width, frame.height) == (width, height) {
            frames.push(frame);
        }
    }
    frames.push(picture);
    write_gif_images(&run_dir.join(GOALS_GIF), &frames, GOALS_FRAME_MS).map_err(render_error)
}

/// The caption of an epoch's picture of the goals: scene, algo, epoch and alpha, and for
/// a staged curriculum the stage learnt in the epoch (1-based) of how many.
fn goals_caption(scene: &str, algo: &str, epoch: usize, alpha: f64, stage: Option<(usize, usize)>) -> String {
    let mut caption = format!("{scene} {algo}  EPOCH {epoch}  ALPHA {alpha:.2}");
    if let Some((stage, stages)) = stage {
        caption.push_str(&format!("  STAGE {stage} OF {stages}"));
    }
    caption
}

/// Removes the temporary files of pictures that a killed run left (as `RunDir::reopen`
/// does for the run's own files).
fn remove_stale_goal_pictures(run_dir: &Path) -> Result<()> {
    use mamic_util::atomic::remove_stale_temp_files;
    remove_stale_temp_files(run_dir, &[GOALS_GIF])
        .with_context(|| format!("cleaning {}", run_dir.display()))?;
    let dir = run_dir.join(GOALS_DIR);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(()); // no pictures (yet)
    };
    // The pictures' names from the temporary files' own (`.<name>.<pid>.<n>.tmp`): the
    // picture being written when the run was killed may have no file yet.
    let names: Vec<String> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let (stem, _) = name.strip_prefix('.')?.split_once(".png.")?;
            Some(format!("{stem}.png"))
        })
        .collect();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    remove_stale_temp_files(&dir, &names).with_context(|| format!("cleaning {}", dir.display()))?;
    Ok(())
}

#[derive(Args)]
pub struct EvalArgs {
    /// A run directory (its best checkpoint) or a checkpoint file.
    target: PathBuf,
    #[arg(long, default_value_t = 100)]
    episodes: u64,
    /// Seed of the evaluation episodes (episode i uses a seed derived from it and i).
    #[arg(long, default_value_t = 12345)]
    seed: u64,
    /// Record the first episode for Foxglove (.mcap).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Render the first episode (.gif).
    #[arg(long)]
    render: Option<PathBuf>,
    /// Print the result as one JSON object (for scripts; Python's `mamic.evaluate`).
    #[arg(long)]
    json: bool,
}

pub fn eval(args: EvalArgs) -> Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    // Before anything is read or run: an output that cannot be written fails at once,
    // and neither may replace the checkpoint being evaluated (the target or, for a run
    // directory, its checkpoints).
    let best = args.target.join(run::BEST_CHECKPOINT);
    let latest = args.target.join(run::LATEST_CHECKPOINT);
    let inputs = [args.target.as_path(), best.as_path(), latest.as_path()];
    if let Some(out) = &args.record {
        crate::check_output("--record", out, &[&crate::MCAP], &inputs)?;
    }
    if let Some(out) = &args.render {
        crate::check_output("--render", out, &[&crate::GIF], &inputs)?;
    }
    let path = run::checkpoint_path(&args.target)?;
    let (config, ck) = Trainer::<FetchEnv>::config_of(&path)?;
    // One env: episode i is reset with derive_seed(seed, i) and acted on alone, whatever
    // the machine, so the figure depends on the seed only.
    let one_env = mamic_sim::vec_env::VecEnv::new(&config.scene_config(), 1, 1);
    let mut trainer = Trainer::from_checkpoint(&ck, &path, one_env)?;
    let seeds: Vec<u64> = (0..args.episodes)
        .map(|i| derive_seed(args.seed, i))
        .collect();
    let want_frames = args.record.is_some() || args.render.is_some();
    let mut frames: Vec<SceneSnapshot> = Vec::new();
    let first_episode_frames = mamic_sim::env::MAX_EPISODE_STEPS + 1;
    let mut take_frames = |envs: &VecEnv<FetchEnv>| {
        if frames.len() < first_episode_frames {
            frames.push(envs.envs()[0].snapshot());
        }
    };
    let epochs_done = trainer.progress().epochs_done;
    let result = trainer.evaluate(
        &seeds,
        false,
        &mut Rng::new(args.seed),
        want_frames.then_some(&mut take_frames as &mut dyn FnMut(&VecEnv<FetchEnv>)),
    )?;
    if let Some(out) = &args.record {
        write_recording(out, &frames, &config)?;
    }
    if let Some(out) = &args.render {
        mamic_io::render::write_gif(
            out,
            &frames,
            &mamic_io::render::RenderOptions::default(),
            40,
        )?;
        println!("wrote {}", out.display());
    }
    // The summary last: with --json it is the last line of the output.
    // A staged policy (MaMiC): how many episodes reached each sub-goal on the way.
    let reached = &result.subgoals_reached;
    if args.json {
        let mut summary = serde_json::json!({
            "checkpoint": path.display().to_string(),
            "scene": config.scene.name,
            "label": config.scene_config().label(),
            "epochs_done": epochs_done,
            "episodes": result.episodes,
            "successes": result.successes,
            "success_rate": result.success_rate(),
            "seed": args.seed,
        });
        if !reached.is_empty() {
            summary["subgoals_reached"] = serde_json::json!(reached);
        }
        println!("{summary}");
    } else {
        let stages: String = reached
            .iter()
            .enumerate()
            .map(|(i, r)| format!(", sub-goal {} reached in {r}", i + 1))
            .collect();
        println!(
            "{} ({}), epoch {epochs_done}: success rate {:.3} over {} deterministic episodes (seed {}){stages}",
            path.display(),
            config.scene_config().label(),
            result.success_rate(),
            result.episodes,
            args.seed
        );
    }
    Ok(())
}

fn write_recording(out: &Path, frames: &[SceneSnapshot], config: &TrainConfig) -> Result<()> {
    let label = config.scene_config().label();
    crate::write_frames_mcap(
        out,
        frames,
        &[("scene", label.as_str()), ("source", "mamic eval")],
    )?;
    println!("wrote {} ({} frames)", out.display(), frames.len());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::goals_caption;

    #[test]
    fn a_staged_runs_goal_picture_names_its_stage() {
        assert_eq!(
            goals_caption("receptor", "mamic", 7, 0.1, Some((2, 3))),
            "receptor mamic  EPOCH 7  ALPHA 0.10  STAGE 2 OF 3"
        );
        assert_eq!(
            goals_caption("push_hard", "micro-g", 3, 0.0, None),
            "push_hard micro-g  EPOCH 3  ALPHA 0.00"
        );
    }
}
