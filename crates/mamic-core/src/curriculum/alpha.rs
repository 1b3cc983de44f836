//! The alpha schedules of the alpha curricula (`curriculum.alpha`):
//!
//! - `threshold` (MaMiC, "Micro curriculum"): alpha starts at `alpha_start` and rises by
//!   `alpha_step`, to at most 1, after `alpha_epochs` consecutive epochs whose success on
//!   the generated goals is at least `alpha_threshold`; the count starts again after each
//!   rise.
//! - `omega` (OMEGA, Pitis et al. 2020): alpha is `mamic_goalgan::omega_alpha` of the
//!   pools' most recent `omega_goals` achieved and desired goals, recomputed at the end of
//!   each epoch; `alpha_start` until the first. At the epoch's end because that is where
//!   the threshold schedule steps too: both hold alpha fixed through an epoch, so a
//!   metrics row (its gen_success, its picture) describes one alpha, and the density
//!   estimate, omega_goals^2 kernel terms, is paid once an epoch rather than at each of
//!   its GAN trainings (alpha-mix has none).
use super::pool::GoalPools;
use crate::config::{AlphaRule, CurriculumConfig};
use crate::replay::GOAL_SIZE;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AlphaSchedule {
    start: f64,
    step: f64,
    threshold: f64,
    epochs: usize,
    /// Rises so far: alpha is start + rises x step (not a running sum, which would drift).
    rises: u32,
    /// Consecutive epochs at or above the threshold since the last rise.
    streak: usize,
    /// `omega` only (absent from a threshold schedule's checkpoint, which stays as it was
    /// before OMEGA existed, and from checkpoints of then, which read as threshold ones).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    omega: Option<Omega>,
}

/// OMEGA's settings and its last alpha.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Omega {
    beta: f64,
    bandwidth: f64,
    goals: usize,
    /// The last recomputed alpha; None before the first (alpha is `start` then).
    alpha: Option<f64>,
}

impl AlphaSchedule {
    pub fn new(config: &CurriculumConfig) -> Self {
        AlphaSchedule {
            start: config.alpha_start,
            step: config.alpha_step,
            threshold: config.alpha_threshold,
            epochs: config.alpha_epochs,
            rises: 0,
            streak: 0,
            omega: (config.alpha == AlphaRule::Omega).then_some(Omega {
                beta: config.omega_beta,
                bandwidth: config.omega_bandwidth,
                goals: config.omega_goals,
                alpha: None,
            }),
        }
    }

    pub fn alpha(&self) -> f64 {
        match &self.omega {
            Some(omega) => omega.alpha.unwrap_or(self.start),
            None => (self.start + self.rises as f64 * self.step).min(1.0),
        }
    }

    /// The epoch's end, with its success on generated goals (None: it had none, which
    /// breaks a streak) and the pools as they are now (OMEGA's input).
    pub fn end_epoch(&mut self, success: Option<f64>, pools: &GoalPools) {
        if let Some(omega) = &mut self.omega {
            let achieved = pools.achieved.recent_flat(omega.goals);
            let desired = pools.desired.recent_flat(omega.goals);
            // None (empty pools, a non-finite goal): alpha stays where it was.
            if let Some(alpha) = mamic_goalgan::omega_alpha(
                &achieved,
                &desired,
                GOAL_SIZE,
                omega.beta,
                omega.bandwidth,
            ) {
                omega.alpha = Some(alpha);
            }
            return;
        }
        match success {
            Some(s) if s >= self.threshold => self.streak += 1,
            _ => self.streak = 0,
        }
        if self.streak >= self.epochs && self.alpha() < 1.0 {
            self.rises += 1;
            self.streak = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alpha_rises_after_enough_good_epochs_in_a_row_and_stops_at_one() {
        let mut schedule = AlphaSchedule::new(&CurriculumConfig::default());
        let pools = GoalPools::new(10);
        let mut alphas = Vec::new();
        for success in [0.9, 0.9, 0.5, 0.8, 0.85, 0.9, 0.9, 0.9] {
            schedule.end_epoch(Some(success), &pools);
            alphas.push(schedule.alpha());
        }
        assert_eq!(alphas, [0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.1, 0.1]);
        schedule.end_epoch(None, &pools);
        schedule.end_epoch(Some(1.0), &pools);
        schedule.end_epoch(Some(1.0), &pools);
        assert_eq!(
            schedule.alpha(),
            0.1,
            "an epoch without generated goals breaks a streak"
        );
        for _ in 0..100 {
            schedule.end_epoch(Some(1.0), &pools);
        }
        assert_eq!(schedule.alpha(), 1.0);
    }

    /// n goals around (cx, 0.75) on the table: x, y uniform in a square of side 0.1.
    fn square(rng: &mut mamic_util::rng::Rng, n: usize, cx: f64) -> Vec<[f64; GOAL_SIZE]> {
        (0..n)
            .map(|_| {
                [
                    rng.uniform(cx - 0.05, cx + 0.05),
                    rng.uniform(0.7, 0.8),
                    0.42,
                ]
            })
            .collect()
    }

    #[test]
    fn omega_alpha_moves_towards_1_as_the_achieved_goals_cover_the_desired_ones() {
        let config = CurriculumConfig {
            alpha: AlphaRule::Omega,
            omega_goals: 300,
            ..CurriculumConfig::default()
        };
        let mut schedule = AlphaSchedule::new(&config);
        let mut pools = GoalPools::new(1000);
        schedule.end_epoch(Some(1.0), &pools);
        assert_eq!(
            schedule.alpha(),
            0.0,
            "alpha_start while the pools are empty"
        );
        let mut rng = mamic_util::rng::Rng::new(3);
        let mut alphas = Vec::new();
        // Epochs of 300 episodes whose achieved goals come nearer the desired ones.
        for shift in [0.3, 0.2, 0.1, 0.0] {
            for (a, d) in square(&mut rng, 300, 1.3 + shift)
                .into_iter()
                .zip(square(&mut rng, 300, 1.3))
            {
                pools.achieved.push(a);
                pools.desired.push(d);
            }
            // A success that would hold a threshold schedule at 0: OMEGA ignores it.
            schedule.end_epoch(Some(0.0), &pools);
            alphas.push(schedule.alpha());
        }
        assert!(alphas[0] < 0.1, "far apart: {alphas:?}");
        for pair in alphas.windows(2) {
            assert!(pair[1] > pair[0] || pair[1] == 1.0, "{alphas:?}");
        }
        assert_eq!(alphas[3], 1.0, "covered: {alphas:?}");
        // The estimate is of the recent goals: an agent that covered the desired goals
        // long ago (700 episodes) but no longer does (the last 300) gets a low alpha,
        // where the whole pool would still say 1.
        let mut pools = GoalPools::new(1000);
        for shift in [0.0, 0.3] {
            let n = if shift == 0.0 { 700 } else { 300 };
            for (a, d) in square(&mut rng, n, 1.3 + shift)
                .into_iter()
                .zip(square(&mut rng, n, 1.3))
            {
                pools.achieved.push(a);
                pools.desired.push(d);
            }
        }
        let mut recent = AlphaSchedule::new(&config);
        recent.end_epoch(None, &pools);
        let mut whole = AlphaSchedule::new(&CurriculumConfig {
            omega_goals: 1000,
            ..config
        });
        whole.end_epoch(None, &pools);
        assert!(
            recent.alpha() < 0.1 && whole.alpha() > 0.5,
            "recent {}, whole {}",
            recent.alpha(),
            whole.alpha()
        );
    }

    #[test]
    fn a_threshold_schedule_saves_as_before_omega_and_old_ones_load() {
        let threshold = AlphaSchedule::new(&CurriculumConfig::default());
        let json = serde_json::to_value(&threshold).unwrap();
        assert!(json.get("omega").is_none(), "{json}");
        let old = serde_json::json!({
            "start": 0.0, "step": 0.1, "threshold": 0.8, "epochs": 3, "rises": 2, "streak": 1
        });
        let loaded: AlphaSchedule = serde_json::from_value(old).unwrap();
        assert_eq!(loaded.alpha(), 0.2);
        let omega = AlphaSchedule::new(&CurriculumConfig {
            alpha: AlphaRule::Omega,
            ..CurriculumConfig::default()
        });
        let back: AlphaSchedule =
            serde_json::from_value(serde_json::to_value(&omega).unwrap()).unwrap();
        assert_eq!(back, omega);
    }
}
