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

pub mod report;

use std::collections::BTreeMap;

/// Stimulation the caller gave: `values` (`steps × columns`, mV) on `pads` from step `start`;
/// one column is the same on every pad. Held as given, so its memory is the caller's array's.
#[derive(Debug, Clone)]
struct Segment {
    start: u64,
    pads: Vec<usize>,
    columns: usize,
    values: Vec<f32>,
}

impl Segment {
    fn end(&self) -> u64 {
        self.start + (self.values.len() / self.columns.max(1)) as u64
    }

    /// Pad `j`'s (of `pads`) amplitude at step `t` (within the segment).
    fn at(&self, t: u64, j: usize) -> f32 {
        let row = (t - self.start) as usize * self.columns;
        self.values[row + if self.columns == 1 { 0 } else { j }]
    }
}
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use report::{EpochCounts, Near, epoch_reports, near_sets};
pub use report::{EpochReport, RunSummary};

use crate::culture::{ArrayError, Culture};
use crate::engine::gpu::lanes;
use crate::engine::{EngineOptions, Network, SimState};
use crate::io::nwb::{self, History, NwbError};
use crate::io::record::Sink;
use crate::scene::{
    Application, ArmDriver, ArrayKind, Drug, EngineChoice, LoadedScene, PadSet, StimulusSource,
};
use crate::session::{ArmRecord, Rig, RigOptions, SessionError};
use crate::stimulus::Waveform;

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
    }
}

/// A saved state of a simulation ([`Simulation::save_state`]).
#[derive(Clone)]
pub struct Checkpoint {
    /// The culture it is of: its seed and size.
    culture: (u64, usize, usize),
    engine: SimState,
    chain: crate::session::ChainState,
    stats: crate::session::RunStats,
    counts: Vec<EpochCounts>,
    user: Vec<Segment>,
    user_rows: usize,
    pharmacology: crate::scene::Pharmacology,
    history: Option<(u64, u64)>,
}

impl Checkpoint {
    /// Its time, ms.
    pub fn time_ms(&self) -> u64 {
        self.engine.step
    }
}

/// One stimulation the caller gave (for the stimulation table of an NWB file).
#[derive(Debug, Clone)]
struct UserRow {
    pad: usize,
    start: u64,
    stop: u64,
    amplitude_mv: f64,
    pulse_width_ms: f64,
    pulse_rate_hz: f64,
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
        let files = opts.lvm.is_some() || opts.spikes.is_some() || !opts.sinks.is_empty();
        let rig = Rig::open(
            &loaded,
            RigOptions {
                culture: opts.culture_file.clone(),
                built: opts.culture,
                arm: Some(ArmDriver::Sim),
                lvm: opts.lvm.clone(),
                spikes: opts.spikes.clone(),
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
            Some(parent) => Some(History::create(parent.as_deref(), rig.pads())?),
            None => None,
        };
        let near = near_sets(&rig.net, &rig.culture);
        let counts = vec![EpochCounts::default(); rig.stimulus.epochs.len()];
        let engine_options = rig.engine_options.clone();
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
        })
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

    /// Electrode indices of `names` (`left`, `right`, `all`, `none` or electrode names).
    pub fn pads_of(&self, names: &[String]) -> Result<Vec<usize>, SimulationError> {
        let set = match names {
            [one] if ["left", "right", "all", "none"].contains(&one.as_str()) => {
                PadSet::Named(one.clone())
            }
            _ => PadSet::List(names.to_vec()),
        };
        let pads = self.rig.culture.array.pads(&set, "pads")?;
        if let Some(r) = self
            .rig
            .culture
            .array
            .reference
            .filter(|r| pads.contains(r))
        {
            return Err(SimulationError::Invalid(format!(
                "pads: electrode {} is the reference electrode; it records nothing and \
                 stimulates nothing",
                self.rig.culture.array.electrodes[r].name
            )));
        }
        Ok(pads)
    }

    /// One pulse of the scene's shape (`stimulus.pulse_width_ms` wide) on `pads` from the next
    /// step, at `amplitude_mv` (the scene's `stimulus.amplitude_mv` when `None`).
    pub fn stimulate(
        &mut self,
        pads: &[String],
        amplitude_mv: Option<f64>,
    ) -> Result<(), SimulationError> {
        let idx = self.pads_of(pads)?;
        let s = &self.loaded.scene.stimulus;
        let amplitude = amplitude_mv.unwrap_or(s.amplitude_mv);
        if !amplitude.is_finite() || amplitude.abs() > f32::MAX as f64 {
            return Err(SimulationError::Invalid(format!(
                "amplitude_mv: {amplitude} is not a finite 32-bit amplitude"
            )));
        }
        let width = s.pulse_width_ms.round().max(1.0) as u64;
        let t0 = self.time_ms();
        self.user.push(Segment {
            start: t0,
            pads: idx.clone(),
            columns: 1,
            values: vec![amplitude as f32; width as usize],
        });
        for &p in &idx {
            self.user_rows.push(UserRow {
                pad: p,
                start: t0,
                stop: t0 + width,
                amplitude_mv: amplitude,
                pulse_width_ms: width as f64,
                pulse_rate_hz: 0.0,
            });
        }
        Ok(())
    }

    /// Any per-step waveform on `pads` from the next step: `waveform` holds `steps × columns`
    /// amplitudes (mV), `columns` 1 (the same on every pad) or one per pad.
    pub fn set_stimulus(
        &mut self,
        pads: &[String],
        waveform: &[f32],
        columns: usize,
    ) -> Result<(), SimulationError> {
        let idx = self.pads_of(pads)?;
        if columns != 1 && columns != idx.len() {
            return Err(SimulationError::Invalid(format!(
                "waveform: {columns} columns for {} pads; give one column (the same on every \
                 pad) or one per pad",
                idx.len()
            )));
        }
        if columns == 0 || !waveform.len().is_multiple_of(columns) {
            return Err(SimulationError::Invalid(format!(
                "waveform: {} values do not make rows of {columns}",
                waveform.len()
            )));
        }
        if let Some(i) = waveform.iter().position(|v| !v.is_finite()) {
            return Err(SimulationError::Invalid(format!(
                "waveform: value {i} is {}, not an amplitude",
                waveform[i]
            )));
        }
        let steps = (waveform.len() / columns) as u64;
        let t0 = self.time_ms();
        self.user.push(Segment {
            start: t0,
            pads: idx.clone(),
            columns,
            values: waveform.to_vec(),
        });
        for (j, &p) in idx.iter().enumerate() {
            let peak = (0..steps as usize)
                .map(|k| waveform[k * columns + if columns == 1 { 0 } else { j }].abs())
                .fold(0.0f32, f32::max);
            self.user_rows.push(UserRow {
                pad: p,
                start: t0,
                stop: t0 + steps,
                amplitude_mv: peak as f64,
                pulse_width_ms: f64::NAN,
                pulse_rate_hz: f64::NAN,
            });
        }
        Ok(())
    }

    /// Apply `drug` at `concentration` (the scene's units: µM, TTX nM) from now, washing in
    /// over `wash_in_s` (0: at once), as a `[[pharmacology.applications]]` entry starting now
    /// would. The engine is reopened on the new schedule and its state carried over.
    pub fn apply_drug(
        &mut self,
        drug: &str,
        concentration: f64,
        wash_in_s: f64,
    ) -> Result<(), SimulationError> {
        let drug: Drug =
            serde_json::from_value(serde_json::Value::String(drug.into())).map_err(|_| {
                SimulationError::Invalid(format!(
                    "drug: `{drug}` is not one of bicuculline, cnqx, apv, ttx"
                ))
            })?;
        if !(concentration.is_finite() && concentration >= 0.0) {
            return Err(SimulationError::Invalid(format!(
                "concentration: {concentration} must be a finite number ≥ 0 ({})",
                drug.unit()
            )));
        }
        if !(wash_in_s.is_finite() && wash_in_s >= 0.0) {
            return Err(SimulationError::Invalid(format!(
                "wash_in_s: {wash_in_s} must be a finite number of seconds ≥ 0"
            )));
        }
        let start_s = self.time_ms() as f64 / 1000.0;
        let mut pharmacology = self.loaded.scene.pharmacology.clone();
        pharmacology.applications.push(Application {
            drug,
            concentration,
            start_s,
            wash_in_s,
        });
        self.set_pharmacology(pharmacology)
    }

    /// Run on a new drug schedule: the state saved, the network rebuilt with it, the engine
    /// reopened and the state restored.
    fn set_pharmacology(
        &mut self,
        pharmacology: crate::scene::Pharmacology,
    ) -> Result<(), SimulationError> {
        let mut scene = self.loaded.scene.clone();
        scene.pharmacology = pharmacology;
        let errors = crate::scene::validate::validate(&scene);
        if !errors.is_empty() {
            return Err(SimulationError::Invalid(
                errors
                    .iter()
                    .map(|e| format!("{}: {}", e.key, e.message))
                    .collect::<Vec<_>>()
                    .join("; "),
            ));
        }
        let state = self.rig.engine.save_state().map_err(SessionError::from)?;
        let mut net =
            Network::from_culture(&self.rig.culture, &scene).map_err(SessionError::from)?;
        net.seed = self.rig.net.seed;
        let engine = crate::session::open_engine(net, &self.engine_options, &mut |_| {})?;
        self.rig.replace_engine(engine);
        self.rig
            .engine
            .restore_state(&state)
            .map_err(SessionError::from)?;
        self.loaded.scene.pharmacology = scene.pharmacology;
        Ok(())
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
            let n = (steps - done).min(batch) as usize;
            if let Err(e) = self.batch(n, chunk.as_deref_mut()) {
                result = Err(e);
                break;
            }
            done += n as u64;
        }
        self.wall_seconds += started.elapsed().as_secs_f64();
        result.map(|()| done)
    }

    /// One engine batch of `n` steps.
    fn batch(&mut self, n: usize, mut chunk: Option<&mut Chunk>) -> Result<(), SimulationError> {
        let first = self.time_ms();
        let pads = self.rig.pads();
        let stimulus = self.rig.stimulus.clone();
        stimulus.fill(first, n, &mut self.amps);
        // The caller's stimulation replaces the schedule's on its pads; the pads stimulated
        // at those steps (for the recording) are the epoch's and the caller's.
        let upto = first + n as u64;
        let mut on: BTreeMap<u64, Vec<usize>> = BTreeMap::new();
        for seg in &self.user {
            for t in seg.start.max(first)..seg.end().min(upto) {
                let at = (t - first) as usize * pads;
                let pads_on = on
                    .entry(t)
                    .or_insert_with(|| stimulus.epoch_at(t).map_or(Vec::new(), |e| e.pads.clone()));
                for (j, &p) in seg.pads.iter().enumerate() {
                    self.amps[at + p] = seg.at(t, j);
                    if !pads_on.contains(&p) {
                        pads_on.push(p);
                    }
                }
            }
        }
        self.user.retain(|seg| seg.end() > upto);
        let extra: Vec<(u64, Vec<usize>)> = on
            .into_iter()
            .map(|(t, mut p)| {
                p.sort_unstable();
                (t, p)
            })
            .collect();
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
        let mut history = self.history.as_mut();
        let mut failed: Option<NwbError> = None;
        let mut c = chunk.as_deref_mut();
        let out = self.rig.advance(&self.amps, n, &pads_at, &mut |ev| {
            if let Some(k) = epoch_of(ev.t) {
                for &c in ev.detected {
                    counts[k].detected_left += near.left_pads[c] as u64;
                    counts[k].detected_right += near.right_pads[c] as u64;
                }
            }
            if let Some(c) = c.as_deref_mut() {
                c.pads.extend(ev.row.iter().map(|&v| v as f32));
                for &e in ev.detected {
                    c.detected_t_ms.push(ev.t as i64);
                    c.detected_electrode.push(e as i32);
                }
            }
            if let Some(h) = history.as_deref_mut()
                && failed.is_none()
                && let Err(e) = h.push_row(ev.row)
            {
                failed = Some(e);
            }
        })?;
        if let Some(e) = failed {
            return Err(e.into());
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

    /// Save the culture's state, the time, the caller's pending stimulation and the backend's,
    /// the arm's and the summary's state, to go back to with [`Simulation::restore_state`].
    pub fn save_state(&mut self) -> Result<Checkpoint, SimulationError> {
        let chain = self.rig.chain.state().ok_or_else(|| {
            SimulationError::Invalid("this simulation's arm cannot be checkpointed".into())
        })?;
        Ok(Checkpoint {
            culture: self.culture_id(),
            engine: self.rig.engine.save_state().map_err(SessionError::from)?,
            chain,
            stats: self.rig.stats.clone(),
            counts: self.counts.clone(),
            user: self.user.clone(),
            user_rows: self.user_rows.len(),
            pharmacology: self.loaded.scene.pharmacology.clone(),
            history: self.history.as_ref().map(|h| (h.steps(), h.spikes())),
        })
    }

    /// Go back (or forward) to a saved state: the culture, the time and everything
    /// [`Simulation::save_state`] saved; the NWB history is cut back to it. A simulation
    /// writing files (LVM, spikes, a recording) cannot: its files cannot be unwritten.
    pub fn restore_state(&mut self, c: &Checkpoint) -> Result<(), SimulationError> {
        if self.files {
            return Err(SimulationError::Invalid(
                "restore_state: this simulation writes files (LVM, spikes or a recording) as \
                 it runs, and what they hold cannot be unwritten"
                    .into(),
            ));
        }
        if c.culture != self.culture_id() {
            let (seed, n, s) = c.culture;
            let (seed2, n2, s2) = self.culture_id();
            return Err(SimulationError::Invalid(format!(
                "restore_state: the state is of another culture (seed {seed}, {n} neurons, {s} \
                 synapses); this one is seed {seed2}, {n2} neurons, {s2} synapses"
            )));
        }
        if c.pharmacology != self.loaded.scene.pharmacology {
            self.set_pharmacology(c.pharmacology.clone())?;
        }
        self.rig
            .engine
            .restore_state(&c.engine)
            .map_err(SessionError::from)?;
        self.rig.chain.restore(c.chain.clone());
        self.rig.stats = c.stats.clone();
        self.counts = c.counts.clone();
        self.user = c.user.clone();
        self.user_rows.truncate(c.user_rows);
        if let (Some(h), Some((steps, spikes))) = (self.history.as_mut(), c.history) {
            h.truncate(steps, spikes)?;
        }
        Ok(())
    }

    /// What tells cultures apart for a checkpoint: the seed they were built with, neurons and
    /// synapses.
    fn culture_id(&self) -> (u64, usize, usize) {
        (
            self.rig.culture.seed,
            self.rig.net.neurons(),
            self.rig.net.synapses(),
        )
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
        })
    }

    /// The NWB file's manifest of what has run.
    fn manifest(&self) -> nwb::Manifest {
        let culture = &self.rig.culture;
        let scene = &self.loaded.scene;
        let array = &culture.array;
        let now = self.time_ms();
        let names = |p: usize| array.electrodes[p].name.clone();
        let mut stim = nwb::StimulationColumns::default();
        let mut row = |pad: usize, start: u64, stop: u64, amp: f64, width: f64, rate: f64| {
            let stop = stop.min(now);
            if start < stop {
                stim.electrode.push(names(pad));
                stim.start_s.push(start as f64 / 1000.0);
                stim.stop_s.push(stop as f64 / 1000.0);
                stim.amplitude_mv.push(amp);
                stim.pulse_width_ms.push(width);
                stim.pulse_rate_hz.push(rate);
            }
        };
        let (amp, width, rate) = match &self.rig.stimulus.waveform {
            Waveform::Pulses {
                amplitude,
                width,
                period,
            } => (
                *amplitude as f64,
                *width as f64,
                if *period > 0 {
                    1000.0 / *period as f64
                } else {
                    0.0
                },
            ),
            Waveform::Recording { samples } => (
                samples.iter().fold(0.0f32, |m, v| m.max(v.abs())) as f64,
                f64::NAN,
                f64::NAN,
            ),
        };
        let silent = matches!(scene.stimulus.source, StimulusSource::Pulses) && amp == 0.0;
        if !silent {
            for e in &self.rig.stimulus.epochs {
                for &p in &e.pads {
                    row(p, e.start, e.end, amp, width, rate);
                }
            }
        }
        for u in &self.user_rows {
            row(
                u.pad,
                u.start,
                u.stop,
                u.amplitude_mv,
                u.pulse_width_ms,
                u.pulse_rate_hz,
            );
        }
        let mut drugs = nwb::DrugColumns::default();
        let ph = &scene.pharmacology;
        let mut drug = |d: Drug, conc: f64, start: f64, wash: f64| {
            drugs.drug.push(
                serde_json::to_value(d)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_default(),
            );
            drugs.concentration.push(conc);
            drugs.unit.push(d.unit().to_string());
            drugs.start_s.push(start);
            drugs.wash_in_s.push(wash);
        };
        for (d, c) in [
            (Drug::Bicuculline, ph.bicuculline_um),
            (Drug::Cnqx, ph.cnqx_um),
            (Drug::Apv, ph.apv_um),
            (Drug::Ttx, ph.ttx_nm),
        ] {
            if c > 0.0 {
                drug(d, c, 0.0, 0.0);
            }
        }
        for a in ph
            .applications
            .iter()
            .filter(|a| a.start_s * 1000.0 < now as f64)
        {
            drug(a.drug, a.concentration, a.start_s, a.wash_in_s);
        }
        let net = &self.rig.net;
        nwb::Manifest {
            rate_hz: 1000.0,
            // The dish state of step n is the pads at the end of the step, (n + 1) ms: the
            // same clock as the spikes'.
            pads_t0_ms: 1,
            steps: self.history.as_ref().map_or(0, History::steps),
            electrodes: nwb::ManifestElectrodes {
                name: array.electrodes.iter().map(|e| e.name.clone()).collect(),
                x_um: array.electrodes.iter().map(|e| e.pos_um.x).collect(),
                y_um: array.electrodes.iter().map(|e| e.pos_um.y).collect(),
                reference: array.reference.map(names),
                diameter_um: scene.electrodes.diameter_um,
            },
            array_name: match scene.electrodes.array {
                ArrayKind::Mcs60mea200 => "MCS 60MEA200/30".into(),
                ArrayKind::File => "electrode array from a file".into(),
            },
            stimulation: stim,
            drugs,
            scene_toml: self.loaded.text.clone(),
            scene_full_toml: self.loaded.to_toml(),
            seed: net.seed,
            description: format!(
                "culturesim {}: a simulated culture of {} neurons ({} synapses) on a \
                 multi-electrode array, seed {}{}",
                env!("CARGO_PKG_VERSION"),
                net.neurons(),
                net.synapses(),
                net.seed,
                match &self.loaded.path {
                    Some(p) => format!(", scene {}", p.display()),
                    None => String::new(),
                }
            ),
            neurons: net.neurons(),
            spikes: self.history.as_ref().map_or(0, History::spikes),
        }
    }

    /// Write what has run as an NWB file at `path` (needs the history: `history` in the
    /// options), with the writer embedded in this binary. The simulation can go on afterwards.
    pub fn write_nwb(&mut self, path: &Path, overwrite: bool) -> Result<(), SimulationError> {
        let dir = self.history_folder()?;
        nwb::convert(&dir, path, overwrite)?;
        Ok(())
    }

    /// Complete the history folder for the NWB writer (the manifest and the cells beside the
    /// spooled arrays) and return it; it stays valid until the simulation runs on.
    pub fn history_folder(&mut self) -> Result<PathBuf, SimulationError> {
        let manifest = self.manifest();
        let culture = &self.rig.culture;
        let xs: Vec<f32> = culture.cells.pos_um.iter().map(|p| p.x).collect();
        let ys: Vec<f32> = culture.cells.pos_um.iter().map(|p| p.y).collect();
        let cells = nwb::ManifestCells {
            x_um: &xs,
            y_um: &ys,
            excitatory: &self.rig.net.excitatory,
        };
        let Some(h) = self.history.as_mut() else {
            return Err(SimulationError::Invalid(
                "write_nwb: this simulation keeps no history (it was opened without one)".into(),
            ));
        };
        Ok(h.write_manifest(&manifest, &cells)?.to_path_buf())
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
        });
        (Finished { summary, end }, finished)
    }
}

/// A finished simulation: its summary, and what is left of its rig.
pub struct Finished {
    pub summary: RunSummary,
    pub end: crate::session::RigEnd,
}

/// What a summary is made of.
struct Parts<'a> {
    engine: &'a dyn crate::engine::Engine,
    net: &'a Network,
    culture: &'a Culture,
    build_seconds: f64,
    stats: &'a crate::session::RunStats,
    epochs: &'a [crate::stimulus::ScheduledEpoch],
    counts: &'a [EpochCounts],
    near: &'a Near,
    done: u64,
    analysis: &'a crate::analysis::Analysis,
    backend: crate::backend::BackendSummary,
    arm: ArmRecord,
    lvm: Option<&'a Path>,
    interrupted: bool,
    wall_seconds: f64,
}

fn summarize(p: Parts<'_>) -> RunSummary {
    let exc = p.net.excitatory.iter().filter(|&&e| e).count();
    RunSummary {
        engine: p.engine.kind().to_string(),
        adapter: p.engine.adapter(),
        neurons: p.net.neurons(),
        synapses: p.net.synapses(),
        seed: p.net.seed,
        culture_seed: p.culture.seed,
        build_seconds: p.build_seconds,
        stats: p.stats.report(p.net.neurons(), exc, p.wall_seconds),
        epochs: epoch_reports(
            p.epochs,
            p.counts,
            p.near,
            p.net.neurons(),
            p.done,
            p.analysis,
        ),
        lvm: p.lvm.map(|p| p.display().to_string()),
        interrupted: p.interrupted,
        bursts: p.analysis.summary(),
        evoked: p.analysis.evoked(),
        backend: p.backend,
        arm: p.arm,
    }
}
