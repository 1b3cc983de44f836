//! What the GAN learns: with alpha = 0 the achieved-goal distribution, with alpha = 1
//! the desired one, with alpha = 0.5 their equal mixture (the discriminator's "real"
//! term is then the mixture's expectation), on 3-D goals in the box [-1, 1]^3.
//!
//! The two distributions (3-D, like a scene's goals): achieved goals a Gaussian blob
//! N((-0.3, -0.3, -0.3), 0.15^2 I), desired goals uniform in [-0.1, 0.7]^3: their
//! means are 0.6 apart per axis and they touch, as an agent's achieved goals reach
//! towards the task's. (Two well separated distributions defeat alpha = 0.5: a
//! generator that starts on one mode gets no gradient towards the other and stays
//! there, a GAN's mode collapse; the curriculum raises alpha by small steps instead.)
//!
//! Measure: the energy distance (V-statistic, `mamic_goalgan::energy_distance`) between
//! 1 000 generated goals and 1 000 fresh goals of a distribution. Thresholds, derived
//! from samples of the distributions themselves rather than picked:
//! - the noise floor, the distance between two independent 1 000-goal samples of the
//!   target (about 2 E|X - X'| / n, 0.0009-0.0013 here), only says what a perfect
//!   generator would score; the generator's parameters keep moving with step size lr,
//!   so its samples wobble around the target by a few hundredths per axis (measured
//!   over GAN seeds 1-9 after 2 000 iterations: 0.002-0.027, up to about 25 times the
//!   floor), and a multiple of the floor would be a test of that wobble;
//! - instead the bound is the distance between the target and the target moved by
//!   0.15 per axis (a quarter of the 0.6 gap between the two means), capped at a tenth
//!   of the distance between the two distributions (1.35): a generator inside it is
//!   nearer its target than a visibly wrong one. Measured: 0.135 (achieved, the cap),
//!   0.103 (desired), 0.071 (mixture); over GAN seeds 1-9 the generator stays below
//!   0.027, 0.026 and 0.023 respectively, and the alpha = 0.5 mean lies 0.47-0.56 of
//!   the way from the achieved mean to the desired one (asserted: 0.25-0.75). The test
//!   asserts the floor is below a tenth of the bound, so that the bound measures the
//!   generator and not sampling noise.
//!
//! Each test trains the paper's networks (G 2 x 128, D 2 x 256, batch 64) for 2 000
//! iterations in rounds of 200 (as the curriculum would), a few seconds in release.
use mamic_goalgan::{energy_distance, GanLosses, GoalBox, GoalGan, GoalGanConfig};
use mamic_util::rng::Rng;
use tch::Device;

const DIM: usize = 3;
const POOL: usize = 2000;
const SAMPLES: usize = 1000;
const ITERATIONS: usize = 2000;
const ROUND: usize = 200;
const SHIFT: f32 = 0.15;

fn achieved(rng: &mut Rng, n: usize) -> Vec<f32> {
    (0..n * DIM)
        .map(|_| (-0.3 + 0.15 * rng.normal()) as f32)
        .collect()
}

fn desired(rng: &mut Rng, n: usize) -> Vec<f32> {
    (0..n * DIM)
        .map(|_| rng.uniform(-0.1, 0.7) as f32)
        .collect()
}

/// Half the goals of each (the first halves of two independent samples).
fn mixture(a: &[f32], d: &[f32]) -> Vec<f32> {
    a[..a.len() / 2]
        .iter()
        .chain(&d[..d.len() / 2])
        .copied()
        .collect()
}

fn mean(goals: &[f32]) -> [f64; DIM] {
    let mut m = [0.0; DIM];
    for g in goals.chunks_exact(DIM) {
        for i in 0..DIM {
            m[i] += g[i] as f64;
        }
    }
    m.map(|v| v / (goals.len() / DIM) as f64)
}

fn shifted(goals: &[f32]) -> Vec<f32> {
    goals.iter().map(|g| g + SHIFT).collect()
}

struct Trained {
    generated: Vec<f32>,
    losses: GanLosses,
    /// Two independent reference samples of each distribution (none from the pools).
    achieved: [Vec<f32>; 2],
    desired: [Vec<f32>; 2],
}

fn train(alpha: f64) -> Trained {
    tch::set_num_threads(1);
    let mut data = Rng::new(2024);
    let (pool_a, pool_d) = (achieved(&mut data, POOL), desired(&mut data, POOL));
    let refs_a = [achieved(&mut data, SAMPLES), achieved(&mut data, SAMPLES)];
    let refs_d = [desired(&mut data, SAMPLES), desired(&mut data, SAMPLES)];
    let bounds = GoalBox::new(vec![-1.0; DIM], vec![1.0; DIM]).unwrap();
    let mut gan = GoalGan::new(&GoalGanConfig::default(), bounds, 1, Device::Cpu).unwrap();
    let mut losses = None;
    for _ in 0..ITERATIONS / ROUND {
        losses = Some(gan.train(&pool_a, &pool_d, alpha, ROUND).unwrap());
    }
    let generated = gan.sample(SAMPLES);
    assert!(generated
        .chunks_exact(DIM)
        .all(|g| gan.bounds().contains(g)));
    Trained {
        generated,
        losses: losses.unwrap(),
        achieved: refs_a,
        desired: refs_d,
    }
}

/// The bound for a target (see the file's doc), after checking that sampling noise is
/// far below it; prints the figures.
fn bound(name: &str, target: &[f32], twin: &[f32], between: f64) -> f64 {
    let floor = energy_distance(target, twin, DIM);
    let moved = energy_distance(target, &shifted(twin), DIM);
    let bound = moved.min(0.1 * between);
    println!(
        "{name}: noise floor {floor:.5}, moved by {SHIFT} per axis {moved:.4}, \
         between the two {between:.4}: bound {bound:.4}"
    );
    assert!(
        floor < 0.1 * bound,
        "{name}: noise floor {floor} against bound {bound}"
    );
    bound
}

/// alpha = 0 or 1: the generated goals match `target`, not `other`.
fn matches(alpha: f64, pick: impl Fn(&Trained) -> (&[Vec<f32>; 2], &[Vec<f32>; 2])) {
    let t = train(alpha);
    let (target, other) = pick(&t);
    let between = energy_distance(&target[0], &other[0], DIM);
    let bound = bound("target", &target[0], &target[1], between);
    let to_target = energy_distance(&t.generated, &target[0], DIM);
    let to_other = energy_distance(&t.generated, &other[0], DIM);
    println!(
        "alpha {alpha}: losses {:?}; generated mean {:?} (target {:?}); energy distance \
         to the target {to_target:.4} (bound {bound:.4}), to the other {to_other:.4}",
        t.losses,
        mean(&t.generated),
        mean(&target[0])
    );
    assert!(t.losses.are_finite());
    assert!(to_target < bound, "{to_target} >= {bound}");
    // Nowhere near the other distribution: at least half as far from it as the target is.
    assert!(to_other > 0.5 * between, "{to_other} against {between}");
}

#[test]
fn alpha_0_imitates_the_achieved_goals() {
    matches(0.0, |t| (&t.achieved, &t.desired));
}

#[test]
fn alpha_1_imitates_the_desired_goals() {
    matches(1.0, |t| (&t.desired, &t.achieved));
}

#[test]
fn alpha_one_half_lies_between_as_their_mixture() {
    let t = train(0.5);
    let between = energy_distance(&t.achieved[0], &t.desired[0], DIM);
    let mix = [
        mixture(&t.achieved[0], &t.desired[0]),
        mixture(&t.achieved[1], &t.desired[1]),
    ];
    let bound = bound("mixture", &mix[0], &mix[1], between);
    let to_mixture = energy_distance(&t.generated, &mix[0], DIM);
    let to_achieved = energy_distance(&t.generated, &t.achieved[0], DIM);
    let to_desired = energy_distance(&t.generated, &t.desired[0], DIM);
    // Where the generated mean lies on the segment from the achieved mean (0) to the
    // desired mean (1); the mixture's is at 0.5.
    let (m_a, m_d, m_g) = (
        mean(&t.achieved[0]),
        mean(&t.desired[0]),
        mean(&t.generated),
    );
    let dot = |u: [f64; DIM], v: [f64; DIM]| (0..DIM).map(|i| u[i] * v[i]).sum::<f64>();
    let axis: [f64; DIM] = std::array::from_fn(|i| m_d[i] - m_a[i]);
    let offset: [f64; DIM] = std::array::from_fn(|i| m_g[i] - m_a[i]);
    let position = dot(offset, axis) / dot(axis, axis);
    println!(
        "alpha 0.5: losses {:?}; generated mean {m_g:?} at {position:.3} of the way from \
         the achieved mean to the desired; energy distance to the mixture {to_mixture:.4} \
         (bound {bound:.4}), to the achieved {to_achieved:.4}, to the desired \
         {to_desired:.4}, between the two {between:.4}",
        t.losses
    );
    assert!(t.losses.are_finite());
    assert!((0.25..=0.75).contains(&position), "mean at {position}");
    assert!(to_achieved < 0.5 * between && to_desired < 0.5 * between);
    assert!(to_mixture < bound, "{to_mixture} >= {bound}");
}
