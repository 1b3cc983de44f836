//! The micro curriculum (MaMiC, Algorithm 1) with the goal GAN of `mamic-goalgan`:
//! each training episode pursues a generated goal G(z); each episode's final achieved
//! goal and desired goal go to the pools; after every `gan_every_updates` DDPG updates
//! the GAN trains `gan_iterations` iterations on the pools with the current alpha (the
//! achieved goals clamped into the feasible region, or, with `drop_off_region_goals`,
//! those beyond it left out); a
//! sampled batch is relabelled by a mixture: `relabel_share` of its rows, of which
//! `her_share` get HER goals and the rest generated goals (micro-g) or their episode's
//! desired goal (micro-sg).
use super::book::GoalBook;
use super::region::FeasibleRegion;
use super::Curriculum;
use crate::config::{CurriculumConfig, ReplayStrategy};
use crate::error::{CoreError, Result};
use crate::goals::BehaviourGoals;
use crate::metrics::MetricValue;
use crate::relabel::{hindsight_goal, GoalRelabeler};
use crate::replay::{Episode, EpisodeStore, GoalSource, TransitionIndex, GOAL_SIZE};
use mamic_goalgan::{GoalGan, GoalGanError};
use mamic_nn::checkpoint::Checkpoint;
use mamic_sim::GoalObs;
use mamic_util::rng::Rng;
use std::path::Path;

/// What the relabelled rows that are not HER's get.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MicroGoals {
    /// micro-g: fresh generated goals.
    Generated,
    /// micro-sg: the episode's desired goal.
    Desired,
}

pub struct Micro {
    others: MicroGoals,
    gan: GoalGan,
    book: GoalBook,
    strategy: ReplayStrategy,
    relabel_share: f64,
    her_share: f64,
    gan_every_updates: u64,
    gan_iterations: usize,
    drop_off_region_goals: bool,
}

impl Micro {
    /// `gan_seed`: the GAN's initial weights and its own random stream (noise, batches).
    pub fn new(
        config: &CurriculumConfig,
        strategy: ReplayStrategy,
        others: MicroGoals,
        region: FeasibleRegion,
        gan_seed: u64,
        device: tch::Device,
    ) -> Result<Self> {
        let gan = GoalGan::new(&config.gan, region.gan_box(), gan_seed, device)
            .map_err(|e| CoreError::Invalid(e.to_string()))?;
        Ok(Micro {
            others,
            gan,
            book: GoalBook::new(config, region),
            strategy,
            relabel_share: config.relabel_share,
            her_share: config.her_share,
            gan_every_updates: config.gan_every_updates as u64,
            gan_iterations: config.gan_iterations,
            drop_off_region_goals: config.drop_off_region_goals,
        })
    }

    /// Computes the GAN's products with the `gemm` crate (as the agent does, for speed).
    pub fn use_gemm_crate(&mut self, on: bool) {
        self.gan.use_gemm_crate(on);
    }

    /// Whether G has trained at all: until then its goals are an untrained network's.
    pub(super) fn generator_trained(&self) -> bool {
        self.gan.iterations_trained() > 0
    }

    pub(super) fn generate(&mut self, n: usize) -> Vec<[f64; GOAL_SIZE]> {
        let generated = self.gan.sample(n);
        self.book.region.from_gan(&generated)
    }
}

impl BehaviourGoals for Micro {
    /// One generated goal per episode, from the GAN's own random stream; the task's
    /// goals until the GAN has trained once: before the pools hold anything (the first
    /// cycle) it has nothing to learn from, and then until its first training (after
    /// `gan_every_updates` updates) G is an untrained network.
    fn choose(&mut self, starts: &[GoalObs], _rng: &mut Rng) -> Vec<[f64; GOAL_SIZE]> {
        if self.generator_trained() {
            self.generate(starts.len())
        } else {
            starts.iter().map(|s| s.desired_goal).collect()
        }
    }
}

impl GoalRelabeler for Micro {
    fn relabel(
        &mut self,
        store: &dyn EpisodeStore,
        indices: &[TransitionIndex],
        rng: &mut Rng,
    ) -> Vec<([f64; GOAL_SIZE], GoalSource)> {
        let her_below = self.relabel_share * self.her_share;
        let mut generated_rows = Vec::new();
        let mut out: Vec<([f64; GOAL_SIZE], GoalSource)> = indices
            .iter()
            .enumerate()
            .map(|(row, ix)| {
                let behaviour = (store.goal(ix.episode), GoalSource::Behaviour);
                // One coin per row: below her_below a HER goal, below relabel_share the
                // other kind, else the behaviour goal.
                let coin = rng.unit();
                if coin < her_below {
                    hindsight_goal(self.strategy, store, ix, rng).unwrap_or(behaviour)
                } else if coin < self.relabel_share {
                    match self.others {
                        MicroGoals::Desired => (store.desired(ix.episode), GoalSource::Desired),
                        MicroGoals::Generated => {
                            generated_rows.push(row);
                            behaviour
                        }
                    }
                } else {
                    behaviour
                }
            })
            .collect();
        // The generated goals in one draw of the GAN, after the rows' own draws.
        if !generated_rows.is_empty() {
            let goals = self.generate(generated_rows.len());
            for (row, goal) in generated_rows.into_iter().zip(goals) {
                out[row] = (goal, GoalSource::Generated);
            }
        }
        out
    }
}

impl Curriculum for Micro {
    fn observe(&mut self, episodes: &[Episode]) {
        // The GAN trains only between updates, so it is as it was when these episodes'
        // goals were chosen.
        let generated = self.generator_trained();
        self.book.observe(episodes, generated);
    }

    // `u64::is_multiple_of` is newer than the workspace's rust-version (1.86).
    #[allow(clippy::manual_is_multiple_of)]
    fn after_update(&mut self, epoch: usize, updates: u64) -> Result<()> {
        if updates % self.gan_every_updates != 0 || self.book.pools.achieved.is_empty() {
            return Ok(());
        }
        let region = &self.book.region;
        let achieved = self.book.pools.achieved.flat();
        let achieved = if self.drop_off_region_goals {
            region.to_gan_within(achieved, self.gan.config().margin)
        } else {
            region.to_gan(achieved)
        };
        let desired = region.to_gan(self.book.pools.desired.flat());
        let alpha = self.book.schedule.alpha();
        // Every achieved goal left the table: nothing for D's achieved term to learn from.
        if achieved.is_empty() && alpha < 1.0 {
            return Ok(());
        }
        match self
            .gan
            .train(&achieved, &desired, alpha, self.gan_iterations)
        {
            Ok(_) => Ok(()),
            Err(GoalGanError::NonFiniteLoss { network, value, .. }) => Err(CoreError::NonFinite {
                epoch,
                update: updates as usize,
                what: if network == "generator" {
                    "goal GAN's generator loss"
                } else {
                    "goal GAN's discriminator loss"
                },
                value,
            }),
            Err(other) => Err(CoreError::Invalid(format!(
                "training stopped at epoch {epoch}, update {updates}: {other}"
            ))),
        }
    }

    fn probe_goals(&mut self) -> Option<&mut dyn BehaviourGoals> {
        self.book.judges_probes().then_some(self as &mut dyn BehaviourGoals)
    }

    fn observe_probes(&mut self, episodes: &[Episode]) {
        let generated = self.generator_trained();
        self.book.observe_probes(episodes, generated);
    }

    fn end_epoch(&mut self) -> Vec<MetricValue> {
        self.book.end_epoch()
    }

    fn alpha(&self) -> Option<f64> {
        Some(self.book.schedule.alpha())
    }

    fn goals_to_draw(&self) -> Option<&super::book::GoalPicture> {
        self.book.picture()
    }

    fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str) {
        self.book.save_into(checkpoint, prefix);
        self.gan.save_into(checkpoint, &format!("{prefix}.gan"));
    }

    fn load_from(&mut self, checkpoint: &Checkpoint, prefix: &str, path: &Path) -> Result<()> {
        self.book.load_from(checkpoint, prefix, path)?;
        self.gan
            .load_from(checkpoint, &format!("{prefix}.gan"), path)?;
        Ok(())
    }
}
