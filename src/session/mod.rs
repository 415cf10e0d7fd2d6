//! The session layer: the chain every command runs, built in one place and stepped one way.
//!
//! ```text
//! Rig::open:  culture (file or plating + growth) → Stimulus → Network → Engine (engine::open)
//!             → DishStates → Chain { Backend, Arm, Outputs (LVM spool, MCAP, live view,
//!             spike file) }
//! Rig::advance(amps, n):  engine.step_batch → RunStats → for each step: DishStates::fill
//!             → Chain::push (backend decides, the arm moves, Outputs::step, the burst
//!             tracker) → the caller's hook → the step's neuron spikes
//!             (Outputs::neuron_spikes); then the batch's neuron spikes → Chain::neurons
//! ```
//!
//! `run` steps a [`Rig`] through the scene's schedule as fast as it can; `loop` steps it in
//! batches paced by a [`pacing::Pacer`], choosing the stimulation from camera frames; `replay`
//! feeds a recording's rows into a [`chain::Chain`] without an engine; `bench` opens engines
//! through [`open_network`] and [`open_engine`]. Each ends through [`Rig::finish`] /
//! [`chain::Chain::finish`]: the arm stops and every file is finished, whatever happened.

pub mod chain;
pub mod dish;
pub mod emit;
pub mod pacing;
pub mod spikes;
pub mod stimrecord;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

pub use crate::io::plot::PlotData;
pub use chain::{ArmRecord, Chain, ChainEnd, ChainState, StepEvent};
pub use dish::{DishStates, ReadoutNoise};
pub use emit::{LvmTarget, Outputs, RunStats, Stats};
pub use pacing::{Histogram, Latency, Pacer, Realtime};

use crate::analysis::{BurstTracker, TrackerSetup};
use crate::backend::{Backend, BackendError};
use crate::camera::CameraError;
use crate::culture::file::{self, CultureFileError};
use crate::culture::{self, ArrayError, BuildError, Culture};
use crate::drivers::ArmOptions;
use crate::engine::gpu::lanes;
use crate::engine::{self, BatchOutput, Engine, EngineError, EngineOptions, Network, NetworkError};
use crate::io::live::LiveError;
use crate::io::lvm::{LvmError, LvmWriteOptions};
use crate::io::record::{RecordError, Sink};
use crate::scene::{ArmDriver, LoadedScene, StimTarget};
use crate::stimulus::{Stimulus, StimulusError};

/// Why a session could not start, or stopped.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error(transparent)]
    Build(#[from] BuildError),
    #[error(transparent)]
    CultureFile(#[from] CultureFileError),
    #[error(transparent)]
    Array(#[from] ArrayError),
    #[error(transparent)]
    Stimulus(#[from] StimulusError),
    #[error(transparent)]
    Network(#[from] NetworkError),
    #[error(transparent)]
    Engine(#[from] EngineError),
    #[error(transparent)]
    Backend(#[from] BackendError),
    #[error(transparent)]
    Camera(#[from] CameraError),
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error(transparent)]
    Live(#[from] LiveError),
    #[error(transparent)]
    Lsl(#[from] crate::io::lsl::LslError),
    #[error(transparent)]
    OpenEphys(#[from] crate::io::openephys::OpenEphysError),
    #[error(transparent)]
    Truth(#[from] crate::readout::extracellular::truth::TruthError),
    #[error(
        "{0} needs readout.model = \"extracellular\" (the paper model records 1 kHz voltage sums, no spikes to the sample)"
    )]
    NeedsExtracellular(&'static str),
    #[error(transparent)]
    Lvm(#[from] LvmError),
    #[error(transparent)]
    StimRecord(#[from] stimrecord::StimRecordError),
    #[error(transparent)]
    Arm(#[from] crate::drivers::OpenArmError),
    #[error(transparent)]
    Plot(#[from] crate::io::plot::PlotError),
    #[error("{what} {}: {source}", path.display())]
    Io {
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "writing {} failed: {source} ({})",
        lvm.display(),
        match kept {
            Some(p) => format!("the pad voltages are kept in {}, raw f64 rows", p.display()),
            None => "the pad voltages could not be kept either".into(),
        }
    )]
    LvmWrite {
        lvm: PathBuf,
        kept: Option<PathBuf>,
        source: crate::io::lvm::LvmWriteError,
    },
    /// The engine's raster dropped spikes of a batch while every spike goes to a file.
    #[error(
        "{}: the engine kept only {kept} of the {total} spikes of the batch from step \
         {first_step}: its raster holds {capacity} per batch (run.raster_capacity; 0, the \
         default, sizes it for every spike up to 16777216), so the run stops there, the spike \
         file complete up to step {first_step}; raise run.raster_capacity or lower \
         run.batch_steps",
        path.display()
    )]
    SpikesDropped {
        path: PathBuf,
        first_step: u64,
        kept: usize,
        total: u64,
        capacity: u32,
    },
    /// Options that do not make a session (a run with no length).
    #[error("{0}")]
    Invalid(String),
}

/// The culture a session uses: from a culture file, or built from the scene; and the seconds
/// it took.
pub fn open_culture(
    loaded: &LoadedScene,
    culture_file: Option<&Path>,
    stop: Option<&AtomicBool>,
) -> Result<(Culture, f64), SessionError> {
    let t = Instant::now();
    let c = match culture_file {
        Some(path) => file::load(path)?,
        None => culture::build_until(loaded, stop)?.culture,
    };
    Ok((c, t.elapsed().as_secs_f64()))
}

/// The network the engines run, from a culture.
pub fn open_network(loaded: &LoadedScene, culture: &Culture) -> Result<Network, SessionError> {
    Ok(Network::from_culture(culture, &loaded.scene)?)
}

/// The engine the options ask for (see [`engine::open`]); its one-line notice goes to `notice`.
pub fn open_engine(
    net: Network,
    opts: &EngineOptions,
    notice: &mut dyn FnMut(&str),
) -> Result<Box<dyn Engine>, SessionError> {
    let (engine, line) = engine::open(net, opts)?;
    notice(&line);
    Ok(engine)
}

/// The electrode names of the scene's array (channel names of every output).
pub fn channel_names(loaded: &LoadedScene) -> Result<Vec<String>, SessionError> {
    Ok(culture::array_for(loaded)?
        .electrodes
        .iter()
        .map(|e| e.name.clone())
        .collect())
}

/// LVM header date and time (`YYYY/MM/DD`, `HH:MM:SS.ffffff`) of now, UTC.
pub fn lvm_now() -> (String, String) {
    let stamp = humantime::format_rfc3339_micros(std::time::SystemTime::now()).to_string();
    // 2026-12-13T09:53:29.123456Z
    let date = stamp.get(0..10).unwrap_or("1904-01-01").replace('-', "/");
    let time = stamp.get(11..26).unwrap_or("00:00:00.000000").to_string();
    (date, time)
}

/// How to open a rig.
#[derive(Default)]
pub struct RigOptions {
    /// Use this culture file instead of building the scene's culture.
    pub culture: Option<PathBuf>,
    /// Or this culture, built before.
    pub built: Option<Culture>,
    /// Size the engine's raster for every spike of a batch, and stop rather than drop one (as
    /// with a spike file): a caller reads every spike.
    pub every_spike: bool,
    /// The arm the decisions drive (the scene's `arm.driver` when absent).
    pub arm: Option<ArmDriver>,
    pub arm_options: ArmOptions,
    /// Write the dish states to this LVM file.
    pub lvm: Option<PathBuf>,
    /// Write every neuron spike to this CSV file ([`spikes`]).
    pub spikes: Option<PathBuf>,
    /// Write the extracellular signal as an Open Ephys binary recording in this folder.
    pub openephys: Option<PathBuf>,
    /// Write the extracellular recording's ground truth to this JSON file.
    pub ground_truth: Option<PathBuf>,
    /// Where every message goes (MCAP recording, live view).
    pub sinks: Vec<Box<dyn Sink>>,
    /// Collect what `--plots` draws.
    pub plots: bool,
    /// Raised by Ctrl-C or SIGTERM: building the culture stops there (nothing is written).
    pub stop: Option<Arc<AtomicBool>>,
    /// Run the culture as one of a GPU batch shared with other sessions (a sweep's
    /// `gpu_batch`) instead of on an engine of its own.
    pub gpu_batch: Option<lanes::Ticket>,
}

/// A culture on an engine, with its dish states, backend, arm and outputs.
pub struct Rig {
    pub culture: Culture,
    pub build_seconds: f64,
    /// The scene's stimulus (waveform and schedule), shared with the caller's hooks.
    pub stimulus: Arc<Stimulus>,
    /// The network as the engine runs it.
    pub net: Network,
    pub engine: Box<dyn Engine>,
    pub dish: DishStates,
    /// The extracellular readout's files, where asked for.
    pub extracellular_files: Option<dish::ExtracellularFiles>,
    pub chain: Chain,
    pub stats: RunStats,
    pub arm: ArmDriver,
    /// The options the engine was opened with.
    pub engine_options: EngineOptions,
    /// Every spike of a batch is kept, or the batch is an error ([`RigOptions::every_spike`]).
    every_spike: bool,
    /// The artefact-only control (`stimulus.target = readout`): no neuron is stimulated; the
    /// artefact still appears on the pads.
    readout_only: bool,
    zero: Vec<f32>,
    out: BatchOutput,
    row: Vec<f64>,
    /// Spikes the engine keeps per batch.
    raster_capacity: u32,
}

impl Rig {
    /// Build the rig a scene describes.
    pub fn open(
        loaded: &LoadedScene,
        opts: RigOptions,
        notice: &mut dyn FnMut(&str),
    ) -> Result<Rig, SessionError> {
        let scene = &loaded.scene;
        // The extracellular outputs need the extracellular readout: refused before any work.
        if scene.readout.model != crate::scene::ReadoutModel::Extracellular {
            if opts.openephys.is_some() {
                return Err(SessionError::NeedsExtracellular("--openephys"));
            }
            if opts.ground_truth.is_some() {
                return Err(SessionError::NeedsExtracellular("--ground-truth"));
            }
        }
        let given = opts.culture.is_some() || opts.built.is_some();
        let (culture, build_seconds) = match opts.built {
            Some(c) => (c, 0.0),
            None => open_culture(loaded, opts.culture.as_deref(), opts.stop.as_deref())?,
        };
        let stimulus = Arc::new(Stimulus::from_scene(loaded, &culture.array)?);
        let arm_choice = opts.arm.unwrap_or(scene.arm.driver);
        let arm = crate::drivers::open_arm(arm_choice, scene, &opts.arm_options)?;
        let mut net = open_network(loaded, &culture)?;
        // The run's random draws (the neurons' noise, the readout's): the culture's seed, or
        // the command line's where it gives one for a culture built before.
        let seed = match given && loaded.seed_given {
            true => scene.run.seed,
            false => culture.seed,
        };
        net.seed = seed;
        let mut engine_options = EngineOptions::from_scene(scene);
        // The extracellular readout draws every spike's waveform: none may be dropped.
        let every_spike = opts.every_spike
            || opts.spikes.is_some()
            || scene.readout.model == crate::scene::ReadoutModel::Extracellular;
        // Automatic raster (0): room for every neuron at every step of the longest batch a
        // command runs, so that no spike misses the file or the caller.
        if every_spike && scene.run.raster_capacity == 0 {
            let batch = scene.run.batch_steps.max(scene.closed_loop.batch_ms) as usize;
            engine_options.raster_capacity =
                spikes::raster_capacity_for_spikes(net.neurons(), batch)
                    .max(engine_options.raster_for(&net));
        }
        let spike_file = match &opts.spikes {
            Some(path) => Some(spikes::SpikeWriter::create(path)?),
            None => None,
        };
        let raster_capacity = engine_options.raster_for(&net);
        let engine: Box<dyn Engine> = match &opts.gpu_batch {
            Some(ticket) => {
                let lane = ticket.join(net, &engine_options)?;
                notice(&format!(
                    "engine: gpu on {}, as the sweep's gpu_batch asks",
                    lane.adapter()
                ));
                Box::new(lane)
            }
            None => open_engine(net, &engine_options, notice)?,
        };
        let net = engine.network().clone();
        let mut dish = DishStates::new(loaded, &culture, seed);
        let extracellular_files = match dish.extracellular.as_mut() {
            Some(ex) => dish::ExtracellularFiles::open(
                opts.openephys.as_deref(),
                opts.ground_truth.as_deref(),
                ex,
                loaded,
                &culture,
            )?,
            None if opts.openephys.is_some() => {
                return Err(SessionError::NeedsExtracellular("--openephys"));
            }
            None if opts.ground_truth.is_some() => {
                return Err(SessionError::NeedsExtracellular("--ground-truth"));
            }
            None => None,
        };
        let backend = Backend::new(scene, &culture.array)?;
        let lvm = opts.lvm.map(|path| {
            let (date, time) = lvm_now();
            LvmTarget {
                path,
                channels: net.pad_names.clone(),
                delta_x_s: 1.0 / scene.readout.rate_hz(),
                options: LvmWriteOptions {
                    date,
                    time,
                    description: Some(format!(
                        "culturesim {}: {} neurons, seed {}",
                        env!("CARGO_PKG_VERSION"),
                        net.neurons(),
                        seed
                    )),
                    ..Default::default()
                },
            }
        });
        let mut outputs = Outputs::new(lvm, opts.sinks, net.pads())?;
        if let Some(w) = spike_file {
            outputs = outputs.with_spikes(w);
        }
        let tracker = BurstTracker::new(TrackerSetup {
            array: &culture.array,
            detect_from_step: scene.detector.window as u64,
            neurons: Some(&culture.cells.pos_um),
            raster: opts.plots,
        });
        let mut chain = Chain::new(backend, arm, outputs, tracker);
        if opts.plots {
            chain = chain.with_plots(PlotData::new(&culture.array)?);
        }
        let pads = net.pads();
        Ok(Rig {
            culture,
            build_seconds,
            stimulus,
            net,
            engine,
            dish,
            extracellular_files,
            chain,
            stats: RunStats::default(),
            arm: arm_choice,
            engine_options,
            every_spike,
            readout_only: scene.stimulus.target == StimTarget::Readout,
            zero: Vec::new(),
            out: BatchOutput::default(),
            row: vec![0.0; pads * scene.readout.samples_per_step()],
            raster_capacity,
        })
    }

    pub fn pads(&self) -> usize {
        self.net.pads()
    }

    /// Publish the run on LSL (`--lsl NAME`): the signal, markers and commands streams, from
    /// the next step on; the marker stream, for the replies of a stimulation inlet.
    pub fn publish_lsl(
        &mut self,
        name: &str,
        loaded: &LoadedScene,
    ) -> Result<crate::io::lsl::publish::Markers, SessionError> {
        let opts =
            crate::io::lsl::publish::PublishOptions::from_scene(name, &loaded.scene, self.net.seed);
        let sink = crate::io::lsl::publish::LslSink::open(&opts, &self.culture.array)?;
        let wait = loaded.scene.lsl.wait_for_consumer_s;
        if wait > 0.0 && !sink.wait_for_consumer(wait) {
            eprintln!("culturesim: lsl: no consumer of {name} within {wait} s; publishing anyway");
        }
        let markers = sink.markers();
        self.chain.outputs().add_sink(Box::new(sink));
        Ok(markers)
    }

    /// Run on `engine` from now on (a new drug schedule: the caller carries the state over).
    pub fn replace_engine(&mut self, engine: Box<dyn Engine>) {
        self.net = engine.network().clone();
        self.engine = engine;
    }

    /// Run `n` steps with `amps` (`n × pads`: each pad's stimulus at each step): the engine
    /// steps, its counts go to [`Rig::stats`], and each step's dish state goes through the
    /// chain (`stim_pads(t)`: the pads stimulated at step t, for the recording), then to
    /// `on_step`. Returns the engine's batch (spikes per neuron, pad sums).
    pub fn advance<'s>(
        &mut self,
        amps: &[f32],
        n: usize,
        stim_pads: &dyn Fn(u64) -> &'s [usize],
        on_step: &mut dyn FnMut(&StepEvent),
    ) -> Result<&BatchOutput, SessionError> {
        let pads = self.net.pads();
        if self.readout_only {
            // Zeros are never written, so the buffer only grows.
            if self.zero.len() < amps.len() {
                self.zero.resize(amps.len(), 0.0);
            }
            self.engine
                .step_batch(&self.zero[..amps.len()], n, &mut self.out)?;
        } else {
            self.engine.step_batch(amps, n, &mut self.out)?;
        }
        // A spike file (or a caller reading every spike) misses what the raster dropped: stop
        // before this batch instead, every output complete up to its first step.
        if self.out.raster_dropped > 0 && self.every_spike {
            let path = self.chain.outputs().spike_file().map_or_else(
                || PathBuf::from("the spikes of the batch"),
                Path::to_path_buf,
            );
            return Err(SessionError::SpikesDropped {
                path,
                first_step: self.out.first_step,
                kept: self.out.spikes.len(),
                total: self.out.spikes_total(),
                capacity: self.raster_capacity,
            });
        }
        self.stats.add_batch(&self.out, &self.net.excitatory);
        let mut lo = 0;
        for s in 0..n {
            let t = self.out.first_step + s as u64;
            let stim = &amps[s * pads..(s + 1) * pads];
            let fired = spikes::step_range(&self.out.spikes, lo, s as u32);
            match self.dish.extracellular.as_mut() {
                Some(ex) => {
                    let neurons = self.out.spikes[fired.clone()].iter().map(|&(_, i)| i);
                    ex.step(t, neurons, stim);
                    ex.fill_volts(&mut self.row);
                    if let Some(files) = self.extracellular_files.as_mut() {
                        files.step(ex, t, stim)?;
                    }
                }
                None => self.dish.fill(&self.out, s, stim, &mut self.row),
            }
            let ev = self.chain.push(t, &self.row, stim, stim_pads(t))?;
            on_step(&ev);
            lo = fired.end;
            let neurons = self.out.spikes[fired].iter().map(|&(_, i)| i);
            self.chain.outputs().neuron_spikes(t, neurons)?;
        }
        self.chain.neurons(&self.out)?;
        Ok(&self.out)
    }

    /// The culture with the weights it has now: the learned ones where the network has STDP
    /// (`plasticity.stdp.enabled`), else the culture as it was built or loaded.
    pub fn learned_culture(&mut self) -> Result<Culture, SessionError> {
        let state = self.engine.save_state()?;
        Ok(match &state.plastic {
            Some(p) => self.net.culture_with_weights(&self.culture, &p.weights),
            None => self.culture.clone(),
        })
    }

    /// Write [`Rig::learned_culture`] as a culture file (`--save-culture`): loaded with
    /// `--culture`, a run goes on from the learned weights.
    pub fn save_culture(&mut self, path: &Path) -> Result<(), SessionError> {
        let c = self.learned_culture()?;
        file::save(&c, path)?;
        Ok(())
    }

    /// Stop the arm and finish every output; what the chain recorded, and the first error
    /// finishing the outputs.
    pub fn finish(mut self) -> (RigEnd, Result<(), SessionError>) {
        let (chain, mut finished) = self.chain.finish();
        if let (Some(files), Some(ex)) = (
            self.extracellular_files.take(),
            self.dish.extracellular.as_mut(),
        ) {
            let t = self.engine.step();
            finished = finished.and(files.finish(ex, t));
        }
        let end = RigEnd {
            culture: self.culture,
            net: self.net,
            engine: self.engine,
            stats: self.stats,
            build_seconds: self.build_seconds,
            stimulus: self.stimulus,
            arm: self.arm,
            chain,
        };
        (end, finished)
    }
}

/// What is left of a rig once its outputs are finished.
pub struct RigEnd {
    pub culture: Culture,
    pub net: Network,
    pub engine: Box<dyn Engine>,
    pub stats: RunStats,
    pub build_seconds: f64,
    pub stimulus: Arc<Stimulus>,
    pub arm: ArmDriver,
    pub chain: ChainEnd,
}

impl RigEnd {
    /// The summary numbers of what ran.
    pub fn stats(&self, wall_seconds: f64) -> Stats {
        let exc = self.net.excitatory.iter().filter(|&&e| e).count();
        self.stats.report(self.net.neurons(), exc, wall_seconds)
    }
}
