//! The curriculum of a run: one object, owned by the trainer and built from the config
//! (`algo` and the `[curriculum]` section), that decides
//!
//! - the behaviour goal of each new training episode (`goals::BehaviourGoals`),
//! - how sampled batches are relabelled (`relabel::GoalRelabeler`),
//! - what it learns from finished training episodes ([`Curriculum::observe`]) and
//!   between updates ([`Curriculum::after_update`]: the goal GAN's training),
//! - what happens at the end of an epoch, and the metrics columns it reports then
//!   ([`Curriculum::end_epoch`]: the alpha step, judged on the epoch's training
//!   episodes or on probe episodes, [`Curriculum::probe_goals`]),
//! - its own part of the latest checkpoint ([`Curriculum::save_into`] / `load_from`), so
//!   that a resumed run goes on as one that never stopped.
//!
//! `her` and `ddpg` are the plain curriculum ([`her::Her`]); `micro-g` and `micro-sg`
//! the micro curriculum with the goal GAN ([`micro::Micro`]); `alpha-mix` its GAN-free
//! control ([`alpha_mix::AlphaMix`]). The three share the goal pools, the alpha schedule
//! and the metrics ([`book::GoalBook`]), in the scene's feasible goal region
//! ([`region::FeasibleRegion`]).
//!
//! `mamic` ([`mamic::Mamic`]) is the macro curriculum: episodes in stages towards the
//! sub-goals of F, learnt one stage at a time with a micro curriculum inside the stage
//! being learnt; its test episodes pursue the task through F's sub-goals
//! ([`Curriculum::test_goals`]).
pub mod alpha;
pub mod alpha_mix;
pub mod book;
pub mod her;
pub mod mamic;
pub mod micro;
pub mod pool;
pub mod region;

use crate::config::{Algo, TrainConfig};
use crate::error::{CoreError, Result};
use crate::evaluate::Evaluation;
use crate::stages::GoalSpace;
use crate::goals::BehaviourGoals;
use crate::metrics::MetricValue;
use crate::relabel::{GoalRelabeler, HerRelabeler};
use crate::replay::Episode;
use mamic_nn::checkpoint::Checkpoint;
use mamic_sim::scene::Region;
use std::path::Path;

/// A run's curriculum (see the module doc). Every method but the two halves it is made
/// of has a default that does nothing, which is HER's.
pub trait Curriculum: BehaviourGoals + GoalRelabeler {
    /// A round of finished training episodes, in the order their goals were chosen.
    fn observe(&mut self, _episodes: &[Episode]) {}

    /// After each gradient step of the learner: `updates` counts the run's steps so far,
    /// `epoch` is the one under way (for errors).
    fn after_update(&mut self, _epoch: usize, _updates: u64) -> Result<()> {
        Ok(())
    }

    /// The end of a training epoch: its metrics columns (empty for HER: metrics.csv
    /// keeps its columns), then the curriculum's own step.
    fn end_epoch(&mut self) -> Vec<MetricValue> {
        Vec::new()
    }

    /// The current alpha, where the curriculum has one (for progress displays).
    fn alpha(&self) -> Option<f64> {
        None
    }

    /// The desired, achieved and generated goals of the epoch that ended last, for its
    /// picture (None: HER, which has no goals of its own, and any curriculum before its
    /// first epoch's end). Only reads what the epoch recorded: drawing it changes nothing.
    fn goals_to_draw(&self) -> Option<&book::GoalPicture> {
        None
    }

    /// Writes its state under `prefix` (latest checkpoints only: a best checkpoint is
    /// the policy alone).
    fn save_into(&self, _checkpoint: &mut Checkpoint, _prefix: &str) {}

    /// Reads what `save_into` wrote into a curriculum built from the same config.
    fn load_from(&mut self, _checkpoint: &Checkpoint, _prefix: &str, _path: &Path) -> Result<()> {
        Ok(())
    }

    /// The epoch's test episodes, before `end_epoch` (MaMiC's stage schedule reads them).
    fn observe_test(&mut self, _test: &Evaluation) {}

    /// The goals of the epoch's probe episodes, where its alpha schedule judges probes
    /// (`curriculum.alpha_probe_episodes_per_worker` > 0): its own behaviour goals,
    /// drawn afresh and recorded nowhere. None: no probes (HER, or no probes asked).
    fn probe_goals(&mut self) -> Option<&mut dyn BehaviourGoals> {
        None
    }

    /// The epoch's probe episodes, acted without exploration towards `probe_goals`,
    /// after the test and before `end_epoch`; they are neither stored nor pooled.
    fn observe_probes(&mut self, _episodes: &[Episode]) {}

    /// Staged curricula (MaMiC): the sub-goal stages' goal spaces; episodes then run in
    /// stages and the policy sees the stage index (`crate::stages`). None otherwise.
    fn stage_spaces(&self) -> Option<Vec<GoalSpace>> {
        None
    }

    /// The stage being learnt (0-based), where the curriculum has stages.
    fn stage(&self) -> Option<usize> {
        None
    }

    /// The goals of test episodes where they are not simply the task's (a staged
    /// policy's: through F's sub-goals). None: the task's (`goals::TaskGoals`).
    fn test_goals(&mut self) -> Option<&mut dyn BehaviourGoals> {
        None
    }

    /// The sub-goal model a staged policy needs at test time: it travels in both
    /// checkpoint kinds.
    fn subgoals(&self) -> Option<&mamic::Subgoals> {
        None
    }
}

/// What the curriculum is built with besides the config.
pub struct Setting {
    /// The scene's feasible goal region (`GoalEnv::goal_region`).
    pub region: Option<Region>,
    /// The GAN's seed (its initial weights and random stream).
    pub gan_seed: u64,
    pub device: tch::Device,
    /// Whether the agent computes on the `gemm` crate (the GAN follows it).
    pub gemm_crate: bool,
    /// MaMiC's sub-goal model F (read from `stages.subgoal_model`, or from a checkpoint
    /// by the caller); None for the other curricula.
    pub subgoals: Option<mamic::Subgoals>,
}

/// The curriculum of `config.algo`.
pub fn for_config(config: &TrainConfig, setting: Setting) -> Result<Box<dyn Curriculum>> {
    let her = HerRelabeler {
        strategy: config.replay.strategy,
        probability: config.relabel_probability(),
    };
    if !config.algo.is_curriculum() {
        return Ok(Box::new(her::Her { relabeler: her }));
    }
    let region = setting.region.ok_or_else(|| {
        CoreError::Invalid(format!(
            "--algo {}: the environment gives no feasible goal region for the curriculum's goals",
            config.algo.name()
        ))
    })?;
    let region = region::FeasibleRegion::new(region)?;
    let c = &config.curriculum;
    let others = match config.algo {
        Algo::MicroG => micro::MicroGoals::Generated,
        Algo::MicroSg => micro::MicroGoals::Desired,
        Algo::AlphaMix => {
            return Ok(Box::new(alpha_mix::AlphaMix {
                book: book::GoalBook::new(c, region),
                relabeler: her,
            }))
        }
        Algo::Mamic => {
            let subgoals = setting.subgoals.ok_or_else(|| {
                CoreError::Invalid(
                    "--algo mamic needs the sub-goal model F (`stages.subgoal_model`)".into(),
                )
            })?;
            return Ok(Box::new(mamic::Mamic::new(
                subgoals,
                c,
                &config.stages,
                config.replay.strategy,
                region,
                setting.gan_seed,
                setting.device,
                setting.gemm_crate,
            )?));
        }
        Algo::Her | Algo::Ddpg => unreachable!("the plain curriculum is built above"),
    };
    let mut micro = micro::Micro::new(
        c,
        config.replay.strategy,
        others,
        region,
        setting.gan_seed,
        setting.device,
    )?;
    micro.use_gemm_crate(setting.gemm_crate);
    Ok(Box::new(micro))
}
