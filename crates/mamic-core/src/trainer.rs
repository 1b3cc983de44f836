//! The training loop of baselines' HER (`FETCH_SPEC.md` §2.4): epochs of cycles; each
//! cycle runs `episodes_per_worker` episodes on every rollout worker with exploration,
//! stores them, updates the normalisers from relabelled samples of them, takes
//! `updates_per_cycle` gradient steps and moves the targets once; each epoch ends with
//! deterministic test episodes on the task's own goals.
//!
//! The run's curriculum (`crate::curriculum`: HER, or a micro curriculum) chooses the
//! training episodes' goals, relabels the batches, learns from the episodes and between
//! updates, and takes its step at the end of each epoch.
//!
//! Everything that decides the future of a run (networks, targets, optimiser moments,
//! normalisers, replay buffer, the curriculum, the random number generator, counters) is
//! in `checkpoint()`, so that a resumed run continues exactly as one that never stopped.
use crate::batch::sample_transitions;
use crate::config::{Algo, DeviceName, TrainConfig};
use crate::curriculum::{self, Curriculum};
use crate::ddpg::{Ddpg, UpdateStats};
use crate::error::{CoreError, Result};
use crate::evaluate::evaluate;
use crate::curriculum::mamic::Subgoals;
use crate::goals::{BehaviourGoals, TaskGoals};
use crate::metrics::MetricsRow;
use crate::relabel::GoalRelabeler;
use crate::replay::{EpisodeSlice, ReplayBuffer};
use crate::rollout::{Exploration, RolloutWorkers};
use mamic_nn::checkpoint::Checkpoint;
use mamic_sim::vec_env::VecEnv;
use mamic_sim::GoalEnv;
use mamic_util::rng::{derive_seed, Rng};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// Seed streams: each use of the run seed gets its own child seed.
const STREAM_LEARNER: u64 = 1;
const STREAM_NETWORKS: u64 = 2;
const STREAM_TRAIN_EPISODES: u64 = 3;
const STREAM_TEST_EPISODES: u64 = 4;
const STREAM_CURRICULUM: u64 = 5;
const STREAM_PROBE_EPISODES: u64 = 6;

/// Counters and history that travel with the checkpoint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    pub epochs_done: usize,
    pub env_steps: u64,
    pub updates: u64,
    pub train_episodes: u64,
    pub test_episodes: u64,
    pub best_test_success: Option<f64>,
    pub wall_seconds: f64,
    pub metrics: Vec<MetricsRow>,
}

/// What a running epoch reports to a progress display.
#[derive(Clone, Copy, Debug)]
pub struct CycleReport {
    pub epoch: usize,
    pub cycle: usize,
    pub cycles: usize,
    pub env_steps: u64,
    pub seconds_in_epoch: f64,
    /// The curriculum's alpha, where it has one.
    pub alpha: Option<f64>,
    /// The stage being learnt (0-based), where the curriculum has stages (MaMiC).
    pub stage: Option<usize>,
}

pub struct Trainer<E: GoalEnv> {
    config: TrainConfig,
    workers: RolloutWorkers<E>,
    agent: Ddpg,
    buffer: ReplayBuffer,
    curriculum: Box<dyn Curriculum>,
    rng: Rng,
    progress: Progress,
    /// Sees the training rollouts step by step (a live view); never changes them.
    rollout_observer: Option<RolloutObserver<E>>,
}

/// A function shown the environments after every reset and step of the training rollouts.
pub type RolloutObserver<E> = Box<dyn FnMut(&VecEnv<E>) + Send>;

/// The trainer's own metadata entry (`trainer`) in a checkpoint; the agent, the replay
/// buffer and the curriculum save their own parts beside it.
#[derive(Serialize, Deserialize)]
struct TrainerMeta {
    /// "latest" (the whole training state) or "best" (the policy alone).
    kind: String,
    config: TrainConfig,
    progress: Progress,
    rng: [u64; 4],
}

/// The checkpoint's component prefixes.
const TRAINER_PART: &str = "trainer";
const AGENT_PART: &str = "agent";
const REPLAY_PART: &str = "replay";
const CURRICULUM_PART: &str = "curriculum";
/// MaMiC's sub-goal model F, in both checkpoint kinds.
const SUBGOALS_PART: &str = "subgoals";

/// Which checkpoint: `Latest` carries the whole training state, `Best` only the policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CheckpointKind {
    Latest,
    Best,
}

impl CheckpointKind {
    pub fn name(self) -> &'static str {
        match self {
            CheckpointKind::Latest => "latest",
            CheckpointKind::Best => "best",
        }
    }
}

/// The libtorch device of `run.device`: "cpu", "cuda" (= "cuda:0") or "cuda:N", the
/// latter two only where libtorch sees that CUDA device.
pub fn torch_device(name: &str) -> Result<tch::Device> {
    let bad = |message: String| {
        Err(CoreError::Config {
            origin: "run.device".into(),
            message,
        })
    };
    let index = match crate::config::parse_device(name) {
        Some(DeviceName::Cpu) => return Ok(tch::Device::Cpu),
        Some(DeviceName::Cuda(index)) => index,
        None => return bad(format!("{name:?} is not `cpu`, `cuda` or `cuda:N`")),
    };
    let visible = tch::Cuda::device_count().max(0) as usize;
    if index >= visible {
        return bad(format!(
            "{name:?} asked for, but libtorch sees {visible} CUDA device(s)"
        ));
    }
    Ok(tch::Device::Cuda(index))
}

impl<E: GoalEnv> Trainer<E> {
    /// A fresh run on the given environments (one per rollout worker). MaMiC reads its
    /// sub-goal model from `stages.subgoal_model`.
    pub fn new(config: TrainConfig, envs: VecEnv<E>) -> Result<Self> {
        config.validate("config")?;
        let device = torch_device(&config.run.device)?;
        let subgoals = if config.algo == Algo::Mamic {
            let path = &config.stages.subgoal_model;
            if path.is_empty() {
                return Err(CoreError::Config {
                    origin: "stages.subgoal_model".into(),
                    message: "--algo mamic needs the sub-goal model F: the file `mamic extract` \
                              writes (`mamic train` prepares one when the field is empty)"
                        .into(),
                });
            }
            let observation_size = envs.observation_size();
            Some(Subgoals::load(Path::new(path), observation_size, device)?)
        } else {
            None
        };
        Self::build(config, envs, subgoals)
    }

    /// A run on the given environments with MaMiC's sub-goal model already read.
    fn build(config: TrainConfig, envs: VecEnv<E>, subgoals: Option<Subgoals>) -> Result<Self> {
        config.validate("config")?;
        let device = torch_device(&config.run.device)?;
        let mut workers = RolloutWorkers::new(envs);
        workers.set_staged(subgoals.is_some());
        let obs_size = workers.policy_observation_size();
        let mut net_rng = Rng::new(derive_seed(config.run.seed, STREAM_NETWORKS));
        let mut agent = Ddpg::new(
            &config.ddpg,
            &config.normalizer,
            obs_size,
            &mut net_rng,
            device,
        );
        agent.use_threads(config.run.torch_threads);
        let curriculum = curriculum::for_config(
            &config,
            curriculum::Setting {
                region: workers.envs().envs()[0].goal_region(),
                gan_seed: derive_seed(config.run.seed, STREAM_CURRICULUM),
                device,
                gemm_crate: agent.uses_gemm_crate(),
                subgoals,
            },
        )?;
        let mut buffer = ReplayBuffer::new(config.replay.buffer_size, workers.horizon(), obs_size);
        if let Some(spaces) = curriculum.stage_spaces() {
            buffer = buffer.staged(spaces);
        }
        Ok(Trainer {
            rng: Rng::new(derive_seed(config.run.seed, STREAM_LEARNER)),
            config,
            workers,
            agent,
            buffer,
            curriculum,
            progress: Progress::default(),
            rollout_observer: None,
        })
    }

    /// Shows the training rollouts to `observer` (e.g. a live view), or stops showing them
    /// (`None`). It only reads the environments: the run stays the same, bit for bit.
    pub fn set_rollout_observer(&mut self, observer: Option<RolloutObserver<E>>) {
        self.rollout_observer = observer;
    }

    pub fn config(&self) -> &TrainConfig {
        &self.config
    }
    pub fn progress(&self) -> &Progress {
        &self.progress
    }
    pub fn agent(&self) -> &Ddpg {
        &self.agent
    }
    pub fn agent_mut(&mut self) -> &mut Ddpg {
        &mut self.agent
    }
    /// The agent and the rollout workers together (an evaluation acts with one on the other).
    pub fn agent_and_workers_mut(&mut self) -> (&Ddpg, &mut RolloutWorkers<E>) {
        (&self.agent, &mut self.workers)
    }
    pub fn buffer(&self) -> &ReplayBuffer {
        &self.buffer
    }
    /// The run's curriculum, to read (its goals for pictures: `goals_to_draw`).
    pub fn curriculum(&self) -> &dyn Curriculum {
        self.curriculum.as_ref()
    }
    pub fn workers_mut(&mut self) -> &mut RolloutWorkers<E> {
        &mut self.workers
    }
    pub fn is_finished(&self) -> bool {
        self.progress.epochs_done >= self.config.schedule.epochs
    }

    /// Sets the epoch count the run trains to (`schedule.epochs`): a finished run goes on
    /// to a larger budget, an unfinished one may stop earlier. Nothing but the stopping
    /// point reads the budget, so a run extended from E to N epochs is, bit for bit, the
    /// run started with N. A budget below the epochs done, or outside the config's range,
    /// is refused and leaves the trainer as it was.
    pub fn set_epoch_budget(&mut self, epochs: usize) -> Result<()> {
        let done = self.progress.epochs_done;
        if epochs < done {
            return Err(CoreError::Invalid(format!(
                "an epoch budget of {epochs} is below the {done} epochs this run has done"
            )));
        }
        let mut config = self.config.clone();
        config.schedule.epochs = epochs;
        config.validate("the new epoch budget")?;
        self.config = config;
        Ok(())
    }

    fn episode_seeds(&self, stream: u64, first: u64) -> Vec<u64> {
        let base = derive_seed(self.config.run.seed, stream);
        (0..self.workers.len() as u64)
            .map(|i| derive_seed(base, first + i))
            .collect()
    }

    /// Runs one training round (one episode per worker), stores it and updates the
    /// normalisers from relabelled samples of it. Returns the successes.
    fn collect(&mut self) -> Result<usize> {
        let seeds = self.episode_seeds(STREAM_TRAIN_EPISODES, self.progress.train_episodes);
        let exploration = Exploration {
            noise_eps: self.config.exploration.noise_eps,
            random_eps: self.config.exploration.random_eps,
        };
        let result = self.workers.run(
            &self.agent,
            &seeds,
            self.curriculum.as_mut() as &mut dyn BehaviourGoals,
            Some(exploration),
            false,
            &mut self.rng,
            self.rollout_observer
                .as_deref_mut()
                .map(|f| f as &mut dyn FnMut(&VecEnv<E>)),
        )?;
        let episodes = result.episodes;
        self.progress.train_episodes += episodes.len() as u64;
        self.progress.env_steps += (episodes.len() * self.workers.horizon()) as u64;
        self.curriculum.observe(&episodes);
        self.buffer.store(&episodes, &mut self.rng);
        // baselines: T x (episodes) relabelled transitions from the new episodes feed the normalisers.
        let workers = &self.workers;
        let reward = |a: &[f64], d: &[f64], f: Option<&[bool]>| workers.compute_reward(a, d, f);
        let samples = episodes.len() * self.workers.horizon();
        let batch = sample_transitions(
            &EpisodeSlice::new(&episodes),
            samples,
            self.curriculum.as_mut() as &mut dyn GoalRelabeler,
            &reward,
            &mut self.rng,
        )?;
        self.agent.update_normalizers(&batch);
        Ok(episodes.iter().filter(|e| e.success).count())
    }

    /// One gradient step on a sampled, relabelled batch.
    fn update(&mut self) -> Result<UpdateStats> {
        let workers = &self.workers;
        let reward = |a: &[f64], d: &[f64], f: Option<&[bool]>| workers.compute_reward(a, d, f);
        let batch = sample_transitions(
            &self.buffer,
            self.config.ddpg.batch_size,
            self.curriculum.as_mut() as &mut dyn GoalRelabeler,
            &reward,
            &mut self.rng,
        )?;
        let stats = self.agent.update(&batch);
        self.progress.updates += 1;
        for (what, value) in [
            ("critic loss", stats.critic_loss),
            ("actor loss", stats.actor_loss),
        ] {
            if !value.is_finite() {
                return Err(CoreError::NonFinite {
                    epoch: self.progress.epochs_done + 1,
                    update: self.progress.updates as usize,
                    what,
                    value,
                });
            }
        }
        self.curriculum
            .after_update(self.progress.epochs_done + 1, self.progress.updates)?;
        Ok(stats)
    }

    /// The epoch's test phase: deterministic episodes on the task's goals
    /// (`evaluate::evaluate`), each seed used once over the run; (success rate, mean Q).
    pub fn test(&mut self) -> Result<(f64, f64)> {
        let rounds = self.config.schedule.test_episodes_per_worker as u64;
        let per_round = self.workers.len() as u64;
        let seeds: Vec<u64> = (0..rounds)
            .flat_map(|r| {
                self.episode_seeds(
                    STREAM_TEST_EPISODES,
                    self.progress.test_episodes + r * per_round,
                )
            })
            .collect();
        let mut rng = std::mem::replace(&mut self.rng, Rng::new(0));
        let result = self.evaluate(&seeds, true, &mut rng, None);
        self.rng = rng;
        let result = result?;
        self.progress.test_episodes += result.episodes as u64;
        self.curriculum.observe_test(&result);
        Ok((result.success_rate(), result.mean_q))
    }

    /// The epoch's probe episodes, where the curriculum's alpha schedule judges them
    /// (`curriculum.alpha_probe_episodes_per_worker` > 0): acted without exploration
    /// towards the curriculum's own goals, then handed to it alone (not stored, not
    /// counted in env_steps: they teach nothing). Their seeds and random stream depend
    /// only on the run seed and the epoch, so the run's other streams are as without them.
    fn probe(&mut self) -> Result<()> {
        let rounds = self.config.curriculum.alpha_probe_episodes_per_worker as u64;
        if rounds == 0 {
            return Ok(());
        }
        let per_round = self.workers.len() as u64;
        let epoch = self.progress.epochs_done as u64;
        let seeds: Vec<u64> = (0..rounds)
            .flat_map(|r| {
                self.episode_seeds(STREAM_PROBE_EPISODES, (epoch * rounds + r) * per_round)
            })
            .collect();
        let mut rng = Rng::new(derive_seed(
            derive_seed(self.config.run.seed, STREAM_PROBE_EPISODES),
            epoch,
        ));
        let Some(goals) = self.curriculum.probe_goals() else {
            return Ok(());
        };
        let mut episodes = Vec::with_capacity(seeds.len());
        for round in seeds.chunks_exact(self.workers.len()) {
            let result = self
                .workers
                .run(&self.agent, round, goals, None, false, &mut rng, None)?;
            episodes.extend(result.episodes);
        }
        self.curriculum.observe_probes(&episodes);
        Ok(())
    }

    /// Deterministic episodes of the policy towards the task's goals (`evaluate::evaluate`),
    /// through the curriculum's test goals where it has them (a staged policy's stages).
    pub fn evaluate(
        &mut self,
        seeds: &[u64],
        with_q: bool,
        rng: &mut Rng,
        observe: Option<&mut dyn FnMut(&VecEnv<E>)>,
    ) -> Result<crate::evaluate::Evaluation> {
        let mut task = TaskGoals;
        let goals: &mut dyn BehaviourGoals = match self.curriculum.test_goals() {
            Some(goals) => goals,
            None => &mut task,
        };
        evaluate(&self.agent, &mut self.workers, seeds, goals, with_q, rng, observe)
    }

    /// Trains one epoch and returns its metrics row. `on_cycle` is called after each cycle.
    pub fn train_epoch(&mut self, on_cycle: &mut dyn FnMut(CycleReport)) -> Result<MetricsRow> {
        let started = Instant::now();
        let schedule = self.config.schedule.clone();
        let (mut train_successes, mut train_episodes) = (0usize, 0usize);
        let (mut critic_sum, mut actor_sum, mut n_updates) = (0.0, 0.0, 0usize);
        for cycle in 0..schedule.cycles_per_epoch {
            for _ in 0..schedule.episodes_per_worker {
                train_successes += self.collect()?;
                train_episodes += self.workers.len();
            }
            for _ in 0..schedule.updates_per_cycle {
                let stats = self.update()?;
                critic_sum += stats.critic_loss;
                actor_sum += stats.actor_loss;
                n_updates += 1;
            }
            self.agent.update_targets();
            on_cycle(CycleReport {
                epoch: self.progress.epochs_done + 1,
                cycle: cycle + 1,
                cycles: schedule.cycles_per_epoch,
                env_steps: self.progress.env_steps,
                seconds_in_epoch: started.elapsed().as_secs_f64(),
                alpha: self.curriculum.alpha(),
                stage: self.curriculum.stage(),
            });
        }
        let (test_success, mean_q) = self.test()?;
        self.probe()?;
        let curriculum = self.curriculum.end_epoch();
        let epoch_seconds = started.elapsed().as_secs_f64();
        self.progress.epochs_done += 1;
        self.progress.wall_seconds += epoch_seconds;
        let mean = |sum: f64| {
            if n_updates == 0 {
                f64::NAN
            } else {
                sum / n_updates as f64
            }
        };
        let row = MetricsRow {
            epoch: self.progress.epochs_done,
            env_steps: self.progress.env_steps,
            updates: self.progress.updates,
            test_success,
            train_success: train_successes as f64 / train_episodes.max(1) as f64,
            mean_q,
            actor_loss: mean(actor_sum),
            critic_loss: mean(critic_sum),
            epoch_seconds,
            wall_seconds: self.progress.wall_seconds,
            curriculum,
        };
        self.progress.metrics.push(row.clone());
        Ok(row)
    }

    /// True if the last epoch's test success is the best so far (ties count, as the baselines).
    pub fn note_best(&mut self) -> bool {
        let Some(last) = self.progress.metrics.last() else {
            return false;
        };
        let better = self
            .progress
            .best_test_success
            .is_none_or(|b| last.test_success >= b);
        if better {
            self.progress.best_test_success = Some(last.test_success);
        }
        better
    }

    /// The training state (Latest) or the policy alone (Best); each component writes
    /// its own part.
    pub fn checkpoint(&self, kind: CheckpointKind) -> Checkpoint {
        let mut ck = Checkpoint::new();
        let latest = kind == CheckpointKind::Latest;
        self.agent.save_into(&mut ck, AGENT_PART, latest);
        if let Some(subgoals) = self.curriculum.subgoals() {
            subgoals.save_into(&mut ck, SUBGOALS_PART);
        }
        if latest {
            self.buffer.save_into(&mut ck, REPLAY_PART);
            self.curriculum.save_into(&mut ck, CURRICULUM_PART);
        }
        let meta = TrainerMeta {
            kind: kind.name().into(),
            config: self.config.clone(),
            progress: self.progress.clone(),
            rng: self.rng.state(),
        };
        ck.put_meta(
            TRAINER_PART,
            serde_json::to_value(meta).expect("checkpoint metadata serialises"),
        );
        ck
    }

    /// The config stored in a checkpoint file (to rebuild its environments first).
    pub fn config_of(path: &Path) -> Result<(TrainConfig, Checkpoint)> {
        let ck = Checkpoint::load(path)?;
        let meta: TrainerMeta = ck.meta(path, TRAINER_PART)?;
        // A checkpoint's config is input like any other: checked before anything uses it.
        meta.config
            .validate(&format!("{} (its config)", path.display()))?;
        Ok((meta.config, ck))
    }

    /// Which checkpoint `ck` is (read from its trainer entry).
    pub fn kind_of(ck: &Checkpoint, path: &Path) -> Result<CheckpointKind> {
        let meta: TrainerMeta = ck.meta(path, TRAINER_PART)?;
        match meta.kind.as_str() {
            "latest" => Ok(CheckpointKind::Latest),
            "best" => Ok(CheckpointKind::Best),
            other => Err(CoreError::Checkpoint {
                path: path.into(),
                message: format!("kind {other:?} is not `latest` or `best`"),
            }),
        }
    }

    /// Rebuilds a trainer from a checkpoint: the whole training state from a Latest one,
    /// the policy (for evaluation) from a Best one. Every array is checked against the
    /// file's own config (and the scene of `envs`) before it is used: a file whose
    /// checksum holds but whose arrays disagree with its config (a normaliser of another
    /// scene's size, a network of other sizes, a replay buffer of other episodes) is an
    /// error naming the file and the array.
    pub fn from_checkpoint(ck: &Checkpoint, path: &Path, envs: VecEnv<E>) -> Result<Self> {
        let meta: TrainerMeta = ck.meta(path, TRAINER_PART)?;
        let latest = match meta.kind.as_str() {
            "latest" => true,
            "best" => false,
            other => {
                return Err(CoreError::Checkpoint {
                    path: path.into(),
                    message: format!("kind {other:?} is not `latest` or `best`"),
                })
            }
        };
        // MaMiC's F comes from the file itself: the run goes on with the F it began with,
        // whatever `stages.subgoal_model` now holds.
        let subgoals = if meta.config.algo == Algo::Mamic {
            let device = torch_device(&meta.config.run.device)?;
            let observation_size = envs.observation_size();
            Some(Subgoals::load_from(ck, SUBGOALS_PART, path, observation_size, device)?)
        } else {
            None
        };
        let mut trainer = Trainer::build(meta.config, envs, subgoals)?;
        trainer.agent.load_from(ck, AGENT_PART, path, latest)?;
        trainer.progress = meta.progress;
        trainer.rng = Rng::from_state(meta.rng);
        if latest {
            let flags_needed = trainer.workers.reward_needs_flags();
            trainer.buffer = ReplayBuffer::load_from(
                ck,
                REPLAY_PART,
                &trainer.buffer,
                flags_needed,
                !trainer.config.algo.is_curriculum(),
                path,
            )?;
            trainer.curriculum.load_from(ck, CURRICULUM_PART, path)?;
        }
        Ok(trainer)
    }

    /// The algorithm's label for displays.
    pub fn algo_name(&self) -> &'static str {
        match self.config.algo {
            Algo::Her => "DDPG+HER",
            Algo::Ddpg => "DDPG",
            Algo::MicroG => "DDPG+micro-g",
            Algo::MicroSg => "DDPG+micro-sg",
            Algo::AlphaMix => "DDPG+alpha-mix",
            Algo::Mamic => "DDPG+MaMiC",
        }
    }
}
