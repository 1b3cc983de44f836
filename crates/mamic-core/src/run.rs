//! A run directory and the loop that fills it:
//!
//! - `config.toml`: the resolved config, written before training starts;
//! - `metrics.csv`: one row per epoch (rewritten whole, atomically, each epoch);
//! - `learning_curve.svg`: test and train success against epochs, redrawn each epoch;
//! - `checkpoint_latest.safetensors`: the whole training state after the last epoch
//!   (resume);
//! - `checkpoint_best.safetensors`: the policy with the best test success so far
//!   (evaluation).
//!
//! Every file is written atomically, so a run killed at any moment (kill -9 included)
//! leaves the files of its last finished epoch, and `resume` continues from them.
use crate::config::TrainConfig;
use crate::error::{io_at, CoreError, Result};
use crate::metrics::{csv, learning_curve_svg, MetricsRow};
use crate::trainer::{CheckpointKind, CycleReport, Trainer};
use mamic_sim::vec_env::VecEnv;
use mamic_sim::GoalEnv;
use mamic_util::atomic::write_bytes_atomically;
use std::path::{Path, PathBuf};

pub const CONFIG_FILE: &str = "config.toml";
pub const METRICS_FILE: &str = "metrics.csv";
pub const CURVE_FILE: &str = "learning_curve.svg";
pub const LATEST_CHECKPOINT: &str = "checkpoint_latest.safetensors";
pub const BEST_CHECKPOINT: &str = "checkpoint_best.safetensors";
/// The checkpoint names of runs made before checkpoints were safetensors files.
const OLD_CHECKPOINTS: [&str; 2] = ["checkpoint_latest.mamic", "checkpoint_best.mamic"];

/// What the loop tells a front end.
pub enum RunEvent<'a> {
    Cycle(CycleReport),
    Epoch(&'a MetricsRow),
}

pub struct RunDir {
    pub path: PathBuf,
}

impl RunDir {
    /// Creates the directory (and parents) for a new run.
    pub fn create(path: &Path) -> Result<Self> {
        std::fs::create_dir_all(path).map_err(io_at(path))?;
        Ok(RunDir {
            path: path.to_path_buf(),
        })
    }

    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    pub fn write_config(&self, config: &TrainConfig) -> Result<()> {
        let path = self.file(CONFIG_FILE);
        write_bytes_atomically(&path, config.to_toml().as_bytes()).map_err(io_at(path))
    }

    /// Rewrites metrics.csv and the learning curve from all rows so far.
    pub fn write_metrics(&self, rows: &[MetricsRow], title: &str) -> Result<()> {
        let metrics = self.file(METRICS_FILE);
        write_bytes_atomically(&metrics, csv(rows).as_bytes()).map_err(io_at(metrics))?;
        let curve = self.file(CURVE_FILE);
        write_bytes_atomically(&curve, learning_curve_svg(rows, title).as_bytes())
            .map_err(io_at(curve))
    }
}

/// Trains until the config's epoch count, writing the run directory after every epoch.
pub fn train<E: GoalEnv>(
    trainer: &mut Trainer<E>,
    dir: &RunDir,
    on_event: &mut dyn FnMut(RunEvent),
) -> Result<()> {
    let title = format!(
        "{} on {} (seed {})",
        trainer.algo_name(),
        trainer.config().scene.name,
        trainer.config().run.seed
    );
    // A resumed run may have been killed after its checkpoint but before its metrics.
    dir.write_metrics(&trainer.progress().metrics, &title)?;
    while !trainer.is_finished() {
        let row = trainer.train_epoch(&mut |report| on_event(RunEvent::Cycle(report)))?;
        // The best-so-far first, so that the latest checkpoint records it: a run killed
        // right after a new best resumes knowing it (tests/resume_keeps_the_best.rs).
        // Then the best checkpoint, then the latest: killed between the two, the run
        // resumes before this epoch and redoes it, bit for bit, writing the same best.
        // The metrics last: they never describe an epoch the latest checkpoint lacks.
        if trainer.note_best() {
            trainer
                .checkpoint(CheckpointKind::Best)
                .save(&dir.file(BEST_CHECKPOINT))?;
        }
        trainer
            .checkpoint(CheckpointKind::Latest)
            .save(&dir.file(LATEST_CHECKPOINT))?;
        dir.write_metrics(&trainer.progress().metrics, &title)?;
        on_event(RunEvent::Epoch(&row));
    }
    Ok(())
}

/// Opens a run directory's latest checkpoint for resuming: its config, and the loaded
/// checkpoint to hand to `Trainer::from_checkpoint` once the environments are built.
pub fn open_for_resume(
    dir: &Path,
) -> Result<(TrainConfig, mamic_nn::checkpoint::Checkpoint, PathBuf)> {
    if !dir.is_dir() {
        return Err(CoreError::Invalid(format!(
            "--resume {}: no such run directory",
            dir.display()
        )));
    }
    let path = dir.join(LATEST_CHECKPOINT);
    if !path.exists() {
        refuse_old_checkpoints(dir)?;
        return Err(CoreError::Checkpoint {
            path,
            message:
                "missing: the run has not finished an epoch yet, so there is nothing to resume"
                    .into(),
        });
    }
    let (config, ck) = Trainer::<mamic_sim::FetchEnv>::config_of(&path)?;
    Ok((config, ck, path))
}

/// A run directory of an earlier mamic holds checkpoints in the old container: reading
/// one gives the error that says how to proceed with it.
fn refuse_old_checkpoints(dir: &Path) -> Result<()> {
    for name in OLD_CHECKPOINTS {
        let old = dir.join(name);
        if old.exists() {
            mamic_nn::checkpoint::Checkpoint::load(&old)?;
        }
    }
    Ok(())
}

/// Resolves a path given to `eval`: a checkpoint file, or a run directory (its best
/// checkpoint, else its latest).
pub fn checkpoint_path(target: &Path) -> Result<PathBuf> {
    if target.is_dir() {
        for name in [BEST_CHECKPOINT, LATEST_CHECKPOINT] {
            if target.join(name).exists() {
                return Ok(target.join(name));
            }
        }
        refuse_old_checkpoints(target)?;
        return Err(CoreError::Checkpoint {
            path: target.into(),
            message: "the run directory holds no checkpoint".into(),
        });
    }
    if !target.exists() {
        return Err(CoreError::Checkpoint {
            path: target.into(),
            message: "no such file".into(),
        });
    }
    Ok(target.to_path_buf())
}

/// Builds the rollout workers' environments of the config's scene, stepped on at most
/// one thread per core (more threads than cores only take turns). Env results do not
/// depend on the thread count.
pub fn scene_envs(config: &TrainConfig) -> VecEnv {
    let workers = config.run.workers;
    VecEnv::new(
        &config.scene_config(),
        workers,
        workers.min(mamic_util::available_cores()),
    )
}
