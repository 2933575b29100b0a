//! The pyo3 module `maps._native`: thin bindings over [`crate::task`], [`crate::vec_env`] and
//! [`crate::augment`]. The Gymnasium classes and the argument handling users see are Python
//! (`python/maps/`); this module takes and returns numpy arrays and raises the exception each
//! error's type calls for ([`PyFailure`]).
//!
//! Every call runs its Rust work inside [`guarded`], so a panic becomes a `RuntimeError` and
//! never unwinds into Python; an object whose lock a panic poisoned refuses further calls.
//! `VecEnv.step`, `VecEnv.reset` and `augment` run with the GIL released.

use std::sync::{Mutex, MutexGuard};

use maps_env::{Env, ObsKind, Observation};
use numpy::ndarray::{ArrayD, ArrayViewD, Axis, IxDyn};
use numpy::{
    Element, IntoPyArray, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyType};

use crate::augment::{self as aug, checked_action, Layout, Request, Rows, Shapes};
use crate::error::{guarded, ApiError, PyFailure, PyKind};
use crate::task::{self, TaskSpec};
use crate::vec_env::{StepOut, VecEnv};

/// A numpy array owned by Python.
type Arr<'py, T> = Bound<'py, PyArrayDyn<T>>;
/// A vector env's observations and, when recorded, its grid records.
type ObsAux<'py> = (Arr<'py, u8>, Option<Arr<'py, u8>>);

/// The exception of `failure`, with its message and hint also as attributes
/// (`err.message`, `err.hint`).
fn raise(py: Python<'_>, failure: PyFailure) -> PyErr {
    let text = failure.text();
    let err = match failure.kind {
        PyKind::Value => PyValueError::new_err(text),
        PyKind::Type => PyTypeError::new_err(text),
        PyKind::Runtime => PyRuntimeError::new_err(text),
        PyKind::ResetNeeded => match py
            .import("gymnasium.error")
            .and_then(|m| m.getattr("ResetNeeded"))
            .and_then(|c| Ok(c.cast_into::<PyType>()?))
        {
            Ok(cls) => PyErr::from_type(cls, text),
            Err(_) => PyRuntimeError::new_err(text),
        },
    };
    let value = err.value(py);
    // Attributes on an exception instance cannot fail to be set; if they did, the exception
    // would still carry both in its text.
    let _ = value.setattr("message", failure.message);
    let _ = value.setattr("hint", failure.hint);
    err
}

/// Runs `f` with panics caught, raising its error as [`raise`] does.
fn run<T>(py: Python<'_>, f: impl FnOnce() -> Result<T, ApiError>) -> PyResult<T> {
    guarded(f).map_err(|e| raise(py, e))
}

/// Locks `m`; a lock poisoned by a panic in an earlier call refuses the call.
fn lock<'a, T>(m: &'a Mutex<T>, what: &'static str) -> Result<MutexGuard<'a, T>, ApiError> {
    m.lock().map_err(|_| ApiError::Broken(what))
}

fn parse_obs(obs: Option<&str>) -> Result<Option<maps_env::doorkey::GridObs>, ApiError> {
    obs.map(task::parse_obs).transpose()
}

/// An observation as a numpy array of its shape (no copy: the bytes move).
fn obs_array(py: Python<'_>, obs: Observation) -> PyResult<Bound<'_, PyArrayDyn<u8>>> {
    array(py, &obs.shape, obs.data)
}

/// `data` as a numpy array of shape `shape` (the vector moves into numpy).
fn array<'py, T: Element>(
    py: Python<'py>,
    shape: &[usize],
    data: Vec<T>,
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)
        .map_err(|e| PyRuntimeError::new_err(format!("internal error in maps: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// The spaces and sizes of a task, as the Python classes need them.
fn spec_dict<'py>(py: Python<'py>, spec: &TaskSpec) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let space = spec.observation_space;
    d.set_item("id", &spec.info.id)?;
    d.set_item("obs_shape", space.shape.to_vec())?;
    d.set_item(
        "obs_kind",
        match space.kind {
            ObsKind::Symbolic => "symbolic",
            ObsKind::Rgb => "rgb",
            ObsKind::Gray => "gray",
        },
    )?;
    d.set_item("obs_high", space.high)?;
    d.set_item("n_actions", spec.n_actions)?;
    d.set_item("aux_len", spec.aux_len)?;
    Ok(d)
}

/// The spaces of task `task` with observation `obs`.
#[pyfunction]
#[pyo3(signature = (task, obs=None))]
fn task_spec<'py>(py: Python<'py>, task: &str, obs: Option<&str>) -> PyResult<Bound<'py, PyDict>> {
    let spec = run(py, || TaskSpec::of(task, parse_obs(obs)?))?;
    spec_dict(py, &spec)
}

/// Every native id (`maps envs list`).
#[pyfunction]
fn native_ids() -> Vec<&'static str> {
    maps_env::registry::ids()
}

/// The augmented task ids over a native id: `base+aug` for every augmentation that fits it.
#[pyfunction]
fn augmented_ids(py: Python<'_>, base: &str) -> PyResult<Vec<String>> {
    run(py, || Ok(maps_augment::augmented_ids(base)?))
}

/// The augmentation catalog: every augmentation's id, kind (`P`, `D`, `S`), family (what a
/// holdout removes together) and summary, in catalog order (`maps augment list`).
#[pyfunction]
fn catalog<'py>(py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
    maps_augment::AugId::ALL
        .iter()
        .map(|a| {
            let d = PyDict::new(py);
            d.set_item("id", a.name())?;
            d.set_item("kind", a.kind().letter().to_string())?;
            d.set_item("family", a.family().name())?;
            d.set_item("summary", a.summary())?;
            Ok(d)
        })
        .collect()
}

/// Panics inside the boundary's guard, for the test that a panic arrives as a `RuntimeError`
/// (tests/test_errors.py); nothing else calls it.
#[pyfunction]
fn _panic(py: Python<'_>, message: &str) -> PyResult<()> {
    run(py, || -> Result<(), ApiError> { panic!("{message}") })
}

/// One environment of a task ([`task::make`]).
#[pyclass(module = "maps._native", name = "Env")]
struct PyEnv {
    env: Mutex<Box<dyn Env>>,
    spec: TaskSpec,
}

#[pymethods]
impl PyEnv {
    #[new]
    #[pyo3(signature = (task, seed, obs=None))]
    fn new(py: Python<'_>, task: &str, seed: u64, obs: Option<&str>) -> PyResult<Self> {
        run(py, || {
            let env = task::make(task, seed, parse_obs(obs)?)?;
            Ok(PyEnv {
                spec: TaskSpec::of_env(env.as_ref()),
                env: Mutex::new(env),
            })
        })
    }

    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_dict(py, &self.spec)
    }

    /// Starts an episode: `seed` reseeds the environment (Gymnasium's `reset(seed=…)`),
    /// `None` continues its stream.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArrayDyn<u8>>> {
        let obs = run(py, || Ok(lock(&self.env, "environment")?.reset(seed)?))?;
        obs_array(py, obs)
    }

    /// One step: `(obs, reward, terminated, truncated)`.
    fn step<'py>(
        &self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(Bound<'py, PyArrayDyn<u8>>, f64, bool, bool)> {
        let step = run(py, || {
            let n = self.spec.n_actions;
            let a = checked_action(action, n, 0, 0).map_err(|_| ApiError::Action {
                at: "this step".into(),
                action,
                n,
            })?;
            Ok(lock(&self.env, "environment")?.step(a as usize)?)
        })?;
        Ok((
            obs_array(py, step.obs)?,
            step.reward,
            step.terminated,
            step.truncated,
        ))
    }

    /// The grid record of the current state (`[aux_len]` u8), if the task has one.
    fn aux<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArrayDyn<u8>>>> {
        let aux = run(py, || Ok(lock(&self.env, "environment")?.aux()))?;
        aux.map(|a| array(py, &[a.len()], a)).transpose()
    }

    /// The full grid rendered in RGB (`render_mode="rgb_array"`).
    fn render<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArrayDyn<u8>>>> {
        let frame = run(py, || Ok(lock(&self.env, "environment")?.render()))?;
        frame.map(|f| obs_array(py, f)).transpose()
    }

    /// The grid as text (`render_mode="ansi"`).
    fn render_text(&self, py: Python<'_>) -> PyResult<Option<String>> {
        run(py, || Ok(lock(&self.env, "environment")?.render_text()))
    }
}

/// Several environments of a task stepped together with NEXT_STEP autoreset
/// ([`VecEnv`]), with the GIL released.
#[pyclass(module = "maps._native", name = "VecEnv")]
struct PyVecEnv {
    inner: Mutex<VecEnv>,
    spec: TaskSpec,
    n: usize,
}

/// The observations (and aux) of a vector env, copied out of it.
type Batch = (Vec<u8>, Option<Vec<u8>>);

impl PyVecEnv {
    fn batch(v: &VecEnv) -> Batch {
        (v.obs().to_vec(), v.aux().map(<[u8]>::to_vec))
    }

    fn arrays<'py>(&self, py: Python<'py>, (obs, aux): Batch) -> PyResult<ObsAux<'py>> {
        let mut shape = vec![self.n];
        shape.extend(self.spec.observation_space.shape);
        let aux = aux
            .map(|a| array(py, &[self.n, self.spec.aux_len], a))
            .transpose()?;
        Ok((array(py, &shape, obs)?, aux))
    }
}

#[pymethods]
impl PyVecEnv {
    #[new]
    #[pyo3(signature = (task, seeds, obs=None, aux=false))]
    fn new(
        py: Python<'_>,
        task: &str,
        seeds: Vec<u64>,
        obs: Option<&str>,
        aux: bool,
    ) -> PyResult<Self> {
        run(py, || {
            let v = VecEnv::new(task, &seeds, parse_obs(obs)?, aux)?;
            Ok(PyVecEnv {
                spec: v.spec().clone(),
                n: v.len(),
                inner: Mutex::new(v),
            })
        })
    }

    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_dict(py, &self.spec)
    }

    /// Resets environment `i` with `seeds[i]` where `mask[i]` (all without a mask):
    /// `(obs [n, …], aux [n, aux_len] or None)`.
    #[pyo3(signature = (seeds, mask=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seeds: Vec<Option<u64>>,
        mask: Option<Vec<bool>>,
    ) -> PyResult<ObsAux<'py>> {
        let inner = &self.inner;
        let batch = py
            .detach(|| {
                guarded(|| {
                    let mut v = lock(inner, "vector environment")?;
                    v.reset(&seeds, mask.as_deref())?;
                    Ok(Self::batch(&v))
                })
            })
            .map_err(|e| raise(py, e))?;
        self.arrays(py, batch)
    }

    /// One step of every environment (NEXT_STEP autoreset):
    /// `(obs, reward f64, terminated, truncated, aux or None)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: Vec<i64>,
    ) -> PyResult<(
        Arr<'py, u8>,
        Arr<'py, f64>,
        Arr<'py, bool>,
        Arr<'py, bool>,
        Option<Arr<'py, u8>>,
    )> {
        let inner = &self.inner;
        let (batch, out) = py
            .detach(|| {
                guarded(|| {
                    let mut v = lock(inner, "vector environment")?;
                    let mut out = StepOut::default();
                    v.step(&actions, &mut out)?;
                    Ok((Self::batch(&v), out))
                })
            })
            .map_err(|e| raise(py, e))?;
        let (obs, aux) = self.arrays(py, batch)?;
        let n = [self.n];
        Ok((
            obs,
            array(py, &n, out.reward)?,
            array(py, &n, out.terminated)?,
            array(py, &n, out.truncated)?,
            aux,
        ))
    }
}

/// A numpy array of element type `T`, or a `TypeError` naming what was given.
fn typed<'py, T: Element>(
    what: &'static str,
    want: &'static str,
    x: &Bound<'py, PyAny>,
) -> Result<Bound<'py, PyArrayDyn<T>>, ApiError> {
    let got = || match x.cast::<PyUntypedArray>() {
        Ok(a) => a.dtype().to_string(),
        Err(_) => format!(
            "none: it is a {}, not a numpy array",
            x.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "?".into())
        ),
    };
    let arr = x.cast::<PyUntypedArray>().map_err(|_| ApiError::Dtype {
        what,
        got: got(),
        want,
    })?;
    if !arr.dtype().is_equiv_to(&numpy::dtype::<T>(x.py())) {
        return Err(ApiError::Dtype {
            what,
            got: got(),
            want,
        });
    }
    x.cast::<PyArrayDyn<T>>()
        .cloned()
        .map_err(|_| ApiError::Dtype {
            what,
            got: got(),
            want,
        })
}

/// The rows of a call, read from numpy views (strided or not) one row at a time.
struct NpRows<'a> {
    batched: bool,
    obs: ArrayViewD<'a, u8>,
    action: ArrayViewD<'a, i64>,
    reward: ArrayViewD<'a, f32>,
    flags: [Option<ArrayViewD<'a, bool>>; 3],
    aux: Option<ArrayViewD<'a, u8>>,
}

impl NpRows<'_> {
    fn row<'v, T>(&self, v: &'v ArrayViewD<'_, T>, b: usize) -> ArrayViewD<'v, T> {
        if self.batched {
            v.index_axis(Axis(0), b)
        } else {
            v.view()
        }
    }
}

/// Copies `src` into `dst` in `src`'s logical (row-major) order.
fn copy_into<T: Copy>(dst: &mut [T], src: ArrayViewD<'_, T>) {
    match src.as_slice() {
        Some(s) => dst.copy_from_slice(s),
        None => dst.iter_mut().zip(src.iter()).for_each(|(d, s)| *d = *s),
    }
}

impl Rows for NpRows<'_> {
    fn load(
        &self,
        b: usize,
        n_actions: usize,
        seq: &mut maps_replay::Sequence,
    ) -> Result<(), ApiError> {
        copy_into(&mut seq.obs, self.row(&self.obs, b));
        for (t, (dst, &a)) in seq
            .action
            .iter_mut()
            .zip(self.row(&self.action, b).iter())
            .enumerate()
        {
            *dst = checked_action(a, n_actions, b, t)?;
        }
        copy_into(&mut seq.reward, self.row(&self.reward, b));
        for (dst, src) in [&mut seq.is_first, &mut seq.is_last, &mut seq.is_terminal]
            .into_iter()
            .zip(&self.flags)
        {
            match src {
                Some(f) => copy_into(dst, self.row(f, b)),
                None => dst.fill(false),
            }
        }
        if let Some(aux) = &self.aux {
            copy_into(&mut seq.aux, self.row(aux, b));
        }
        Ok(())
    }
}

/// MAPS augmentation `augment` (an id, a group or a mix) applied to sequences recorded on
/// `task`, row `b` drawn from the builder's generator of (`seed`, `batch`, `b`). Takes
/// `obs` uint8, `action` int64, `reward` float32 and the optional bool flags and uint8 `aux`
/// (the Python wrapper converts the small arrays) and returns a dict of new arrays.
#[pyfunction(name = "augment")]
#[pyo3(signature = (obs, action, reward, augment, task, seed, batch, obs_mode=None, aux=None, is_first=None, is_last=None, is_terminal=None, identity_weight=None))]
#[allow(clippy::too_many_arguments)]
fn augment_rows<'py>(
    py: Python<'py>,
    obs: &Bound<'py, PyAny>,
    action: &Bound<'py, PyAny>,
    reward: &Bound<'py, PyAny>,
    augment: &str,
    task: &str,
    seed: u64,
    batch: u64,
    obs_mode: Option<&str>,
    aux: Option<&Bound<'py, PyAny>>,
    is_first: Option<&Bound<'py, PyAny>>,
    is_last: Option<&Bound<'py, PyAny>>,
    is_terminal: Option<&Bound<'py, PyAny>>,
    identity_weight: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let (spec, obs, action, reward, flags, aux) = run(py, || {
        let spec = TaskSpec::of(task, parse_obs(obs_mode)?)?;
        let flag = |what, f: Option<&Bound<'py, PyAny>>| {
            f.map(|f| typed::<bool>(what, "bool", f)).transpose()
        };
        Ok((
            spec,
            typed::<u8>("obs", "uint8", obs)?,
            typed::<i64>("action", "int64", action)?,
            typed::<f32>("reward", "float32", reward)?,
            [
                flag("is_first", is_first)?,
                flag("is_last", is_last)?,
                flag("is_terminal", is_terminal)?,
            ],
            aux.map(|a| typed::<u8>("aux", "uint8", a)).transpose()?,
        ))
    })?;
    let layout = run(py, || {
        aug::layout(
            &spec,
            &Shapes {
                obs: obs.shape(),
                action: action.shape(),
                reward: reward.shape(),
                flags: [0, 1, 2].map(|i| flags[i].as_ref().map(|f| f.shape())),
                aux: aux.as_ref().map(|a| a.shape()),
            },
        )
    })?;
    let borrow = |e: numpy::BorrowError| PyRuntimeError::new_err(format!("{e}"));
    let obs_r = obs.try_readonly().map_err(borrow)?;
    let action_r = action.try_readonly().map_err(borrow)?;
    let reward_r = reward.try_readonly().map_err(borrow)?;
    let flags_r = [0, 1, 2]
        .map(|i| flags[i].as_ref().map(|f| f.try_readonly()).transpose())
        .into_iter()
        .collect::<Result<Vec<_>, _>>()
        .map_err(borrow)?;
    let aux_r = aux
        .as_ref()
        .map(|a| a.try_readonly())
        .transpose()
        .map_err(borrow)?;
    let rows = NpRows {
        batched: layout.batched,
        obs: obs_r.as_array(),
        action: action_r.as_array(),
        reward: reward_r.as_array(),
        flags: [0, 1, 2].map(|i| flags_r[i].as_ref().map(|f| f.as_array())),
        aux: aux_r.as_ref().map(|a| a.as_array()),
    };
    let request = Request {
        augment,
        task: &spec,
        seed,
        batch,
        identity_weight,
    };
    let has_aux = aux_r.is_some();
    let out = py
        .detach(|| guarded(|| aug::augment(&request, layout, has_aux, &rows)))
        .map_err(|e| raise(py, e))?;
    result_dict(py, &spec, layout, out)
}

fn result_dict<'py>(
    py: Python<'py>,
    spec: &TaskSpec,
    layout: Layout,
    out: aug::Augmented,
) -> PyResult<Bound<'py, PyDict>> {
    let lead: Vec<usize> = if layout.batched {
        vec![layout.batch, layout.length]
    } else {
        vec![layout.length]
    };
    let with = |tail: &[usize]| [&lead[..], tail].concat();
    let d = PyDict::new(py);
    d.set_item(
        "obs",
        array(py, &with(&spec.observation_space.shape), out.obs)?,
    )?;
    d.set_item("action", array(py, &lead, out.action)?)?;
    d.set_item("reward", array(py, &lead, out.reward)?)?;
    d.set_item("is_first", array(py, &lead, out.is_first)?)?;
    d.set_item("is_last", array(py, &lead, out.is_last)?)?;
    d.set_item("is_terminal", array(py, &lead, out.is_terminal)?)?;
    let aux = out
        .aux
        .map(|a| array(py, &with(&[spec.aux_len]), a))
        .transpose()?;
    d.set_item("aux", aux)?;
    d.set_item("augmentation", out.labels)?;
    Ok(d)
}

/// The native half of the `maps` package.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_function(wrap_pyfunction!(task_spec, m)?)?;
    m.add_function(wrap_pyfunction!(native_ids, m)?)?;
    m.add_function(wrap_pyfunction!(augmented_ids, m)?)?;
    m.add_function(wrap_pyfunction!(augment_rows, m)?)?;
    m.add_function(wrap_pyfunction!(catalog, m)?)?;
    m.add_function(wrap_pyfunction!(_panic, m)?)?;
    m.add("source_hash", crate::SOURCE_HASH)?;
    m.add("obs_modes", task::OBS_MODES.to_vec())?;
    Ok(())
}
