//! The alpha schedule (MaMiC, "Micro curriculum"): alpha starts at `alpha_start` and
//! rises by `alpha_step`, to at most 1, after `alpha_epochs` consecutive epochs whose
//! success on the generated goals is at least `alpha_threshold`; the count starts again
//! after each rise.
use crate::config::CurriculumConfig;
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
        }
    }

    pub fn alpha(&self) -> f64 {
        (self.start + self.rises as f64 * self.step).min(1.0)
    }

    /// The epoch's end, with its success on generated goals (None: it had none, which
    /// breaks a streak).
    pub fn end_epoch(&mut self, success: Option<f64>) {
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
        let mut alphas = Vec::new();
        for success in [0.9, 0.9, 0.5, 0.8, 0.85, 0.9, 0.9, 0.9] {
            schedule.end_epoch(Some(success));
            alphas.push(schedule.alpha());
        }
        assert_eq!(alphas, [0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.1, 0.1]);
        schedule.end_epoch(None);
        schedule.end_epoch(Some(1.0));
        schedule.end_epoch(Some(1.0));
        assert_eq!(
            schedule.alpha(),
            0.1,
            "an epoch without generated goals breaks a streak"
        );
        for _ in 0..100 {
            schedule.end_epoch(Some(1.0));
        }
        assert_eq!(schedule.alpha(), 1.0);
    }
}
