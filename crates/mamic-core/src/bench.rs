//! Learner throughput: updates/s and the floating-point rate they reach, next to the rate
//! of the very same matrix multiplies done alone (the limit for this machine and thread
//! count), and end-to-end env steps/s of training at a given update ratio.
use crate::batch::TransitionBatch;
use crate::config::TrainConfig;
use crate::ddpg::Ddpg;
use crate::replay::{GoalSource, TransitionIndex, GOAL_SIZE};
use crate::trainer::Trainer;
use mamic_sim::env::ACTION_SIZE;
use mamic_sim::vec_env::VecEnv;
use mamic_sim::GoalEnv;
use mamic_util::rng::Rng;
use std::time::Instant;
use tch::{Device, Kind, Tensor};

/// One GEMM of an update: [m, k] x [k, n].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Gemm {
    pub m: i64,
    pub k: i64,
    pub n: i64,
}

impl Gemm {
    pub fn flops(&self) -> f64 {
        2.0 * (self.m * self.k * self.n) as f64
    }
}

/// The matrix multiplies of one DDPG update (batch B), in the order the update runs them:
/// forward y = x W^T is [B, in] x [in, out]; the input gradient [B, out] x [out, in]; the
/// weight gradient [out, B] x [B, in]. Inputs that need no gradient get no input GEMM.
pub fn update_gemms(actor: &[(i64, i64)], critic: &[(i64, i64)], batch: i64) -> Vec<Gemm> {
    let fwd = |layers: &[(i64, i64)]| {
        layers
            .iter()
            .map(|&(i, o)| Gemm {
                m: batch,
                k: i,
                n: o,
            })
            .collect::<Vec<_>>()
    };
    let input_grads = |layers: &[(i64, i64)], first: bool| {
        layers
            .iter()
            .enumerate()
            .filter(|(l, _)| first || *l > 0)
            .map(|(_, &(i, o))| Gemm {
                m: batch,
                k: o,
                n: i,
            })
            .collect::<Vec<_>>()
    };
    let weight_grads = |layers: &[(i64, i64)]| {
        layers
            .iter()
            .map(|&(i, o)| Gemm {
                m: o,
                k: batch,
                n: i,
            })
            .collect::<Vec<_>>()
    };
    [
        fwd(actor),  // target actor on o'
        fwd(critic), // target critic
        fwd(critic), // critic on (o, g, u)
        input_grads(critic, false),
        weight_grads(critic),
        fwd(actor),                // actor on (o, g)
        fwd(critic),               // frozen critic on (o, g, pi)
        input_grads(critic, true), // down to the action input
        input_grads(actor, false),
        weight_grads(actor),
    ]
    .concat()
}

#[derive(Clone, Debug)]
pub struct UpdateFigures {
    pub precision: Kind,
    /// The library of the update's products: "libtorch" or "gemm crate".
    pub update_library: &'static str,
    /// The library of the better plain-matmul rate.
    pub limit_library: &'static str,
    pub batch: usize,
    pub threads: i32,
    pub updates_per_second: f64,
    pub update_gflops: f64,
    pub matmul_gflops: f64,
    pub flops_per_update: f64,
}

/// A synthetic batch of the right shapes (the update's cost does not depend on values).
fn random_batch(obs_size: usize, batch: usize, rng: &mut Rng) -> TransitionBatch {
    let mut v = |n: usize| (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect::<Vec<f64>>();
    TransitionBatch {
        obs: v(batch * obs_size),
        next_obs: v(batch * obs_size),
        goals: v(batch * GOAL_SIZE),
        actions: v(batch * ACTION_SIZE)
            .into_iter()
            .map(|x| x as f32)
            .collect(),
        rewards: v(batch)
            .into_iter()
            .map(|x| if x > 0.0 { -1.0 } else { 0.0 })
            .collect(),
        indices: vec![TransitionIndex { episode: 0, t: 0 }; batch],
        sources: vec![GoalSource::Behaviour; batch],
    }
}

/// Times DDPG updates on a fixed batch, then the same GEMMs alone, each for about `seconds`.
pub fn measure_updates(config: &TrainConfig, obs_size: usize, seconds: f64) -> UpdateFigures {
    let threads = config.run.torch_threads.max(1);
    let mut rng = Rng::new(7);
    let mut agent = Ddpg::new(
        &config.ddpg,
        &config.normalizer,
        obs_size,
        &mut rng,
        Device::Cpu,
    );
    agent.use_threads(threads);
    let batch = random_batch(obs_size, config.ddpg.batch_size, &mut rng);
    agent.update_normalizers(&batch);
    for _ in 0..5 {
        agent.update(&batch);
    }
    let start = Instant::now();
    let mut updates = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        agent.update(&batch);
        updates += 1;
    }
    let updates_per_second = updates as f64 / start.elapsed().as_secs_f64();
    let gemms = update_gemms(
        agent.actor.layer_sizes(),
        agent.critic.layer_sizes(),
        config.ddpg.batch_size as i64,
    );
    let flops_per_update: f64 = gemms.iter().map(Gemm::flops).sum();
    let kind = matmul_kind(config);
    // The limit is the better library's: the gemm crate only computes float32.
    let mut limit = (
        matmul_limit(&gemms, seconds, kind, threads, false),
        LIBTORCH,
    );
    if kind == Kind::Float && mamic_nn::cpu_gemm::gemm_crate_runs_here() {
        let by_crate = matmul_limit(&gemms, seconds, kind, threads, true);
        if by_crate > limit.0 {
            limit = (by_crate, GEMM_CRATE);
        }
    }
    UpdateFigures {
        precision: kind,
        update_library: if agent.uses_gemm_crate() {
            GEMM_CRATE
        } else {
            LIBTORCH
        },
        limit_library: limit.1,
        batch: config.ddpg.batch_size,
        threads: threads as i32,
        updates_per_second,
        update_gflops: updates_per_second * flops_per_update / 1e9,
        matmul_gflops: limit.0 / 1e9,
        flops_per_update,
    }
}

const LIBTORCH: &str = "libtorch";
const GEMM_CRATE: &str = "gemm crate";

/// The element kind of the update's matrix multiplies.
pub fn matmul_kind(config: &TrainConfig) -> Kind {
    match config.ddpg.matmul_precision {
        crate::config::MatmulPrecision::F32 => Kind::Float,
        crate::config::MatmulPrecision::Bf16 => Kind::BFloat16,
    }
}

/// The best FLOP/s `threads` threads get out of the given GEMMs: back to back on all
/// threads, or (with 2 or more) as two streams at once on half the threads each, as the
/// update runs its critic and actor halves; by libtorch, or (float32) by the gemm crate,
/// one thread per product. Leaves libtorch's thread count as it found it.
pub fn matmul_limit(
    gemms: &[Gemm],
    seconds: f64,
    kind: Kind,
    threads: usize,
    by_gemm_crate: bool,
) -> f64 {
    let previous = tch::get_num_threads();
    tch::set_num_threads(threads as i32);
    let rate = || matmul_rate(gemms, seconds, kind, by_gemm_crate);
    let mut best = rate();
    if threads >= 2 {
        tch::set_num_threads((threads / 2) as i32);
        let two_streams: f64 = std::thread::scope(|s| {
            let other = s.spawn(rate);
            rate() + other.join().expect("matmul stream")
        });
        best = best.max(two_streams);
    }
    tch::set_num_threads(previous);
    best
}

/// FLOP/s of running the given GEMMs back to back with plain `matmul` (or the gemm
/// crate's product) on prepared inputs of the given kind.
pub fn matmul_rate(gemms: &[Gemm], seconds: f64, kind: Kind, by_gemm_crate: bool) -> f64 {
    let operands: Vec<(Tensor, Tensor)> = gemms
        .iter()
        .map(|g| {
            (
                Tensor::randn([g.m, g.k], (kind, Device::Cpu)),
                Tensor::randn([g.k, g.n], (kind, Device::Cpu)),
            )
        })
        .collect();
    let flops_per_round: f64 = gemms.iter().map(Gemm::flops).sum();
    let round = || {
        for (a, b) in &operands {
            let _ = if by_gemm_crate {
                mamic_nn::cpu_gemm::matmul(a, b)
            } else {
                a.matmul(b)
            };
        }
    };
    tch::no_grad(|| {
        round();
        let start = Instant::now();
        let mut rounds = 0u64;
        while start.elapsed().as_secs_f64() < seconds {
            round();
            rounds += 1;
        }
        rounds as f64 * flops_per_round / start.elapsed().as_secs_f64()
    })
}

#[derive(Clone, Debug)]
pub struct TrainingFigures {
    pub workers: usize,
    pub env_steps: u64,
    pub updates: u64,
    pub seconds: f64,
}

impl TrainingFigures {
    pub fn env_steps_per_second(&self) -> f64 {
        self.env_steps as f64 / self.seconds
    }
    pub fn updates_per_second(&self) -> f64 {
        self.updates as f64 / self.seconds
    }
}

/// Trains `cycles` cycles and times them: everything the training loop does (rollouts
/// with exploration, storing, normaliser updates, HER sampling, updates). An epoch ends
/// with test episodes (at least one per worker, as a config must ask for), which are
/// not timed: the figures stop at the last cycle's end.
pub fn measure_training<E: GoalEnv>(
    mut config: TrainConfig,
    envs: VecEnv<E>,
    cycles: usize,
) -> crate::Result<TrainingFigures> {
    config.schedule.cycles_per_epoch = cycles;
    config.schedule.test_episodes_per_worker = 1;
    config.schedule.epochs = 1;
    let workers = envs.len();
    let mut trainer = Trainer::new(config, envs)?;
    let mut last_cycle = None;
    let row = trainer.train_epoch(&mut |report| last_cycle = Some(report))?;
    let last = last_cycle.expect("an epoch of at least one cycle reports it");
    Ok(TrainingFigures {
        workers,
        env_steps: last.env_steps,
        updates: row.updates,
        seconds: last.seconds_in_epoch,
    })
}
