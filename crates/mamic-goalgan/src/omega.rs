//! OMEGA's automatic alpha (Pitis et al. 2020, "Maximum Entropy Gain Exploration for
//! Long Horizon Multi-goal Reinforcement Learning"): how far the desired goals lie from
//! what the agent already achieves, as a density ratio, turned into the weight of the
//! desired goals in the curriculum's target.
//!
//!   alpha = 1 / max(beta + mean log p_dg(dg) - mean log p_ag(dg), 1)
//!
//! with p_dg and p_ag Gaussian kernel density estimates of the desired and the achieved
//! goals, on goals standardised by the achieved goals' mean and standard deviation (plus
//! 1e-4, so that a dimension the achieved goals never leave, e.g. the table height, does
//! not divide by zero), evaluated at the desired goals. While the achieved goals cover the
//! desired ones the log ratio is small and alpha is 1; the further apart they are, the
//! smaller alpha. This is the rule of the authors' code (spitis/mrl,
//! `DensityAchievedGoalCurriculum`): beta -3 and bandwidth 0.1 by default.

/// OMEGA's alpha from samples of achieved and desired goals (flat, `dim` per goal).
/// Returns None when either set is empty or holds a non-finite value.
pub fn omega_alpha(
    achieved: &[f64],
    desired: &[f64],
    dim: usize,
    beta: f64,
    bandwidth: f64,
) -> Option<f64> {
    let log_ratio = mean_log_density_ratio(achieved, desired, dim, bandwidth)?;
    Some(1.0 / (beta + log_ratio).max(1.0))
}

/// mean over the desired goals of log p_dg(dg) - log p_ag(dg) (see the module doc).
pub fn mean_log_density_ratio(
    achieved: &[f64],
    desired: &[f64],
    dim: usize,
    bandwidth: f64,
) -> Option<f64> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if dim == 0
        || achieved.is_empty()
        || desired.is_empty()
        || achieved.len() % dim != 0
        || desired.len() % dim != 0
        || !finite(achieved)
        || !finite(desired)
        || !(bandwidth > 0.0)
    {
        return None;
    }
    let n = achieved.len() / dim;
    let mut mean = vec![0.0; dim];
    for goal in achieved.chunks_exact(dim) {
        for (m, x) in mean.iter_mut().zip(goal) {
            *m += x / n as f64;
        }
    }
    let mut std = vec![0.0; dim];
    for goal in achieved.chunks_exact(dim) {
        for ((s, x), m) in std.iter_mut().zip(goal).zip(&mean) {
            *s += (x - m).powi(2) / n as f64;
        }
    }
    let standardise = |v: &[f64]| -> Vec<f64> {
        v.chunks_exact(dim)
            .flat_map(|g| {
                g.iter()
                    .enumerate()
                    .map(|(i, x)| (x - mean[i]) / (std[i].sqrt() + 1e-4))
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let (ag, dg) = (standardise(achieved), standardise(desired));
    let total: f64 = dg
        .chunks_exact(dim)
        .map(|x| log_kde(&dg, x, dim, bandwidth) - log_kde(&ag, x, dim, bandwidth))
        .sum();
    Some(total / (dg.len() / dim) as f64)
}

/// log of the Gaussian kernel density estimate of `samples` (bandwidth h) at `x`:
/// log (1/n) sum_i N(x; x_i, h^2 I), by log-sum-exp.
fn log_kde(samples: &[f64], x: &[f64], dim: usize, h: f64) -> f64 {
    let exponents: Vec<f64> = samples
        .chunks_exact(dim)
        .map(|s| {
            let d2: f64 = s.iter().zip(x).map(|(a, b)| (a - b).powi(2)).sum();
            -d2 / (2.0 * h * h)
        })
        .collect();
    let top = exponents.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let sum: f64 = exponents.iter().map(|e| (e - top).exp()).sum();
    let n = exponents.len() as f64;
    top + sum.ln() - n.ln() - 0.5 * dim as f64 * (2.0 * std::f64::consts::PI * h * h).ln()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mamic_util::rng::Rng;

    /// n goals of 3 values: x, y uniform in a square of side 0.1 at (cx, cy), z fixed at
    /// the table (the push scenes' goals).
    fn square(rng: &mut Rng, n: usize, cx: f64, cy: f64) -> Vec<f64> {
        (0..n)
            .flat_map(|_| {
                [
                    rng.uniform(cx - 0.05, cx + 0.05),
                    rng.uniform(cy - 0.05, cy + 0.05),
                    0.42,
                ]
            })
            .collect()
    }

    #[test]
    fn alpha_is_1_when_the_achieved_goals_cover_the_desired_ones() {
        let mut rng = Rng::new(1);
        let achieved = square(&mut rng, 500, 1.3, 0.75);
        let desired = square(&mut rng, 500, 1.3, 0.75);
        let ratio = mean_log_density_ratio(&achieved, &desired, 3, 0.1).unwrap();
        assert!(ratio.abs() < 1.0, "log ratio {ratio}");
        assert_eq!(omega_alpha(&achieved, &desired, 3, -3.0, 0.1), Some(1.0));
    }

    #[test]
    fn alpha_falls_as_the_desired_goals_move_away_and_rises_as_they_are_reached() {
        let mut rng = Rng::new(2);
        let achieved = square(&mut rng, 500, 1.3, 0.75);
        let alphas: Vec<f64> = [0.05, 0.1, 0.2, 0.3]
            .iter()
            .map(|&shift| {
                let desired = square(&mut rng, 500, 1.3 + shift, 0.75);
                omega_alpha(&achieved, &desired, 3, -3.0, 0.1).unwrap()
            })
            .collect();
        for pair in alphas.windows(2) {
            assert!(pair[1] < pair[0], "alpha by distance {alphas:?}");
        }
        assert!(
            alphas[3] < 0.05,
            "far-away goals still get alpha {}",
            alphas[3]
        );
    }

    #[test]
    fn empty_or_non_finite_sets_give_none() {
        let good = [1.0, 2.0, 3.0];
        assert_eq!(omega_alpha(&[], &good, 3, -3.0, 0.1), None);
        assert_eq!(
            omega_alpha(&good, &[f64::NAN, 0.0, 0.0], 3, -3.0, 0.1),
            None
        );
        assert_eq!(omega_alpha(&good, &good[..2], 3, -3.0, 0.1), None);
        assert_eq!(omega_alpha(&good, &good, 3, -3.0, 0.0), None);
    }
}
