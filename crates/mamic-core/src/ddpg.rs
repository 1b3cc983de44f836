//! DDPG as in baselines' HER (`FETCH_SPEC.md` §2.2): actor and critic on normalised
//! (observation, goal), critic also on the action; critic targets from the target
//! networks, clipped to [-1/(1-gamma), 0]; actor loss -Q + action_l2 * mean(pi^2); both
//! gradients from the same (pre-update) networks; targets move by Polyak once per cycle.
//! Gradients are computed by hand (`nets::Mlp::backward`), not by autograd.
use crate::batch::TransitionBatch;
use crate::config::{DdpgConfig, MatmulPrecision, NormalizerConfig};
use crate::normalizer::Normalizer;
use crate::replay::GOAL_SIZE;
use mamic_nn::adam::Adam;
use mamic_nn::checkpoint::{Checkpoint, CheckpointError};
use mamic_nn::mlp::Mlp;
use mamic_sim::env::ACTION_SIZE;
use mamic_util::rng::Rng;
use mamic_util::spin_pool::SpinPool;
use std::path::Path;
use std::sync::Mutex;
use tch::{Device, Kind, Tensor};

/// Actor output = MAX_U * tanh(.), as the baselines' max_u.
pub const MAX_U: f64 = 1.0;

/// Losses and Q of one update.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    pub critic_loss: f64,
    pub actor_loss: f64,
    pub mean_q: f64,
}

pub struct Ddpg {
    pub config: DdpgConfig,
    device: Device,
    obs_size: usize,
    pub actor: Mlp,
    pub critic: Mlp,
    pub actor_target: Mlp,
    pub critic_target: Mlp,
    pub actor_optimizer: Adam,
    pub critic_optimizer: Adam,
    pub obs_normalizer: Normalizer,
    pub goal_normalizer: Normalizer,
    /// When set, an update's critic and actor gradients are computed at the same time
    /// on this pool's two threads (see [`Ddpg::use_threads`]).
    halves: Option<SpinPool>,
}

/// Shares `T` with the pool's other thread, which only reads it. tch's tensors are not
/// `Sync` because some of its methods write through `&Tensor`; the update's two halves
/// read the networks' parameters and the batch's inputs, and write only tensors they
/// create themselves. libtorch tensors may be read from several threads at once (their
/// reference counts are atomic).
struct ReadOnly<T>(T);
// SAFETY: see above; only the gradient halves in `Ddpg::gradients` use it.
unsafe impl<T> Sync for ReadOnly<T> {}

/// One optimiser step to take: an Adam, the parameters it moves (a shallow clone) and
/// their gradient. Owning its tensors makes it `Send`, so that a pool thread can take it.
struct OptimizerStep<'a> {
    optimizer: &'a mut Adam,
    params: Tensor,
    grad: Tensor,
}

impl OptimizerStep<'_> {
    fn run(mut self) {
        self.optimizer.step(&mut self.params, &self.grad);
    }
}

impl<T> ReadOnly<T> {
    /// (A method, so that closures capture the whole wrapper, not its field.)
    fn get(&self) -> &T {
        &self.0
    }
}

impl Ddpg {
    pub fn new(
        config: &DdpgConfig,
        norm: &NormalizerConfig,
        obs_size: usize,
        rng: &mut Rng,
        device: Device,
    ) -> Self {
        mamic_nn::mlp::keep_freed_memory_for_reuse();
        let input = obs_size + GOAL_SIZE;
        let hidden = vec![config.hidden_units; config.hidden_layers];
        let sizes = |first: usize, last: usize| [vec![first], hidden.clone(), vec![last]].concat();
        let bf16 = config.matmul_precision == MatmulPrecision::Bf16;
        let mlp = |rng: &mut Rng, first: usize, last: usize| {
            Mlp::new(&sizes(first, last), rng, device).with_bf16_matmuls(bf16)
        };
        let actor = mlp(rng, input, ACTION_SIZE);
        let critic = mlp(rng, input + ACTION_SIZE, 1);
        let mut actor_target = mlp(rng, input, ACTION_SIZE);
        let mut critic_target = mlp(rng, input + ACTION_SIZE, 1);
        actor_target.copy_from(&actor);
        critic_target.copy_from(&critic);
        let mut agent = Ddpg {
            actor_optimizer: Adam::new(actor.params(), config.actor_lr),
            critic_optimizer: Adam::new(critic.params(), config.critic_lr),
            config: config.clone(),
            device,
            obs_size,
            actor,
            critic,
            actor_target,
            critic_target,
            obs_normalizer: Normalizer::new(obs_size, norm.eps, norm.clip, norm.clip_obs),
            goal_normalizer: Normalizer::new(GOAL_SIZE, norm.eps, norm.clip, norm.clip_obs),
            halves: None,
        };
        agent.choose_cpu_matmul(tch::get_num_threads().max(1) as usize);
        agent
    }

    /// Picks the library of the float32 products (`ddpg.cpu_matmul`, see `cpu_gemm`) for
    /// products that get `threads_per_product` threads.
    fn choose_cpu_matmul(&mut self, threads_per_product: usize) {
        let on = mamic_nn::cpu_gemm::use_gemm_crate(
            self.config.cpu_matmul,
            self.device,
            threads_per_product,
        );
        for net in [
            &mut self.actor,
            &mut self.critic,
            &mut self.actor_target,
            &mut self.critic_target,
        ] {
            net.use_gemm_crate(on);
        }
    }

    /// Whether the float32 products run on the `gemm` crate (else libtorch).
    pub fn uses_gemm_crate(&self) -> bool {
        self.actor.uses_gemm_crate()
    }

    /// Uses `threads` CPU threads for updates, and sets libtorch's thread count (which
    /// is process-wide). With 2 or more on the CPU, the critic's and the actor's
    /// gradients are computed at the same time, each with half the threads for
    /// libtorch's own parallelism: the layers here (256 x 256, batch 256) are too small
    /// for one matrix product to keep two cores busy, two independent ones do (2 cores,
    /// `examples/update_profile 2`: 3.5 ms against 4.1 ms per update). Two threads give
    /// the results of one (each half runs on one libtorch thread).
    pub fn use_threads(&mut self, threads: usize) {
        let threads = threads.max(1);
        let split = threads >= 2 && self.device == Device::Cpu;
        self.halves = if split { SpinPool::new(2) } else { None };
        let per_half = if self.halves.is_some() {
            threads / 2
        } else {
            threads
        };
        tch::set_num_threads(per_half as i32);
        self.choose_cpu_matmul(per_half);
    }

    /// Saves the agent's part of a checkpoint under `prefix`: the actor, the critic and
    /// the normalisers (`{prefix}.actor.0.weight`, `{prefix}.obs_normalizer.mean`, ...),
    /// and with `training_state` also the target networks and both Adams' moments.
    pub fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str, training_state: bool) {
        let name = |part: &str| format!("{prefix}.{part}");
        for (part, net) in self.networks(training_state) {
            net.save_into(checkpoint, &name(part));
        }
        self.obs_normalizer
            .save_into(checkpoint, &name("obs_normalizer"));
        self.goal_normalizer
            .save_into(checkpoint, &name("goal_normalizer"));
        if training_state {
            self.actor_optimizer
                .save_into(checkpoint, &name("actor_adam"));
            self.critic_optimizer
                .save_into(checkpoint, &name("critic_adam"));
        }
    }

    /// Loads what `save_into` saved; the networks' and normalisers' sizes must match.
    pub fn load_from(
        &mut self,
        checkpoint: &Checkpoint,
        prefix: &str,
        path: &Path,
        training_state: bool,
    ) -> std::result::Result<(), CheckpointError> {
        let name = |part: &str| format!("{prefix}.{part}");
        for (part, net) in self.networks_mut(training_state) {
            net.load_from(checkpoint, &name(part), path)?;
        }
        let (obs, goals) = (name("obs_normalizer"), name("goal_normalizer"));
        let (obs_norm, goal_norm) = (&self.obs_normalizer, &self.goal_normalizer);
        let obs_norm =
            Normalizer::load_from(checkpoint, &obs, obs_norm, "the config's scene", path)?;
        let goal_norm = Normalizer::load_from(checkpoint, &goals, goal_norm, "a goal", path)?;
        (self.obs_normalizer, self.goal_normalizer) = (obs_norm, goal_norm);
        if training_state {
            self.actor_optimizer
                .load_from(checkpoint, &name("actor_adam"), path)?;
            self.critic_optimizer
                .load_from(checkpoint, &name("critic_adam"), path)?;
        }
        Ok(())
    }

    /// The networks by checkpoint name: the policy's two, and the targets with them.
    fn networks(&self, with_targets: bool) -> Vec<(&'static str, &Mlp)> {
        let mut nets = vec![("actor", &self.actor), ("critic", &self.critic)];
        if with_targets {
            nets.extend([
                ("actor_target", &self.actor_target),
                ("critic_target", &self.critic_target),
            ]);
        }
        nets
    }

    fn networks_mut(&mut self, with_targets: bool) -> Vec<(&'static str, &mut Mlp)> {
        let mut nets = vec![("actor", &mut self.actor), ("critic", &mut self.critic)];
        if with_targets {
            nets.extend([
                ("actor_target", &mut self.actor_target),
                ("critic_target", &mut self.critic_target),
            ]);
        }
        nets
    }

    pub fn obs_size(&self) -> usize {
        self.obs_size
    }
    pub fn device(&self) -> Device {
        self.device
    }

    /// Rows of [norm(o), norm(g)] (+ actions / max_u if given) as a [rows, width] tensor.
    fn inputs(&self, obs: &[f64], goals: &[f64], actions: Option<&[f32]>) -> Tensor {
        let rows = goals.len() / GOAL_SIZE;
        let width = self.obs_size + GOAL_SIZE + if actions.is_some() { ACTION_SIZE } else { 0 };
        let mut data = vec![0f32; rows * width];
        for (i, row) in data.chunks_exact_mut(width).enumerate() {
            let (o, rest) = row.split_at_mut(self.obs_size);
            self.obs_normalizer
                .normalize_into(&obs[i * self.obs_size..(i + 1) * self.obs_size], o);
            let (g, a) = rest.split_at_mut(GOAL_SIZE);
            self.goal_normalizer
                .normalize_into(&goals[i * GOAL_SIZE..(i + 1) * GOAL_SIZE], g);
            if let Some(actions) = actions {
                for (dst, &src) in a
                    .iter_mut()
                    .zip(&actions[i * ACTION_SIZE..(i + 1) * ACTION_SIZE])
                {
                    *dst = (src as f64 / MAX_U) as f32;
                }
            }
        }
        Tensor::from_slice(&data)
            .view([rows as i64, width as i64])
            .to_device(self.device)
    }

    fn policy(actor: &Mlp, x: &Tensor) -> Tensor {
        actor.forward(x).tanh() * MAX_U
    }

    /// Deterministic actions for rows of observations and goals (rows x 4).
    pub fn act(&self, obs: &[f64], goals: &[f64]) -> Vec<f32> {
        let _ftz = mamic_nn::mlp::FlushDenormals::new();
        tch::no_grad(|| {
            let x = self.inputs(obs, goals, None);
            mamic_nn::mlp::tensor_to_vec(&Self::policy(&self.actor, &x))
        })
    }

    /// Q(o, g, u) of the main critic, one per row.
    pub fn q_values(&self, obs: &[f64], goals: &[f64], actions: &[f32]) -> Vec<f32> {
        tch::no_grad(|| {
            mamic_nn::mlp::tensor_to_vec(&self.critic.forward(&self.inputs(
                obs,
                goals,
                Some(actions),
            )))
        })
    }

    /// Adds a batch's observations and goals to the normalisers' statistics.
    pub fn update_normalizers(&mut self, batch: &TransitionBatch) {
        self.obs_normalizer.update(&batch.obs);
        self.goal_normalizer.update(&batch.goals);
    }

    /// The lower clip of critic targets: -1/(1-gamma) (or -inf without clipping).
    pub fn return_floor(&self) -> f64 {
        if self.config.clip_return {
            -1.0 / (1.0 - self.config.gamma)
        } else {
            f64::NEG_INFINITY
        }
    }

    /// Critic targets y = clip(r + gamma Q'(o', g, pi'(o', g)), floor, 0).
    fn critic_targets(&self, next_inputs: &Tensor, rewards: &Tensor) -> Tensor {
        tch::no_grad(|| {
            let next_actions = Self::policy(&self.actor_target, next_inputs) / MAX_U;
            let next_q = self
                .critic_target
                .forward(&Tensor::cat(&[next_inputs, &next_actions], 1));
            let y = rewards + next_q * self.config.gamma;
            if self.config.clip_return {
                y.clamp(self.return_floor(), 0.0)
            } else {
                y
            }
        })
    }

    /// The critic targets of a batch (what `update` regresses Q towards).
    pub fn targets(&self, batch: &TransitionBatch) -> Vec<f32> {
        let rows = batch.len() as i64;
        let next_inputs = self.inputs(&batch.next_obs, &batch.goals, None);
        let rewards = Tensor::from_slice(&batch.rewards)
            .to_kind(Kind::Float)
            .view([rows, 1])
            .to_device(self.device);
        mamic_nn::mlp::tensor_to_vec(&self.critic_targets(&next_inputs, &rewards))
    }

    /// One critic and one actor step on a batch, both from the same (pre-update)
    /// networks. Gradients by hand (see `nets`): critic loss mean((y - Q)^2); actor loss
    /// -mean(Q(o, g, pi)) + action_l2 mean((pi / max_u)^2), through the critic's input.
    pub fn update(&mut self, batch: &TransitionBatch) -> UpdateStats {
        let _ftz = mamic_nn::mlp::FlushDenormals::new();
        tch::no_grad(|| {
            let (critic_grad, actor_grad, stats) = self.gradients(batch);
            let critic_step = OptimizerStep {
                optimizer: &mut self.critic_optimizer,
                params: self.critic.params().shallow_clone(),
                grad: critic_grad,
            };
            let actor_step = OptimizerStep {
                optimizer: &mut self.actor_optimizer,
                params: self.actor.params().shallow_clone(),
                grad: actor_grad,
            };
            match &self.halves {
                None => {
                    critic_step.run();
                    actor_step.run();
                }
                // The two steps touch disjoint memory: one on each thread (an Adam step
                // is a pass over 2 MB, 0.1-0.2 ms, too long to leave the other core idle).
                Some(pool) => {
                    let steps = [Mutex::new(Some(critic_step)), Mutex::new(Some(actor_step))];
                    pool.run(2, &|i| {
                        let step = steps[i].lock().unwrap().take();
                        let _ftz = mamic_nn::mlp::FlushDenormals::new();
                        step.expect("each step runs once").run();
                    });
                }
            }
            stats
        })
    }

    /// The critic's and the actor's loss gradients on a batch (flat, like their
    /// parameters), and the losses. The two are independent (both read the pre-update
    /// networks); with [`Ddpg::use_threads`] they are computed at the same time.
    fn gradients(&self, batch: &TransitionBatch) -> (Tensor, Tensor, UpdateStats) {
        let rows = batch.len() as i64;
        let inputs = self.inputs(&batch.obs, &batch.goals, None);
        let next_inputs = self.inputs(&batch.next_obs, &batch.goals, None);
        let actions = Tensor::from_slice(&batch.actions)
            .view([rows, ACTION_SIZE as i64])
            .to_device(self.device);
        let rewards = Tensor::from_slice(&batch.rewards)
            .to_kind(Kind::Float)
            .view([rows, 1])
            .to_device(self.device);
        let ((critic_grad, critic_loss, mean_q), (actor_grad, actor_loss)) = match &self.halves {
            None => (
                self.critic_gradient(&inputs, &next_inputs, &actions, &rewards),
                self.actor_gradient(&inputs),
            ),
            Some(pool) => {
                let critic_half = Mutex::new(None);
                let actor_half = Mutex::new(None);
                let shared = ReadOnly((self, &inputs, &next_inputs, &actions, &rewards));
                pool.run(2, &|half| {
                    let &(agent, inputs, next_inputs, actions, rewards) = shared.get();
                    // Per-thread state: each half may run on the pool's other thread.
                    let _ftz = mamic_nn::mlp::FlushDenormals::new();
                    tch::no_grad(|| {
                        if half == 0 {
                            let grad = agent.critic_gradient(inputs, next_inputs, actions, rewards);
                            *critic_half.lock().unwrap() = Some(grad);
                        } else {
                            *actor_half.lock().unwrap() = Some(agent.actor_gradient(inputs));
                        }
                    })
                });
                let ran = "the pool ran both halves";
                (
                    critic_half.into_inner().unwrap().expect(ran),
                    actor_half.into_inner().unwrap().expect(ran),
                )
            }
        };
        let stats = UpdateStats {
            critic_loss: f64::try_from(&critic_loss).unwrap_or(f64::NAN),
            actor_loss: f64::try_from(&actor_loss).unwrap_or(f64::NAN),
            mean_q: f64::try_from(&mean_q).unwrap_or(f64::NAN),
        };
        (critic_grad, actor_grad, stats)
    }

    /// The critic's loss gradient, its loss mean((y - Q)^2) and mean Q.
    fn critic_gradient(
        &self,
        inputs: &Tensor,
        next_inputs: &Tensor,
        actions: &Tensor,
        rewards: &Tensor,
    ) -> (Tensor, Tensor, Tensor) {
        let rows = inputs.size()[0];
        let targets = self.critic_targets(next_inputs, rewards);
        let (q, critic_tape) = self
            .critic
            .forward_taped(&Tensor::cat(&[inputs, &(actions / MAX_U)], 1));
        let error = &q - &targets;
        let critic_loss = error.square().mean(Kind::Float);
        let mut critic_grad = self.critic.zero_grad();
        self.critic.backward(
            &critic_tape,
            &(&error * (2.0 / rows as f64)),
            Some(&mut critic_grad),
            false,
        );
        (critic_grad, critic_loss, q.mean(Kind::Float))
    }

    /// The actor's loss gradient and its loss -mean(Q(o, g, pi)) + action_l2 mean((pi /
    /// max_u)^2), through the critic's input.
    fn actor_gradient(&self, inputs: &Tensor) -> (Tensor, Tensor) {
        let rows = inputs.size()[0];
        let (pre_tanh, actor_tape) = self.actor.forward_taped(inputs);
        let u = pre_tanh.tanh(); // pi / max_u
        let (q_pi, q_pi_tape) = self.critic.forward_taped(&Tensor::cat(&[inputs, &u], 1));
        let actor_loss =
            -q_pi.mean(Kind::Float) + u.square().mean(Kind::Float) * self.config.action_l2;
        let d_q_pi = Tensor::full([rows, 1], -1.0 / rows as f64, (Kind::Float, self.device));
        let d_critic_input = self
            .critic
            .backward(&q_pi_tape, &d_q_pi, None, true)
            .expect("input gradient asked for");
        let input_width = d_critic_input.size()[1] - ACTION_SIZE as i64;
        let d_u = d_critic_input.narrow(1, input_width, ACTION_SIZE as i64)
            + &u * (2.0 * self.config.action_l2 / (rows * ACTION_SIZE as i64) as f64);
        let mut actor_grad = self.actor.zero_grad();
        self.actor.backward(
            &actor_tape,
            &Tensor::tanh_backward(&d_u, &u),
            Some(&mut actor_grad),
            false,
        );
        (actor_grad, actor_loss)
    }

    /// Moves both target networks towards the main ones.
    pub fn update_targets(&mut self) {
        self.actor_target
            .polyak_towards(&self.actor, self.config.polyak);
        self.critic_target
            .polyak_towards(&self.critic, self.config.polyak);
    }
}

/// Exploration of the baselines: Gaussian noise (std noise_eps * max_u), clipped, then
/// with probability random_eps a uniformly random action instead.
pub fn explore(action: &mut [f32], noise_eps: f64, random_eps: f64, rng: &mut Rng) {
    for a in action.iter_mut() {
        *a = (*a as f64 + noise_eps * MAX_U * rng.normal()).clamp(-MAX_U, MAX_U) as f32;
    }
    // One coin and a full random action always drawn, so the stream does not depend on
    // the coin (as numpy's vectorised draws in the baselines).
    let random: Vec<f64> = (0..action.len())
        .map(|_| rng.uniform(-MAX_U, MAX_U))
        .collect();
    if rng.unit() < random_eps {
        for (a, r) in action.iter_mut().zip(random) {
            *a = r as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{CpuMatmul, TrainConfig};
    use crate::replay::{GoalSource, TransitionIndex};
    use mamic_nn::reference::{assert_close, autograd_mlp};

    const OBS_SIZE: usize = 10;

    /// A small agent whose target networks differ from the main ones (as after a few
    /// updates), and a random batch it has normalised.
    fn agent_and_batch(config: &TrainConfig) -> (Ddpg, TransitionBatch) {
        let mut rng = Rng::new(5);
        let mut agent = Ddpg::new(
            &config.ddpg,
            &config.normalizer,
            OBS_SIZE,
            &mut rng,
            Device::Cpu,
        );
        agent.actor_target.polyak_towards(
            &Ddpg::new(
                &config.ddpg,
                &config.normalizer,
                OBS_SIZE,
                &mut rng,
                Device::Cpu,
            )
            .actor,
            0.5,
        );
        let rows = 64;
        let mut v = |n: usize, scale: f64| {
            (0..n)
                .map(|_| rng.uniform(-scale, scale))
                .collect::<Vec<f64>>()
        };
        let batch = TransitionBatch {
            obs: v(rows * OBS_SIZE, 2.0),
            next_obs: v(rows * OBS_SIZE, 2.0),
            goals: v(rows * GOAL_SIZE, 1.0),
            actions: v(rows * ACTION_SIZE, 1.0)
                .into_iter()
                .map(|x| x as f32)
                .collect(),
            rewards: v(rows, 1.0)
                .into_iter()
                .map(|x| if x > 0.0 { -1.0 } else { 0.0 })
                .collect(),
            indices: vec![TransitionIndex { episode: 0, t: 0 }; rows],
            sources: vec![GoalSource::Behaviour; rows],
        };
        agent.update_normalizers(&batch);
        (agent, batch)
    }

    fn small_config() -> TrainConfig {
        let mut config = TrainConfig::default();
        config.ddpg.hidden_units = 32;
        config
    }

    /// The libraries the float32 products can run on here.
    fn cpu_matmuls() -> Vec<CpuMatmul> {
        let mut libraries = vec![CpuMatmul::Libtorch];
        if mamic_nn::cpu_gemm::gemm_crate_runs_here() {
            libraries.push(CpuMatmul::Gemm);
        }
        libraries
    }

    #[test]
    fn hand_written_gradients_equal_autograd() {
        for library in cpu_matmuls() {
            gradients_equal_autograd(library);
        }
    }

    fn gradients_equal_autograd(library: CpuMatmul) {
        let mut config = small_config();
        config.ddpg.cpu_matmul = library;
        let (agent, batch) = agent_and_batch(&config);
        assert_eq!(agent.uses_gemm_crate(), library == CpuMatmul::Gemm);
        let rows = batch.len();
        let (critic_grad, actor_grad, stats) = agent.gradients(&batch);

        let inputs = agent.inputs(&batch.obs, &batch.goals, None);
        let next_inputs = agent.inputs(&batch.next_obs, &batch.goals, None);
        let actions = Tensor::from_slice(&batch.actions).view([rows as i64, ACTION_SIZE as i64]);
        let rewards = Tensor::from_slice(&batch.rewards)
            .to_kind(Kind::Float)
            .view([rows as i64, 1]);
        let targets = agent.critic_targets(&next_inputs, &rewards);
        let critic_params = agent
            .critic
            .params()
            .detach()
            .copy()
            .set_requires_grad(true);
        let q = autograd_mlp(
            &critic_params,
            agent.critic.layer_sizes(),
            &Tensor::cat(&[&inputs, &actions], 1),
        );
        let critic_loss = (&targets - &q).square().mean(Kind::Float);
        critic_loss.backward();
        assert_close(&critic_grad, &critic_params.grad(), 1e-4, "critic gradient");
        assert!((stats.critic_loss - f64::try_from(&critic_loss).unwrap()).abs() < 1e-5);

        let actor_params = agent.actor.params().detach().copy().set_requires_grad(true);
        let frozen_critic = agent.critic.params().detach();
        let pi = autograd_mlp(&actor_params, agent.actor.layer_sizes(), &inputs).tanh();
        let q_pi = autograd_mlp(
            &frozen_critic,
            agent.critic.layer_sizes(),
            &Tensor::cat(&[&inputs, &pi], 1),
        );
        let actor_loss =
            -q_pi.mean(Kind::Float) + pi.square().mean(Kind::Float) * config.ddpg.action_l2;
        actor_loss.backward();
        assert_close(&actor_grad, &actor_params.grad(), 1e-4, "actor gradient");
        assert!((stats.actor_loss - f64::try_from(&actor_loss).unwrap()).abs() < 1e-5);
    }

    /// The two halves on the pool's two threads compute exactly what they compute one
    /// after the other (the layers here are too small for libtorch to split them, so
    /// the thread count of other tests running beside this one cannot matter).
    #[test]
    fn gradient_halves_on_two_threads_equal_them_one_after_the_other() {
        for library in cpu_matmuls() {
            halves_on_two_threads_equal_them_one_after_the_other(library);
        }
    }

    fn halves_on_two_threads_equal_them_one_after_the_other(library: CpuMatmul) {
        let mut config = small_config();
        config.ddpg.cpu_matmul = library;
        let (mut agent, batch) = agent_and_batch(&config);
        let (critic, actor, stats) = agent.gradients(&batch);
        agent.halves = SpinPool::new(2);
        for _ in 0..3 {
            let (critic_2, actor_2, stats_2) = agent.gradients(&batch);
            assert!(critic_2.equal(&critic), "critic gradient differs");
            assert!(actor_2.equal(&actor), "actor gradient differs");
            assert_eq!(stats_2, stats);
        }
    }

    /// Whole updates, the optimiser steps included (on a thread each with two threads),
    /// move the networks exactly as on one thread.
    #[test]
    fn updates_on_two_threads_equal_updates_on_one() {
        for library in cpu_matmuls() {
            let mut config = small_config();
            config.ddpg.cpu_matmul = library;
            let (mut one, batch) = agent_and_batch(&config);
            let (mut two, _) = agent_and_batch(&config);
            two.halves = SpinPool::new(2);
            for _ in 0..3 {
                assert_eq!(two.update(&batch), one.update(&batch));
            }
            assert!(
                two.critic.params().equal(one.critic.params()),
                "critic differs"
            );
            assert!(
                two.actor.params().equal(one.actor.params()),
                "actor differs"
            );
        }
    }

    #[test]
    fn bf16_matmuls_give_nearly_the_float32_gradients() {
        let config = small_config();
        let mut bf16 = small_config();
        bf16.ddpg.matmul_precision = MatmulPrecision::Bf16;
        let (agent, batch) = agent_and_batch(&config);
        let (agent_bf16, _) = agent_and_batch(&bf16);
        let (critic, actor, _) = agent.gradients(&batch);
        let (critic_bf16, actor_bf16, _) = agent_bf16.gradients(&batch);
        // bfloat16 keeps 8 bits of mantissa: a few per cent on sums of 32-256 terms.
        assert_close(&critic_bf16, &critic, 0.05, "critic gradient in bf16");
        assert_close(&actor_bf16, &actor, 0.05, "actor gradient in bf16");
    }
}
