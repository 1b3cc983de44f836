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
    /// `her` (DDPG + HER), `ddpg` (no relabelling, the baseline), or a micro curriculum:
    /// `micro-g`, `micro-sg`, `alpha-mix` (see [`Algo`]).
    pub algo: Algo,
    pub ddpg: DdpgConfig,
    pub replay: ReplayConfig,
    pub normalizer: NormalizerConfig,
    pub exploration: ExplorationConfig,
    pub schedule: ScheduleConfig,
    pub curriculum: CurriculumConfig,
    /// The macro curriculum's stages (`mamic`; the others ignore it).
    pub stages: StagesConfig,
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

/// The learner's algorithm: DDPG with one of the curricula (`crate::curriculum`). Ordered
/// as declared (`ALL`): reports list methods in this order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algo {
    /// DDPG + HER: behaviour goals are the task's, batches relabelled by `replay.strategy`.
    Her,
    /// Plain DDPG: the task's goals, no relabelling.
    Ddpg,
    /// The micro curriculum with a mixture of HER goals and generated (GAN) goals.
    MicroG,
    /// The micro curriculum with a mixture of HER goals and the episodes' desired goals.
    MicroSg,
    /// The GAN-free control: behaviour goals from stored achieved goals (probability
    /// 1 - alpha) or the task's (alpha), HER relabelling.
    AlphaMix,
    /// MaMiC: the macro curriculum (sub-goals predicted from the start state by F, learnt
    /// in stages, `[stages]`) with the micro curriculum (micro-g) inside each stage.
    Mamic,
}

impl Algo {
    pub const ALL: [Algo; 6] = [
        Algo::Her,
        Algo::Ddpg,
        Algo::MicroG,
        Algo::MicroSg,
        Algo::AlphaMix,
        Algo::Mamic,
    ];

    /// The name in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Her => "her",
            Algo::Ddpg => "ddpg",
            Algo::MicroG => "micro-g",
            Algo::MicroSg => "micro-sg",
            Algo::AlphaMix => "alpha-mix",
            Algo::Mamic => "mamic",
        }
    }

    /// Parses a name; an unknown one is an error that lists the valid ones.
    pub fn from_name(name: &str) -> std::result::Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|a| a.name() == name)
            .ok_or_else(|| {
                let valid: Vec<&str> = Self::ALL.iter().map(|a| a.name()).collect();
                format!("unknown algorithm {name:?}; valid: {}", valid.join(", "))
            })
    }

    /// Whether the run has an alpha curriculum (goal pools, the alpha schedule, its
    /// metrics columns), i.e. is neither `her` nor `ddpg`.
    pub fn is_curriculum(self) -> bool {
        !matches!(self, Algo::Her | Algo::Ddpg)
    }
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

/// The macro curriculum's settings (`--algo mamic`; `shared/reference/MAMIC_SPEC.md`,
/// "Macro curriculum"). Training starts in stage 1 (the first sub-goal); the stage being
/// learnt moves on when the epoch's test episodes, pursuing the task through F's
/// sub-goals, reach its goal in at least `advance_success` of them for `advance_epochs`
/// epochs in a row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StagesConfig {
    /// The sub-goal model F (the `subgoals.safetensors` of `mamic extract`). Empty: `mamic
    /// train` prepares one (K = `subgoals`, from `demos` scripted demonstrations, cached).
    pub subgoal_model: String,
    /// K and the demonstrations of the F that `mamic train` prepares (the paper: 1000;
    /// about 200 are nearly as good).
    pub subgoals: usize,
    pub demos: usize,
    /// Where `mamic train` caches the demonstrations and F it prepares (relative paths
    /// from the working directory).
    pub cache_dir: String,
    pub advance_success: f64,
    pub advance_epochs: usize,
}

impl Default for StagesConfig {
    fn default() -> Self {
        StagesConfig {
            subgoal_model: String::new(),
            subgoals: 2,
            demos: 1000,
            cache_dir: "data/subgoals".into(),
            advance_success: 0.8,
            advance_epochs: 2,
        }
    }
}

/// The micro curriculum's settings (`micro-g`, `micro-sg`, `alpha-mix`; HER and DDPG
/// ignore them). Defaults: the MaMiC paper's where it says (200 GAN iterations after
/// every 100 DDPG updates, the GAN's sizes), mamic's where it is silent
/// (`shared/reference/MAMIC_SPEC.md`, "Micro curriculum").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CurriculumConfig {
    /// micro-g and micro-sg: the share of each sampled batch whose goals are relabelled
    /// (`replay.k` is HER's and alpha-mix's).
    pub relabel_share: f64,
    /// Of the relabelled rows, the share given HER goals (by `replay.strategy`); the
    /// others get generated goals (micro-g) or their episode's desired goal (micro-sg).
    pub her_share: f64,
    /// The final achieved goals and the desired goals of the most recent training
    /// episodes kept, each (the GAN's training data; alpha-mix's behaviour goals).
    pub pool_size: usize,
    /// The GAN trains `gan_iterations` iterations after every `gan_every_updates` DDPG
    /// updates.
    pub gan_every_updates: usize,
    pub gan_iterations: usize,
    /// alpha starts at `alpha_start` and rises by `alpha_step` (to at most 1) after
    /// `alpha_epochs` consecutive epochs whose success on the generated goals is at least
    /// `alpha_threshold`.
    pub alpha_start: f64,
    pub alpha_step: f64,
    pub alpha_threshold: f64,
    pub alpha_epochs: usize,
    /// What the threshold schedule judges: 0, the epoch's training episodes with a
    /// generated goal (acted with exploration noise); N > 0, N probe episodes per worker
    /// at each epoch's end, acted as test episodes are (no noise) towards freshly
    /// generated goals (MaMiC: through F's stages up to the one being learnt), neither
    /// stored nor pooled: "the success rate of the currently learned policy" on the
    /// GAN's goals, as the paper puts it, which the noise holds below the policy's own
    /// (docs/benchmarks.md, Fig. 5). Their success is the `probe_success` column.
    pub alpha_probe_episodes_per_worker: usize,
    /// How alpha moves: `threshold` (the schedule of the four fields above) or `omega`
    /// (OMEGA's automatic alpha from the goal pools, see [`AlphaRule`]).
    pub alpha: AlphaRule,
    /// `alpha = "omega"`: its beta (Pitis et al. 2020: -3); alpha = 1 / max(beta + the
    /// mean log density ratio of desired to achieved goals, 1).
    pub omega_beta: f64,
    /// `alpha = "omega"`: the Gaussian kernel bandwidth on standardised goals (0.1).
    pub omega_bandwidth: f64,
    /// `alpha = "omega"`: the most recent goals of each pool its densities are estimated
    /// from: the achieved goals of about the last epoch (the policy as it is, not as it
    /// was `pool_size` episodes ago), and a cost of omega_goals^2 kernel terms an epoch.
    pub omega_goals: usize,
    /// micro-g, micro-sg: whether the GAN's pool of achieved goals leaves out those
    /// lying outside the feasible region (objects fallen off the table), rather than
    /// clamping them onto its edges, where they pile up (docs/benchmarks.md, "the goal
    /// generator's tanh saturates"). Outside means beyond the region by more than
    /// `gan.margin` of its half-width or 1 cm, whichever is more (1 cm: the slack of an
    /// object resting on the table); the goals kept are clamped into the region.
    pub drop_off_region_goals: bool,
    /// The goal GAN (micro-g, micro-sg).
    pub gan: mamic_goalgan::GoalGanConfig,
}

/// `curriculum.alpha`: how an alpha curriculum's alpha moves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", try_from = "String")]
pub enum AlphaRule {
    /// From `alpha_start`, up by `alpha_step` after `alpha_epochs` consecutive epochs with
    /// success on the generated goals at least `alpha_threshold` (MaMiC's schedule).
    #[default]
    Threshold,
    /// OMEGA's automatic alpha (`mamic_goalgan::omega_alpha`), recomputed at each epoch's
    /// end from the pools' most recent `omega_goals` goals; `alpha_start` until the first.
    Omega,
}

impl AlphaRule {
    pub const ALL: [AlphaRule; 2] = [AlphaRule::Threshold, AlphaRule::Omega];

    pub fn name(self) -> &'static str {
        match self {
            AlphaRule::Threshold => "threshold",
            AlphaRule::Omega => "omega",
        }
    }
}

/// Parsing through a string (not serde's variant names) so that an unknown value names
/// its field and the valid values, wherever the config comes from.
impl TryFrom<String> for AlphaRule {
    type Error = String;
    fn try_from(name: String) -> std::result::Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|r| r.name() == name)
            .ok_or_else(|| {
                let valid: Vec<&str> = Self::ALL.iter().map(|r| r.name()).collect();
                format!(
                    "unknown alpha schedule {name:?} (curriculum.alpha); valid: {}",
                    valid.join(", ")
                )
            })
    }
}

impl CurriculumConfig {
    /// The range checks of the OMEGA fields, and probes asked of OMEGA (the others are
    /// in the tables of `TrainConfig::validate`).
    fn omega_problem(&self) -> Option<(&'static str, String)> {
        if !(self.omega_beta.is_finite() && self.omega_beta.abs() <= 1e3) {
            let why = format!("{} is not a number in [-1000, 1000]", self.omega_beta);
            return Some(("curriculum.omega_beta", why));
        }
        if !(self.omega_bandwidth.is_finite()
            && self.omega_bandwidth > 0.0
            && self.omega_bandwidth <= 1e3)
        {
            let why = format!("{} is not a number in (0, 1000]", self.omega_bandwidth);
            return Some(("curriculum.omega_bandwidth", why));
        }
        if !(1..=1 << 16).contains(&self.omega_goals) {
            let why = format!("{} is not in 1..=65536", self.omega_goals);
            return Some(("curriculum.omega_goals", why));
        }
        if self.alpha == AlphaRule::Omega && self.alpha_probe_episodes_per_worker > 0 {
            let why = format!(
                "{} probe episodes judge the threshold schedule, but curriculum.alpha is \"omega\", \
                 which judges no success; set it to 0 or curriculum.alpha to \"threshold\"",
                self.alpha_probe_episodes_per_worker
            );
            return Some(("curriculum.alpha_probe_episodes_per_worker", why));
        }
        None
    }
}

impl Default for CurriculumConfig {
    fn default() -> Self {
        CurriculumConfig {
            relabel_share: 0.8,
            her_share: 0.5,
            pool_size: 10_000,
            gan_every_updates: 100,
            gan_iterations: 200,
            alpha_start: 0.0,
            alpha_step: 0.1,
            alpha_threshold: 0.8,
            alpha_epochs: 3,
            alpha_probe_episodes_per_worker: 0,
            alpha: AlphaRule::Threshold,
            omega_beta: -3.0,
            omega_bandwidth: 0.1,
            omega_goals: 1000,
            drop_off_region_goals: false,
            gan: mamic_goalgan::GoalGanConfig::default(),
        }
    }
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
            curriculum: CurriculumConfig::default(),
            stages: StagesConfig::default(),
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
        let already_invalid = self.first_problem().is_some();
        let mut tree = match toml::Value::try_from(&*self) {
            Ok(tree) => tree,
            Err(e) => {
                // A field TOML cannot hold (a seed beyond 2^63 - 1) is named by validation.
                self.validate("command line")?;
                return Err(CoreError::Config {
                    origin: origin.clone(),
                    message: format!(
                        "the config cannot be written as TOML: {}",
                        one_line(&e.to_string())
                    ),
                });
            }
        };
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
        // A problem the config had before this assignment is not this assignment's: the
        // final validation reports it against its own origin.
        if !already_invalid {
            updated.validate(&origin)?;
        }
        *self = updated;
        Ok(())
    }

    /// Range checks serde cannot express.
    pub fn validate(&self, origin: &str) -> Result<()> {
        self.first_problem().map_or(Ok(()), |(field, why)| {
            Err(CoreError::Config {
                origin: origin.into(),
                message: format!("field `{field}`: {why}"),
            })
        })
    }

    /// The first field out of its range, and why; every numeric field has one.
    fn first_problem(&self) -> Option<(String, String)> {
        self.first_problem_of_sections()
            .or_else(|| self.curriculum.omega_problem())
            .map(|(field, why)| (field.to_string(), why))
            .or_else(|| {
                // The GAN's own checks, its fields named by their place in the tree.
                match self.curriculum.gan.validate() {
                    Err(mamic_goalgan::GoalGanError::Config { field, message }) => {
                        Some((format!("curriculum.gan.{field}"), message))
                    }
                    Err(other) => Some(("curriculum.gan".into(), other.to_string())),
                    Ok(()) => None,
                }
            })
    }

    fn first_problem_of_sections(&self) -> Option<(&'static str, String)> {
        if mamic_sim::SceneKind::from_name(&self.scene.name).is_err() {
            let why = format!(
                "unknown scene {:?} (`mamic scenes` lists them)",
                self.scene.name
            );
            return Some(("scene.name", why));
        }
        if mamic_sim::AirGoals::from_name(&self.scene.air_goals).is_err() {
            let why = format!("{:?} is not `half` or `always`", self.scene.air_goals);
            return Some(("scene.air_goals", why));
        }
        if parse_device(&self.run.device).is_none() {
            let why = format!("{:?} is not `cpu`, `cuda` or `cuda:N`", self.run.device);
            return Some(("run.device", why));
        }
        let (d, r, n, e, s, run) = (
            &self.ddpg,
            &self.replay,
            &self.normalizer,
            &self.exploration,
            &self.schedule,
            &self.run,
        );
        let c = &self.curriculum;
        let counts: [(&'static str, usize, usize, usize); 20] = [
            ("ddpg.hidden_layers", d.hidden_layers, 1, 64),
            ("ddpg.hidden_units", d.hidden_units, 1, 1 << 16),
            ("ddpg.batch_size", d.batch_size, 1, 1 << 24),
            (
                "replay.buffer_size",
                r.buffer_size,
                mamic_sim::env::MAX_EPISODE_STEPS,
                1 << 32,
            ),
            ("schedule.epochs", s.epochs, 1, 1 << 20),
            ("schedule.cycles_per_epoch", s.cycles_per_epoch, 1, 1 << 20),
            (
                "schedule.episodes_per_worker",
                s.episodes_per_worker,
                1,
                1 << 16,
            ),
            (
                "schedule.updates_per_cycle",
                s.updates_per_cycle,
                1,
                1 << 20,
            ),
            (
                "schedule.test_episodes_per_worker",
                s.test_episodes_per_worker,
                1,
                1 << 16,
            ),
            ("curriculum.pool_size", c.pool_size, 1, 1 << 24),
            (
                "curriculum.gan_every_updates",
                c.gan_every_updates,
                1,
                1 << 20,
            ),
            ("curriculum.gan_iterations", c.gan_iterations, 1, 1 << 20),
            ("curriculum.alpha_epochs", c.alpha_epochs, 1, 1 << 20),
            (
                "curriculum.alpha_probe_episodes_per_worker",
                c.alpha_probe_episodes_per_worker,
                0,
                1 << 16,
            ),
            ("stages.advance_epochs", self.stages.advance_epochs, 1, 1 << 20),
            ("stages.subgoals", self.stages.subgoals, 1, 16),
            ("stages.demos", self.stages.demos, 2, 1 << 20),
            ("run.workers", run.workers, 1, 1 << 16),
            ("run.torch_threads", run.torch_threads, 1, 1024),
            // TOML integers are signed 64-bit: config.toml must be able to hold the seed.
            (
                "run.seed",
                usize::try_from(run.seed).unwrap_or(usize::MAX),
                0,
                i64::MAX as usize,
            ),
        ];
        for (field, value, lo, hi) in counts {
            if value < lo || value > hi {
                let why = match field {
                    "run.workers" if value == 0 => {
                        "must be at least 1 (it is not taken from the core count: results depend on it)".to_string()
                    }
                    "run.seed" => format!("{} is above 2^63 - 1, the largest integer a TOML file holds", run.seed),
                    _ => format!("{value} is not in {lo}..={hi}"),
                };
                return Some((field, why));
            }
        }
        // (field, value, lowest, highest, lowest allowed itself?)
        let reals: [(&'static str, f64, f64, f64, bool); 17] = [
            ("ddpg.actor_lr", d.actor_lr, 0.0, 1.0, false),
            ("ddpg.critic_lr", d.critic_lr, 0.0, 1.0, false),
            ("ddpg.gamma", d.gamma, 0.0, 1.0 - f64::EPSILON, true),
            ("ddpg.polyak", d.polyak, 0.0, 1.0, true),
            ("ddpg.action_l2", d.action_l2, 0.0, 1e6, true),
            ("replay.k", r.k, 0.0, 1e6, true),
            ("normalizer.clip_obs", n.clip_obs, 0.0, f64::MAX, false),
            ("normalizer.eps", n.eps, 0.0, f64::MAX, false),
            ("normalizer.clip", n.clip, 0.0, f64::MAX, false),
            ("exploration.random_eps", e.random_eps, 0.0, 1.0, true),
            ("exploration.noise_eps", e.noise_eps, 0.0, 1e6, true),
            ("curriculum.relabel_share", c.relabel_share, 0.0, 1.0, true),
            ("curriculum.her_share", c.her_share, 0.0, 1.0, true),
            ("curriculum.alpha_start", c.alpha_start, 0.0, 1.0, true),
            ("curriculum.alpha_step", c.alpha_step, 0.0, 1.0, true),
            (
                "curriculum.alpha_threshold",
                c.alpha_threshold,
                0.0,
                1.0,
                true,
            ),
            (
                "stages.advance_success",
                self.stages.advance_success,
                0.0,
                1.0,
                true,
            ),
        ];
        for (field, value, lo, hi, lo_allowed) in reals {
            let above_lo = if lo_allowed { value >= lo } else { value > lo };
            if !(value.is_finite() && above_lo && value <= hi) {
                let open = if lo_allowed { "[" } else { "(" };
                let hi_text = if hi == f64::MAX {
                    "inf)".to_string()
                } else {
                    format!("{hi}]")
                };
                return Some((
                    field,
                    format!("{value} is not a number in {open}{lo}, {hi_text}"),
                ));
            }
        }
        None
    }

    /// Refuses, before anything is allocated, a run whose buffers would not fit in the
    /// memory this machine has free (`available_bytes`), saying how much it would need.
    /// `observation_size` is the scene's. The estimate errs high; it is not a budget.
    pub fn check_memory(&self, observation_size: usize, available_bytes: u64) -> Result<()> {
        let need = self.memory_estimate(observation_size);
        if need > available_bytes as f64 {
            let gib = |b: f64| b / f64::from(1u32 << 30);
            return Err(CoreError::TooLarge(format!(
                    "this run would need about {:.1} GiB of memory (replay buffer, rollouts of {} workers, \
                     networks of {} x {} units, batches of {}); {:.1} GiB are available",
                    gib(need),
                    self.run.workers,
                    self.ddpg.hidden_layers,
                    self.ddpg.hidden_units,
                    self.ddpg.batch_size,
                    gib(available_bytes as f64)
            )));
        }
        Ok(())
    }

    /// Bytes the run's largest buffers take, roughly (from the sizes of the arrays).
    fn memory_estimate(&self, observation_size: usize) -> f64 {
        const GOAL: f64 = 3.0;
        const ACTION: f64 = 4.0;
        let steps = mamic_sim::env::MAX_EPISODE_STEPS as f64;
        let obs = observation_size as f64;
        // One transition as stored: observation f32, achieved and desired goal f64, action f32.
        let transition = 4.0 * obs + 16.0 * GOAL + 4.0 * ACTION;
        let replay = self.replay.buffer_size as f64 * transition;
        let workers = self.run.workers as f64;
        // Per worker: its world (measured about 0.1 MB), and each round's episodes held
        // about three times over (the episodes, the relabelled batch, the buffer's copy).
        let episodes = workers
            * self
                .schedule
                .episodes_per_worker
                .max(self.schedule.test_episodes_per_worker) as f64;
        let rollouts = workers * 0.25e6 + 3.0 * episodes * (steps + 1.0) * transition;
        let (layers, units) = (
            self.ddpg.hidden_layers as f64,
            self.ddpg.hidden_units as f64,
        );
        let input = obs + 2.0 * GOAL + ACTION;
        let parameters = (input + units) * units + (layers - 1.0).max(0.0) * units * units;
        // Four networks (actor, critic, their targets), Adam's two moments for two of them.
        let networks = 4.0 * 8.0 * parameters;
        // A batch's activations and gradients through both networks, several times over.
        let batch = 16.0 * 4.0 * self.ddpg.batch_size as f64 * (layers * units + input);
        // The curriculum's two goal pools, f64 goals (the GAN itself is small).
        let pools = if self.algo.is_curriculum() {
            2.0 * self.curriculum.pool_size as f64 * 8.0 * GOAL
        } else {
            0.0
        };
        replay + rollouts + networks + batch + pools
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
