//! Bounded pools of goals: the final achieved goals and the desired goals of the most
//! recent training episodes (Algorithm 1's `AchievedGoal` and `DesiredGoal`), the goal
//! GAN's training data and alpha-mix's behaviour goals.
use crate::error::{CoreError, Result};
use crate::replay::{Episode, GOAL_SIZE};
use mamic_nn::checkpoint::{Array, Checkpoint};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The most recent `capacity` goals: appended until full, then each replaces the oldest.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalPool {
    capacity: usize,
    /// Flat rows of 3.
    goals: Vec<f64>,
    /// Goals ever pushed (the oldest held is at `pushed % capacity` once full).
    pushed: u64,
}

impl GoalPool {
    pub fn new(capacity: usize) -> Self {
        assert!(capacity > 0, "a goal pool holds at least one goal");
        GoalPool {
            capacity,
            goals: Vec::new(),
            pushed: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.goals.len() / GOAL_SIZE
    }

    pub fn is_empty(&self) -> bool {
        self.goals.is_empty()
    }

    /// The goals held, flat rows of 3 (in slot order, not age order).
    pub fn flat(&self) -> &[f64] {
        &self.goals
    }

    pub fn get(&self, i: usize) -> [f64; GOAL_SIZE] {
        let g = &self.goals[i * GOAL_SIZE..(i + 1) * GOAL_SIZE];
        [g[0], g[1], g[2]]
    }

    /// The most recent `n` goals held (all if fewer), oldest first.
    pub fn recent(&self, n: usize) -> Vec<[f64; GOAL_SIZE]> {
        let len = self.len();
        // The oldest held goal's slot: 0 until the pool is full, then the next to replace.
        let oldest = if (self.pushed as usize) <= self.capacity {
            0
        } else {
            (self.pushed % self.capacity as u64) as usize
        };
        (len - n.min(len)..len)
            .map(|age| self.get((oldest + age) % len))
            .collect()
    }

    /// [`GoalPool::recent`] as flat rows of 3.
    pub fn recent_flat(&self, n: usize) -> Vec<f64> {
        self.recent(n).into_iter().flatten().collect()
    }

    pub fn push(&mut self, goal: [f64; GOAL_SIZE]) {
        if self.len() < self.capacity {
            self.goals.extend_from_slice(&goal);
        } else {
            let slot = (self.pushed % self.capacity as u64) as usize;
            self.goals[slot * GOAL_SIZE..(slot + 1) * GOAL_SIZE].copy_from_slice(&goal);
        }
        self.pushed += 1;
    }
}

/// The two pools of a curriculum run.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalPools {
    pub achieved: GoalPool,
    pub desired: GoalPool,
}

#[derive(Serialize, Deserialize)]
struct PoolsMeta {
    capacity: usize,
    achieved_pushed: u64,
    desired_pushed: u64,
}

impl GoalPools {
    pub fn new(capacity: usize) -> Self {
        GoalPools {
            achieved: GoalPool::new(capacity),
            desired: GoalPool::new(capacity),
        }
    }

    /// Keeps each episode's final achieved goal and its desired goal.
    pub fn observe(&mut self, episodes: &[Episode]) {
        for ep in episodes {
            let last = &ep.achieved[ep.achieved.len() - GOAL_SIZE..];
            self.achieved.push([last[0], last[1], last[2]]);
            self.desired.push(ep.desired);
        }
    }

    /// Saves the pools as `{prefix}.achieved` and `{prefix}.desired` [goals, 3] and their
    /// counters as the metadata `{prefix}`.
    pub fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str) {
        for (part, pool) in [("achieved", &self.achieved), ("desired", &self.desired)] {
            checkpoint.put(
                &format!("{prefix}.{part}"),
                &[pool.len(), GOAL_SIZE],
                Array::F64(pool.goals.clone()),
            );
        }
        let meta = PoolsMeta {
            capacity: self.achieved.capacity,
            achieved_pushed: self.achieved.pushed,
            desired_pushed: self.desired.pushed,
        };
        checkpoint.put_meta(
            prefix,
            serde_json::to_value(meta).expect("pool metadata serialises"),
        );
    }

    /// Loads what `save_into` saved into pools of this capacity (the config's), checking
    /// every array against it and the counters.
    pub fn load_from(&mut self, checkpoint: &Checkpoint, prefix: &str, path: &Path) -> Result<()> {
        let meta: PoolsMeta = checkpoint.meta(path, prefix)?;
        let capacity = self.achieved.capacity;
        if meta.capacity != capacity {
            return Err(CoreError::Checkpoint {
                path: path.into(),
                message: format!(
                    "metadata `{prefix}`: pools of {} goals; the config's curriculum.pool_size is {capacity}",
                    meta.capacity
                ),
            });
        }
        let load = |part: &str, pushed: u64| -> Result<GoalPool> {
            let name = format!("{prefix}.{part}");
            let held = pushed.min(capacity as u64) as usize;
            let needs = format!("a pool that has taken {pushed} goals");
            checkpoint.check_shape(path, &name, &[held, GOAL_SIZE], &needs)?;
            Ok(GoalPool {
                capacity,
                goals: checkpoint.f64(path, &name)?.to_vec(),
                pushed,
            })
        };
        let achieved = load("achieved", meta.achieved_pushed)?;
        let desired = load("desired", meta.desired_pushed)?;
        *self = GoalPools { achieved, desired };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_pool_replaces_its_oldest_goal() {
        let mut pool = GoalPool::new(3);
        for i in 0..5 {
            pool.push([i as f64, 0.0, 0.0]);
        }
        let held: Vec<f64> = (0..pool.len()).map(|i| pool.get(i)[0]).collect();
        assert_eq!(held, vec![3.0, 4.0, 2.0]);
        let first = |goals: Vec<[f64; GOAL_SIZE]>| goals.iter().map(|g| g[0]).collect::<Vec<_>>();
        assert_eq!(first(pool.recent(2)), [3.0, 4.0], "newest last");
        assert_eq!(first(pool.recent(9)), [2.0, 3.0, 4.0], "all, oldest first");
        let mut filling = GoalPool::new(5);
        for i in 0..3 {
            filling.push([i as f64, 0.0, 0.0]);
        }
        assert_eq!(first(filling.recent(2)), [1.0, 2.0]);
        assert_eq!(filling.recent_flat(1), [2.0, 0.0, 0.0]);
    }
}
