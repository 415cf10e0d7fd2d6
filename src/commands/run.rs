//! `culturesim run`: a scene's schedule, headless and as fast as possible, on a
//! [`Rig`](crate::session::Rig): the dish states stream to an LVM file (volts, a row per ms
//! or per extracellular sample, one column per electrode named by its label) and to the
//! recording; the summary reports the engine's counts, per-epoch rates and bursts, the
//! bursts and evoked responses of the whole run ([`crate::analysis`]) and the backend's
//! record; every neuron spike can go to a CSV file (`--spikes`, [`crate::session::spikes`]).
//! Ctrl-C (or SIGTERM) stops after the current batch; the files are complete up to there.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use crate::engine::gpu::lanes;
use crate::io::record::{Recorder, Sink};
use crate::scene::{ArmDriver, LoadedScene};
use crate::session::SessionError;
pub use crate::simulation::{EpochReport, RunSummary};
use crate::simulation::{Finished, Simulation, SimulationError, SimulationOptions};

/// What to run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Use this culture file instead of building the scene's culture.
    pub culture: Option<PathBuf>,
    /// Override the duration, s.
    pub duration_s: Option<f64>,
    /// Write pad voltages here.
    pub lvm: Option<PathBuf>,
    /// Write every neuron spike here (`t_ms,neuron`).
    pub spikes: Option<PathBuf>,
    /// Write the extracellular signal as an Open Ephys recording in this folder.
    pub openephys: Option<PathBuf>,
    /// Write the extracellular recording's ground truth here.
    pub ground_truth: Option<PathBuf>,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
    /// Raised to stop the run early (Ctrl-C); checked between batches.
    pub stop: Option<Arc<AtomicBool>>,
    /// Write the plots (`total_motion`, `raster`, `pad_traces`, `activation`, and the burst
    /// figures `asdr`, `raster_bursts`, `psth`) into this folder.
    pub plots: Option<PathBuf>,
    /// Record every message to this MCAP file.
    pub record: Option<PathBuf>,
    /// Run as one culture of a shared GPU batch (a sweep's `gpu_batch`).
    pub gpu_batch: Option<lanes::Ticket>,
    /// Write the run as an NWB file here (through the Python writer, `crate::io::nwb`).
    pub nwb: Option<PathBuf>,
    /// Publish the run on LSL under this name (`--lsl`).
    pub lsl: Option<String>,
    /// Write the culture with its weights at the end (the learned ones under STDP) to this
    /// culture file (`--save-culture`).
    pub save_culture: Option<PathBuf>,
}

/// Run a scene.
pub fn run(
    loaded: &LoadedScene,
    opts: &RunOptions,
    notice: &mut dyn FnMut(&str),
) -> Result<RunSummary, SimulationError> {
    let scene = &loaded.scene;
    // With a `[training]` protocol and no length given, the run ends with the protocol (at
    // most the protocol's longest, every cycle at its most stimuli).
    let until_trained =
        scene.training.is_some() && opts.duration_s.is_none() && scene.run.duration_s.is_none();
    let duration_s =
        opts.duration_s
            .or(scene.run.duration_s)
            .unwrap_or_else(|| match &scene.training {
                Some(t) => t.longest_s().max(scene.stimulus.schedule_s()),
                None => scene.stimulus.schedule_s(),
            });
    if !(duration_s > 0.0 && duration_s.is_finite()) {
        return Err(SessionError::Invalid(
            "the run has no length: give --duration SECONDS or stimulus epochs".into(),
        )
        .into());
    }
    let total_steps = (duration_s * 1000.0).round() as u64;
    if total_steps == 0 {
        return Err(SessionError::Invalid(format!(
            "the run is {duration_s} s long, shorter than one 1 ms step: give --duration 0.001 or more"
        ))
        .into());
    }
    if scene.arm.driver != ArmDriver::Sim {
        notice("arm: `run` drives the simulated arm; arm.driver applies to `culturesim loop`");
    }
    for late in scene.pharmacology.late_applications(duration_s) {
        notice(&late);
    }
    let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
    if let Some(p) = &opts.record {
        let names = crate::session::channel_names(loaded)?;
        sinks.push(Box::new(
            Recorder::create(p, &names).map_err(SessionError::from)?,
        ));
    }
    let nwb_parent = opts.nwb.as_ref().map(|path| {
        Some(match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        })
    });
    let mut sim = Simulation::open(
        loaded.clone(),
        SimulationOptions {
            culture_file: opts.culture.clone(),
            lvm: opts.lvm.clone(),
            spikes: opts.spikes.clone(),
            openephys: opts.openephys.clone(),
            ground_truth: opts.ground_truth.clone(),
            history: nwb_parent,
            sinks,
            plots: opts.plots.is_some(),
            stop: opts.stop.clone(),
            gpu_batch: opts.gpu_batch.clone(),
            ..Default::default()
        },
        notice,
    )?;
    if let Some(name) = &opts.lsl {
        sim.publish_lsl(name)?;
        notice(&format!(
            "lsl: publishing {name} (signal), {name}-markers, {name}-commands"
        ));
    }
    let bar = progress_bar(opts.progress, total_steps);
    let batch = scene.run.batch_steps as u64;
    let mut done = 0u64;
    let mut result = Ok(());
    // The simulation watches the stop flag (Ctrl-C, SIGTERM) between its batches.
    let trained = |sim: &Simulation| until_trained && sim.training_done() == Some(true);
    while done < total_steps && !sim.interrupted() && !trained(&sim) {
        let steps = (total_steps - done).min(batch);
        let ran = if until_trained {
            sim.train(steps)
        } else {
            sim.advance(steps, None)
        };
        match ran {
            Ok(n) => done += n,
            Err(e) => {
                result = Err(e);
                break;
            }
        }
        bar.set_position(done);
    }
    bar.finish_and_clear();
    let finished_training = trained(&sim);
    // The culture as it ends (learned weights), complete or interrupted.
    if result.is_ok()
        && let Some(path) = &opts.save_culture
    {
        result = sim.save_culture(path);
    }
    // The NWB file holds what ran, complete or interrupted, and is written before the other
    // files are finished (its history is the simulation's).
    if result.is_ok()
        && let Some(path) = &opts.nwb
    {
        result = sim.write_nwb(path, true);
    }
    // Whatever happened, the files are finished before anything is reported.
    let (finished, closed) = sim.finish();
    result?;
    closed?;
    let Finished { mut summary, end } = finished;
    summary.interrupted = done < total_steps && !finished_training;
    if let (Some(dir), Some(data)) = (&opts.plots, &end.chain.plot) {
        crate::io::plot::session::write_plots(
            dir,
            data,
            &end.chain.summary,
            &end.chain.analysis,
            &end.stimulus.epochs,
            done as f64 / 1000.0,
        )
        .map_err(SessionError::from)?;
    }
    Ok(summary)
}

/// A progress bar over simulated ms, hidden unless asked for.
fn progress_bar(show: bool, total_steps: u64) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(total_steps);
    b.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} ms  {per_sec}  eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b
}
