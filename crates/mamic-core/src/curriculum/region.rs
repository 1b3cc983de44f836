//! The scene's feasible goal region as a curriculum uses it: the box its generated goals
//! are mapped into, and the test of whether a goal lies in it.
use crate::error::{CoreError, Result};
use crate::replay::GOAL_SIZE;
use mamic_goalgan::GoalBox;
use mamic_sim::scene::Region;

/// Generated goals are float32 (the GAN's) and its box's bounds were rounded to float32:
/// a goal on the box's edge may lie this far outside the float64 region.
const FLOAT32_SLACK: f64 = 1e-6;

/// How far below the table's top (or beyond the region) an achieved goal may lie and
/// still be an object at rest on the table: contacts sink objects by millimetres.
pub const RESTING_SLACK: f64 = 0.01;

/// A goal region whose flat dimensions (lo == hi: the table height of push and slide)
/// are not generated: the GAN works on the others (its box needs lo < hi), and a
/// generated goal takes the region's value there.
#[derive(Clone, Debug, PartialEq)]
pub struct FeasibleRegion {
    region: Region,
    /// The dimensions with an extent, in order.
    free: Vec<usize>,
}

impl FeasibleRegion {
    pub fn new(region: Region) -> Result<Self> {
        let usable = (0..GOAL_SIZE).all(|i| {
            region.lo[i].is_finite() && region.hi[i].is_finite() && region.lo[i] <= region.hi[i]
        });
        let free: Vec<usize> = (0..GOAL_SIZE)
            .filter(|&i| region.hi[i] > region.lo[i])
            .collect();
        if !usable || free.is_empty() {
            return Err(CoreError::Invalid(format!(
                "the scene's goal region {region:?} is not a box with an extent"
            )));
        }
        Ok(FeasibleRegion { region, free })
    }

    /// The scene's region itself.
    pub fn region(&self) -> Region {
        self.region
    }

    /// The GAN's box: the region's free dimensions.
    pub fn gan_box(&self) -> GoalBox {
        let pick = |b: &[f64; GOAL_SIZE]| self.free.iter().map(|&i| b[i] as f32).collect();
        GoalBox::new(pick(&self.region.lo), pick(&self.region.hi))
            .expect("free dimensions have lo < hi, both finite")
    }

    /// Goals (flat rows of 3) as the GAN sees them: their free dimensions, clamped into
    /// the region. An achieved goal can lie outside it (an object knocked off the table),
    /// where G could never follow; a NaN stays NaN, for the GAN to report.
    pub fn to_gan(&self, goals: &[f64]) -> Vec<f32> {
        goals
            .chunks_exact(GOAL_SIZE)
            .flat_map(|g| {
                self.free
                    .iter()
                    .map(move |&i| g[i].clamp(self.region.lo[i], self.region.hi[i]) as f32)
            })
            .collect()
    }

    /// Achieved goals (flat rows of 3) as the GAN sees them, leaving out those beyond the
    /// region by more than `margin` of its half-width on a free dimension, or by more
    /// than [`RESTING_SLACK`] if that is more (and on a flat dimension): objects that
    /// left the table. The goals kept are clamped into the region, as [`Self::to_gan`]
    /// does; a NaN is kept (it is not beyond anything), for the GAN to report.
    pub fn to_gan_within(&self, goals: &[f64], margin: f64) -> Vec<f32> {
        let slack: [f64; GOAL_SIZE] = std::array::from_fn(|i| {
            let half = (self.region.hi[i] - self.region.lo[i]) / 2.0;
            (margin * half).max(RESTING_SLACK)
        });
        let beyond = |g: &[f64]| {
            (0..GOAL_SIZE)
                .any(|i| g[i] < self.region.lo[i] - slack[i] || g[i] > self.region.hi[i] + slack[i])
        };
        let kept: Vec<f64> = goals
            .chunks_exact(GOAL_SIZE)
            .filter(|g| !beyond(g))
            .flatten()
            .copied()
            .collect();
        self.to_gan(&kept)
    }

    /// The GAN's goals (flat rows of its free dimensions) as full goals.
    pub fn from_gan(&self, generated: &[f32]) -> Vec<[f64; GOAL_SIZE]> {
        generated
            .chunks_exact(self.free.len())
            .map(|row| {
                let mut goal = self.region.lo;
                for (&i, &v) in self.free.iter().zip(row) {
                    goal[i] = v as f64;
                }
                goal
            })
            .collect()
    }

    /// The nearest goal of the region.
    pub fn clamp(&self, goal: [f64; GOAL_SIZE]) -> [f64; GOAL_SIZE] {
        std::array::from_fn(|i| goal[i].clamp(self.region.lo[i], self.region.hi[i]))
    }

    /// Whether a goal lies in the region (to within float32 rounding).
    pub fn contains(&self, goal: &[f64; GOAL_SIZE]) -> bool {
        (0..GOAL_SIZE).all(|i| {
            goal[i] >= self.region.lo[i] - FLOAT32_SLACK
                && goal[i] <= self.region.hi[i] + FLOAT32_SLACK
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_dimension_is_not_generated_and_takes_the_region_value() {
        let flat = FeasibleRegion::new(Region {
            lo: [1.0, 0.4, 0.42],
            hi: [1.5, 1.1, 0.42],
        })
        .unwrap();
        assert_eq!(flat.gan_box().dim(), 2);
        assert_eq!(
            flat.to_gan(&[1.2, 0.5, 0.3, 9.0, -9.0, 0.42]),
            vec![1.2, 0.5, 1.5, 0.4]
        );
        let goals = flat.from_gan(&[1.25, 0.75]);
        assert_eq!(goals.len(), 1);
        assert!((goals[0][0] - 1.25).abs() < 1e-6 && goals[0][2] == 0.42);
        assert!(flat.contains(&goals[0]));
        assert!(!flat.contains(&[1.25, 0.75, 0.43]));
        assert_eq!(flat.clamp([2.0, 0.0, 0.0]), [1.5, 0.4, 0.42]);
        // Off the table (below its top, or beyond its far edge) is left out; near the
        // edges (within 1 cm, or within the margin of a free dimension) is clamped.
        let achieved = [
            1.2, 0.5, 0.415, // resting, sunk 5 mm: kept
            1.2, 0.5, 0.30, // fallen below the table's top
            1.52, 0.5, 0.42, // beyond the far edge by 2 cm: within 0.1 of 0.25 m
            1.6, 0.5, 0.42, // beyond it by 10 cm
        ];
        assert_eq!(flat.to_gan_within(&achieved, 0.1), vec![1.2, 0.5, 1.5, 0.5]);
        assert_eq!(flat.to_gan_within(&achieved, 0.0), vec![1.2, 0.5]);
        assert!(flat.to_gan_within(&[1.2, f64::NAN, 0.42], 0.1)[1].is_nan());
        assert!(FeasibleRegion::new(Region {
            lo: [0.0; 3],
            hi: [0.0; 3]
        })
        .is_err());
    }
}
