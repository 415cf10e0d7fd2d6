//! Burst analysis and evoked responses of a session: what every summary reports under
//! `bursts` (and `evoked` where the stimulus has pulses), the `/bursts` topic, and the burst
//! figures of `--plots`. Works on any spike trains: the backend's detected electrode spikes
//! (every command, replay included) and the engine's neuron spikes (where a culture runs).
//!
//! **Electrode level** ([`bursts`]): Wagenaar's rule per channel, on the channel's mean
//! detected rate f over the analysed record (from the detector's first detecting step on):
//! cores of ≥ 4 spikes with every ISI under min(1/(4f), 100 ms), extended both ways by spikes
//! with ISIs under min(1/(3f), 200 ms); network bursts are chains of overlapping channel
//! bursts on at least [`MIN_NETWORK_CHANNELS`] (5) channels (MEABench's network-burst minimum,
//! so one channel's burst is not a network event); recruitment = the fraction of the
//! recording electrodes (all but the reference) in the chain.
//!
//! **Neuron level** ([`population`]): pooled spikes in 10 ms bins, bursts as runs of bins above
//! 5× the running median and 0.5 % of the neurons, merged under 50 ms, kept from 5 %
//! recruitment; where each started (the centroid of its first 20 spikes).
//!
//! **Evoked** ([`evoked`]): per pulse group (the pads a pulse turns on), the rate of each
//! electrode's detected spikes, and of the neurons near (≤ [`NEAR_UM`]) and far (≥ [`FAR_UM`])
//! from the group's pads, in the 500 ms before each pulse, 0–25 ms and 25–300 ms after.
//!
//! **Memory** grows with the record: a `u32` per detected spike and one per 10 ms bin (a few
//! MB per hour of a 60-electrode culture), plus the bursts and pulses found; per-neuron state
//! is O(neurons). [`tracker::BurstTracker`] is the streaming collector the session feeds;
//! [`Analysis`] is what it ends as, and [`report`] turns it into summary keys.

pub mod bursts;
pub mod evoked;
pub mod population;
pub mod report;
pub mod tracker;

use glam::Vec2;
use serde::Serialize;

pub use bursts::{BurstStats, ChannelBurst, ChannelRule, NetworkBurst, Quantiles};
pub use population::{NeuronBurst, PopulationRule};
pub use report::{BurstSummary, EvokedGroup};
pub use tracker::{BurstTracker, TrackerSetup};

/// Fewest channels in an electrode-level network burst.
pub const MIN_NETWORK_CHANNELS: usize = 5;
/// Electrodes and neurons this close to a stimulated pad are "near", µm.
pub const NEAR_UM: f64 = 300.0;
/// And this far or farther "far", µm.
pub const FAR_UM: f64 = 600.0;
/// Most neurons drawn in the `raster_bursts` figure (an even sample by x position).
pub const RASTER_NEURONS: usize = 500;
/// Most spikes kept for it.
pub const RASTER_SPIKES: usize = 100_000;

/// One network burst as a `/bursts` message (electrode or neuron level).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BurstEvent {
    /// `"electrodes"` or `"neurons"`.
    pub level: &'static str,
    pub start_s: f64,
    pub end_s: f64,
    pub spikes: u64,
    /// Channels (electrode level) or neurons that took part.
    pub members: u64,
    pub recruitment: f64,
    /// Electrode level: the electrodes that took part.
    pub electrodes: Vec<String>,
    /// Neuron level: where it started, µm in dish coordinates.
    pub start_um: Option<[f64; 2]>,
}

/// The neuron spikes `raster_bursts` draws: every spike of an even sample of the neurons in x
/// order (every `every`-th), at most [`RASTER_SPIKES`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RasterSample {
    keep: Vec<bool>,
    pub every: usize,
    pub kept_neurons: usize,
    pub neurons: usize,
    /// (t_s, soma x µm) of each spike kept.
    pub spikes: Vec<(f32, f32)>,
    pub dropped: u64,
}

impl RasterSample {
    pub fn new(pos: &[Vec2]) -> RasterSample {
        let mut order: Vec<usize> = (0..pos.len()).collect();
        order.sort_by(|&a, &b| pos[a].x.total_cmp(&pos[b].x).then(a.cmp(&b)));
        let every = pos.len().div_ceil(RASTER_NEURONS).max(1);
        let mut keep = vec![false; pos.len()];
        for &i in order.iter().step_by(every) {
            keep[i] = true;
        }
        RasterSample {
            kept_neurons: keep.iter().filter(|&&k| k).count(),
            keep,
            every,
            neurons: pos.len(),
            spikes: Vec::new(),
            dropped: 0,
        }
    }

    /// A spike of `neuron` at `step`.
    pub fn push(&mut self, step: u64, neuron: u32, pos: &[Vec2]) {
        if !self.keep.get(neuron as usize).copied().unwrap_or(false) {
            return;
        }
        if self.spikes.len() < RASTER_SPIKES {
            let x = pos[neuron as usize].x;
            self.spikes.push(((step + 1) as f32 / 1000.0, x));
        } else {
            self.dropped += 1;
        }
    }
}

/// The neuron side of an [`Analysis`].
#[derive(Debug, Clone, PartialEq)]
pub struct NeuronAnalysis {
    pub pos: Vec<Vec2>,
    /// Steps analysed.
    pub steps: u64,
    pub spikes: u64,
    /// Pooled counts per 10 ms bin from step 0.
    pub bins: Vec<u32>,
    pub bursts: Vec<NeuronBurst>,
    /// Per pulse group, per class (near, far), per window (pre, early, late): spikes.
    pub evoked: Vec<[[u64; 3]; 2]>,
    /// Per pulse group: neurons near, far.
    pub class_sizes: Vec<[usize; 2]>,
    pub raster: Option<RasterSample>,
}

/// What a session's spike trains showed, once it ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Analysis {
    pub names: Vec<String>,
    pub pad_pos: Vec<Vec2>,
    /// The channels that record (every electrode but the reference).
    pub recording: Vec<usize>,
    /// The first step the detector detects at.
    pub detect_from: u64,
    /// Dish states in the record.
    pub steps: u64,
    /// Detected spikes per channel, as the steps of their dish states.
    pub channel_steps: Vec<Vec<u32>>,
    /// Wagenaar bursts per channel.
    pub channel_bursts: Vec<Vec<ChannelBurst>>,
    /// Electrode-level network bursts.
    pub network: Vec<NetworkBurst>,
    /// Detected spikes of all channels per 10 ms bin.
    pub electrode_bins: Vec<u32>,
    /// Stimulated pad sets of the pulses, and each pulse's onset and set.
    pub groups: Vec<Vec<usize>>,
    /// Each group's name: `left`, `right`, `all` where it is that set, else its pads' names.
    pub group_labels: Vec<String>,
    pub pulses: Vec<(u64, usize)>,
    pub pulses_ignored: u64,
    pub neurons: Option<NeuronAnalysis>,
}

impl Analysis {
    /// Run the electrode-level rule on what the tracker kept.
    #[allow(
        clippy::too_many_arguments,
        reason = "the tracker's parts, each its own argument"
    )]
    pub(crate) fn new(
        names: Vec<String>,
        pad_pos: Vec<Vec2>,
        reference: Option<usize>,
        detect_from: u64,
        steps: u64,
        channel_steps: Vec<Vec<u32>>,
        groups: Vec<Vec<usize>>,
        group_labels: Vec<String>,
        pulses: Vec<(u64, usize)>,
        pulses_ignored: u64,
        neurons: Option<NeuronAnalysis>,
    ) -> Analysis {
        let recording: Vec<usize> = (0..names.len()).filter(|&c| Some(c) != reference).collect();
        let secs = steps.saturating_sub(detect_from) as f64 / 1000.0;
        let rule = ChannelRule::default();
        let channel_bursts: Vec<Vec<ChannelBurst>> = channel_steps
            .iter()
            .enumerate()
            .map(|(c, t)| {
                if !recording.contains(&c) || secs <= 0.0 {
                    return Vec::new();
                }
                bursts::channel_bursts(t, t.len() as f64 / secs, &rule)
            })
            .collect();
        let network = bursts::network_bursts(&channel_bursts, MIN_NETWORK_CHANNELS);
        let mut electrode_bins = vec![0u32; steps.div_ceil(bursts::BIN_MS) as usize];
        for &c in &recording {
            for &s in &channel_steps[c] {
                if let Some(b) = electrode_bins.get_mut((s as u64 / bursts::BIN_MS) as usize) {
                    *b += 1;
                }
            }
        }
        Analysis {
            names,
            pad_pos,
            recording,
            detect_from,
            steps,
            channel_steps,
            channel_bursts,
            network,
            electrode_bins,
            groups,
            group_labels,
            pulses,
            pulses_ignored,
            neurons,
        }
    }

    /// The electrode-level network bursts as `/bursts` messages.
    pub fn electrode_events(&self) -> Vec<BurstEvent> {
        let n = self.recording.len().max(1) as f64;
        self.network
            .iter()
            .map(|b| BurstEvent {
                level: "electrodes",
                start_s: (b.start_ms as f64 + 1.0) / 1000.0,
                end_s: (b.end_ms as f64 + 1.0) / 1000.0,
                spikes: b.spikes,
                members: b.channels.len() as u64,
                recruitment: b.channels.len() as f64 / n,
                electrodes: b.channels.iter().map(|&c| self.names[c].clone()).collect(),
                start_um: None,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;
