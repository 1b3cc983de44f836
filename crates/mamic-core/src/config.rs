//! One typed config tree for a training run. Defaults are the baselines' (Plappert et
//! al. 2018, `FETCH_SPEC.md` §2.1); a TOML file and `--set section.field=value`
//! overrides change any of it, and unknown fields or wrong types are errors that name
//! the field.
use crate::error::{CoreError, Result};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    pub scene: SceneSection,
    /// `her` (DDPG + HER) or `ddpg` (no relabelling, the baseline).
    pub algo: Algo,
    pub ddpg: DdpgConfig,
    pub replay: ReplayConfig,
    pub normalizer: NormalizerConfig,
    pub exploration: ExplorationConfig,
    pub schedule: ScheduleConfig,
    pub run: RunSection,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneSection {
    /// A mamic-sim scene name (`mamic scenes` lists them).
    pub name: String,
    /// pick_and_place only: `half` or `always`.
    pub air_goals: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    Her,
    Ddpg,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DdpgConfig {
    pub hidden_layers: usize,
    pub hidden_units: usize,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub gamma: f64,
    /// target <- polyak * target + (1 - polyak) * main, once per cycle.
    pub polyak: f64,
    /// Weight of mean((pi / max_u)^2) in the actor loss.
    pub action_l2: f64,
    pub batch_size: usize,
    /// Clip critic targets to [-1 / (1 - gamma), 0].
    pub clip_return: bool,
    /// Arithmetic of the networks' matrix multiplies: `f32`, or `bf16` (bfloat16 inputs
    /// and weights, float32 parameters, optimiser and losses), several times faster on
    /// CPUs with AMX or AVX512-BF16.
    pub matmul_precision: MatmulPrecision,
    /// Which library computes the float32 matrix products on the CPU: `libtorch` (its
    /// BLAS, MKL), `gemm` (the `gemm` crate, one thread per product), or `auto`: the
    /// `gemm` crate on x86-64 CPUs without AVX-512 when each product gets one thread
    /// (1 to 3 torch threads), where it is the faster one (`cpu_gemm`), else libtorch.
    pub cpu_matmul: CpuMatmul,
}

pub use mamic_nn::CpuMatmul;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MatmulPrecision {
    F32,
    Bf16,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReplayStrategy {
    /// A goal achieved later in the same episode (baselines' `future`).
    Future,
    /// The episode's final achieved goal.
    Final,
    /// Any goal achieved in the same episode.
    Episode,
    /// No relabelling.
    None,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayConfig {
    /// Transitions kept (stored as whole episodes; random replacement once full).
    pub buffer_size: usize,
    pub strategy: ReplayStrategy,
    /// Relabelled share = 1 - 1 / (1 + k).
    pub k: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NormalizerConfig {
    /// Raw observations and goals are clipped to +-clip_obs first.
    pub clip_obs: f64,
    pub eps: f64,
    /// Normalised values are clipped to +-clip.
    pub clip: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExplorationConfig {
    /// Probability of a uniformly random action.
    pub random_eps: f64,
    /// Gaussian noise std (fraction of max_u), added before the random swap.
    pub noise_eps: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScheduleConfig {
    pub epochs: usize,
    pub cycles_per_epoch: usize,
    /// Training episodes per rollout worker per cycle.
    pub episodes_per_worker: usize,
    pub updates_per_cycle: usize,
    /// Deterministic test episodes per worker per epoch.
    pub test_episodes_per_worker: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSection {
    pub seed: u64,
    /// Rollout workers (environments stepped in parallel). Results depend on it, so it is
    /// never taken from the machine: the presets set 8 (`assets/presets/recipe.toml`).
    pub workers: usize,
    /// Threads libtorch may use (1 is fastest while physics runs beside it).
    pub torch_threads: usize,
    /// `cpu` or `cuda` (`cuda:N` for a given GPU).
    pub device: String,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            scene: SceneSection::default(),
            algo: Algo::Her,
            ddpg: DdpgConfig::default(),
            replay: ReplayConfig::default(),
            normalizer: NormalizerConfig::default(),
            exploration: ExplorationConfig::default(),
            schedule: ScheduleConfig::default(),
            run: RunSection::default(),
        }
    }
}

impl Default for SceneSection {
    fn default() -> Self {
        SceneSection {
            name: "receptor".into(),
            air_goals: "half".into(),
        }
    }
}

impl Default for DdpgConfig {
    fn default() -> Self {
        DdpgConfig {
            hidden_layers: 3,
            hidden_units: 256,
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            gamma: 0.98,
            polyak: 0.95,
            action_l2: 1.0,
            batch_size: 256,
            clip_return: true,
            matmul_precision: MatmulPrecision::F32,
            cpu_matmul: CpuMatmul::Auto,
        }
    }
}

impl Default for ReplayConfig {
    fn default() -> Self {
        ReplayConfig {
            buffer_size: 1_000_000,
            strategy: ReplayStrategy::Future,
            k: 4.0,
        }
    }
}

impl Default for NormalizerConfig {
    fn default() -> Self {
        NormalizerConfig {
            clip_obs: 200.0,
            eps: 0.01,
            clip: 5.0,
        }
    }
}

impl Default for ExplorationConfig {
    fn default() -> Self {
        ExplorationConfig {
            random_eps: 0.3,
            noise_eps: 0.2,
        }
    }
}

impl Default for ScheduleConfig {
    fn default() -> Self {
        ScheduleConfig {
            epochs: 50,
            cycles_per_epoch: 50,
            episodes_per_worker: 2,
            updates_per_cycle: 40,
            test_episodes_per_worker: 10,
        }
    }
}

impl Default for RunSection {
    fn default() -> Self {
        RunSection {
            seed: 0,
            // The baselines' single-CPU setting (one worker of 2 episodes per cycle).
            workers: 1,
            torch_threads: 1,
            device: "cpu".into(),
        }
    }
}

/// What a `run.device` names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeviceName {
    Cpu,
    /// A CUDA device by index ("cuda" is "cuda:0").
    Cuda(usize),
}

/// Parses `cpu`, `cuda` or `cuda:N`; None if `name` is none of these.
pub fn parse_device(name: &str) -> Option<DeviceName> {
    match name {
        "cpu" => Some(DeviceName::Cpu),
        "cuda" => Some(DeviceName::Cuda(0)),
        other => other
            .strip_prefix("cuda:")?
            .parse()
            .ok()
            .map(DeviceName::Cuda),
    }
}

impl TrainConfig {
    /// The built-in defaults (the baselines' hyper-parameters) for one scene; what
    /// `mamic train` runs without --config is the scene's preset (`crate::presets`).
    pub fn for_scene(name: &str) -> Self {
        let mut c = TrainConfig::default();
        c.scene.name = name.to_string();
        c
    }

    /// Parses a TOML document; `origin` (a file name) is quoted in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self> {
        let config: TrainConfig = toml::from_str(text).map_err(|e| CoreError::Config {
            origin: origin.into(),
            message: one_line(&e.to_string()),
        })?;
        config.validate(origin)?;
        Ok(config)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config always serialises")
    }

    /// Applies `section.field=value` (the value in TOML syntax; bare words are strings).
    pub fn set(&mut self, assignment: &str) -> Result<()> {
        let origin = format!("--set {assignment}");
        let (path, raw) = assignment
            .split_once('=')
            .ok_or_else(|| CoreError::Config {
                origin: origin.clone(),
                message: "expected section.field=value".into(),
            })?;
        let path = path.trim();
        let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
            Ok(mut t) => t.remove("v").expect("parsed key"),
            Err(_) => toml::Value::String(raw.trim().to_string()),
        };
        let mut tree = toml::Value::try_from(&*self).expect("a config always serialises");
        let mut node = &mut tree;
        let keys: Vec<&str> = path.split('.').collect();
        for (i, key) in keys.iter().enumerate() {
            let table = node.as_table_mut().ok_or_else(|| CoreError::Config {
                origin: origin.clone(),
                message: format!("`{}` is not a section", keys[..i].join(".")),
            })?;
            if !table.contains_key(*key) {
                return Err(CoreError::Config {
                    origin: origin.clone(),
                    message: format!("unknown field `{path}`"),
                });
            }
            if i + 1 == keys.len() {
                table.insert(key.to_string(), value.clone());
                break;
            }
            node = table.get_mut(*key).expect("checked");
        }
        let updated: TrainConfig =
            tree.try_into()
                .map_err(|e: toml::de::Error| CoreError::Config {
                    origin: origin.clone(),
                    message: format!("field `{path}`: {}", one_line(&e.to_string())),
                })?;
        updated.validate(&origin)?;
        *self = updated;
        Ok(())
    }

    /// Range checks serde cannot express.
    pub fn validate(&self, origin: &str) -> Result<()> {
        let bad = |field: &str, why: String| {
            Err(CoreError::Config {
                origin: origin.into(),
                message: format!("field `{field}`: {why}"),
            })
        };
        if mamic_sim::SceneKind::from_name(&self.scene.name).is_err() {
            return bad(
                "scene.name",
                format!(
                    "unknown scene {:?} (`mamic scenes` lists them)",
                    self.scene.name
                ),
            );
        }
        if mamic_sim::AirGoals::from_name(&self.scene.air_goals).is_err() {
            return bad(
                "scene.air_goals",
                format!("{:?} is not `half` or `always`", self.scene.air_goals),
            );
        }
        let d = &self.ddpg;
        if d.hidden_layers == 0 || d.hidden_units == 0 {
            return bad(
                "ddpg.hidden_layers",
                "the networks need at least one hidden layer of at least one unit".into(),
            );
        }
        if !(0.0..1.0).contains(&d.gamma) {
            return bad("ddpg.gamma", format!("{} is not in [0, 1)", d.gamma));
        }
        if !(0.0..=1.0).contains(&d.polyak) {
            return bad("ddpg.polyak", format!("{} is not in [0, 1]", d.polyak));
        }
        if d.batch_size == 0 {
            return bad("ddpg.batch_size", "must be at least 1".into());
        }
        if !(d.actor_lr > 0.0 && d.critic_lr > 0.0) {
            return bad("ddpg.actor_lr", "learning rates must be positive".into());
        }
        if self.replay.k < 0.0 || !self.replay.k.is_finite() {
            return bad(
                "replay.k",
                format!("{} is not a non-negative number", self.replay.k),
            );
        }
        if self.replay.buffer_size < mamic_sim::env::MAX_EPISODE_STEPS {
            return bad(
                "replay.buffer_size",
                format!("{} cannot hold one episode", self.replay.buffer_size),
            );
        }
        let e = &self.exploration;
        if !(0.0..=1.0).contains(&e.random_eps) || e.noise_eps < 0.0 {
            return bad(
                "exploration.random_eps",
                "random_eps must be in [0, 1] and noise_eps >= 0".into(),
            );
        }
        let s = &self.schedule;
        if s.cycles_per_epoch == 0 || s.episodes_per_worker == 0 {
            return bad(
                "schedule.cycles_per_epoch",
                "cycles and episodes per worker must be at least 1".into(),
            );
        }
        if self.run.workers == 0 {
            return bad(
                "run.workers",
                "must be at least 1 (it is not taken from the core count: results depend on it)"
                    .into(),
            );
        }
        if self.run.torch_threads == 0 {
            return bad("run.torch_threads", "must be at least 1".into());
        }
        if parse_device(&self.run.device).is_none() {
            return bad(
                "run.device",
                format!("{:?} is not `cpu`, `cuda` or `cuda:N`", self.run.device),
            );
        }
        Ok(())
    }

    /// The relabelled share of a batch (0 with plain DDPG).
    pub fn relabel_probability(&self) -> f64 {
        if self.algo == Algo::Ddpg || self.replay.strategy == ReplayStrategy::None {
            0.0
        } else {
            1.0 - 1.0 / (1.0 + self.replay.k)
        }
    }

    pub fn scene_config(&self) -> mamic_sim::SceneConfig {
        let kind = mamic_sim::SceneKind::from_name(&self.scene.name).expect("validated");
        let air = mamic_sim::AirGoals::from_name(&self.scene.air_goals).expect("validated");
        mamic_sim::SceneConfig::new(kind).with_air_goals(air)
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
