//! A simulation a program drives step by step: the library's front door, used by `culturesim
//! run` and by the Python package. It is a [`Rig`] (culture, engine, dish states, backend, arm,
//! outputs) with the scene's stimulation schedule, stimulation the caller adds
//! ([`Simulation::stimulate`], [`Simulation::set_stimulus`]), drugs applied while it runs
//! ([`Simulation::apply_drug`]), checkpoints ([`Simulation::save_state`]), the run summary of
//! what has run ([`Simulation::summary`]) and, where asked for, the history an NWB file is
//! made from ([`crate::io::nwb`]).
//!
//! [`Simulation::advance`] runs in engine batches of `run.batch_steps`; how the caller splits
//! a run into calls does not change a single spike (the engines' noise is drawn by step and
//! neuron, never from a stream), so `run(1000)` twice is `run(2000)`.

mod checkpoint;
mod history;
pub mod report;
mod stimulation;
pub mod training;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

pub use checkpoint::Checkpoint;
use report::{EpochCounts, Near, Parts, near_sets, summarize};
pub use report::{EpochReport, RunSummary};
use stimulation::{Segment, UserRow};

use crate::culture::{ArrayError, Culture};
use crate::engine::gpu::lanes;
use crate::engine::{EngineOptions, Network};
use crate::io::nwb::{History, NwbError};
use crate::io::record::Sink;
use crate::scene::{ArmDriver, EngineChoice, LoadedScene};
use crate::session::{Rig, RigOptions, SessionError};

/// Why a call on a simulation was refused (bad arguments; the simulation is unchanged).
#[derive(Debug, thiserror::Error)]
pub enum SimulationError {
    #[error(transparent)]
    Session(#[from] SessionError),
    #[error(transparent)]
    Array(#[from] ArrayError),
    #[error(transparent)]
    Nwb(#[from] NwbError),
    #[error("{0}")]
    Invalid(String),
}

/// How to open a simulation.
#[derive(Default)]
pub struct SimulationOptions {
    /// A culture built before (in memory).
    pub culture: Option<Culture>,
    /// Or a culture file.
    pub culture_file: Option<PathBuf>,
    /// The engine, instead of the scene's `run.engine`.
    pub engine: Option<EngineChoice>,
    /// Write the dish states to this LVM file.
    pub lvm: Option<PathBuf>,
    /// Write every neuron spike to this CSV file.
    pub spikes: Option<PathBuf>,
    /// Write the extracellular signal as an Open Ephys recording in this folder.
    pub openephys: Option<PathBuf>,
    /// Write the extracellular recording's ground truth to this JSON file.
    pub ground_truth: Option<PathBuf>,
    /// Keep the history an NWB file is made from, in a folder inside this one (`Some(None)`:
    /// the system's temporary folder).
    pub history: Option<Option<PathBuf>>,
    /// Where every message goes (MCAP recording, live view).
    pub sinks: Vec<Box<dyn Sink>>,
    /// Collect what `--plots` draws.
    pub plots: bool,
    /// Raised by Ctrl-C or SIGTERM: building stops, and [`Simulation::advance`] returns at the
    /// end of the batch it is in.
    pub stop: Option<Arc<AtomicBool>>,
    /// Run as one culture of a shared GPU batch (a sweep's `gpu_batch`).
    pub gpu_batch: Option<lanes::Ticket>,
    /// Keep every spike of every batch (the engine's raster sized for it): what a caller that
    /// reads the spikes of each call needs.
    pub every_spike: bool,
}

/// What a call to [`Simulation::advance`] produced, when the caller asks for it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Chunk {
    /// The first step's time, ms.
    pub t0_ms: u64,
    pub steps: usize,
    /// Electrodes (the width of `pads`).
    pub electrodes: usize,
    /// Every neuron spike: its step (ms) and neuron, in step order, then neuron order.
    pub spikes_t_ms: Vec<i64>,
    pub spikes_neuron: Vec<i32>,
    /// The dish states, `steps × electrodes`: the values an LVM file holds (volts).
    pub pads: Vec<f32>,
    /// Electrodes whose spike detector fired, and when.
    pub detected_t_ms: Vec<i64>,
    pub detected_electrode: Vec<i32>,
    /// Set by the caller: keep every sample of the extracellular readout in `samples`.
    pub want_samples: bool,
    /// With `want_samples`, every sample, `(steps × samples per step) × electrodes`, µV (for
    /// `storage = "int16"`, whole multiples of `readout.uv_per_unit`).
    pub samples: Vec<f32>,
}

impl Chunk {
    fn clear(&mut self, t0: u64, electrodes: usize) {
        self.t0_ms = t0;
        self.steps = 0;
        self.electrodes = electrodes;
        self.spikes_t_ms.clear();
        self.spikes_neuron.clear();
        self.pads.clear();
        self.detected_t_ms.clear();
        self.detected_electrode.clear();
        self.samples.clear();
    }
}

/// A culture on an engine, stepped by its caller.
pub struct Simulation {
    loaded: LoadedScene,
    rig: Rig,
    engine_options: EngineOptions,
    near: Near,
    counts: Vec<EpochCounts>,
    amps: Vec<f32>,
    /// The caller's stimulation not yet run, in the order given: it replaces the schedule's
    /// on its pads at its steps, and a later segment a former one.
    user: Vec<Segment>,
    user_rows: Vec<UserRow>,
    history: Option<History>,
    stop: Option<Arc<AtomicBool>>,
    lvm: Option<PathBuf>,
    /// Wall seconds spent in `advance`.
    wall_seconds: f64,
    interrupted: bool,
    files: bool,
    /// `publish_lsl`'s marker stream (the stimulation inlet answers there).
    lsl_markers: Option<crate::io::lsl::publish::Markers>,
    /// `lsl_stimulation`'s inlet: commands polled at each batch.
    stim_in: Option<crate::io::lsl::stim::StimInlet>,
    /// The scene's `[training]` protocol in progress.
    training: Option<training::Trainer>,
}

impl Simulation {
    /// Build (or load) the culture and open the engine the scene or `opts` asks for.
    pub fn open(
        loaded: LoadedScene,
        opts: SimulationOptions,
        notice: &mut dyn FnMut(&str),
    ) -> Result<Simulation, SimulationError> {
        let mut loaded = loaded;
        if let Some(engine) = opts.engine {
            loaded.scene.run.engine = engine;
        }
        let files = opts.lvm.is_some()
            || opts.spikes.is_some()
            || opts.openephys.is_some()
            || opts.ground_truth.is_some()
            || !opts.sinks.is_empty();
        let rig = Rig::open(
            &loaded,
            RigOptions {
                culture: opts.culture_file.clone(),
                built: opts.culture,
                arm: Some(ArmDriver::Sim),
                lvm: opts.lvm.clone(),
                spikes: opts.spikes.clone(),
                openephys: opts.openephys.clone(),
                ground_truth: opts.ground_truth.clone(),
                every_spike: opts.every_spike,
                sinks: opts.sinks,
                plots: opts.plots,
                stop: opts.stop.clone(),
                gpu_batch: opts.gpu_batch,
                ..Default::default()
            },
            notice,
        )?;
        let history = match &opts.history {
            Some(parent) => Some(History::create(
                parent.as_deref(),
                rig.pads() * loaded.scene.readout.samples_per_step(),
            )?),
            None => None,
        };
        let near = near_sets(&rig.net, &rig.culture);
        let counts = vec![EpochCounts::default(); rig.stimulus.epochs.len()];
        let engine_options = rig.engine_options.clone();
        let training = match &loaded.scene.training {
            Some(t) => Some(
                training::Trainer::new(
                    t,
                    &rig.culture.array,
                    loaded.scene.stimulus.amplitude_mv,
                    loaded.scene.stimulus.pulse_width_ms.round().max(1.0) as u64,
                )
                .map_err(|e| SimulationError::Invalid(e.to_string()))?,
            ),
            None => None,
        };
        Ok(Simulation {
            loaded,
            rig,
            engine_options,
            near,
            counts,
            amps: Vec::new(),
            user: Vec::new(),
            user_rows: Vec::new(),
            history,
            stop: opts.stop,
            lvm: opts.lvm,
            wall_seconds: 0.0,
            interrupted: false,
            files,
            lsl_markers: None,
            stim_in: None,
            training,
        })
    }

    /// Publish from the next step on LSL under `name` (`--lsl NAME`): the signal, the markers
    /// (spikes, bursts, stimulation) and the decoder's commands.
    pub fn publish_lsl(&mut self, name: &str) -> Result<(), SimulationError> {
        if self.lsl_markers.is_some() {
            return Err(SimulationError::Invalid(
                "this simulation already publishes on LSL".into(),
            ));
        }
        self.lsl_markers = Some(self.rig.publish_lsl(name, &self.loaded)?);
        self.files = true;
        Ok(())
    }

    /// Take stimulation commands from the LSL stream `name` (found within `lsl.timeout_s`),
    /// polled before each engine batch; replies go to the marker stream of
    /// [`Simulation::publish_lsl`] where one is published.
    pub fn lsl_stimulation(&mut self, name: &str) -> Result<(), SimulationError> {
        if self.stim_in.is_some() {
            return Err(SimulationError::Invalid(
                "this simulation already takes LSL stimulation commands".into(),
            ));
        }
        let sc = &self.loaded.scene;
        let inlet = crate::io::lsl::stim::StimInlet::open(
            name,
            sc.lsl.timeout_s,
            &self.rig.culture.array,
            sc.stimulus.amplitude_mv,
            sc.stimulus.pulse_width_ms.round().max(1.0) as u32,
            self.lsl_markers.clone(),
        )
        .map_err(SessionError::from)?;
        self.stim_in = Some(inlet);
        Ok(())
    }

    /// The LSL stimulation inlet's counts and latencies so far.
    pub fn lsl_stimulation_summary(&self) -> Option<crate::io::lsl::stim::StimSummary> {
        self.stim_in.as_ref().map(|s| s.summary())
    }

    /// The time of the next step, ms (steps run so far).
    pub fn time_ms(&self) -> u64 {
        self.rig.engine.step()
    }

    pub fn scene(&self) -> &LoadedScene {
        &self.loaded
    }

    pub fn culture(&self) -> &Culture {
        &self.rig.culture
    }

    pub fn network(&self) -> &Network {
        &self.rig.net
    }
    /// The culture with the weights it has now: the learned ones under STDP
    /// ([`crate::session::Rig::learned_culture`]).
    pub fn learned_culture(&mut self) -> Result<Culture, SimulationError> {
        Ok(self.rig.learned_culture()?)
    }

    /// Write the culture with the weights it has now as a culture file (`--save-culture`).
    pub fn save_culture(&mut self, path: &std::path::Path) -> Result<(), SimulationError> {
        Ok(self.rig.save_culture(path)?)
    }

    /// The electrodes' names, in the order of every per-electrode value.
    pub fn electrode_names(&self) -> Vec<String> {
        self.rig.net.pad_names.clone()
    }

    /// The engine's kind (`cpu`, `gpu`) and device.
    pub fn engine(&self) -> (String, String) {
        (
            self.rig.engine.kind().to_string(),
            self.rig.engine.adapter(),
        )
    }

    /// Whether the stop flag stopped the last [`Simulation::advance`] early.
    pub fn interrupted(&self) -> bool {
        self.interrupted
    }

    /// Run `steps` steps (1 ms each) in engine batches; the outputs get every step, and
    /// `chunk`, when given, what they produced. Returns the steps run: fewer when the stop
    /// flag was raised (the outputs complete up to there).
    pub fn advance(
        &mut self,
        steps: u64,
        mut chunk: Option<&mut Chunk>,
    ) -> Result<u64, SimulationError> {
        let pads = self.rig.pads();
        if let Some(c) = chunk.as_deref_mut() {
            c.clear(self.time_ms(), pads);
        }
        self.advance_into(steps, chunk)
    }

    /// [`Simulation::advance`], appending to what `chunk` holds (a chunk that holds nothing
    /// starts at the next step) instead of replacing it.
    pub fn advance_into(
        &mut self,
        steps: u64,
        mut chunk: Option<&mut Chunk>,
    ) -> Result<u64, SimulationError> {
        let started = std::time::Instant::now();
        if let Some(c) = chunk.as_deref_mut()
            && c.steps == 0
        {
            c.clear(self.time_ms(), self.rig.pads());
        }
        let batch = self.loaded.scene.run.batch_steps.max(1) as u64;
        let mut done = 0;
        let mut result = Ok(());
        self.interrupted = false;
        while done < steps {
            if self
                .stop
                .as_ref()
                .is_some_and(|s| s.load(Ordering::Relaxed))
            {
                self.interrupted = true;
                break;
            }
            let mut n = (steps - done).min(batch);
            // The protocol's stimulus due now goes out, and the batch ends before the next
            // (the protocol judges each response before it decides on the next stimulus).
            if self.training.is_some() {
                let now = self.rig.engine.step();
                while let Some(p) = self.training.as_mut().and_then(|t| t.pulse(now)) {
                    self.push_pulse(now, &p.pads, p.amplitude_mv, p.width);
                }
                if let Some(next) = self.training.as_ref().and_then(|t| t.next_pulse()) {
                    n = n.min(next.saturating_sub(now).max(1));
                }
            }
            let n = n as usize;
            if let Err(e) = self.batch(n, chunk.as_deref_mut()) {
                result = Err(e);
                break;
            }
            done += n as u64;
            if let Some(tr) = self.training.as_mut() {
                tr.settle(self.rig.engine.step());
            }
        }
        self.wall_seconds += started.elapsed().as_secs_f64();
        result.map(|()| done)
    }

    /// One engine batch of `n` steps.
    fn batch(&mut self, n: usize, mut chunk: Option<&mut Chunk>) -> Result<(), SimulationError> {
        let first = self.time_ms();
        let stimulus = self.rig.stimulus.clone();
        stimulus.fill(first, n, &mut self.amps);
        // The caller's stimulation replaces the schedule's on its pads; the pads stimulated
        // at those steps (for the recording) are the epoch's and the caller's.
        let extra = self.apply_user(first, n);
        if let Some(s) = self.stim_in.as_mut() {
            let pads = self.rig.pads();
            s.poll(first, &mut |line| eprintln!("culturesim: {line}"))
                .map_err(SessionError::from)?;
            s.overlay(first, n as u64, pads, &mut self.amps);
        }
        let pads_at = |t: u64| -> &[usize] {
            match extra.binary_search_by_key(&t, |(s, _)| *s) {
                Ok(i) => extra[i].1.as_slice(),
                Err(_) => stimulus.epoch_at(t).map_or(&[][..], |e| e.pads.as_slice()),
            }
        };
        let epoch_of = |t: u64| {
            stimulus
                .epochs
                .iter()
                .position(|e| e.start <= t && t < e.end)
        };
        let (counts, near) = (&mut self.counts, &self.near);
        let mut trainer = self.training.as_mut();
        let mut history = self.history.as_mut();
        let mut failed: Option<NwbError> = None;
        let mut c = chunk.as_deref_mut();
        let out = self.rig.advance(&self.amps, n, &pads_at, &mut |ev| {
            if let Some(tr) = trainer.as_deref_mut()
                && !ev.detected.is_empty()
            {
                tr.detected(ev.t, ev.detected);
            }
            if let Some(k) = epoch_of(ev.t) {
                for &c in ev.detected {
                    counts[k].detected_left += near.left_pads[c] as u64;
                    counts[k].detected_right += near.right_pads[c] as u64;
                }
            }
            if let Some(c) = c.as_deref_mut() {
                c.pads.extend(ev.row.iter().map(|&v| v as f32));
                if c.want_samples {
                    // The readout's µV through the backend's volts and back: exact in f32.
                    c.samples.extend(ev.rows.iter().map(|&v| (v * 1e6) as f32));
                }
                for &e in ev.detected {
                    c.detected_t_ms.push(ev.t as i64);
                    c.detected_electrode.push(e as i32);
                }
            }
            if let Some(h) = history.as_deref_mut()
                && failed.is_none()
                && let Err(e) = h.push_row(ev.rows)
            {
                failed = Some(e);
            }
        })?;
        if let Some(e) = failed {
            return Err(e.into());
        }
        if let Some(s) = self.stim_in.as_mut() {
            s.delivered(first, n as u64).map_err(SessionError::from)?;
        }
        for &(s, i) in &out.spikes {
            let t = out.first_step + s as u64;
            if let Some(k) = epoch_of(t) {
                let c = &mut counts[k];
                c.all += 1;
                c.near_left += near.left[i as usize] as u64;
                c.near_right += near.right[i as usize] as u64;
            }
        }
        if let Some(h) = self.history.as_mut() {
            let mut lo = 0;
            while lo < out.spikes.len() {
                let s = out.spikes[lo].0;
                let hi = lo + out.spikes[lo..].iter().take_while(|x| x.0 == s).count();
                h.push_spikes(
                    out.first_step + s as u64,
                    out.spikes[lo..hi].iter().map(|&(_, i)| i),
                )?;
                lo = hi;
            }
        }
        if let Some(c) = chunk {
            c.steps += n;
            c.spikes_t_ms.extend(
                out.spikes
                    .iter()
                    .map(|&(s, _)| (out.first_step + s as u64) as i64),
            );
            c.spikes_neuron
                .extend(out.spikes.iter().map(|&(_, i)| i as i32));
        }
        Ok(())
    }

    /// What the scene's `[training]` protocol has measured so far (`None` without one).
    pub fn training(&self) -> Option<training::TrainingReport> {
        self.training.as_ref().map(|t| t.report())
    }

    /// Run at most `max_steps` steps, stopping at the step the scene's `[training]` protocol
    /// ends (its last window judged), whatever the calls' sizes; returns the steps run (0
    /// without a protocol, or once it has ended).
    pub fn train(&mut self, max_steps: u64) -> Result<u64, SimulationError> {
        let batch = self.loaded.scene.run.batch_steps.max(1) as u64;
        let mut ran = 0;
        while ran < max_steps && self.training_done() == Some(false) && !self.interrupted {
            let now = self.time_ms();
            let mut n = (max_steps - ran).min(batch);
            if let Some(next) = self.training.as_ref().and_then(|t| t.next_pulse())
                && next > now
            {
                n = n.min(next - now);
            }
            let got = self.advance(n, None)?;
            ran += got;
            if got < n {
                break;
            }
        }
        Ok(ran)
    }

    /// Whether the scene's `[training]` protocol has run to its end (`None` without one).
    pub fn training_done(&self) -> Option<bool> {
        self.training.as_ref().map(|t| t.done())
    }

    /// The summary of what has run (the keys of `culturesim run --summary`).
    pub fn summary(&self) -> RunSummary {
        let (backend, arm, analysis) = self.rig.chain.records();
        summarize(Parts {
            engine: self.rig.engine.as_ref(),
            net: &self.rig.net,
            culture: &self.rig.culture,
            build_seconds: self.rig.build_seconds,
            stats: &self.rig.stats,
            epochs: &self.rig.stimulus.epochs,
            counts: &self.counts,
            near: &self.near,
            done: self.time_ms(),
            analysis: &analysis,
            backend,
            arm,
            lvm: self.lvm.as_deref(),
            interrupted: self.interrupted,
            wall_seconds: self.wall_seconds,
            training: self.training(),
        })
    }

    /// Stop the arm and finish every output (whatever failed before); the summary of what
    /// ran and what is left of the rig (for the figures), and the first error finishing the
    /// outputs.
    pub fn finish(self) -> (Finished, Result<(), SessionError>) {
        let Simulation {
            rig,
            near,
            counts,
            lvm,
            wall_seconds,
            interrupted,
            training,
            ..
        } = self;
        let done = rig.engine.step();
        let (end, finished) = rig.finish();
        let summary = summarize(Parts {
            engine: end.engine.as_ref(),
            net: &end.net,
            culture: &end.culture,
            build_seconds: end.build_seconds,
            stats: &end.stats,
            epochs: &end.stimulus.epochs,
            counts: &counts,
            near: &near,
            done,
            analysis: &end.chain.analysis,
            backend: end.chain.summary.clone(),
            arm: end.chain.arm.clone(),
            lvm: lvm.as_deref(),
            interrupted,
            wall_seconds,
            training: training.as_ref().map(|t| t.report()),
        });
        (Finished { summary, end }, finished)
    }
}

/// A finished simulation: its summary, and what is left of its rig.
pub struct Finished {
    pub summary: RunSummary,
    pub end: crate::session::RigEnd,
}
