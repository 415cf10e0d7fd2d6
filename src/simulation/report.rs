//! The run summary (the `run` command's `--summary`, `Simulation::summary`) and the per-epoch
//! counts it reports.

use std::path::Path;

use serde::Serialize;

use crate::analysis::{Analysis, BurstSummary, EvokedGroup};
use crate::backend::BackendSummary;
use crate::culture::Culture;
use crate::engine::Network;
use crate::scene::PadSet;
use crate::session::{ArmRecord, Stats};
use crate::stimulus::ScheduledEpoch;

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

/// The summary JSON of a run (key names are a contract, see the book's outputs page).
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
    /// What the `[training]` protocol measured (absent without one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub training: Option<super::training::TrainingReport>,
}

/// Spike counts of one epoch: all neurons, those near the left/right pads; detected spikes on
/// the left/right pads.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct EpochCounts {
    pub all: u64,
    pub near_left: u64,
    pub near_right: u64,
    pub detected_left: u64,
    pub detected_right: u64,
}

/// Per-epoch rates of the epochs that started before step `done`.
pub(crate) fn epoch_reports(
    epochs: &[ScheduledEpoch],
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
pub(crate) struct Near {
    pub left: Vec<bool>,
    pub right: Vec<bool>,
    pub left_pads: Vec<bool>,
    pub right_pads: Vec<bool>,
}

pub(crate) fn near_sets(net: &Network, culture: &Culture) -> Near {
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

/// What a summary is made of.
pub(super) struct Parts<'a> {
    pub(super) engine: &'a dyn crate::engine::Engine,
    pub(super) net: &'a Network,
    pub(super) culture: &'a Culture,
    pub(super) build_seconds: f64,
    pub(super) stats: &'a crate::session::RunStats,
    pub(super) epochs: &'a [crate::stimulus::ScheduledEpoch],
    pub(super) counts: &'a [EpochCounts],
    pub(super) near: &'a Near,
    pub(super) done: u64,
    pub(super) analysis: &'a crate::analysis::Analysis,
    pub(super) backend: crate::backend::BackendSummary,
    pub(super) arm: ArmRecord,
    pub(super) lvm: Option<&'a Path>,
    pub(super) interrupted: bool,
    pub(super) wall_seconds: f64,
    pub(super) training: Option<super::training::TrainingReport>,
}

pub(super) fn summarize(p: Parts<'_>) -> RunSummary {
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
        training: p.training,
    }
}
