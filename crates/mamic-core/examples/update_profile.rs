//! Where the time of one DDPG update goes (figures quoted in docs/benchmarks.md):
//! `cargo run --release -p mamic-core --example update_profile [threads]`.
use mamic_core::ddpg::Ddpg;
use mamic_core::nets::Mlp;
use mamic_core::TrainConfig;
use mamic_sim::rng::Rng;
use std::time::Instant;
use tch::{Device, Kind, Tensor};

fn time(label: &str, n: usize, mut f: impl FnMut()) {
    for _ in 0..10 { f(); }
    let s = Instant::now();
    for _ in 0..n { f(); }
    println!("{label:40} {:8.3} ms", s.elapsed().as_secs_f64() * 1e3 / n as f64);
}

fn main() {
    let threads: i32 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(1);
    tch::set_num_threads(threads);
    let config = TrainConfig::default();
    let mut rng = Rng::new(1);
    let critic = Mlp::new(&[32, 256, 256, 256, 1], &mut rng, Device::Cpu);
    let actor = Mlp::new(&[28, 256, 256, 256, 4], &mut rng, Device::Cpu);
    let x = Tensor::randn([256, 28], (Kind::Float, Device::Cpu));
    let xa = Tensor::randn([256, 32], (Kind::Float, Device::Cpu));
    time("critic forward no_grad", 300, || { tch::no_grad(|| { let _ = critic.forward(&xa); }); });
    time("actor forward no_grad", 300, || { tch::no_grad(|| { let _ = actor.forward(&x); }); });
    time("critic fwd+bwd", 300, || { let l = critic.forward(&xa).mean(Kind::Float); l.backward(); });
    time("actor fwd+bwd", 300, || { let l = actor.forward(&x).tanh().square().mean(Kind::Float); l.backward(); });
    let mut adam = mamic_core::adam::Adam::new(critic.params(), 1e-3);
    let mut p = critic.params().shallow_clone();
    let g = p.zeros_like();
    time("adam critic zeros", 300, || { adam.step(&mut p, &g); });
    time("adam critic zeros ftz", 300, || { let _f = mamic_core::nets::FlushDenormals::new(); adam.step(&mut p, &g); });
    let g = p.randn_like() * 0.01;
    time("adam critic randn", 300, || { adam.step(&mut p, &g); });
    let mut agent = Ddpg::new(&config.ddpg, &config.normalizer, 25, &mut rng, Device::Cpu);
    let batch = {
        let mut v = |n: usize| (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect::<Vec<f64>>();
        mamic_core::replay::TransitionBatch { obs: v(256*25), next_obs: v(256*25), goals: v(256*3), actions: v(256*4).into_iter().map(|x| x as f32).collect(), rewards: vec![-1.0; 256], indices: vec![mamic_core::replay::TransitionIndex{episode:0,t:0}; 256], sources: vec![mamic_core::replay::GoalSource::Behaviour; 256] }
    };
    time("full update", 200, || { agent.update(&batch); });
    time("targets only", 200, || { let _ = agent.targets(&batch); });
    let a = Tensor::randn([256, 256], (Kind::Float, Device::Cpu));
    let b = Tensor::randn([256, 256], (Kind::Float, Device::Cpu));
    time("matmul 256^3", 1000, || { let _ = a.matmul(&b); });
    let ab = a.to_kind(Kind::BFloat16); let bb = b.to_kind(Kind::BFloat16);
    time("matmul 256^3 bf16", 1000, || { let _ = ab.matmul(&bb); });
    time("relu 256x256", 1000, || { let _ = a.relu(); });
    leaves_variant();
    let mut m = Tensor::randn([140_000], (Kind::Float, Device::Cpu));
    let g = Tensor::randn([140_000], (Kind::Float, Device::Cpu));
    time("lerp_ 140k", 2000, || { let _ = m.lerp_(&g, 0.1); });
    time("square 140k", 2000, || { let _ = g.square(); });
    time("sqrt 140k", 2000, || { let _ = g.abs().sqrt(); });
    time("abs 140k", 2000, || { let _ = g.abs(); });
    time("mul scalar 140k", 2000, || { let _ = &g * 0.3; });
    let d = g.abs() + 1.0;
    time("addcdiv_ 140k", 2000, || { let _ = m.addcdiv_(&g, &d); });
}

#[allow(dead_code)]
pub fn leaves_variant() {
    let sizes = [32i64, 256, 256, 256, 1];
    let total: i64 = sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
    let flat = Tensor::randn([total], (Kind::Float, Device::Cpu)) * 0.05;
    let mut leaves = Vec::new();
    let mut off = 0;
    for w in sizes.windows(2) {
        let (i, o) = (w[0], w[1]);
        leaves.push(flat.narrow(0, off, i * o).view([o, i]).detach().set_requires_grad(true));
        off += i * o;
        leaves.push(flat.narrow(0, off, o).detach().set_requires_grad(true));
        off += o;
    }
    let xa = Tensor::randn([256, 32], (Kind::Float, Device::Cpu));
    let fwd = |x: &Tensor| {
        let mut h = x.shallow_clone();
        for l in 0..4 {
            h = h.linear(&leaves[2 * l], Some(&leaves[2 * l + 1]));
            if l < 3 { h = h.relu(); }
        }
        h
    };
    time("leaves critic fwd+bwd", 300, || { let l = fwd(&xa).mean(Kind::Float); l.backward(); });
    time("leaves critic fwd+bwd+cat grads", 300, || {
        let l = fwd(&xa).mean(Kind::Float); l.backward();
        let g: Vec<Tensor> = leaves.iter().map(|t| t.grad().view([-1])).collect();
        let _ = Tensor::cat(&g, 0);
        for t in leaves.iter() { let mut g = t.grad(); let _ = g.zero_(); }
    });
    let _ = fwd; 
}
