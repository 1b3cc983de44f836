//! A run directory and the loop that fills it:
//!
//! - `config.toml`: the resolved config, written before training starts;
//! - `metrics.csv`: one row per epoch (rewritten whole, atomically, each epoch);
//! - `learning_curve.svg`: test and train success against epochs, redrawn each epoch;
//! - `checkpoint_latest.safetensors`: the whole training state after the last epoch
//!   (resume);
//! - `checkpoint_best.safetensors`: the policy with the best test success so far
//!   (evaluation);
//! - a curriculum run's pictures of its goals, `goals/epoch_NNNN.png` and `goals.gif`,
//!   drawn by the CLI (mamic-core draws nothing) through [`train_with`].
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

/// Every file a run directory holds (temporary files of their writers aside).
const RUN_FILES: [&str; 5] = [
    CONFIG_FILE,
    METRICS_FILE,
    CURVE_FILE,
    LATEST_CHECKPOINT,
    BEST_CHECKPOINT,
];

impl RunDir {
    /// Creates the directory (and parents) for a new run. An existing directory must be
    /// empty: one that holds a run is continued with `--resume`, and anything else is not
    /// ours to overwrite.
    pub fn create(path: &Path) -> Result<Self> {
        Self::check_free(path)?;
        std::fs::create_dir_all(path).map_err(io_at(path))?;
        Ok(RunDir {
            path: path.to_path_buf(),
        })
    }

    /// Whether a new run may use `path`: absent, or an empty directory.
    pub fn check_free(path: &Path) -> Result<()> {
        if path.join(CONFIG_FILE).exists() {
            return Err(CoreError::Invalid(format!(
                "{} already holds a run: continue it with --resume {0}, or choose another --out",
                path.display()
            )));
        }
        if let Ok(mut entries) = std::fs::read_dir(path) {
            if entries.next().is_some() {
                return Err(CoreError::Invalid(format!(
                    "{} is not empty and holds no mamic run (no {CONFIG_FILE}): nothing in it is overwritten; choose another --out",
                    path.display()
                )));
            }
        }
        Ok(())
    }

    /// An existing run directory, to continue; the temporary files a killed process left
    /// in it are removed.
    pub fn reopen(path: &Path) -> Result<Self> {
        mamic_util::atomic::remove_stale_temp_files(path, &RUN_FILES).map_err(io_at(path))?;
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
    train_with(trainer, dir, &mut |_| Ok(()), on_event)
}

/// [`train`], with `write_epoch` called after each epoch has trained and before any
/// file of it is written, to write a front end's own files of the epoch (the CLI's
/// pictures of the curriculum's goals). Before the latest checkpoint, so that every
/// epoch the checkpoint holds has its files, and a run killed in between redoes the
/// epoch and writes them again, the same. An error from it stops the run, as a failed
/// write of the run's own files does.
pub fn train_with<E: GoalEnv>(
    trainer: &mut Trainer<E>,
    dir: &RunDir,
    write_epoch: &mut dyn FnMut(&Trainer<E>) -> Result<()>,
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
        write_epoch(trainer)?;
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

/// Where a resumed run starts.
pub enum Resume {
    /// From the latest checkpoint (its config, the loaded file, its path).
    Checkpoint(TrainConfig, mamic_nn::checkpoint::Checkpoint, PathBuf),
    /// From the start, with the directory's config.toml: the run was stopped before it
    /// finished its first epoch, and starting it again gives the same run, bit for bit.
    Start(TrainConfig),
}

/// Opens a run directory for resuming: its latest checkpoint, checked to be a latest
/// checkpoint of this directory's run (its config is config.toml's but for the epoch
/// budget, which is config.toml's), or, when the run never finished an epoch, its
/// config.toml alone. The returned config's budget is the one to train to
/// ([`Trainer::set_epoch_budget`]).
pub fn open_for_resume(dir: &Path) -> Result<Resume> {
    if !dir.is_dir() {
        return Err(CoreError::Invalid(format!(
            "--resume {}: no such run directory",
            dir.display()
        )));
    }
    let config_path = dir.join(CONFIG_FILE);
    let recorded = match std::fs::read_to_string(&config_path) {
        Ok(text) => Some(TrainConfig::from_toml(
            &text,
            &config_path.display().to_string(),
        )?),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(io_at(&config_path)(e)),
    };
    let path = dir.join(LATEST_CHECKPOINT);
    if !path.exists() {
        refuse_old_checkpoints(dir)?;
        return match recorded {
            Some(config) => {
                config.validate(&config_path.display().to_string())?;
                Ok(Resume::Start(config))
            }
            None => Err(CoreError::Invalid(format!(
                "--resume {}: not a run directory (no {CONFIG_FILE}, no {LATEST_CHECKPOINT}): nothing to resume",
                dir.display()
            ))),
        };
    }
    let (mut config, ck) = Trainer::<mamic_sim::FetchEnv>::config_of(&path)?;
    if Trainer::<mamic_sim::FetchEnv>::kind_of(&ck, &path)? != CheckpointKind::Latest {
        return Err(CoreError::Checkpoint {
            path,
            message: "is a best checkpoint (the policy alone, no replay buffer or optimiser): \
                      it cannot be resumed; resume from the run's own latest checkpoint"
                .into(),
        });
    }
    if let Some(recorded) = recorded {
        // The epoch budget is config.toml's: `train --resume DIR --epochs N` rewrites it
        // before the run goes on, so a run killed before its next checkpoint still
        // continues to N. Nothing else may differ.
        config.schedule.epochs = recorded.schedule.epochs;
        if recorded != config {
            return Err(CoreError::Checkpoint {
                path,
                message: format!(
                    "its config is not this directory's {CONFIG_FILE} (scene {:?} seed {} there, scene {:?} seed {} here): \
                     it is another run's checkpoint",
                    recorded.scene.name, recorded.run.seed, config.scene.name, config.run.seed
                ),
            });
        }
    }
    Ok(Resume::Checkpoint(config, ck, path))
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
/// depend on the thread count. The config is validated first, and a run too large for
/// the memory this machine has free is refused before anything is allocated.
pub fn scene_envs(config: &TrainConfig) -> Result<VecEnv> {
    config.validate("of the run")?;
    let scene = config.scene_config();
    let observation_size = mamic_sim::FetchEnv::observation_size_for(scene.kind);
    if let Some(available) = mamic_util::available_memory_bytes() {
        config.check_memory(observation_size, available)?;
    }
    let workers = config.run.workers;
    Ok(VecEnv::new(
        &scene,
        workers,
        workers.min(mamic_util::available_cores()),
    ))
}
