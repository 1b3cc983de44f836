//! Where the time of one DDPG update goes (figures quoted in docs/benchmarks.md):
//! `cargo run --release -p mamic-core --example update_profile [threads]`.
//! (Profiled with `perf record`, the "one after the other" update shows libgomp's barriers.)
use mamic_core::batch::TransitionBatch;
use mamic_core::ddpg::Ddpg;
use mamic_core::replay::{GoalSource, TransitionIndex};
use mamic_core::TrainConfig;
use mamic_nn::mlp::Mlp;
use mamic_util::rng::Rng;
use std::time::Instant;
use tch::{Device, Kind, Tensor};

const BATCH: i64 = 256;
const OBS: usize = 25;

fn time(label: &str, n: usize, mut f: impl FnMut()) {
    for _ in 0..10 {
        f();
    }
    let start = Instant::now();
    for _ in 0..n {
        f();
    }
    println!(
        "{label:44} {:8.3} ms",
        start.elapsed().as_secs_f64() * 1e3 / n as f64
    );
}

fn main() {
    let threads: i32 = std::env::args()
        .nth(1)
        .map(|s| s.parse().expect("threads: a number"))
        .unwrap_or(1);
    tch::set_num_threads(threads);
    let _ftz = mamic_nn::mlp::FlushDenormals::new();
    // As the learner does (else freed 256 KB activations go back to the kernel, and the
    // timings below include page faults).
    mamic_nn::mlp::keep_freed_memory_for_reuse();
    let mut rng = Rng::new(1);
    let mut critic = Mlp::new(&[OBS + 7, 256, 256, 256, 1], &mut rng, Device::Cpu);
    let mut actor = Mlp::new(&[OBS + 3, 256, 256, 256, 4], &mut rng, Device::Cpu);
    // The product library the learner's `ddpg.cpu_matmul = auto` picks for this thread count.
    let gemm_crate = mamic_nn::cpu_gemm::use_gemm_crate(
        mamic_core::config::CpuMatmul::Auto,
        Device::Cpu,
        threads as usize,
    );
    critic.use_gemm_crate(gemm_crate);
    actor.use_gemm_crate(gemm_crate);
    println!(
        "network passes below on {}",
        if gemm_crate {
            "the gemm crate"
        } else {
            "libtorch"
        }
    );
    let x = Tensor::randn([BATCH, OBS as i64 + 3], (Kind::Float, Device::Cpu));
    let xa = Tensor::randn([BATCH, OBS as i64 + 7], (Kind::Float, Device::Cpu));
    let d_q = Tensor::randn([BATCH, 1], (Kind::Float, Device::Cpu));
    tch::no_grad(|| {
        time("critic forward", 300, || drop(critic.forward(&xa)));
        time("actor forward", 300, || drop(actor.forward(&x)));
        let mut grad = critic.zero_grad();
        time("critic forward + weight gradients", 300, || {
            let (_, tape) = critic.forward_taped(&xa);
            critic.backward(&tape, &d_q, Some(&mut grad), false);
        });
        time("critic forward + input gradient only", 300, || {
            let (_, tape) = critic.forward_taped(&xa);
            critic.backward(&tape, &d_q, None, true);
        });
        let mut adam = mamic_nn::adam::Adam::new(critic.params(), 1e-3);
        let mut params = critic.params().copy();
        let g = params.randn_like() * 0.01;
        time("adam step, critic", 300, || adam.step(&mut params, &g));
        let a = Tensor::randn([256, 256], (Kind::Float, Device::Cpu));
        time("matmul 256^3", 1000, || drop(a.matmul(&a)));
        time("matmul 256^3, first operand transposed", 1000, || {
            drop(a.tr().mm(&a))
        });
        time("column sums 256x256", 1000, || {
            drop(a.sum_dim_intlist(&[0i64][..], false, Kind::Float))
        });
        time("addmm 256^3 with bias", 1000, || {
            drop(a.get(0).addmm(&a, &a.tr()))
        });
        time("relu 256x256", 1000, || drop(a.relu()));
    });
    let config = TrainConfig::default();
    let mut agent = Ddpg::new(&config.ddpg, &config.normalizer, OBS, &mut rng, Device::Cpu);
    let rows = BATCH as usize;
    let mut v = |n: usize| (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect::<Vec<f64>>();
    let batch = TransitionBatch {
        obs: v(rows * OBS),
        next_obs: v(rows * OBS),
        goals: v(rows * 3),
        actions: v(rows * 4).into_iter().map(|x| x as f32).collect(),
        rewards: vec![-1.0; rows],
        indices: vec![TransitionIndex { episode: 0, t: 0 }; rows],
        sources: vec![GoalSource::Behaviour; rows],
    };
    agent.update_normalizers(&batch);
    time("critic targets only", 200, || drop(agent.targets(&batch)));
    time("full update, halves one after the other", 1000, || {
        agent.update(&batch);
    });
    // As training runs it: with 2+ threads, the critic and actor halves at once.
    agent.use_threads(threads as usize);
    time("full update, as training runs it", 1000, || {
        agent.update(&batch);
    });
}
