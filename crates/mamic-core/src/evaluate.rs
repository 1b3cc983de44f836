//! Evaluation: deterministic episodes towards the task's own goals, acted as a deployed
//! policy acts (no exploration noise), with success judged at the last step. The
//! trainer's test phase, `mamic eval` and Python's `mamic.evaluate` (through `mamic
//! eval --json`) all run this one function, so their figures mean the same thing.
use crate::ddpg::Ddpg;
use crate::error::Result;
use crate::goals::BehaviourGoals;
use crate::rollout::RolloutWorkers;
use mamic_sim::vec_env::VecEnv;
use mamic_sim::GoalEnv;
use mamic_util::rng::Rng;

/// What an evaluation measured.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    pub episodes: usize,
    pub successes: usize,
    /// Mean Q(o, g, u) of the actions taken (NaN unless asked for).
    pub mean_q: f64,
    /// Staged episodes (MaMiC): per sub-goal stage s, the episodes that reached its goal
    /// (ended in a later stage); empty otherwise.
    pub subgoals_reached: Vec<usize>,
}

impl Evaluation {
    /// The share of episodes that ended in success (NaN for no episodes).
    pub fn success_rate(&self) -> f64 {
        if self.episodes == 0 {
            f64::NAN
        } else {
            self.successes as f64 / self.episodes as f64
        }
    }
}

/// Runs one deterministic episode per seed, its goals chosen by `goals` (the task's own,
/// `goals::TaskGoals`, or the stages of a staged policy, which pursue the task's goal
/// through sub-goals predicted from the start state alone), `workers.len()` at a time (episode i on env
/// i % workers.len(), reset with `seeds[i]`); the seed count must be a multiple of the
/// worker count. With `with_q` the critic is evaluated on every action (the mean over
/// rounds is reported). `observe` sees the environments after each reset and each step
/// (a recorder takes snapshots there). `rng` is handed to the rollouts, which draw
/// nothing from it without exploration.
pub fn evaluate<E: GoalEnv>(
    agent: &Ddpg,
    workers: &mut RolloutWorkers<E>,
    seeds: &[u64],
    goals: &mut dyn BehaviourGoals,
    with_q: bool,
    rng: &mut Rng,
    mut observe: Option<&mut dyn FnMut(&VecEnv<E>)>,
) -> Result<Evaluation> {
    let n = workers.len();
    assert!(
        n > 0 && seeds.len() % n == 0,
        "{} seeds for {n} workers",
        seeds.len()
    );
    let (mut successes, mut q_sum) = (0usize, 0.0);
    let mut subgoals_reached: Vec<usize> = Vec::new();
    let rounds = seeds.len() / n;
    for round in seeds.chunks_exact(n) {
        // A reborrow for this round (`as_deref_mut` would tie it to the whole loop).
        let observe_round: Option<&mut dyn FnMut(&VecEnv<E>)> = match observe {
            Some(ref mut f) => Some(&mut **f),
            None => None,
        };
        let result = workers.run(
            agent,
            round,
            goals,
            None,
            with_q,
            rng,
            observe_round,
        )?;
        successes += result.episodes.iter().filter(|e| e.success).count();
        for stages in result.episodes.iter().filter_map(|e| e.stages.as_ref()) {
            subgoals_reached.resize(stages.spaces.len(), 0);
            for reached in &mut subgoals_reached[..stages.reached] {
                *reached += 1;
            }
        }
        q_sum += result.mean_q;
    }
    Ok(Evaluation {
        episodes: seeds.len(),
        successes,
        mean_q: if rounds == 0 {
            f64::NAN
        } else {
            q_sum / rounds as f64
        },
        subgoals_reached,
    })
}
