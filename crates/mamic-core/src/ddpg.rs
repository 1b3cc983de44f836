//! DDPG as in baselines' HER (`FETCH_SPEC.md` §2.2): actor and critic on normalised
//! (observation, goal), critic also on the action; critic targets from the target
//! networks, clipped to [-1/(1-gamma), 0]; actor loss -Q + action_l2 * mean(pi^2); both
//! gradients from the same (pre-update) networks; targets move by Polyak once per cycle.
use crate::adam::Adam;
use crate::config::{DdpgConfig, MatmulPrecision, NormalizerConfig};
use crate::nets::Mlp;
use crate::normalizer::Normalizer;
use crate::replay::{TransitionBatch, GOAL_SIZE};
use mamic_sim::rng::Rng;
use tch::{Device, Kind, Tensor};

pub const ACTION_SIZE: usize = 4;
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
}

impl Ddpg {
    pub fn new(config: &DdpgConfig, norm: &NormalizerConfig, obs_size: usize, rng: &mut Rng, device: Device) -> Self {
        let input = obs_size + GOAL_SIZE;
        let hidden = vec![config.hidden_units; config.hidden_layers];
        let sizes = |first: usize, last: usize| [vec![first], hidden.clone(), vec![last]].concat();
        let bf16 = config.matmul_precision == MatmulPrecision::Bf16;
        let mlp = |rng: &mut Rng, first: usize, last: usize| Mlp::new(&sizes(first, last), rng, device).with_bf16_matmuls(bf16);
        let actor = mlp(rng, input, ACTION_SIZE);
        let critic = mlp(rng, input + ACTION_SIZE, 1);
        let mut actor_target = mlp(rng, input, ACTION_SIZE);
        let mut critic_target = mlp(rng, input + ACTION_SIZE, 1);
        actor_target.set_trainable(false);
        critic_target.set_trainable(false);
        actor_target.copy_from(&actor);
        critic_target.copy_from(&critic);
        Ddpg {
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
        }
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
            self.obs_normalizer.normalize_into(&obs[i * self.obs_size..(i + 1) * self.obs_size], o);
            let (g, a) = rest.split_at_mut(GOAL_SIZE);
            self.goal_normalizer.normalize_into(&goals[i * GOAL_SIZE..(i + 1) * GOAL_SIZE], g);
            if let Some(actions) = actions {
                for (dst, &src) in a.iter_mut().zip(&actions[i * ACTION_SIZE..(i + 1) * ACTION_SIZE]) {
                    *dst = (src as f64 / MAX_U) as f32;
                }
            }
        }
        Tensor::from_slice(&data).view([rows as i64, width as i64]).to_device(self.device)
    }

    fn policy(actor: &Mlp, x: &Tensor) -> Tensor {
        actor.forward(x).tanh() * MAX_U
    }

    /// Deterministic actions for rows of observations and goals (rows x 4).
    pub fn act(&self, obs: &[f64], goals: &[f64]) -> Vec<f32> {
        let _ftz = crate::nets::FlushDenormals::new();
        tch::no_grad(|| {
            let x = self.inputs(obs, goals, None);
            crate::nets::tensor_to_vec(&Self::policy(&self.actor, &x))
        })
    }

    /// Q(o, g, u) of the main critic, one per row.
    pub fn q_values(&self, obs: &[f64], goals: &[f64], actions: &[f32]) -> Vec<f32> {
        tch::no_grad(|| crate::nets::tensor_to_vec(&self.critic.forward(&self.inputs(obs, goals, Some(actions)))))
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
            let next_q = self.critic_target.forward(&Tensor::cat(&[next_inputs, &next_actions], 1));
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
        let rewards = Tensor::from_slice(&batch.rewards).to_kind(Kind::Float).view([rows, 1]).to_device(self.device);
        crate::nets::tensor_to_vec(&self.critic_targets(&next_inputs, &rewards))
    }

    /// One critic and one actor step on a batch.
    pub fn update(&mut self, batch: &TransitionBatch) -> UpdateStats {
        let _ftz = crate::nets::FlushDenormals::new();
        let rows = batch.len() as i64;
        let inputs = self.inputs(&batch.obs, &batch.goals, None);
        let next_inputs = self.inputs(&batch.next_obs, &batch.goals, None);
        let actions = Tensor::from_slice(&batch.actions).view([rows, ACTION_SIZE as i64]).to_device(self.device);
        let rewards = Tensor::from_slice(&batch.rewards).to_kind(Kind::Float).view([rows, 1]).to_device(self.device);

        let targets = self.critic_targets(&next_inputs, &rewards);
        let q = self.critic.forward(&Tensor::cat(&[&inputs, &(actions / MAX_U)], 1));
        let critic_loss = (&targets - &q).square().mean(Kind::Float);
        critic_loss.backward();

        // The actor's gradient flows through the critic, whose parameters are frozen for
        // this pass so that it neither spends time on nor disturbs the critic's gradient.
        self.critic.set_trainable(false);
        let pi = Self::policy(&self.actor, &inputs);
        let q_pi = self.critic.forward(&Tensor::cat(&[&inputs, &(&pi / MAX_U)], 1));
        let actor_loss = -q_pi.mean(Kind::Float) + (&pi / MAX_U).square().mean(Kind::Float) * self.config.action_l2;
        actor_loss.backward();
        self.critic.set_trainable(true);

        let critic_grad = self.critic.take_flat_grad();
        let mut critic_params = self.critic.params().shallow_clone();
        self.critic_optimizer.step(&mut critic_params, &critic_grad);
        let actor_grad = self.actor.take_flat_grad();
        let mut actor_params = self.actor.params().shallow_clone();
        self.actor_optimizer.step(&mut actor_params, &actor_grad);
        UpdateStats {
            critic_loss: f64::try_from(&critic_loss).unwrap_or(f64::NAN),
            actor_loss: f64::try_from(&actor_loss).unwrap_or(f64::NAN),
            mean_q: f64::try_from(&q.mean(Kind::Float)).unwrap_or(f64::NAN),
        }
    }

    /// Moves both target networks towards the main ones.
    pub fn update_targets(&mut self) {
        self.actor_target.polyak_towards(&self.actor, self.config.polyak);
        self.critic_target.polyak_towards(&self.critic, self.config.polyak);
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
    let random: Vec<f64> = (0..action.len()).map(|_| rng.uniform(-MAX_U, MAX_U)).collect();
    if rng.unit() < random_eps {
        for (a, r) in action.iter_mut().zip(random) {
            *a = r as f32;
        }
    }
}
