//! `culturesim replay`: an LVM recording played through the backend as if it came from a
//! culture — channels matched to the scene's electrodes by name, one row per dish state, paced
//! 1 ms per row with `realtime` — on the same [`Chain`] (backend, simulated arm, outputs) as a
//! live run. The scene's schedule says what was stimulated when (a recording does not), for
//! artefact blanking and subtraction as in the live run.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use serde::Serialize;

use crate::backend::{Backend, BackendSummary};
use crate::io::lvm::LvmReader;
use crate::io::record::{Recorder, Sink};
use crate::scene::{ArmDriver, LoadedScene};
use crate::session::{ArmRecord, Chain, Outputs, Pacer, PlotData, SessionError};
use crate::stimulus::Stimulus;

/// What to replay.
#[derive(Debug, Clone, Default)]
pub struct ReplayOptions {
    /// Pace the dish states to the wall clock.
    pub realtime: bool,
    /// Raised to stop early (Ctrl-C).
    pub stop: Option<Arc<AtomicBool>>,
    /// Write the plots into this folder.
    pub plots: Option<PathBuf>,
    /// Record every message to this MCAP file.
    pub record: Option<PathBuf>,
}

/// What `replay` reports (key names are a contract, see the README).
#[derive(Debug, Clone, Serialize)]
pub struct ReplaySummary {
    pub source: String,
    pub dish_states: u64,
    pub seconds: f64,
    pub wall_seconds: f64,
    pub realtime: bool,
    pub interrupted: bool,
    #[serde(flatten)]
    pub backend: BackendSummary,
    #[serde(flatten)]
    pub arm: ArmRecord,
}

/// Play the recording at `path` through the backend.
pub fn replay(
    loaded: &LoadedScene,
    path: &Path,
    opts: &ReplayOptions,
) -> Result<ReplaySummary, SessionError> {
    let scene = &loaded.scene;
    let layout = crate::culture::layout_for(loaded)?;
    let mut reader = LvmReader::open(path)?;
    if (reader.delta_x() - 0.001).abs() > 1e-9 {
        return Err(SessionError::Invalid(format!(
            "{}: Delta_X is {} s; dish states come at 1 kHz (0.001 s)",
            path.display(),
            reader.delta_x()
        )));
    }
    let channels = reader.channels().to_vec();
    let mut index = Vec::with_capacity(layout.electrodes.len());
    for e in &layout.electrodes {
        match channels.iter().position(|c| *c == e.name) {
            Some(i) => index.push(i),
            None => {
                return Err(SessionError::Invalid(format!(
                    "{}: the recording has no channel `{}` for electrode {} of the layout (its \
                     channels: {})",
                    path.display(),
                    e.name,
                    e.name,
                    channels.join(", ")
                )));
            }
        }
    }
    if let Some(extra) = channels
        .iter()
        .find(|c| !layout.electrodes.iter().any(|e| &e.name == *c))
    {
        return Err(SessionError::Invalid(format!(
            "{}: the recording's channel `{extra}` is not an electrode of the layout",
            path.display()
        )));
    }
    let backend = Backend::new(scene, &layout)?;
    let stimulus = Stimulus::from_scene(loaded, &layout)?;
    let names: Vec<String> = layout.electrodes.iter().map(|e| e.name.clone()).collect();
    let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
    if let Some(p) = &opts.record {
        sinks.push(Box::new(Recorder::create(p, &names)?));
    }
    let arm = crate::drivers::open_arm(ArmDriver::Sim, scene, &Default::default())?;
    let mut chain = Chain::new(backend, arm, Outputs::new(None, sinks, names.len())?);
    if opts.plots.is_some() {
        chain = chain.with_plots(PlotData::new(&layout)?);
    }
    let mut row = Vec::new();
    let mut state = vec![0f64; index.len()];
    let mut amps: Vec<f32> = Vec::new();
    let pacer = Pacer::start(opts.realtime, opts.stop.clone());
    let mut k = 0u64;
    let mut result = Ok(());
    loop {
        match reader.next_row(&mut row) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                result = Err(e.into());
                break;
            }
        }
        if pacer.stopped() {
            break;
        }
        pacer.wait_until_step(k);
        for (s, &i) in state.iter_mut().zip(&index) {
            *s = row[i];
        }
        // The backend's statistics would turn one NaN or infinity into nonsense for the window.
        if let Some(j) = state.iter().position(|v| !v.is_finite()) {
            result = Err(SessionError::Invalid(format!(
                "{}:{}: channel `{}` has {} where a voltage is needed (an empty cell, NaN or \
                 Inf): the backend cannot replay a missing sample",
                path.display(),
                reader.line(),
                layout.electrodes[j].name,
                state[j]
            )));
            break;
        }
        stimulus.fill(k, 1, &mut amps);
        let pads = stimulus.epoch_at(k).map_or(&[][..], |e| e.pads.as_slice());
        if let Err(e) = chain.push(k, &state, &amps, pads) {
            result = Err(e);
            break;
        }
        k += 1;
    }
    let interrupted = pacer.stopped();
    let (end, finished) = chain.finish();
    result?;
    finished?;
    if let (Some(dir), Some(data)) = (&opts.plots, &end.plot) {
        crate::backend::plots::write_plots(
            dir,
            data,
            &end.summary,
            &stimulus.epochs,
            k as f64 / 1000.0,
        )?;
    }
    Ok(ReplaySummary {
        source: path.display().to_string(),
        dish_states: k,
        seconds: k as f64 / 1000.0,
        wall_seconds: pacer.wall_seconds(),
        realtime: opts.realtime,
        interrupted,
        backend: end.summary,
        arm: end.arm,
    })
}
