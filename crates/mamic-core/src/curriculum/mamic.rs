//! MaMiC (`--algo mamic`): the macro curriculum, sub-goals predicted from each episode's
//! start state by F (`mamic_subgoals::SubgoalModel`, made by `mamic extract` from
//! demonstrations), learnt in stages, with the micro curriculum inside the stage being
//! learnt (`shared/reference/MAMIC_SPEC.md`, "Macro curriculum").
//!
//! - Every episode runs in stages (`crate::stages`): sub-goal 1, ..., sub-goal K, then the
//!   task's goal; a reached stage hands over to the next in the same episode.
//! - The run learns one stage at a time (`stage`, from 0): training episodes go through
//!   the stages before it towards F's sub-goals and stop in it, where they pursue the
//!   micro curriculum's goal: the goal GAN's (micro-g), whose desired distribution is this
//!   stage's goals (F's sub-goal, or the task's goal in the last stage) and whose achieved
//!   distribution is where the episodes end in this stage's goal space. The stage moves
//!   on (with a fresh micro curriculum: pools, alpha, GAN) once the epoch's test episodes
//!   reach its goal often enough (`[stages]`).
//! - Test episodes pursue the task through all stages with F's sub-goals, nothing else:
//!   as a deployed policy would.
//! - Batches: a transition is relabelled within the stage it was acted in: HER goals are
//!   the positions its stage's space reaches later in the episode; in the stage being
//!   learnt, generated goals as micro-g's mixture; its reward is judged in that space
//!   (`batch::sample_transitions`).
use super::book::GoalPicture;
use super::micro::{Micro, MicroGoals};
use super::region::FeasibleRegion;
use super::Curriculum;
use crate::config::{CurriculumConfig, ReplayStrategy, StagesConfig};
use crate::error::{CoreError, Result};
use crate::evaluate::Evaluation;
use crate::goals::BehaviourGoals;
use crate::metrics::MetricValue;
use crate::relabel::GoalRelabeler;
use crate::replay::{Episode, EpisodeStore, GoalSource, TransitionIndex, GOAL_SIZE};
use crate::stages::{stage_of, GoalSpace, StagePlan, GRIPPER_POSITION};
use mamic_nn::checkpoint::Checkpoint;
use mamic_sim::GoalObs;
use mamic_subgoals::{ModelInfo, SubgoalModel, SubgoalRegressor, SubgoalSpace};
use mamic_util::rng::{derive_seed, Rng};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// F with the stages' goal spaces in the learner's terms.
pub struct Subgoals {
    pub model: SubgoalModel,
    pub spaces: Vec<GoalSpace>,
}

impl Subgoals {
    /// F of a `mamic extract` file, for a scene whose observations have
    /// `observation_size` values; an error naming the file where F was made for another
    /// observation size or its second space is not the gripper's.
    pub fn load(path: &Path, observation_size: usize, device: tch::Device) -> Result<Self> {
        let model = SubgoalModel::load(path, device).map_err(|e| CoreError::Checkpoint {
            path: path.into(),
            message: e.message,
        })?;
        Self::new(model, observation_size, path)
    }

    fn new(model: SubgoalModel, observation_size: usize, path: &Path) -> Result<Self> {
        if model.info.observation_size != observation_size {
            return Err(CoreError::Checkpoint {
                path: path.into(),
                message: format!(
                    "the sub-goal model F takes observations of {} values; the config's scene \
                     has {observation_size} (F was made from another scene's demonstrations: {:?})",
                    model.info.observation_size, model.info.scene
                ),
            });
        }
        let spaces = model
            .info
            .spaces
            .iter()
            .map(|s| match s {
                SubgoalSpace::Achieved => GoalSpace::Object,
                SubgoalSpace::Other => GoalSpace::Gripper,
            })
            .collect();
        Ok(Subgoals { model, spaces })
    }

    /// K.
    pub fn count(&self) -> usize {
        self.spaces.len()
    }

    /// Writes F and its info under `prefix` (both checkpoint kinds carry it: a policy
    /// conditioned on stages is nothing without its sub-goals).
    pub fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str) {
        self.model
            .regressor
            .save_into(checkpoint, &format!("{prefix}.f"));
        checkpoint.put_meta(
            &format!("{prefix}.info"),
            serde_json::to_value(&self.model.info).expect("the model info serialises"),
        );
    }

    pub fn load_from(
        checkpoint: &Checkpoint,
        prefix: &str,
        path: &Path,
        observation_size: usize,
        device: tch::Device,
    ) -> Result<Self> {
        let info: ModelInfo = checkpoint.meta(path, &format!("{prefix}.info"))?;
        let regressor =
            SubgoalRegressor::from_checkpoint(checkpoint, &format!("{prefix}.f"), path, device)?;
        let model = SubgoalModel::new(regressor, info).map_err(|e| CoreError::Checkpoint {
            path: path.into(),
            message: e.to_string(),
        })?;
        Self::new(model, observation_size, path)
    }

    /// The stage goals of each start: F's K sub-goals, then the task's goal; every
    /// episode may go up to stage `last`.
    pub fn plan(&self, starts: &[GoalObs], last: usize) -> StagePlan {
        let goals = starts
            .iter()
            .map(|s| {
                let subgoals = self
                    .model
                    .subgoals(&s.observation, &s.desired_goal)
                    .expect("F's sizes are checked against the scene when it is loaded");
                subgoals
                    .iter()
                    .map(|g| [g[0], g[1], g[2]])
                    .chain(std::iter::once(s.desired_goal))
                    .collect()
            })
            .collect();
        StagePlan {
            spaces: self.spaces.clone(),
            goals,
            last: vec![last; starts.len()],
        }
    }
}

/// Test episodes' goals: the task's through every stage, F's sub-goals on the way.
pub struct StagedTest {
    pub subgoals: Subgoals,
}

impl BehaviourGoals for StagedTest {
    fn choose(&mut self, starts: &[GoalObs], _rng: &mut Rng) -> Vec<[f64; GOAL_SIZE]> {
        starts.iter().map(|s| s.desired_goal).collect()
    }
    fn plan(&mut self, starts: &[GoalObs], _rng: &mut Rng) -> Option<StagePlan> {
        Some(self.subgoals.plan(starts, self.subgoals.count()))
    }
}

/// The stage schedule: which stage is being learnt and the good test epochs in a row.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Schedule {
    stage: usize,
    streak: usize,
    /// The last test's share of episodes that reached each sub-goal (K values) and the
    /// task's success, for the metrics columns.
    reached: Vec<f64>,
}

pub struct Mamic {
    test: StagedTest,
    micro: Micro,
    schedule: Schedule,
    curriculum: CurriculumConfig,
    stages: StagesConfig,
    strategy: ReplayStrategy,
    region: FeasibleRegion,
    gan_seed: u64,
    device: tch::Device,
    gemm_crate: bool,
    /// The goals to draw of an epoch after which the stage moved on (its micro curriculum
    /// is gone by the time they are drawn); None otherwise. Drawn in the same process
    /// before the epoch's checkpoint, so it is not part of the checkpoint.
    handed_on_picture: Option<GoalPicture>,
}

impl Mamic {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        subgoals: Subgoals,
        curriculum: &CurriculumConfig,
        stages: &StagesConfig,
        strategy: ReplayStrategy,
        region: FeasibleRegion,
        gan_seed: u64,
        device: tch::Device,
        gemm_crate: bool,
    ) -> Result<Self> {
        let micro = Self::micro_for(curriculum, strategy, &region, gan_seed, 0, device, gemm_crate)?;
        Ok(Mamic {
            test: StagedTest { subgoals },
            micro,
            schedule: Schedule::default(),
            curriculum: curriculum.clone(),
            stages: stages.clone(),
            strategy,
            region,
            gan_seed,
            device,
            gemm_crate,
            handed_on_picture: None,
        })
    }

    /// The micro curriculum of one stage: its own GAN seed, fresh pools and alpha.
    fn micro_for(
        curriculum: &CurriculumConfig,
        strategy: ReplayStrategy,
        region: &FeasibleRegion,
        gan_seed: u64,
        stage: usize,
        device: tch::Device,
        gemm_crate: bool,
    ) -> Result<Micro> {
        let mut micro = Micro::new(
            curriculum,
            strategy,
            MicroGoals::Generated,
            region.clone(),
            derive_seed(gan_seed, stage as u64),
            device,
        )?;
        micro.use_gemm_crate(gemm_crate);
        Ok(micro)
    }

    pub fn subgoals(&self) -> &Subgoals {
        &self.test.subgoals
    }

    /// The stage being learnt (0-based; K is the task's).
    pub fn stage(&self) -> usize {
        self.schedule.stage
    }

    fn subgoal_count(&self) -> usize {
        self.test.subgoals.count()
    }

    /// The stage being learnt's space (None: the task's).
    fn space(&self) -> Option<GoalSpace> {
        self.test.subgoals.spaces.get(self.schedule.stage).copied()
    }

    /// Episodes as the stage being learnt sees them, for its micro curriculum's pools and
    /// metrics: where each ended in this stage's space, this stage's goal from F (or the
    /// task's) as the desired goal, its goal in this stage as the behaviour goal, and
    /// success only where it ended in this stage at that goal.
    fn in_stage(&self, episodes: &[Episode]) -> Vec<Episode> {
        let stage = self.schedule.stage;
        let space = self.space();
        episodes
            .iter()
            .map(|ep| {
                let stages = ep.stages.as_ref().expect("MaMiC's episodes are staged");
                let horizon = ep.actions.len() / mamic_sim::env::ACTION_SIZE;
                let obs_size = ep.obs.len() / (horizon + 1);
                let last_obs = &ep.obs[horizon * obs_size..];
                let a = &ep.achieved[horizon * GOAL_SIZE..];
                let achieved = [a[0], a[1], a[2]];
                let end = space.map_or(achieved, |s| s.position(last_obs, achieved));
                let desired = match stage < self.subgoal_count() {
                    true => self.f_goal(ep),
                    false => ep.desired,
                };
                Episode {
                    obs: Vec::new(),
                    achieved: end.to_vec(),
                    goal: stages.goals[stage],
                    desired,
                    actions: Vec::new(),
                    activated: None,
                    success: stages.reached == stage && ep.success,
                    stages: None,
                }
            })
            .collect()
    }

    /// F's goal of the stage being learnt for an episode, from its start (its plan's
    /// goal there may be the micro curriculum's instead).
    fn f_goal(&self, ep: &Episode) -> [f64; GOAL_SIZE] {
        let stage = self.schedule.stage;
        let obs_size = ep.obs.len() / (ep.actions.len() / mamic_sim::env::ACTION_SIZE + 1);
        let start: Vec<f64> = ep.obs[..obs_size - crate::stages::STAGE_FEATURE]
            .iter()
            .map(|&x| x as f64)
            .collect();
        let g = &self
            .test
            .subgoals
            .model
            .subgoals(&start, &ep.desired)
            .expect("F's sizes are checked when it is loaded")[stage];
        [g[0], g[1], g[2]]
    }

    /// The position stage `s`'s space reaches at state `t` of stored episode `e`.
    fn position(store: &dyn EpisodeStore, e: usize, t: usize, s: usize) -> [f64; GOAL_SIZE] {
        match store.stage_spaces().get(s) {
            Some(GoalSpace::Gripper) => {
                let g = &store.obs(e, t)[GRIPPER_POSITION];
                [g[0] as f64, g[1] as f64, g[2] as f64]
            }
            Some(GoalSpace::Object) | None => store.achieved(e, t),
        }
    }
}

impl BehaviourGoals for Mamic {
    fn choose(&mut self, starts: &[GoalObs], rng: &mut Rng) -> Vec<[f64; GOAL_SIZE]> {
        let plan = self.plan(starts, rng).expect("MaMiC always plans");
        plan.goals.iter().map(|g| g[0]).collect()
    }

    /// F's stages up to the one being learnt, whose goal is the micro curriculum's
    /// (generated once the GAN has trained; F's or the task's until then).
    fn plan(&mut self, starts: &[GoalObs], _rng: &mut Rng) -> Option<StagePlan> {
        let stage = self.schedule.stage;
        let mut plan = self.test.subgoals.plan(starts, stage);
        if self.micro.generator_trained() {
            let generated = self.micro.generate(starts.len());
            for (goals, g) in plan.goals.iter_mut().zip(generated) {
                goals[stage] = g;
            }
        }
        Some(plan)
    }
}

impl GoalRelabeler for Mamic {
    fn relabel(
        &mut self,
        store: &dyn EpisodeStore,
        indices: &[TransitionIndex],
        rng: &mut Rng,
    ) -> Vec<([f64; GOAL_SIZE], GoalSource)> {
        let c = &self.curriculum;
        let her_below = c.relabel_share * c.her_share;
        let horizon = store.horizon();
        let mut generated_rows = Vec::new();
        let mut out: Vec<([f64; GOAL_SIZE], GoalSource)> = indices
            .iter()
            .enumerate()
            .map(|(row, ix)| {
                let s = stage_of(store.obs(ix.episode, ix.t));
                let behaviour = (store.stage_goal(ix.episode, s), GoalSource::Behaviour);
                let hindsight = |rng: &mut Rng| {
                    let t = match self.strategy {
                        ReplayStrategy::Future => ix.t + 1 + rng.below(horizon - ix.t),
                        ReplayStrategy::Final => horizon,
                        ReplayStrategy::Episode => rng.below(horizon + 1),
                        ReplayStrategy::None => return behaviour,
                    };
                    (Self::position(store, ix.episode, t, s), GoalSource::Achieved(t))
                };
                let coin = rng.unit();
                if coin < her_below {
                    hindsight(rng)
                } else if coin < c.relabel_share {
                    if s == self.schedule.stage && self.micro.generator_trained() {
                        generated_rows.push(row);
                        behaviour
                    } else {
                        hindsight(rng)
                    }
                } else {
                    behaviour
                }
            })
            .collect();
        if !generated_rows.is_empty() {
            let goals = self.micro.generate(generated_rows.len());
            for (row, goal) in generated_rows.into_iter().zip(goals) {
                out[row] = (goal, GoalSource::Generated);
            }
        }
        out
    }
}

/// The columns MaMiC adds after the micro curriculum's: the stage being learnt (1-based,
/// K + 1 the task's) during the epoch, then, from its test episodes, the share that
/// reached each sub-goal (`subgoal_1` ...).
fn stage_columns(k: usize) -> Vec<String> {
    std::iter::once("stage".to_string())
        .chain((1..=k).map(|i| format!("subgoal_{i}")))
        .collect()
}

impl Curriculum for Mamic {
    fn observe(&mut self, episodes: &[Episode]) {
        let in_stage = self.in_stage(episodes);
        self.micro.observe(&in_stage);
    }

    fn after_update(&mut self, epoch: usize, updates: u64) -> Result<()> {
        self.micro.after_update(epoch, updates)
    }

    fn observe_test(&mut self, test: &Evaluation) {
        let n = test.episodes.max(1) as f64;
        self.schedule.reached = test
            .subgoals_reached
            .iter()
            .map(|&r| r as f64 / n)
            .chain(std::iter::once(test.success_rate()))
            .collect();
    }

    /// The micro curriculum's goals in the stage being learnt, reached through F's
    /// stages before it, as its training episodes.
    fn probe_goals(&mut self) -> Option<&mut dyn BehaviourGoals> {
        // The stage's micro curriculum's book says whether its schedule judges probes.
        let probes = self.micro.probe_goals().is_some();
        probes.then_some(self as &mut dyn BehaviourGoals)
    }

    fn observe_probes(&mut self, episodes: &[Episode]) {
        let in_stage = self.in_stage(episodes);
        self.micro.observe_probes(&in_stage);
    }

    fn end_epoch(&mut self) -> Vec<MetricValue> {
        let mut columns = self.micro.end_epoch();
        self.handed_on_picture = None;
        let k = self.subgoal_count();
        let names = stage_columns(k);
        columns.push(MetricValue::new(&names[0], Some((self.schedule.stage + 1) as f64)));
        for (i, name) in names[1..].iter().enumerate() {
            columns.push(MetricValue::new(name, self.schedule.reached.get(i).copied()));
        }
        // The stage step: the stage being learnt moves on when its goal was reached in
        // enough test episodes, `advance_epochs` epochs in a row (the task's stage is the
        // last: it never moves on).
        let stage = self.schedule.stage;
        if stage < k {
            let reached = self.schedule.reached.get(stage).copied().unwrap_or(0.0);
            if reached >= self.stages.advance_success {
                self.schedule.streak += 1;
            } else {
                self.schedule.streak = 0;
            }
            if self.schedule.streak >= self.stages.advance_epochs {
                // The epoch's picture is of the stage it learnt, whose micro curriculum
                // goes now.
                self.handed_on_picture = self.micro.goals_to_draw().cloned();
                self.schedule.stage += 1;
                self.schedule.streak = 0;
                match Self::micro_for(
                    &self.curriculum,
                    self.strategy,
                    &self.region,
                    self.gan_seed,
                    self.schedule.stage,
                    self.device,
                    self.gemm_crate,
                ) {
                    Ok(micro) => self.micro = micro,
                    Err(e) => unreachable!("the first stage's micro curriculum was built: {e}"),
                }
            }
        }
        columns
    }

    fn alpha(&self) -> Option<f64> {
        self.micro.alpha()
    }

    /// The goals of the stage learnt in the epoch that ended last (in its goal space).
    fn goals_to_draw(&self) -> Option<&GoalPicture> {
        self.handed_on_picture
            .as_ref()
            .or_else(|| self.micro.goals_to_draw())
    }

    fn stage(&self) -> Option<usize> {
        Some(self.schedule.stage)
    }

    fn test_goals(&mut self) -> Option<&mut dyn BehaviourGoals> {
        Some(&mut self.test)
    }

    fn stage_spaces(&self) -> Option<Vec<GoalSpace>> {
        Some(self.test.subgoals.spaces.clone())
    }

    fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str) {
        checkpoint.put_meta(
            &format!("{prefix}.stages"),
            serde_json::to_value(&self.schedule).expect("the stage schedule serialises"),
        );
        self.micro.save_into(checkpoint, &format!("{prefix}.micro"));
    }

    fn load_from(&mut self, checkpoint: &Checkpoint, prefix: &str, path: &Path) -> Result<()> {
        let schedule: Schedule = checkpoint.meta(path, &format!("{prefix}.stages"))?;
        if schedule.stage > self.subgoal_count() {
            return Err(CoreError::Checkpoint {
                path: path.into(),
                message: format!(
                    "metadata `{prefix}.stages`: stage {} of {} sub-goals",
                    schedule.stage,
                    self.subgoal_count()
                ),
            });
        }
        self.micro = Self::micro_for(
            &self.curriculum,
            self.strategy,
            &self.region,
            self.gan_seed,
            schedule.stage,
            self.device,
            self.gemm_crate,
        )?;
        self.micro
            .load_from(checkpoint, &format!("{prefix}.micro"), path)?;
        self.schedule = schedule;
        Ok(())
    }

    fn subgoals(&self) -> Option<&Subgoals> {
        Some(&self.test.subgoals)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stage_columns_name_each_subgoal() {
        assert_eq!(stage_columns(2), ["stage", "subgoal_1", "subgoal_2"]);
    }
}
