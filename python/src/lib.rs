//! `culturesim._culturesim`: the native module of the Python package. Thin: each class wraps
//! the library's own type (`LoadedScene`, `Culture`, `Simulation`), arrays leave as numpy
//! arrays that own the Rust vectors they were made from (no copy), every long call runs with
//! the interpreter detached and checks for Ctrl-C between engine batches, and every error is
//! a Python exception carrying the library's message. The Python layer (`culturesim/`) adds
//! the conveniences (dicts, `set=` as a dict, pandas, NWB through pynwb).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyException, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyType};

use culturesim::culture::{self, Culture as RustCulture, file as culture_file};
use culturesim::scene::{self, EngineChoice, LoadedScene};
use culturesim::simulation::{self, Checkpoint, Chunk as RustChunk, SimulationOptions};

pyo3::create_exception!(
    _culturesim,
    CulturesimError,
    PyException,
    "Base of every culturesim error."
);

/// The error classes below `CulturesimError`, each also a subclass of the builtin it is a kind
/// of (`SceneError` is a `ValueError`): made once, when the module loads.
struct Kinds {
    scene: Py<PyType>,
    culture: Py<PyType>,
    simulation: Py<PyType>,
    sweep: Py<PyType>,
}

static KINDS: PyOnceLock<Kinds> = PyOnceLock::new();

fn kind(py: Python<'_>, name: &str, builtin: Bound<'_, PyType>, doc: &str) -> PyResult<Py<PyType>> {
    let base = py.get_type::<CulturesimError>();
    let attrs = PyDict::new(py);
    attrs.set_item("__doc__", doc)?;
    attrs.set_item("__module__", "culturesim")?;
    let t = py
        .import("builtins")?
        .getattr("type")?
        .call1((name, (base, builtin), attrs))?;
    Ok(t.cast_into::<PyType>()?.unbind())
}

fn kinds(py: Python<'_>) -> PyResult<&Kinds> {
    KINDS.get_or_try_init(py, || {
        Ok(Kinds {
            scene: kind(
                py,
                "SceneError",
                py.get_type::<PyValueError>(),
                "A scene that cannot be read or is invalid: the message names the key, the file \
                 and the line.",
            )?,
            culture: kind(
                py,
                "CultureError",
                py.get_type::<PyValueError>(),
                "A culture that cannot be built, read or written.",
            )?,
            simulation: kind(
                py,
                "SimulationError",
                py.get_type::<PyRuntimeError>(),
                "A simulation that could not start or go on (the engine, an output).",
            )?,
            sweep: kind(
                py,
                "SweepError",
                py.get_type::<PyRuntimeError>(),
                "A sweep file that cannot be read, or a sweep that could not run.",
            )?,
        })
    })
}

/// An error of one of [`Kinds`], with `message`.
fn raise(pick: fn(&Kinds) -> &Py<PyType>, message: String) -> PyErr {
    Python::attach(|py| match kinds(py) {
        Ok(k) => PyErr::from_type(pick(k).bind(py).clone(), message),
        Err(e) => e,
    })
}

fn scene_err(e: impl std::fmt::Display) -> PyErr {
    raise(|k| &k.scene, e.to_string())
}

fn culture_err(e: impl std::fmt::Display) -> PyErr {
    raise(|k| &k.culture, e.to_string())
}

fn simulation_err(message: String) -> PyErr {
    raise(|k| &k.simulation, message)
}

fn sweep_err(e: impl std::fmt::Display) -> PyErr {
    raise(|k| &k.sweep, e.to_string())
}

fn sim_err(e: simulation::SimulationError) -> PyErr {
    match e {
        simulation::SimulationError::Invalid(m) => PyValueError::new_err(m),
        simulation::SimulationError::Array(a) => PyValueError::new_err(a.to_string()),
        other => simulation_err(format!("{other}")),
    }
}

/// Parse JSON text into Python objects (dicts, lists, numbers, strings).
fn json_to_py<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

fn to_json(v: &impl serde::Serialize) -> PyResult<String> {
    serde_json::to_string(v).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Run `f` on a thread of its own with the interpreter detached, raising `stop` (so that `f`
/// stops) when Ctrl-C arrives; the KeyboardInterrupt is raised once `f` has returned.
fn interruptible<T: Send>(
    py: Python<'_>,
    stop: &Arc<AtomicBool>,
    f: impl FnOnce() -> T + Send,
) -> PyResult<T> {
    let done = AtomicBool::new(false);
    let out: Mutex<Option<T>> = Mutex::new(None);
    std::thread::scope(|s| {
        s.spawn(|| {
            let r = f();
            if let Ok(mut o) = out.lock() {
                *o = Some(r);
            }
            done.store(true, Ordering::Release);
        });
        let mut interrupt = None;
        while !done.load(Ordering::Acquire) {
            py.detach(|| {
                let t0 = Instant::now();
                while !done.load(Ordering::Acquire) && t0.elapsed() < Duration::from_millis(50) {
                    std::thread::sleep(Duration::from_millis(1));
                }
            });
            if interrupt.is_none()
                && let Err(e) = py.check_signals()
            {
                stop.store(true, Ordering::Relaxed);
                interrupt = Some(e);
            }
        }
        if let Some(e) = interrupt {
            return Err(e);
        }
        out.lock()
            .ok()
            .and_then(|mut o| o.take())
            .ok_or_else(|| PyRuntimeError::new_err("the call ended without a result"))
    })
}

/// A scene: a scene file (or the built-in defaults) with overrides, validated.
#[pyclass(module = "culturesim._culturesim", name = "Scene", frozen, subclass)]
struct Scene {
    loaded: LoadedScene,
}

#[pymethods]
impl Scene {
    /// The scene file, or None for the built-in defaults.
    #[getter]
    fn path(&self) -> Option<String> {
        self.loaded.path.as_ref().map(|p| p.display().to_string())
    }

    /// The seed of the culture and the run (`run.seed`).
    #[getter]
    fn seed(&self) -> u64 {
        self.loaded.scene.run.seed
    }

    /// The scene with every key written out, as TOML (what `culturesim scene` prints).
    fn to_toml(&self) -> String {
        self.loaded.to_toml()
    }

    /// The scene with every key written out, as nested dicts.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, &to_json(&self.loaded.scene)?)
    }

    /// The value at a dotted key (`"run.seed"`, `"stimulus.epochs.0.pads"`).
    fn get<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        let value = serde_json::to_value(&self.loaded.scene)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let mut at = &value;
        for seg in key.split('.') {
            let next = match at {
                serde_json::Value::Object(m) => m.get(seg),
                serde_json::Value::Array(a) => seg.parse::<usize>().ok().and_then(|i| a.get(i)),
                _ => None,
            };
            at = next.ok_or_else(|| {
                pyo3::exceptions::PyKeyError::new_err(format!(
                    "{key}: the scene has no such key (at `{seg}`)"
                ))
            })?;
        }
        json_to_py(py, &at.to_string())
    }

    /// Pickled as its full TOML, the text as written, its file and folder: the same scene
    /// comes back (for `multiprocessing`, `concurrent.futures`).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let py = slf.py();
        let me = slf.get();
        let l = &me.loaded;
        let f = py
            .import("culturesim._culturesim")?
            .getattr("_scene_from_parts")?;
        let args = (
            l.to_toml(),
            l.text.clone(),
            l.path.as_ref().map(|p| p.display().to_string()),
            l.base_dir.display().to_string(),
            l.seed_given,
        )
            .into_pyobject(py)?
            .into_any();
        Ok((f, args))
    }

    fn __repr__(&self) -> String {
        match &self.loaded.path {
            Some(p) => format!("Scene({:?}, seed={})", p.display().to_string(), self.seed()),
            None => format!("Scene(built-in defaults, seed={})", self.seed()),
        }
    }
}

/// Load a scene file (None: the default scene, `scenes/paper_left_right.toml` as shipped;
/// `defaults`: the built-in defaults instead), apply `sets` (`KEY=VALUE`, as `--set`) and
/// `seed`, and validate it.
#[pyfunction]
#[pyo3(signature = (path=None, sets=Vec::new(), seed=None, defaults=false))]
fn load_scene(
    path: Option<PathBuf>,
    sets: Vec<String>,
    seed: Option<u64>,
    defaults: bool,
) -> PyResult<Scene> {
    let loaded = match (&path, defaults) {
        (Some(_), true) => {
            return Err(PyValueError::new_err(
                "defaults: the built-in defaults are a scene of their own; give no path with it",
            ));
        }
        (Some(p), false) => scene::load_scene(Some(p), &sets, seed),
        (None, true) => scene::load_scene(None, &sets, seed),
        (None, false) => {
            let mut l = scene::load_scene_text(
                Some(std::path::Path::new(scene::DEFAULT_SCENE_PATH)),
                scene::DEFAULT_SCENE_TOML,
                &sets,
                seed,
            );
            // The default scene names no file: it is not read from the working directory.
            if let Ok(l) = l.as_mut() {
                l.path = None;
            }
            l
        }
    }
    .map_err(scene_err)?;
    Ok(Scene { loaded })
}

/// A scene from what `Scene.__reduce__` gave.
#[pyfunction]
fn _scene_from_parts(
    full: &str,
    text: String,
    path: Option<PathBuf>,
    base_dir: PathBuf,
    seed_given: bool,
) -> PyResult<Scene> {
    let location = path.as_ref().map_or_else(
        || "(pickled scene)".to_string(),
        |p| p.display().to_string(),
    );
    let scene = scene::parse_scene_text(full, &location, &[], None).map_err(scene_err)?;
    Ok(Scene {
        loaded: LoadedScene {
            scene,
            path,
            base_dir,
            seed_given,
            text,
        },
    })
}

/// A culture: cells plated and grown into a network, under an electrode array.
#[pyclass(module = "culturesim._culturesim", name = "Culture", frozen)]
struct Culture {
    culture: Arc<RustCulture>,
}

#[pymethods]
impl Culture {
    /// Read a culture file (`culturesim build` writes them).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Culture> {
        let c = py
            .detach(|| culture_file::load(&path))
            .map_err(culture_err)?;
        Ok(Culture {
            culture: Arc::new(c),
        })
    }

    /// Pickled as the culture file's bytes.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let py = slf.py();
        let bytes = culture_file::to_bytes(&slf.get().culture).map_err(culture_err)?;
        let f = py
            .import("culturesim._culturesim")?
            .getattr("_culture_from_bytes")?;
        let args = (pyo3::types::PyBytes::new(py, &bytes),)
            .into_pyobject(py)?
            .into_any();
        Ok((f, args))
    }

    /// Write it as a culture file (atomically).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let c = self.culture.clone();
        py.detach(|| culture_file::save(&c, &path))
            .map_err(culture_err)
    }

    #[getter]
    fn neurons(&self) -> usize {
        self.culture.cells.len()
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.culture.seed
    }

    #[getter]
    fn n_synapses(&self) -> usize {
        self.culture.synapses.synapses()
    }

    /// Cell positions (µm, dish coordinates: origin top-left, y down) and types.
    #[getter]
    fn cells<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = &self.culture.cells;
        let d = PyDict::new(py);
        let xs: Vec<f32> = c.pos_um.iter().map(|p| p.x).collect();
        let ys: Vec<f32> = c.pos_um.iter().map(|p| p.y).collect();
        let exc: Vec<bool> = c
            .kind
            .iter()
            .map(|&k| k == culture::CellKind::Excitatory)
            .collect();
        d.set_item("x_um", xs.into_pyarray(py))?;
        d.set_item("y_um", ys.into_pyarray(py))?;
        d.set_item("excitatory", exc.into_pyarray(py))?;
        Ok(d)
    }

    /// Every synapse: presynaptic and postsynaptic neuron, signed weight (negative:
    /// inhibitory) and axonal delay (whole ms).
    #[getter]
    fn synapses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.culture.synapses;
        let mut pre = Vec::with_capacity(s.synapses());
        for i in 0..s.neurons() {
            pre.extend(std::iter::repeat_n(i as u32, s.row(i).len()));
        }
        let d = PyDict::new(py);
        d.set_item("pre", pre.into_pyarray(py))?;
        d.set_item("post", s.target.clone().into_pyarray(py))?;
        d.set_item("weight", s.weight.clone().into_pyarray(py))?;
        d.set_item("delay_ms", s.delay_ms.clone().into_pyarray(py))?;
        Ok(d)
    }

    /// The electrode array: names, centres (µm, dish coordinates) and the reference.
    #[getter]
    fn electrodes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let a = &self.culture.array;
        let d = PyDict::new(py);
        let names: Vec<String> = a.electrodes.iter().map(|e| e.name.clone()).collect();
        let xs: Vec<f32> = a.electrodes.iter().map(|e| e.pos_um.x).collect();
        let ys: Vec<f32> = a.electrodes.iter().map(|e| e.pos_um.y).collect();
        let reference: Vec<bool> = (0..a.electrodes.len())
            .map(|i| Some(i) == a.reference)
            .collect();
        d.set_item("name", names)?;
        d.set_item("x_um", xs.into_pyarray(py))?;
        d.set_item("y_um", ys.into_pyarray(py))?;
        d.set_item("reference", reference.into_pyarray(py))?;
        Ok(d)
    }

    /// What `culturesim info --json` prints.
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let st = culture::stats::stats(&self.culture);
        json_to_py(py, &to_json(&st)?)
    }

    fn __repr__(&self) -> String {
        format!(
            "Culture({} neurons, {} synapses, seed {})",
            self.neurons(),
            self.n_synapses(),
            self.seed()
        )
    }
}

/// A culture from the bytes of a culture file (`Culture.__reduce__`).
#[pyfunction]
fn _culture_from_bytes(bytes: &[u8]) -> PyResult<Culture> {
    let c = culture_file::parse(bytes, std::path::Path::new("(pickled culture)"))
        .map_err(culture_err)?;
    Ok(Culture {
        culture: Arc::new(c),
    })
}

/// Plate and grow the culture a scene describes (Ctrl-C stops the growth).
#[pyfunction]
fn build(py: Python<'_>, scene: &Scene) -> PyResult<Culture> {
    let stop = Arc::new(AtomicBool::new(false));
    let loaded = &scene.loaded;
    let flag = stop.clone();
    let built = interruptible(py, &stop, || culture::build_until(loaded, Some(&flag)))?;
    let c = built.map_err(culture_err)?.culture;
    Ok(Culture {
        culture: Arc::new(c),
    })
}

/// What one `Simulation.run` produced.
#[pyclass(module = "culturesim._culturesim", name = "Chunk", frozen)]
struct Chunk {
    /// The first step's time, ms.
    #[pyo3(get)]
    t0_ms: u64,
    /// Steps run (ms).
    #[pyo3(get)]
    steps: usize,
    /// Every neuron spike: its time (ms; a spike of step n at n + 1 ms, as `--spikes`
    /// writes it) and neuron.
    #[pyo3(get)]
    spikes_t_ms: Py<PyArray1<i64>>,
    #[pyo3(get)]
    spikes_neuron: Py<PyArray1<i32>>,
    /// The dish states, steps × electrodes: the LVM file's values (volts).
    #[pyo3(get)]
    pads: Py<PyArray2<f32>>,
    /// When (ms, the end of the step, the spikes' clock) and on which electrode (index) the
    /// backend's spike detector fired.
    #[pyo3(get)]
    detected_t_ms: Py<PyArray1<i64>>,
    #[pyo3(get)]
    detected_electrode: Py<PyArray1<i32>>,
    /// With `run(ms, samples=True)` (the extracellular readout): every sample,
    /// (steps × samples per step) × electrodes, µV; None otherwise.
    #[pyo3(get)]
    samples: Option<Py<PyArray2<f32>>>,
}

#[pymethods]
impl Chunk {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Chunk(t0_ms={}, steps={}, spikes={})",
            self.t0_ms,
            self.steps,
            self.spikes_neuron.bind(py).len()
        )
    }
}

fn pads_array<'py>(
    py: Python<'py>,
    pads: Vec<f32>,
    steps: usize,
    width: usize,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    pads.into_pyarray(py).reshape([steps, width])
}

/// Steps as the spike file stamps them: an event of step n at n + 1 ms (the end of its step).
fn stamped(mut spikes: Vec<i64>, mut detected: Vec<i64>) -> (Vec<i64>, Vec<i64>) {
    spikes.iter_mut().for_each(|t| *t += 1);
    detected.iter_mut().for_each(|t| *t += 1);
    (spikes, detected)
}

fn chunk_to_py(py: Python<'_>, c: RustChunk) -> PyResult<Chunk> {
    let (t, dt) = stamped(c.spikes_t_ms, c.detected_t_ms);
    let samples = match c.want_samples {
        true => {
            let rows = c.samples.len() / c.electrodes.max(1);
            Some(pads_array(py, c.samples, rows, c.electrodes)?.unbind())
        }
        false => None,
    };
    Ok(Chunk {
        samples,
        t0_ms: c.t0_ms,
        steps: c.steps,
        spikes_t_ms: t.into_pyarray(py).unbind(),
        spikes_neuron: c.spikes_neuron.into_pyarray(py).unbind(),
        pads: pads_array(py, c.pads, c.steps, c.electrodes)?.unbind(),
        detected_t_ms: dt.into_pyarray(py).unbind(),
        detected_electrode: c.detected_electrode.into_pyarray(py).unbind(),
    })
}

/// A saved simulation state (`Simulation.save_state`).
#[pyclass(module = "culturesim._culturesim", name = "State", frozen)]
struct State {
    checkpoint: Checkpoint,
}

#[pymethods]
impl State {
    /// The time it was saved at, ms.
    #[getter]
    fn time_ms(&self) -> u64 {
        self.checkpoint.time_ms()
    }

    fn __repr__(&self) -> String {
        format!("State(time_ms={})", self.time_ms())
    }
}

/// Lags of a loop's ticks, in 10 µs bins up to 10 s (bounded memory however long it runs).
#[derive(Default, Clone)]
struct LagStats {
    ticks: u64,
    missed: u64,
    max_ms: f64,
    sum_ms: f64,
    bins: Vec<u64>,
}

impl LagStats {
    const BIN_MS: f64 = 0.01;
    const BINS: usize = 1_000_000;

    fn add(&mut self, lag_ms: f64, missed: bool) {
        self.ticks += 1;
        self.missed += missed as u64;
        let lag = lag_ms.max(0.0);
        self.max_ms = self.max_ms.max(lag);
        self.sum_ms += lag;
        let b = ((lag / Self::BIN_MS) as usize).min(Self::BINS - 1);
        if self.bins.len() <= b {
            self.bins.resize(b + 1, 0);
        }
        self.bins[b] += 1;
    }

    fn quantile(&self, q: f64) -> f64 {
        if self.ticks == 0 {
            return 0.0;
        }
        let want = ((self.ticks as f64) * q).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (b, &n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= want {
                return ((b + 1) as f64 * Self::BIN_MS).min(self.max_ms);
            }
        }
        self.max_ms
    }
}

/// One tick of `Simulation.loop`.
#[pyclass(module = "culturesim._culturesim", name = "Tick", frozen)]
struct Tick {
    /// The tick's first step, ms.
    #[pyo3(get)]
    t_ms: u64,
    #[pyo3(get)]
    steps: usize,
    #[pyo3(get)]
    spikes_t_ms: Py<PyArray1<i64>>,
    #[pyo3(get)]
    spikes_neuron: Py<PyArray1<i32>>,
    /// The tick's dish states, steps × electrodes (volts).
    #[pyo3(get)]
    pads: Py<PyArray2<f32>>,
    /// Names of the electrodes whose detector fired in this tick, each once, in the array's
    /// order (what `stimulate` takes).
    #[pyo3(get)]
    detected: Vec<String>,
    /// Every detection of the tick: its time (ms, the end of its step) and electrode index.
    #[pyo3(get)]
    detected_t_ms: Py<PyArray1<i64>>,
    #[pyo3(get)]
    detected_electrode: Py<PyArray1<i32>>,
    /// How late the tick was delivered after its last step was due, ms (0 when not real time).
    #[pyo3(get)]
    lag_ms: f64,
}

/// A culture on an engine, stepped from Python.
#[pyclass(module = "culturesim._culturesim", name = "Simulation", subclass)]
struct Simulation {
    sim: Mutex<simulation::Simulation>,
    names: Vec<String>,
    batch: u64,
    lag: LagStats,
}

impl Simulation {
    fn lock(&self) -> PyResult<MutexGuard<'_, simulation::Simulation>> {
        self.sim
            .lock()
            .map_err(|_| simulation_err("the simulation failed in another call".into()))
    }

    /// Run `steps` in engine batches, the interpreter detached during each and Ctrl-C
    /// checked between them.
    fn run_steps(&self, py: Python<'_>, steps: u64, samples: bool) -> PyResult<RustChunk> {
        let mut total = RustChunk {
            want_samples: samples,
            ..RustChunk::default()
        };
        let width = self.names.len();
        total.pads.reserve_exact(steps as usize * width);
        {
            let mut guard = self.lock()?;
            if samples {
                let readout = &guard.scene().scene.readout;
                if readout.model != culturesim::scene::ReadoutModel::Extracellular {
                    return Err(PyValueError::new_err(
                        "samples=True: needs readout.model = \"extracellular\" (the paper \
                         model's dish states are `pads`)",
                    ));
                }
                total
                    .samples
                    .reserve_exact(steps as usize * readout.samples_per_step() * width);
            }
            let sim: &mut simulation::Simulation = &mut guard;
            // An empty chunk still says where it starts.
            sim.advance_into(0, Some(&mut total)).map_err(sim_err)?;
        }
        let mut done = 0;
        while done < steps {
            let n = (steps - done).min(self.batch);
            let mut guard = self.lock()?;
            let sim: &mut simulation::Simulation = &mut guard;
            let ran = py
                .detach(|| sim.advance_into(n, Some(&mut total)))
                .map_err(sim_err)?;
            drop(guard);
            done += ran;
            py.check_signals()?;
        }
        Ok(total)
    }
}

fn engine_choice(engine: &str) -> PyResult<EngineChoice> {
    match engine {
        "auto" => Ok(EngineChoice::Auto),
        "cpu" => Ok(EngineChoice::Cpu),
        "gpu" => Ok(EngineChoice::Gpu),
        other => Err(PyValueError::new_err(format!(
            "engine: `{other}` is not one of \"auto\", \"cpu\", \"gpu\""
        ))),
    }
}

#[pymethods]
impl Simulation {
    /// Open a simulation of `scene` on `culture` (built from the scene when None), on the
    /// engine asked for. `history` keeps what runs (on disk, in bounded memory) for
    /// `write_nwb`.
    #[new]
    #[pyo3(signature = (scene, culture=None, engine="cpu", history=true))]
    fn new(
        py: Python<'_>,
        scene: &Scene,
        culture: Option<&Culture>,
        engine: &str,
        history: bool,
    ) -> PyResult<Simulation> {
        let choice = engine_choice(engine)?;
        let stop = Arc::new(AtomicBool::new(false));
        let loaded = scene.loaded.clone();
        let given = culture.map(|c| (*c.culture).clone());
        let flag = stop.clone();
        let build = given.is_none();
        let open = move || {
            simulation::Simulation::open(
                loaded,
                SimulationOptions {
                    culture: given,
                    engine: Some(choice),
                    history: history.then_some(None),
                    every_spike: true,
                    stop: Some(flag),
                    ..Default::default()
                },
                &mut |_| {},
            )
        };
        // Growing a culture takes long enough for Ctrl-C to matter: on a thread of its own,
        // watched. A culture given is opened here, on the thread that will step it.
        let opened = match build {
            true => interruptible(py, &stop, open)?,
            false => py.detach(open),
        };
        let sim = opened.map_err(sim_err)?;
        // The stop flag was for building: a run stops by Ctrl-C between batches instead.
        stop.store(false, Ordering::Relaxed);
        let names = sim.electrode_names();
        let batch = sim.scene().scene.run.batch_steps.max(1) as u64;
        Ok(Simulation {
            sim: Mutex::new(sim),
            names,
            batch,
            lag: LagStats::default(),
        })
    }

    /// The time of the next step, ms (the steps run so far).
    #[getter]
    fn time_ms(&self) -> PyResult<u64> {
        Ok(self.lock()?.time_ms())
    }

    /// The electrodes' names, in the order of every per-electrode array.
    #[getter]
    fn electrode_names(&self) -> Vec<String> {
        self.names.clone()
    }

    /// The engine it runs on: `cpu` or `gpu`.
    #[getter]
    fn engine(&self) -> PyResult<String> {
        Ok(self.lock()?.engine().0)
    }

    /// The device the engine runs on.
    #[getter]
    fn adapter(&self) -> PyResult<String> {
        Ok(self.lock()?.engine().1)
    }

    #[getter]
    fn neurons(&self) -> PyResult<usize> {
        Ok(self.lock()?.network().neurons())
    }

    /// Run `ms` milliseconds (whole steps of 1 ms) and return what they produced; with
    /// `samples`, every sample of the extracellular readout too (`Chunk.samples`, µV: 6 MB
    /// per second of culture at 25 kHz and 60 electrodes).
    #[pyo3(signature = (ms, samples=false))]
    fn run(&self, py: Python<'_>, ms: u64, samples: bool) -> PyResult<Chunk> {
        let c = self.run_steps(py, ms, samples)?;
        chunk_to_py(py, c)
    }

    /// One pulse of the scene's shape (`stimulus.pulse_width_ms`) on `pads` from the next
    /// step, at `amplitude_mv` (the scene's `stimulus.amplitude_mv` when None). `pads`:
    /// electrode names, or one of "left", "right", "all", "none".
    #[pyo3(signature = (pads, amplitude_mv=None))]
    fn stimulate(&self, pads: Vec<String>, amplitude_mv: Option<f64>) -> PyResult<()> {
        self.lock()?.stimulate(&pads, amplitude_mv).map_err(sim_err)
    }

    /// Any per-step waveform (mV) on `pads` from the next step: 1-D (the same on every pad)
    /// or 2-D, steps × len(pads).
    fn set_stimulus(
        &self,
        pads: Vec<String>,
        waveform: PyReadonlyArrayDyn<'_, f32>,
    ) -> PyResult<()> {
        let shape = waveform.shape().to_vec();
        let columns = match shape.as_slice() {
            [_] => 1,
            [_, c] => *c,
            _ => {
                return Err(PyValueError::new_err(format!(
                    "waveform: {} dimensions; give a 1-D (steps) or 2-D (steps × pads) array",
                    shape.len()
                )));
            }
        };
        let values: Vec<f32> = waveform.as_array().iter().copied().collect();
        self.lock()?
            .set_stimulus(&pads, &values, columns)
            .map_err(sim_err)
    }

    /// Apply a drug from now ("bicuculline", "cnqx", "apv" in µM; "ttx" in nM), washing in
    /// over `wash_in_s` seconds, as a `[[pharmacology.applications]]` entry would.
    #[pyo3(signature = (drug, concentration, wash_in_s=0.0))]
    fn apply_drug(&self, drug: &str, concentration: f64, wash_in_s: f64) -> PyResult<()> {
        self.lock()?
            .apply_drug(drug, concentration, wash_in_s)
            .map_err(sim_err)
    }

    /// Publish from the next step on Lab Streaming Layer under `name`: the electrode signal
    /// (stream `name`), `name-markers` (spikes, bursts, stimulation) and `name-commands`.
    fn publish_lsl(&self, name: &str) -> PyResult<()> {
        self.lock()?.publish_lsl(name).map_err(sim_err)
    }

    /// Take stimulation commands (JSON strings) from the LSL stream `name`, polled before
    /// each engine batch; replies go to `publish_lsl`'s marker stream.
    fn lsl_stimulation(&self, py: Python<'_>, name: &str) -> PyResult<()> {
        let mut guard = self.lock()?;
        let sim: &mut simulation::Simulation = &mut guard;
        py.detach(|| sim.lsl_stimulation(name)).map_err(sim_err)
    }

    /// The LSL stimulation inlet's counts and command → pulse latencies (ms), or None.
    fn lsl_stimulation_summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let s = self.lock()?.lsl_stimulation_summary();
        json_to_py(py, &to_json(&s)?)
    }

    /// Save the culture's state, the time, the pending stimulation and the backend's state.
    fn save_state(&self) -> PyResult<State> {
        let checkpoint = self.lock()?.save_state().map_err(sim_err)?;
        Ok(State { checkpoint })
    }

    /// Go back (or forward) to a saved state.
    fn restore_state(&self, state: &State) -> PyResult<()> {
        self.lock()?
            .restore_state(&state.checkpoint)
            .map_err(sim_err)
    }

    /// What the scene's `[training]` protocol has measured so far (the summary's `training`
    /// section: per-cycle stimuli to criterion and response ratio, or the tetanus's pathways),
    /// or None for a scene without one.
    fn training<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let t = self.lock()?.training();
        json_to_py(py, &to_json(&t)?)
    }

    /// Run at most `ms` steps, an engine batch at a time, stopping at the step the scene's
    /// `[training]` protocol ends (as `culturesim run` stops); returns the steps run.
    fn _train(&self, py: Python<'_>, ms: u64) -> PyResult<u64> {
        let mut done = 0;
        while done < ms {
            let n = (ms - done).min(self.batch);
            let mut guard = self.lock()?;
            let sim: &mut simulation::Simulation = &mut guard;
            let ran = py.detach(|| sim.train(n)).map_err(sim_err)?;
            drop(guard);
            done += ran;
            py.check_signals()?;
            if ran < n {
                break;
            }
        }
        Ok(done)
    }

    /// Whether the scene's `[training]` protocol has run to its end (None without one).
    fn training_done(&self) -> PyResult<Option<bool>> {
        Ok(self.lock()?.training_done())
    }

    /// Write the culture with the weights it has now (the learned ones under
    /// `plasticity.stdp`) as a culture file, as `culturesim run --save-culture FILE` does;
    /// `Culture.load(path)` (or `culturesim run --culture FILE`) goes on from them.
    fn save_culture(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let mut guard = self.lock()?;
        let sim: &mut simulation::Simulation = &mut guard;
        py.detach(|| sim.save_culture(&path)).map_err(sim_err)
    }

    /// The summary of what has run: the keys `culturesim run --summary` writes.
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let s = self.lock()?.summary();
        json_to_py(py, &to_json(&s)?)
    }

    /// The folder the NWB writer reads (the history so far, with its manifest).
    fn _history_folder(&self) -> PyResult<String> {
        let dir = self.lock()?.history_folder().map_err(sim_err)?;
        Ok(dir.display().to_string())
    }

    /// One tick of a loop: wait (real time) until `due` (s on the loop's clock, `_clock`),
    /// when the tick's last step is due, run its `steps`, and record its lag; a tick
    /// delivered more than `tick_ms` late missed its deadline.
    fn _tick(
        &mut self,
        py: Python<'_>,
        steps: u64,
        realtime: bool,
        due: f64,
        tick_ms: u64,
    ) -> PyResult<Tick> {
        if realtime {
            py.detach(|| wait_until(due));
        }
        let c = self.run_steps(py, steps, false)?;
        let lag_ms = if realtime {
            ((now_s() - due) * 1000.0).max(0.0)
        } else {
            0.0
        };
        self.lag.add(lag_ms, realtime && lag_ms > tick_ms as f64);
        // Each electrode once, in the array's order.
        let mut fired = vec![false; self.names.len()];
        for &e in &c.detected_electrode {
            if let Some(f) = fired.get_mut(e as usize) {
                *f = true;
            }
        }
        let detected: Vec<String> = self
            .names
            .iter()
            .zip(&fired)
            .filter(|(_, f)| **f)
            .map(|(n, _)| n.clone())
            .collect();
        // The tick's arrays are a chunk's.
        let c = chunk_to_py(py, c)?;
        Ok(Tick {
            t_ms: c.t0_ms,
            steps: c.steps,
            spikes_t_ms: c.spikes_t_ms,
            spikes_neuron: c.spikes_neuron,
            pads: c.pads,
            detected,
            detected_t_ms: c.detected_t_ms,
            detected_electrode: c.detected_electrode,
            lag_ms,
        })
    }

    /// Forget the loop statistics (a new loop starts).
    fn _reset_loop_stats(&mut self) {
        self.lag = LagStats::default();
    }

    /// Ticks run by `loop`, missed deadlines (a tick delivered more than one tick late), and
    /// the maximum, mean and 99th-percentile lag (ms).
    fn loop_stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let l = &self.lag;
        let d = PyDict::new(py);
        d.set_item("ticks", l.ticks)?;
        d.set_item("missed", l.missed)?;
        d.set_item(
            "missed_fraction",
            if l.ticks > 0 {
                l.missed as f64 / l.ticks as f64
            } else {
                0.0
            },
        )?;
        d.set_item("max_lag_ms", l.max_ms)?;
        d.set_item(
            "mean_lag_ms",
            if l.ticks > 0 {
                l.sum_ms / l.ticks as f64
            } else {
                0.0
            },
        )?;
        d.set_item("p99_lag_ms", l.quantile(0.99))?;
        Ok(d)
    }

    fn __repr__(&self) -> PyResult<String> {
        let sim = self.lock()?;
        Ok(format!(
            "Simulation({} neurons on {}, t = {} ms)",
            sim.network().neurons(),
            sim.engine().0,
            sim.time_ms()
        ))
    }
}

/// Seconds on a monotonic clock (the loop's wall clock).
fn now_s() -> f64 {
    static T0: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    T0.get_or_init(Instant::now).elapsed().as_secs_f64()
}

/// The loop's wall clock now, s.
#[pyfunction]
fn _clock() -> f64 {
    now_s()
}

/// Sleep until `t` (s on [`now_s`]'s clock): most of it asleep, the last 0.3 ms spinning, so a
/// 1 ms tick is not late by the scheduler's wake-up.
fn wait_until(t: f64) {
    loop {
        let left = t - now_s();
        if left <= 0.0 {
            return;
        }
        if left > 0.0005 {
            std::thread::sleep(Duration::from_secs_f64(left - 0.0003));
        } else {
            std::hint::spin_loop();
        }
    }
}

/// Run a sweep file's points that are not done, `jobs` at once, in this process; write
/// `OUT/results.csv` and return its path and the counts.
#[pyfunction]
#[pyo3(signature = (path, jobs=None))]
fn _sweep<'py>(
    py: Python<'py>,
    path: PathBuf,
    jobs: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    let sweep = culturesim::sweep::Sweep::load(&path).map_err(sweep_err)?;
    let jobs = jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(usize::from)
            .unwrap_or(1)
    });
    if jobs == 0 {
        return Err(PyValueError::new_err("jobs: must be at least 1"));
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let sw = &sweep;
    let report = interruptible(py, &stop, move || {
        culturesim::sweep::local::run_here(sw, jobs, Some(flag), &|_| {})
    })?
    .map_err(sweep_err)?;
    let table = culturesim::sweep::table::write_table(&sweep).map_err(sweep_err)?;
    let d = PyDict::new(py);
    d.set_item("results", table.path.display().to_string())?;
    d.set_item("ran", report.ran)?;
    d.set_item("skipped", report.skipped)?;
    d.set_item(
        "failed",
        report.failed.iter().map(|(k, _)| *k).collect::<Vec<_>>(),
    )?;
    d.set_item("done_elsewhere", report.done_elsewhere)?;
    d.set_item("unknown_columns", table.unknown_columns)?;
    Ok(d)
}

/// The closed loop on a live LSL stream (`loop --source lsl:NAME`): its summary as JSON.
#[pyfunction]
#[pyo3(signature = (scene, stream, duration_s=None, lsl=None, camera=None))]
fn _live_loop(
    py: Python<'_>,
    scene: &Scene,
    stream: String,
    duration_s: Option<f64>,
    lsl: Option<String>,
    camera: Option<String>,
) -> PyResult<String> {
    if let Some(d) = duration_s
        && !(d > 0.0 && d.is_finite())
    {
        return Err(PyValueError::new_err(format!(
            "duration_s: {d} must be a positive number of seconds"
        )));
    }
    let stop = Arc::new(AtomicBool::new(false));
    let opts = culturesim::commands::closed_loop::LoopOptions {
        duration_s,
        lsl,
        camera,
        stop: Some(stop.clone()),
        ..Default::default()
    };
    let loaded = &scene.loaded;
    let s = interruptible(py, &stop, move || {
        culturesim::commands::live_source::run_live(loaded, opts, &stream, &mut |_| {})
    })?
    .map_err(|e| simulation_err(e.to_string()))?;
    to_json(&s)
}

#[pymodule]
fn _culturesim(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("CulturesimError", py.get_type::<CulturesimError>())?;
    let k = kinds(py)?;
    m.add("SceneError", k.scene.bind(py))?;
    m.add("CultureError", k.culture.bind(py))?;
    m.add("SimulationError", k.simulation.bind(py))?;
    m.add("SweepError", k.sweep.bind(py))?;
    m.add_class::<Scene>()?;
    m.add_class::<Culture>()?;
    m.add_class::<Simulation>()?;
    m.add_class::<Chunk>()?;
    m.add_class::<Tick>()?;
    m.add_class::<State>()?;
    m.add_function(wrap_pyfunction!(load_scene, m)?)?;
    m.add_function(wrap_pyfunction!(build, m)?)?;
    m.add_function(wrap_pyfunction!(_sweep, m)?)?;
    m.add_function(wrap_pyfunction!(_live_loop, m)?)?;
    m.add_function(wrap_pyfunction!(_clock, m)?)?;
    m.add_function(wrap_pyfunction!(_scene_from_parts, m)?)?;
    m.add_function(wrap_pyfunction!(_culture_from_bytes, m)?)?;
    Ok(())
}
