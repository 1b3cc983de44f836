//! Sub-goals of one demonstration from the spikes of its dense signal's gradient ratio
//! (the paper's Method 1, steps 2-4; MAMIC_SPEC "Macro curriculum" with mamic's
//! defaults for what the paper leaves open). Plain Rust on f64, no tensors.
//!
//! For states t = 0..=T of one trajectory (T + 1 achieved goals, the desired goal):
//!
//! - r_dense(t) = ||achieved(t) - desired(t)||^2 (the paper's dense reward, without its
//!   sign: only |r_grad| matters below);
//! - r_grad(t) = r_dense(t) - r_dense(t - 1) for t >= 1; r_grad(0) = 0;
//! - ratio(t) = |r_grad(t)| / (|r_grad(t - 1)| + eps) for t >= 2, except 0 where both
//!   |r_grad(t)| and |r_grad(t - 1)| are below the noise floor (a goal at rest, whose
//!   float jitter would otherwise make spikes); ratio(0) = ratio(1) = 0 (r_grad(0) is
//!   not a measured gradient, so a trajectory already moving at t = 0 has no spike at 1);
//! - p(t) = (ratio(t) - min) / (max - min), min and max over t >= 2 (p = 0 for t < 2,
//!   and everywhere when ratio is constant).
//!
//! The ratio spikes where the signal's gradient grows suddenly: a goal at rest starts
//! moving (there ratio is about |r_grad(t)| / eps), speeds up, turns towards or away
//! from the desired goal, or passes its closest point to it (r_grad changes sign
//! through 0). It does not spike where motion dies away (ratio < 1 there), nor where
//! the gradient only flips sign at the same size (|r_grad| is all it sees).
//!
//! Peaks: the local maxima of ratio (above the step before, at least the step after)
//! whose ratio is at least `min_ratio`, taken greedily from the highest (ties: the
//! earlier step) and skipped within `min_separation` steps of one already taken
//! (non-maximum suppression), until K are taken or none is left; they are returned in
//! time order, which is the order of the stages.
//!
//! A spike of ratio(t) compares the step into state t with the step into state t - 1:
//! the motion changed at state t - 1, the kink's vertex. Each peak's values are read
//! there by default ([`ReadAt`]). Its sub-goal is the achieved goal's value or the
//! second space's ([`SpaceRule`]: by default the second space's while the achieved goal
//! has not moved yet, in the states up to the vertex).
use crate::config::{ExtractionConfig, ReadAt, SpaceRule, SubgoalError};
use serde::{Deserialize, Serialize};

/// One demonstration as goal-space values per state, flat row-major (`dim` values per
/// state): what `extract` reads.
#[derive(Clone, Copy, Debug)]
pub struct GoalTrajectory<'a> {
    /// The goal space's size (3 in mamic's scenes).
    pub dim: usize,
    /// T + 1 achieved goals (after reset, then after each step).
    pub achieved: &'a [f64],
    /// The desired goal: `dim` values (one goal for the whole trajectory) or T + 1 rows.
    pub desired: &'a [f64],
    /// The second goal space a sub-goal may live in, T + 1 rows of `dim` values aligned
    /// with `achieved` (in mamic: the gripper position, observation 0..3), or None.
    pub other: Option<&'a [f64]>,
}

/// The goal space a sub-goal's value was taken from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SubgoalSpace {
    Achieved,
    Other,
}

/// One chosen peak and its sub-goal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Peak {
    /// The state index t (0..=T) of the spike: where ratio and p peak.
    pub step: usize,
    /// The state the values below are read at: `step - 1` (the kink's vertex) or
    /// `step`, as [`ReadAt`] says.
    pub state: usize,
    /// Its place among the chosen peaks by height: 0 the highest.
    pub rank: usize,
    pub ratio: f64,
    pub p: f64,
    /// The achieved goal at `state`.
    pub achieved: Vec<f64>,
    /// The second space's value at `state`, where the trajectory has one.
    pub other: Option<Vec<f64>>,
    /// Whether the achieved goal had moved (more than `move_threshold` from its first
    /// value) in some state before `step` (up to the vertex).
    pub achieved_moved: bool,
    /// The space `subgoal` is taken from, by the config's [`SpaceRule`].
    pub space: SubgoalSpace,
    /// The sub-goal: `achieved` or `other`, as `space` says.
    pub subgoal: Vec<f64>,
}

/// Everything the extraction computed for one trajectory (T + 1 values per signal,
/// indexed by state), enough to draw the paper's Fig. 4 with the peaks marked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Extraction {
    pub r_dense: Vec<f64>,
    pub r_grad: Vec<f64>,
    pub ratio: Vec<f64>,
    pub p: Vec<f64>,
    /// The chosen peaks in time order: at most K, fewer where the trajectory has fewer.
    pub peaks: Vec<Peak>,
    /// K, as asked for.
    pub num_subgoals: usize,
}

impl Extraction {
    /// The chosen peaks' spike indices (`Peak::step`), in time order.
    pub fn peak_steps(&self) -> Vec<usize> {
        self.peaks.iter().map(|p| p.step).collect()
    }

    /// Whether all K sub-goals were found.
    pub fn is_complete(&self) -> bool {
        self.peaks.len() == self.num_subgoals
    }

    /// The sub-goals in time order, flat (`peaks.len() * dim` values): a training target
    /// of the regressor F where [`Extraction::is_complete`].
    pub fn subgoals(&self) -> Vec<f64> {
        self.peaks
            .iter()
            .flat_map(|p| p.subgoal.iter().copied())
            .collect()
    }
}

/// Checks that a flat array has `rows` rows of `dim` finite values.
fn check_rows(name: &str, values: &[f64], rows: usize, dim: usize) -> Result<(), SubgoalError> {
    if values.len() != rows * dim {
        return Err(SubgoalError::Input(format!(
            "`{name}` has {} values; {rows} states of {dim} need {}",
            values.len(),
            rows * dim
        )));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(SubgoalError::Input(format!(
            "`{name}` value {} of state {} is {}",
            i % dim,
            i / dim,
            values[i]
        )));
    }
    Ok(())
}

/// State `t`'s row of a flat array of `dim` values per state.
fn row(values: &[f64], t: usize, dim: usize) -> &[f64] {
    &values[t * dim..(t + 1) * dim]
}

fn distance_squared(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// The dense signal, its gradient, the gradient ratio and its normalisation (see the
/// module's doc) of one trajectory; no peaks.
pub fn signals(
    config: &ExtractionConfig,
    trajectory: &GoalTrajectory,
) -> Result<Extraction, SubgoalError> {
    config.validate()?;
    let dim = trajectory.dim;
    if dim == 0 {
        return Err(SubgoalError::Input("goal size `dim` is 0".into()));
    }
    if trajectory.achieved.is_empty() || trajectory.achieved.len() % dim != 0 {
        return Err(SubgoalError::Input(format!(
            "`achieved` has {} values, not a positive multiple of the goal size {dim}",
            trajectory.achieved.len()
        )));
    }
    let states = trajectory.achieved.len() / dim;
    check_rows("achieved", trajectory.achieved, states, dim)?;
    let desired_rows = if trajectory.desired.len() == dim {
        1
    } else {
        states
    };
    check_rows("desired", trajectory.desired, desired_rows, dim)?;
    if let Some(other) = trajectory.other {
        check_rows("other", other, states, dim)?;
    }

    let r_dense: Vec<f64> = (0..states)
        .map(|t| {
            let d = if desired_rows == 1 { 0 } else { t };
            distance_squared(
                row(trajectory.achieved, t, dim),
                row(trajectory.desired, d, dim),
            )
        })
        .collect();
    let mut r_grad = vec![0.0; states];
    for t in 1..states {
        r_grad[t] = r_dense[t] - r_dense[t - 1];
    }
    let mut ratio = vec![0.0; states];
    for t in 2..states {
        let (now, before) = (r_grad[t].abs(), r_grad[t - 1].abs());
        ratio[t] = if now < config.noise_floor && before < config.noise_floor {
            0.0
        } else {
            now / (before + config.epsilon)
        };
    }
    let mut p = vec![0.0; states];
    if states > 2 {
        let defined = &ratio[2..];
        let lo = defined.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = defined.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if hi > lo {
            for t in 2..states {
                p[t] = (ratio[t] - lo) / (hi - lo);
            }
        }
    }
    Ok(Extraction {
        r_dense,
        r_grad,
        ratio,
        p,
        peaks: Vec::new(),
        num_subgoals: config.num_subgoals,
    })
}

/// The sub-goals of one trajectory: its signals (see the module's doc) and up to K
/// peaks with their sub-goals, in time order. An error for a config out of range
/// ([`SubgoalError::Config`]), or input of the wrong sizes, with non-finite values, or
/// without the second space that [`SpaceRule::Other`] needs ([`SubgoalError::Input`]).
/// A trajectory of fewer than 3 states has no peaks.
pub fn extract(
    config: &ExtractionConfig,
    trajectory: &GoalTrajectory,
) -> Result<Extraction, SubgoalError> {
    if config.space_rule == SpaceRule::Other && trajectory.other.is_none() {
        return Err(SubgoalError::Input(
            "the space rule `other` needs the trajectory's second goal space".into(),
        ));
    }
    let mut extraction = signals(config, trajectory)?;
    let steps = choose_peaks(
        &extraction.ratio,
        config.min_ratio,
        config.min_separation,
        config.num_subgoals,
    );
    let dim = trajectory.dim;
    let start = row(trajectory.achieved, 0, dim);
    // The largest distance from the start over states 0..t (exclusive), per t.
    let mut moved_before = vec![0.0f64; extraction.ratio.len()];
    for t in 1..moved_before.len() {
        let previous = row(trajectory.achieved, t - 1, dim);
        moved_before[t] = moved_before[t - 1].max(distance_squared(previous, start).sqrt());
    }
    let mut peaks: Vec<Peak> = steps
        .iter()
        .enumerate()
        .map(|(rank, &step)| {
            // Peaks have step >= 2 (the ratio is 0 before).
            let state = match config.read_at {
                ReadAt::Vertex => step - 1,
                ReadAt::Spike => step,
            };
            let achieved = row(trajectory.achieved, state, dim).to_vec();
            let other = trajectory.other.map(|o| row(o, state, dim).to_vec());
            let achieved_moved = moved_before[step] > config.move_threshold;
            let space = match (config.space_rule, &other) {
                (SpaceRule::Achieved, _) | (SpaceRule::OtherUntilAchievedMoves, None) => {
                    SubgoalSpace::Achieved
                }
                (SpaceRule::Other, _) => SubgoalSpace::Other,
                (SpaceRule::OtherUntilAchievedMoves, Some(_)) => {
                    if achieved_moved {
                        SubgoalSpace::Achieved
                    } else {
                        SubgoalSpace::Other
                    }
                }
            };
            let subgoal = match space {
                SubgoalSpace::Achieved => achieved.clone(),
                SubgoalSpace::Other => other.clone().expect("checked above"),
            };
            Peak {
                step,
                state,
                rank,
                ratio: extraction.ratio[step],
                p: extraction.p[step],
                achieved,
                other,
                achieved_moved,
                space,
                subgoal,
            }
        })
        .collect();
    peaks.sort_by_key(|p| p.step);
    extraction.peaks = peaks;
    Ok(extraction)
}

/// Up to `k` peak steps of `ratio`, highest first: local maxima (above the step before,
/// at least the step after; the last step needs only the first) with ratio at least
/// `min_ratio` and above 0, greedily, none within `min_separation` steps of one taken.
pub fn choose_peaks(ratio: &[f64], min_ratio: f64, min_separation: usize, k: usize) -> Vec<usize> {
    let n = ratio.len();
    let mut candidates: Vec<usize> = (1..n)
        .filter(|&t| {
            let r = ratio[t];
            r > 0.0 && r >= min_ratio && r > ratio[t - 1] && (t + 1 == n || r >= ratio[t + 1])
        })
        .collect();
    // Highest first; equal ratios: the earlier step first (a stable sort keeps it).
    candidates.sort_by(|&a, &b| ratio[b].total_cmp(&ratio[a]));
    let mut chosen: Vec<usize> = Vec::with_capacity(k);
    for t in candidates {
        if chosen.len() == k {
            break;
        }
        if chosen.iter().all(|&s| s.abs_diff(t) >= min_separation) {
            chosen.push(t);
        }
    }
    chosen
}
