//! What the alpha curricula (micro-g, micro-sg, alpha-mix) record, and the metrics
//! columns they report from it: the goal pools, the alpha schedule, and the epoch's
//! generated behaviour goals with their successes; and, from the epoch that ended last,
//! the goals a picture of it shows ([`GoalPicture`]).
use super::alpha::AlphaSchedule;
use super::pool::GoalPools;
use super::region::FeasibleRegion;
use crate::config::CurriculumConfig;
use crate::error::Result;
use crate::metrics::MetricValue;
use crate::replay::{Episode, GOAL_SIZE};
use mamic_nn::checkpoint::Checkpoint;
use mamic_sim::scene::Region;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The most goals of each kind a picture shows (the pools' most recent, the epoch's
/// last generated ones): enough to show the distributions, few enough to tell the dots
/// apart and to keep the pictures small.
pub const PICTURE_GOALS: usize = 1000;

/// What a picture of an alpha curriculum's last epoch shows
/// ([`super::Curriculum::goals_to_draw`]): taken from what the epoch recorded anyway,
/// so drawing it changes nothing in the run.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalPicture {
    /// The alpha the epoch ran with (metrics.csv's `alpha` of its row).
    pub alpha: f64,
    /// The most recent desired and final achieved goals of the pools at the epoch's end.
    pub desired: Vec<[f64; GOAL_SIZE]>,
    pub achieved: Vec<[f64; GOAL_SIZE]>,
    /// The epoch's generated behaviour goals (alpha-mix: its mixture's goals), the last
    /// [`PICTURE_GOALS`] of them; none in an epoch before the GAN first trained.
    pub generated: Vec<[f64; GOAL_SIZE]>,
    /// The scene's feasible goal region.
    pub region: Region,
}

/// The metrics columns of an alpha curriculum, in order:
/// - `alpha`: the alpha the epoch ran with (a rise at its end shows in the next row);
/// - `gen_success`: the share of the epoch's training episodes with a generated
///   behaviour goal that were successful against it at their last step;
/// - `gen_feasible`: the share of those goals inside the scene's feasible goal region;
/// - `gen_to_desired`, `gen_to_achieved`: the mean, over those goals, of the distance
///   (m) to the nearest goal of the desired (resp. final achieved) goal pool: near 0
///   where the generated goals lie among the task's goals (resp. where the policy's
///   episodes end).
///
/// With probes (`curriculum.alpha_probe_episodes_per_worker` > 0) a sixth,
/// [`PROBE_COLUMN`]: the share of the epoch's probe episodes successful against their
/// generated goal, which the threshold schedule then judges instead of `gen_success`.
///
/// An epoch without generated goals gives `nan` for all but alpha.
pub const COLUMNS: [&str; 5] = [
    "alpha",
    "gen_success",
    "gen_feasible",
    "gen_to_desired",
    "gen_to_achieved",
];

pub const PROBE_COLUMN: &str = "probe_success";

/// The epoch's generated behaviour goals and how many of their episodes succeeded, and
/// the same of its probe episodes (absent from checkpoints written before probes).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct EpochGoals {
    goals: Vec<[f64; GOAL_SIZE]>,
    successes: usize,
    #[serde(default, skip_serializing_if = "is_zero")]
    probes: usize,
    #[serde(default, skip_serializing_if = "is_zero")]
    probe_successes: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The part of the checkpoint's metadata beside the pools' arrays.
#[derive(Serialize, Deserialize)]
struct BookMeta {
    schedule: AlphaSchedule,
    epoch: EpochGoals,
}

pub struct GoalBook {
    pub region: FeasibleRegion,
    pub pools: GoalPools,
    pub schedule: AlphaSchedule,
    /// Whether the schedule judges probe episodes (see [`PROBE_COLUMN`]).
    judges_probes: bool,
    epoch: EpochGoals,
    /// The last ended epoch's picture; not in the checkpoint: it decides nothing, and a
    /// run writes it before the checkpoint of its epoch (`run::train_with`).
    picture: Option<GoalPicture>,
}

impl GoalBook {
    pub fn new(config: &CurriculumConfig, region: FeasibleRegion) -> Self {
        GoalBook {
            region,
            pools: GoalPools::new(config.pool_size),
            schedule: AlphaSchedule::new(config),
            judges_probes: config.alpha_probe_episodes_per_worker > 0,
            epoch: EpochGoals::default(),
            picture: None,
        }
    }

    /// Whether the schedule judges probe episodes (`alpha_probe_episodes_per_worker`).
    pub fn judges_probes(&self) -> bool {
        self.judges_probes
    }

    /// The goals of the epoch that ended last, to draw (None before the first's end).
    pub fn picture(&self) -> Option<&GoalPicture> {
        self.picture.as_ref()
    }

    /// Keeps a round's goals in the pools and, where their behaviour goals were
    /// generated (`generated`), the goals and successes for the epoch's metrics.
    pub fn observe(&mut self, episodes: &[Episode], generated: bool) {
        self.pools.observe(episodes);
        if generated {
            for ep in episodes {
                self.epoch.goals.push(ep.goal);
                self.epoch.successes += ep.success as usize;
            }
        }
    }

    /// The epoch's probe episodes (deterministic, towards generated goals: neither
    /// pooled nor drawn), counted where their goals were generated (`generated`).
    pub fn observe_probes(&mut self, episodes: &[Episode], generated: bool) {
        if generated {
            self.epoch.probes += episodes.len();
            self.epoch.probe_successes += episodes.iter().filter(|e| e.success).count();
        }
    }

    /// The epoch's metrics (`COLUMNS`, and [`PROBE_COLUMN`] with probes) and picture,
    /// then the schedule's step.
    pub fn end_epoch(&mut self) -> Vec<MetricValue> {
        let epoch = std::mem::take(&mut self.epoch);
        let n = epoch.goals.len();
        let share = |count: usize| (n > 0).then(|| count as f64 / n as f64);
        let success = share(epoch.successes);
        let feasible = share(
            epoch
                .goals
                .iter()
                .filter(|g| self.region.contains(g))
                .count(),
        );
        let mut values = vec![
            MetricValue::new(COLUMNS[0], Some(self.schedule.alpha())),
            MetricValue::new(COLUMNS[1], success),
            MetricValue::new(COLUMNS[2], feasible),
            MetricValue::new(
                COLUMNS[3],
                mean_nearest(&epoch.goals, self.pools.desired.flat()),
            ),
            MetricValue::new(
                COLUMNS[4],
                mean_nearest(&epoch.goals, self.pools.achieved.flat()),
            ),
        ];
        let shown = epoch.goals.len().saturating_sub(PICTURE_GOALS);
        self.picture = Some(GoalPicture {
            alpha: self.schedule.alpha(),
            desired: self.pools.desired.recent(PICTURE_GOALS),
            achieved: self.pools.achieved.recent(PICTURE_GOALS),
            generated: epoch.goals[shown..].to_vec(),
            region: self.region.region(),
        });
        let judged = if self.judges_probes {
            let probes = (epoch.probes > 0)
                .then(|| epoch.probe_successes as f64 / epoch.probes as f64);
            values.push(MetricValue::new(PROBE_COLUMN, probes));
            probes
        } else {
            success
        };
        self.schedule.end_epoch(judged, &self.pools);
        values
    }

    /// Saves the pools (`{prefix}.pools`) and the schedule and epoch (metadata `{prefix}`).
    pub fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str) {
        self.pools.save_into(checkpoint, &format!("{prefix}.pools"));
        let meta = BookMeta {
            schedule: self.schedule.clone(),
            epoch: self.epoch.clone(),
        };
        checkpoint.put_meta(
            prefix,
            serde_json::to_value(meta).expect("curriculum metadata serialises"),
        );
    }

    pub fn load_from(&mut self, checkpoint: &Checkpoint, prefix: &str, path: &Path) -> Result<()> {
        let meta: BookMeta = checkpoint.meta(path, prefix)?;
        self.pools
            .load_from(checkpoint, &format!("{prefix}.pools"), path)?;
        self.schedule = meta.schedule;
        self.epoch = meta.epoch;
        Ok(())
    }
}

/// The mean over `goals` of the Euclidean distance to the nearest goal of `pool` (flat
/// rows of 3); None if either is empty.
fn mean_nearest(goals: &[[f64; GOAL_SIZE]], pool: &[f64]) -> Option<f64> {
    if goals.is_empty() || pool.is_empty() {
        return None;
    }
    let total: f64 = goals
        .iter()
        .map(|g| {
            pool.chunks_exact(GOAL_SIZE)
                .map(|p| (0..GOAL_SIZE).map(|i| (g[i] - p[i]).powi(2)).sum::<f64>())
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .sum();
    Some(total / goals.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episodes(n: usize, success: bool) -> Vec<Episode> {
        (0..n)
            .map(|_| Episode {
                obs: Vec::new(),
                achieved: vec![0.1, 0.1, 0.1],
                goal: [0.1, 0.1, 0.1],
                desired: [0.5, 0.5, 0.5],
                actions: Vec::new(),
                activated: None,
                success,
                stages: None,
            })
            .collect()
    }

    /// One epoch of 10 training episodes and 10 probes, then its alpha step.
    fn epoch(book: &mut GoalBook, train: bool, probes: bool) -> Vec<MetricValue> {
        book.observe(&episodes(10, train), true);
        book.observe_probes(&episodes(10, probes), true);
        book.end_epoch()
    }

    #[test]
    fn with_probes_the_schedule_judges_them_and_not_the_training_episodes() {
        let region = FeasibleRegion::new(Region { lo: [0.0; 3], hi: [1.0; 3] }).unwrap();
        let mut config = CurriculumConfig {
            alpha_threshold: 0.8,
            alpha_epochs: 1,
            ..CurriculumConfig::default()
        };
        let mut plain = GoalBook::new(&config, region.clone());
        config.alpha_probe_episodes_per_worker = 1;
        let mut probed = GoalBook::new(&config, region);

        // Training episodes all succeed, probes all fail: only the plain book steps.
        let plain_row = epoch(&mut plain, true, false);
        let probed_row = epoch(&mut probed, true, false);
        assert_eq!(plain_row.len(), COLUMNS.len(), "no probe column without probes");
        assert_eq!(probed_row.len(), COLUMNS.len() + 1);
        assert_eq!(probed_row[1].value, Some(1.0), "gen_success is still the training one");
        assert_eq!(probed_row[COLUMNS.len()].name, PROBE_COLUMN);
        assert_eq!(probed_row[COLUMNS.len()].value, Some(0.0));
        assert_eq!((plain.schedule.alpha(), probed.schedule.alpha()), (0.1, 0.0));

        // The other way round: only the probed book steps.
        epoch(&mut plain, false, true);
        epoch(&mut probed, false, true);
        assert_eq!((plain.schedule.alpha(), probed.schedule.alpha()), (0.1, 0.1));

        // An epoch without probes on generated goals breaks the streak (nan, not 0).
        probed.observe(&episodes(10, true), true);
        probed.observe_probes(&episodes(10, true), false);
        let row = probed.end_epoch();
        assert!(row[COLUMNS.len()].value.is_none());
        assert_eq!(probed.schedule.alpha(), 0.1);
    }

    #[test]
    fn the_nearest_distance_is_to_the_closest_pool_goal() {
        let pool = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0];
        let mean = mean_nearest(&[[0.0, 3.0, 0.0], [0.9, 0.0, 0.0]], &pool).unwrap();
        assert!((mean - 1.55).abs() < 1e-12, "{mean}");
        assert_eq!(mean_nearest(&[], &pool), None);
    }
}
