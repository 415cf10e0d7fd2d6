//! `culturesim run`: a scene's schedule, headless and as fast as possible, on a
//! [`Rig`](crate::session::Rig): the dish states stream to an LVM file (1 ms per row, volts,
//! one column per electrode named by its label) and to the recording; the summary reports the
//! engine's counts, per-epoch rates and bursts, the bursts and evoked responses of the whole
//! run ([`crate::analysis`]) and the backend's record; every neuron spike can go to a CSV file
//! (`--spikes`, [`crate::session::spikes`]). Ctrl-C (or SIGTERM) stops after
//! the current batch; the files are complete up to there.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use serde::Serialize;

use crate::analysis::{Analysis, BurstSummary, EvokedGroup};
use crate::backend::BackendSummary;
use crate::culture::Culture;
use crate::engine::Network;
use crate::engine::gpu::lanes;
use crate::io::record::{Recorder, Sink};
use crate::scene::{ArmDriver, LoadedScene, PadSet};
use crate::session::{ArmRecord, Pacer, Rig, RigOptions, SessionError, Stats};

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
}

/// Activity during one epoch of the schedule.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EpochReport {
    pub start_s: f64,
    pub end_s: f64,
    pub pads: String,
    /// Mean rate of all neurons, Hz.
    pub rate_hz: f64,
    /// Mean rate of the neurons within half a pad radius of the left-half / right-half pads, Hz.
    pub rate_near_left_hz: f64,
    pub rate_near_right_hz: f64,
    /// Spikes the backend detected per left-half / right-half pad per second (what the decoder
    /// sees; 0 while the detector is still learning its statistics).
    pub detected_left_per_pad_hz: f64,
    pub detected_right_per_pad_hz: f64,
    /// Bursts that started in the epoch (the same keys as the run's `bursts`).
    pub bursts: BurstSummary,
}

/// The summary JSON of a run (key names are a contract, see the README).
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub engine: String,
    pub adapter: String,
    pub neurons: usize,
    pub synapses: usize,
    /// The seed of the run's random draws (noise): the culture's, or `--seed` with `--culture`.
    pub seed: u64,
    /// The seed the culture was built with.
    pub culture_seed: u64,
    pub build_seconds: f64,
    /// Steps, rates, faults, raster drops, timing.
    #[serde(flatten)]
    pub stats: Stats,
    pub epochs: Vec<EpochReport>,
    pub lvm: Option<String>,
    /// The run was stopped before its duration (Ctrl-C); everything above covers what ran.
    pub interrupted: bool,
    /// The backend's record: spikes per channel, commands, total motion.
    #[serde(flatten)]
    pub backend: BackendSummary,
    /// The simulated arm's yaw over time.
    #[serde(flatten)]
    pub arm: ArmRecord,
    /// Electrode- and neuron-level bursts over the run.
    pub bursts: BurstSummary,
    /// Responses to single pulses, per stimulated pad set (absent without pulses).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub evoked: Vec<EvokedGroup>,
}

/// Spike counts of one epoch: all neurons, those near the left/right pads; detected spikes on
/// the left/right pads.
#[derive(Debug, Clone, Copy, Default)]
struct EpochCounts {
    all: u64,
    near_left: u64,
    near_right: u64,
    detected_left: u64,
    detected_right: u64,
}

/// Run a scene.
pub fn run(
    loaded: &LoadedScene,
    opts: &RunOptions,
    notice: &mut dyn FnMut(&str),
) -> Result<RunSummary, SessionError> {
    let scene = &loaded.scene;
    let duration_s = opts
        .duration_s
        .or(scene.run.duration_s)
        .unwrap_or_else(|| scene.stimulus.schedule_s());
    if !(duration_s > 0.0 && duration_s.is_finite()) {
        return Err(SessionError::Invalid(
            "the run has no length: give --duration SECONDS or stimulus epochs".into(),
        ));
    }
    let total_steps = (duration_s * 1000.0).round() as u64;
    if total_steps == 0 {
        return Err(SessionError::Invalid(format!(
            "the run is {duration_s} s long, shorter than one 1 ms step: give --duration 0.001 or more"
        )));
    }
    if scene.arm.driver != ArmDriver::Sim {
        notice("arm: `run` drives the simulated arm; arm.driver applies to `culturesim loop`");
    }
    for late in scene.pharmacology.late_applications(duration_s) {
        notice(&late);
    }
    let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
    if let Some(p) = &opts.record {
        sinks.push(Box::new(Recorder::create(
            p,
            &crate::session::channel_names(loaded)?,
        )?));
    }
    let mut rig = Rig::open(
        loaded,
        RigOptions {
            culture: opts.culture.clone(),
            arm: Some(ArmDriver::Sim),
            lvm: opts.lvm.clone(),
            spikes: opts.spikes.clone(),
            sinks,
            plots: opts.plots.is_some(),
            stop: opts.stop.clone(),
            gpu_batch: opts.gpu_batch.clone(),
            ..Default::default()
        },
        notice,
    )?;
    let near = near_sets(&rig.net, &rig.culture);
    let bar = progress_bar(opts.progress, total_steps);
    let batch = scene.run.batch_steps as u64;
    let mut counts = vec![EpochCounts::default(); rig.stimulus.epochs.len()];
    let mut amps = Vec::new();
    let pacer = Pacer::start(false, opts.stop.clone());
    let mut done = 0u64;
    let mut result = Ok(());
    let stimulus = rig.stimulus.clone();
    let epoch_of = |t: u64| {
        stimulus
            .epochs
            .iter()
            .position(|e| e.start <= t && t < e.end)
    };
    let pads_at = |t: u64| stimulus.epoch_at(t).map_or(&[][..], |e| e.pads.as_slice());
    while done < total_steps && !pacer.stopped() {
        let steps = (total_steps - done).min(batch) as usize;
        stimulus.fill(done, steps, &mut amps);
        let stepped = rig.advance(&amps, steps, &pads_at, &mut |ev| {
            if let Some(k) = epoch_of(ev.t) {
                for &c in ev.detected {
                    counts[k].detected_left += near.left_pads[c] as u64;
                    counts[k].detected_right += near.right_pads[c] as u64;
                }
            }
        });
        let out = match stepped {
            Ok(out) => out,
            Err(e) => {
                result = Err(e);
                break;
            }
        };
        for &(s, i) in &out.spikes {
            if let Some(k) = epoch_of(out.first_step + s as u64) {
                let c = &mut counts[k];
                c.all += 1;
                c.near_left += near.left[i as usize] as u64;
                c.near_right += near.right[i as usize] as u64;
            }
        }
        done += steps as u64;
        bar.set_position(done);
    }
    let wall = pacer.wall_seconds();
    bar.finish_and_clear();
    let interrupted = done < total_steps;
    // Whatever happened, the files are finished before anything is reported.
    let (end, finished) = rig.finish();
    result?;
    finished?;
    let stats = end.stats(wall);
    if let (Some(dir), Some(data)) = (&opts.plots, &end.chain.plot) {
        crate::io::plot::session::write_plots(
            dir,
            data,
            &end.chain.summary,
            &end.chain.analysis,
            &end.stimulus.epochs,
            done as f64 / 1000.0,
        )?;
    }
    let epochs = epoch_reports(
        &end.stimulus.epochs,
        &counts,
        &near,
        end.net.neurons(),
        done,
        &end.chain.analysis,
    );
    Ok(RunSummary {
        engine: end.engine.kind().to_string(),
        adapter: end.engine.adapter(),
        neurons: end.net.neurons(),
        synapses: end.net.synapses(),
        seed: end.net.seed,
        culture_seed: end.culture.seed,
        build_seconds: end.build_seconds,
        stats,
        epochs,
        lvm: opts.lvm.as_ref().map(|p| p.display().to_string()),
        interrupted,
        bursts: end.chain.analysis.summary(),
        evoked: end.chain.analysis.evoked(),
        backend: end.chain.summary,
        arm: end.chain.arm,
    })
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

/// Per-epoch rates of the epochs that started before step `done`.
fn epoch_reports(
    epochs: &[crate::stimulus::ScheduledEpoch],
    counts: &[EpochCounts],
    near: &Near,
    neurons: usize,
    done: u64,
    analysis: &Analysis,
) -> Vec<EpochReport> {
    let count = |m: &[bool]| m.iter().filter(|&&b| b).count().max(1) as f64;
    let (n_left, n_right) = (count(&near.left), count(&near.right));
    let (pads_left, pads_right) = (count(&near.left_pads), count(&near.right_pads));
    let n = neurons as f64;
    epochs
        .iter()
        .zip(counts)
        .filter(|(e, _)| e.start < done)
        .map(|(e, c)| {
            let secs = ((e.end.min(done) - e.start) as f64 / 1000.0).max(1e-3);
            EpochReport {
                start_s: e.start as f64 / 1000.0,
                end_s: e.end.min(done) as f64 / 1000.0,
                pads: e.label.clone(),
                rate_hz: c.all as f64 / (n * secs),
                rate_near_left_hz: c.near_left as f64 / (n_left * secs),
                rate_near_right_hz: c.near_right as f64 / (n_right * secs),
                detected_left_per_pad_hz: c.detected_left as f64 / (pads_left * secs),
                detected_right_per_pad_hz: c.detected_right as f64 / (pads_right * secs),
                bursts: analysis.summary_between(e.start, e.end.min(done)),
            }
        })
        .collect()
}

/// The neurons within half a pad radius (stimulation weight ≥ 0.5) of the left-half and
/// right-half pads — the cells a pad stimulates and senses most — and those pads.
struct Near {
    left: Vec<bool>,
    right: Vec<bool>,
    left_pads: Vec<bool>,
    right_pads: Vec<bool>,
}

fn near_sets(net: &Network, culture: &Culture) -> Near {
    let n = net.neurons();
    let (mut left, mut right) = (vec![false; n], vec![false; n]);
    let set = |name: &str| {
        culture
            .array
            .pads(&PadSet::Named(name.into()), "pads")
            .unwrap_or_default()
    };
    let (l, r) = (set("left"), set("right"));
    for e in net.stim_entries.iter().filter(|e| e.weight >= 0.5) {
        if l.contains(&(e.pad as usize)) {
            left[e.neuron as usize] = true;
        }
        if r.contains(&(e.pad as usize)) {
            right[e.neuron as usize] = true;
        }
    }
    let mask = |set: &[usize]| {
        let mut m = vec![false; net.pads()];
        for &p in set {
            m[p] = true;
        }
        m
    };
    Near {
        left,
        right,
        left_pads: mask(&l),
        right_pads: mask(&r),
    }
}
