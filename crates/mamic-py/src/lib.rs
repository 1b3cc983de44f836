//! `mamic._mamic`: the Rust side of the Python module. It exposes mamic-sim's goal envs
//! with numpy in and out and no per-element Python work; `python/mamic` wraps them as
//! gymnasium environments. It links no libtorch: importing mamic needs no PyTorch.

/// Rust-side allocations of the module (Rapier's, every physics step) go to mimalloc, as
/// in the `mamic` binary: glibc malloc made the env threads contend.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use mamic_io::render::{render_rgb, RenderOptions};
use mamic_sim::env::{compute_reward_batch, ACTION_SIZE};
use mamic_sim::scene::SceneParams;
use mamic_sim::vec_env::VecEnv;
use mamic_sim::{AirGoals, FetchEnv, GoalEnv, GoalObs, RewardInfo, SceneConfig, SceneKind};
use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray3, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyComplex, PyString, PyTuple};

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn scene_config(scene: &str, air_goals: &str) -> PyResult<SceneConfig> {
    let kind = SceneKind::from_name(scene).map_err(value_error)?;
    let air = AirGoals::from_name(air_goals).map_err(value_error)?;
    Ok(SceneConfig::new(kind).with_air_goals(air))
}

/// What is complex in `value`, if anything: itself (a Python or numpy complex number, a
/// complex numpy array: its dtype) or an element of it (a list, tuple or object array
/// with a complex number `depth` levels down). Converting those to floats would drop
/// their imaginary parts without a word (numpy's complex scalars convert, with a warning).
fn complex_part(value: &Bound<'_, PyAny>, depth: usize) -> Option<String> {
    complex_type(value, depth).map(|(name, inside)| {
        if inside {
            format!("an element of type {name}")
        } else {
            name
        }
    })
}

/// The complex type found in `value`, and whether it is an element's.
fn complex_type(value: &Bound<'_, PyAny>, depth: usize) -> Option<(String, bool)> {
    if value.is_instance_of::<PyComplex>() {
        let name = value.get_type().name().map(|n| n.to_string());
        return Some((name.unwrap_or_default(), false));
    }
    let dtype = value.getattr("dtype").ok();
    let kind = dtype
        .as_ref()
        .and_then(|d| d.getattr("kind").ok())
        .and_then(|k| k.extract::<String>().ok());
    match kind.as_deref() {
        Some("c") => return Some((dtype?.to_string(), false)),
        // A numeric array or scalar has no complex element.
        Some(k) if k != "O" => return None,
        _ => {}
    }
    if depth == 0 || value.is_instance_of::<PyString>() {
        return None;
    }
    let (name, _) = value
        .try_iter()
        .ok()?
        .flatten()
        .find_map(|item| complex_type(&item, depth - 1))?;
    Some((name, true))
}

/// Reads a float array (float32 or float64, any layout) of exactly `shape`; complex
/// numbers are refused.
fn float_array(value: &Bound<'_, PyAny>, shape: &[usize], what: &str) -> PyResult<Vec<f64>> {
    let shape_text = format!(
        "({})",
        shape
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join(", ")
            + if shape.len() == 1 { "," } else { "" }
    );
    if let Some(complex) = complex_part(value, shape.len()) {
        return Err(PyValueError::new_err(format!(
            "{what} must be real: a float32 or float64 array of shape {shape_text}; got {complex}"
        )));
    }
    let (got_shape, values): (Vec<usize>, Vec<f64>) =
        if let Ok(a) = value.extract::<PyReadonlyArrayDyn<'_, f64>>() {
            (a.shape().to_vec(), a.as_array().iter().copied().collect())
        } else if let Ok(a) = value.extract::<PyReadonlyArrayDyn<'_, f32>>() {
            (
                a.shape().to_vec(),
                a.as_array().iter().map(|&x| x as f64).collect(),
            )
        } else if let Ok(v) = value.extract::<Vec<f64>>() {
            (vec![v.len()], v)
        } else {
            let type_name = value
                .get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default();
            let dtype = value
                .getattr("dtype")
                .map(|d| d.to_string())
                .unwrap_or(type_name);
            return Err(PyValueError::new_err(format!(
                "{what} must be a float32 or float64 array of shape {shape_text}; got {dtype}"
            )));
        };
    if got_shape != shape {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape {shape_text}; got shape {got_shape:?}"
        )));
    }
    if let Some(i) = values.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{what} must be finite; element {i} is {}",
            values[i]
        )));
    }
    Ok(values)
}

/// (observation, achieved_goal, desired_goal) as numpy float64 arrays.
fn obs_arrays<'py>(
    py: Python<'py>,
    obs: &GoalObs,
) -> (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
) {
    (
        PyArray1::from_slice(py, &obs.observation),
        PyArray1::from_slice(py, &obs.achieved_goal),
        PyArray1::from_slice(py, &obs.desired_goal),
    )
}

/// Geometry a front end needs to build observation and goal spaces.
#[pyclass(module = "mamic._mamic", frozen)]
struct SceneInfo {
    #[pyo3(get)]
    name: String,
    #[pyo3(get)]
    observation_size: usize,
    #[pyo3(get)]
    max_episode_steps: usize,
    #[pyo3(get)]
    distance_threshold: f64,
    #[pyo3(get)]
    has_receptor: bool,
}

/// One environment.
#[pyclass(module = "mamic._mamic", name = "Env")]
struct PyEnv {
    env: FetchEnv,
    render: RenderOptions,
}

#[pymethods]
impl PyEnv {
    #[new]
    #[pyo3(signature = (scene, air_goals = "half", width = 480, height = 360))]
    fn new(scene: &str, air_goals: &str, width: u32, height: u32) -> PyResult<Self> {
        let render = RenderOptions {
            width,
            height,
            ..RenderOptions::default()
        };
        if let Some(why) = render.size_problem() {
            return Err(PyValueError::new_err(format!("render size {why}")));
        }
        let env = FetchEnv::new(scene_config(scene, air_goals)?);
        Ok(PyEnv { env, render })
    }

    fn info(&self) -> SceneInfo {
        scene_info(&self.env)
    }

    /// Returns (observation, achieved_goal, desired_goal).
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> Bound<'py, PyTuple> {
        let obs = self.env.reset(seed);
        let (o, a, d) = obs_arrays(py, &obs);
        PyTuple::new(py, [o.into_any(), a.into_any(), d.into_any()]).expect("a tuple of three")
    }

    /// Returns (observation, achieved_goal, desired_goal, reward, terminated, truncated,
    /// is_success, receptor_activated or None).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let a = float_array(action, &[ACTION_SIZE], "action")?;
        let step = self
            .env
            .step(&a)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let (o, ag, dg) = obs_arrays(py, &step.obs);
        let items: [Bound<'py, PyAny>; 8] = [
            o.into_any(),
            ag.into_any(),
            dg.into_any(),
            step.reward.into_pyobject(py)?.into_any(),
            pyo3::types::PyBool::new(py, step.terminated)
                .to_owned()
                .into_any(),
            pyo3::types::PyBool::new(py, step.truncated)
                .to_owned()
                .into_any(),
            pyo3::types::PyBool::new(py, step.info.is_success)
                .to_owned()
                .into_any(),
            step.info.receptor_activated.into_pyobject(py)?.into_any(),
        ];
        PyTuple::new(py, items)
    }

    /// The scene as a picture: uint8 array (height, width, 3).
    fn render<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let image = render_rgb(&self.env.snapshot(), &self.render);
        let (h, w) = (image.height as usize, image.width as usize);
        image.pixels.into_pyarray(py).reshape([h, w, 3])
    }
}

fn scene_info(env: &FetchEnv) -> SceneInfo {
    SceneInfo {
        name: env.config().label(),
        observation_size: env.observation_size(),
        max_episode_steps: env.max_episode_steps(),
        distance_threshold: env.params().distance_threshold,
        has_receptor: env.kind() == SceneKind::Receptor,
    }
}

/// N environments stepped together on threads; arrays are (N, ...). Envs are not reset
/// automatically: `reset_done` resets the given ones (the gymnasium wrapper does autoreset).
#[pyclass(module = "mamic._mamic", name = "VecEnv")]
struct PyVecEnv {
    envs: VecEnv,
}

impl PyVecEnv {
    fn stacked<'py>(&self, py: Python<'py>, obs: &[GoalObs]) -> PyResult<[Bound<'py, PyAny>; 3]> {
        let n = obs.len();
        let size = self.envs.observation_size();
        let o: Vec<f64> = obs
            .iter()
            .flat_map(|g| g.observation.iter().copied())
            .collect();
        let a: Vec<f64> = obs.iter().flat_map(|g| g.achieved_goal).collect();
        let d: Vec<f64> = obs.iter().flat_map(|g| g.desired_goal).collect();
        let to2 = |v: Vec<f64>, cols: usize| -> PyResult<Bound<'py, PyAny>> {
            Ok(Array2::from_shape_vec((n, cols), v)
                .map_err(value_error)?
                .into_pyarray(py)
                .into_any())
        };
        Ok([to2(o, size)?, to2(a, 3)?, to2(d, 3)?])
    }
}

#[pymethods]
impl PyVecEnv {
    #[new]
    #[pyo3(signature = (scene, num_envs, threads = 0, air_goals = "half"))]
    fn new(scene: &str, num_envs: usize, threads: usize, air_goals: &str) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        let threads = if threads == 0 {
            mamic_util::available_cores()
        } else {
            threads
        };
        Ok(PyVecEnv {
            envs: VecEnv::new(
                &scene_config(scene, air_goals)?,
                num_envs,
                threads.min(num_envs),
            ),
        })
    }

    fn info(&self) -> SceneInfo {
        scene_info(&self.envs.envs()[0])
    }

    /// Resets every env (env i with derive_seed(seed, i) when a seed is given).
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyTuple>> {
        let obs = self.envs.reset(seed);
        PyTuple::new(py, self.stacked(py, &obs)?)
    }

    /// Resets the envs whose mask entry is true; returns the stacked observations of all.
    fn reset_done<'py>(
        &mut self,
        py: Python<'py>,
        mask: Vec<bool>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        if mask.len() != self.envs.len() {
            return Err(PyValueError::new_err(format!(
                "mask must have {} entries; got {}",
                self.envs.len(),
                mask.len()
            )));
        }
        let envs = &mut self.envs;
        let reset = py.detach(|| envs.reset_where(&mask));
        let obs: Vec<GoalObs> = reset
            .into_iter()
            .zip(self.envs.envs())
            .map(|(obs, env)| obs.unwrap_or_else(|| env.observe()))
            .collect();
        PyTuple::new(py, self.stacked(py, &obs)?)
    }

    /// Reseeds env i with derive_seed(seed, i) and resets it.
    fn reset_seeded<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Bound<'py, PyTuple>> {
        let envs = &mut self.envs;
        let obs = py.detach(|| envs.reset(Some(seed)));
        PyTuple::new(py, self.stacked(py, &obs)?)
    }

    /// Steps every env with actions (N, 4), the GIL released while physics runs. Returns
    /// (observation, achieved_goal, desired_goal, reward, terminated, truncated,
    /// is_success, receptor_activated or None), all (N, ...) arrays.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let n = self.envs.len();
        let flat = float_array(actions, &[n, ACTION_SIZE], "actions")?;
        let rows: Vec<[f64; 4]> = flat
            .chunks_exact(4)
            .map(|c| [c[0], c[1], c[2], c[3]])
            .collect();
        let envs = &mut self.envs;
        let steps = py
            .detach(|| envs.step(&rows))
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let obs: Vec<GoalObs> = steps.iter().map(|s| s.obs.clone()).collect();
        let [o, a, d] = self.stacked(py, &obs)?;
        let reward: Vec<f64> = steps.iter().map(|s| s.reward).collect();
        let terminated: Vec<bool> = steps.iter().map(|s| s.terminated).collect();
        let truncated: Vec<bool> = steps.iter().map(|s| s.truncated).collect();
        let success: Vec<bool> = steps.iter().map(|s| s.info.is_success).collect();
        let activated: Option<Vec<bool>> =
            steps.iter().map(|s| s.info.receptor_activated).collect();
        let activated = match activated {
            Some(v) => v.into_pyarray(py).into_any(),
            None => py.None().into_bound(py),
        };
        PyTuple::new(
            py,
            [
                o,
                a,
                d,
                reward.into_pyarray(py).into_any(),
                terminated.into_pyarray(py).into_any(),
                truncated.into_pyarray(py).into_any(),
                success.into_pyarray(py).into_any(),
                activated,
            ],
        )
    }

    fn __len__(&self) -> usize {
        self.envs.len()
    }
}

/// The scene's sparse reward for goals of shape (3,) or (N, 3); `receptor_activated`
/// (a bool or N bools) is needed by the receptor scene. Returns a float or an (N,) array.
#[pyfunction]
#[pyo3(signature = (scene, achieved_goal, desired_goal, receptor_activated = None))]
fn compute_reward<'py>(
    py: Python<'py>,
    scene: &str,
    achieved_goal: &Bound<'py, PyAny>,
    desired_goal: &Bound<'py, PyAny>,
    receptor_activated: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let kind = SceneKind::from_name(scene).map_err(value_error)?;
    let threshold = SceneParams::for_config(&SceneConfig::new(kind)).distance_threshold;
    let shape: Vec<usize> = achieved_goal
        .getattr("shape")
        .and_then(|s| s.extract())
        .unwrap_or_else(|_| vec![3]);
    let single = shape.len() == 1;
    let rows = if single {
        1
    } else {
        shape.first().copied().unwrap_or(0)
    };
    let want: Vec<usize> = if single { vec![3] } else { vec![rows, 3] };
    let achieved = float_array(achieved_goal, &want, "achieved_goal")?;
    let desired = float_array(desired_goal, &want, "desired_goal")?;
    let flags: Option<Vec<bool>> = match receptor_activated {
        None => None,
        Some(f) if f.is_none() => None,
        Some(f) => Some(if let Ok(b) = f.extract::<bool>() {
            vec![b; rows]
        } else {
            let v: Vec<bool> = f
                .call_method0("tolist")
                .and_then(|l| l.extract())
                .or_else(|_| f.extract())?;
            v
        }),
    };
    let info = RewardInfo {
        receptor_activated: flags.as_deref(),
    };
    let rewards = compute_reward_batch(
        threshold,
        kind == SceneKind::Receptor,
        &achieved,
        &desired,
        &info,
    )
    .map_err(value_error)?;
    if single {
        Ok(rewards[0].into_pyobject(py)?.into_any())
    } else {
        Ok(rewards.into_pyarray(py).into_any())
    }
}

/// Every scene name.
#[pyfunction]
fn scene_names() -> Vec<&'static str> {
    SceneKind::ALL.iter().map(|k| k.name()).collect()
}

/// The length of a scene's observation vector (a checkpoint's normaliser must have it).
#[pyfunction]
fn observation_size(scene: &str) -> PyResult<usize> {
    let kind = SceneKind::from_name(scene).map_err(value_error)?;
    Ok(FetchEnv::observation_size_for(kind))
}

#[pymodule]
fn _mamic(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_class::<SceneInfo>()?;
    m.add_function(wrap_pyfunction!(compute_reward, m)?)?;
    m.add_function(wrap_pyfunction!(scene_names, m)?)?;
    m.add_function(wrap_pyfunction!(observation_size, m)?)?;
    Ok(())
}
