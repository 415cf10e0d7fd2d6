//! The extracellular readout: at each 1 ms engine step, `readout.sample_rate_hz / 1000`
//! samples per electrode, in µV, made of
//!
//! 1. the spike waveform of every cell that fired this step (or the steps before, while its
//!    waveform lasts) at every electrode within its reach ([`units`]), its trough
//!    0.5 + u ms after the step began (u uniform in [0, 1) from a counter-based draw of
//!    (seed, cell, step): a spike's time inside its step is sub-millisecond and the same on
//!    both engines; a cell firing in consecutive steps takes the larger of its draw and its
//!    last u, so its troughs are at least 1 ms apart, the absolute refractory period), its size varied per spike (×N(1, 0.05)) and shrinking within bursts
//!    (×(ISI/100 ms)^0.2 for intervals under 100 ms: MEArec's modulation, Buccino and Einevoll
//!    2021);
//! 2. noise ([`noise`]): white, a spatially correlated 1/f-like background, mains;
//! 3. stimulation artefacts ([`artefact`]);
//!
//! then clipped at ±`readout.range_uv` (the amplifier saturates) and, for `storage = "int16"`,
//! rounded to counts of `readout.uv_per_unit` µV. Sample j of step t is global sample
//! g = t·n + j (n samples per step) at the instant (g + 1)/rate: the last sample of step t at
//! (t + 1) ms, where the paper model's dish state of that step lies.

pub mod artefact;
pub mod noise;
pub mod truth;
pub mod units;

use crate::culture::Culture;
use crate::engine::rng;
use crate::scene::{Readout, SampleStorage};

pub use artefact::{ArtefactWindow, StimArtefacts};
pub use noise::Noise;
pub use units::{Shape, Units};

/// Steps a waveform can reach beyond the step it starts in, plus that step.
const RING_STEPS: usize = 4;
/// A cell is a ground-truth unit of an electrode where its trough there is at least this many
/// noise RMS.
pub const UNIT_FLOOR_SD: f32 = 3.0;

/// One spike of a ground-truth unit: the cell and its trough's time, s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSpike {
    pub neuron: u32,
    pub trough_s: f64,
}

/// What of an [`Extracellular`] readout changes as it runs, for a checkpoint: the waveforms
/// still to come, each cell's last spike, the noise's filter states and the artefacts'
/// residuals ([`Extracellular::save_state`]). The units, couplings and scratch are not in it:
/// they do not change.
#[derive(Debug, Clone)]
pub struct ExtracellularState {
    ring: Vec<f32>,
    last_spike: Vec<u64>,
    last_u: Vec<f32>,
    noise: noise::NoiseState,
    artefacts: artefact::ArtefactState,
}

/// The extracellular readout of one culture.
#[derive(Clone)]
pub struct Extracellular {
    spp: usize,
    rate: f64,
    pads: usize,
    units: Units,
    noise: Noise,
    artefacts: StimArtefacts,
    storage: SampleStorage,
    uv_per_unit: f32,
    range_uv: f32,
    ring: Vec<f32>,
    spike_key: (u32, u32),
    /// Step after each cell's last spike (0: none yet).
    last_spike: Vec<u64>,
    /// Each cell's last spike's offset u in its step.
    last_u: Vec<f32>,
    wave: Vec<f32>,
    block: Vec<f32>,
    counts: Vec<i16>,
    /// Spike-band noise RMS per electrode, µV.
    noise_uv: Vec<f32>,
    is_unit: Vec<bool>,
    /// The units' spikes rendered since the ground truth last drained them ([`truth`]).
    pub truth_spikes: Vec<TruthSpike>,
    /// Whether the units' spikes and the artefact windows are kept for a ground truth (off by
    /// default: nothing then accumulates).
    keep_truth: bool,
}

impl Extracellular {
    /// The readout `r` of `culture`, its draws seeded by `seed`.
    pub fn new(r: &Readout, culture: &Culture, seed: u64) -> Extracellular {
        let array = &culture.array;
        let pos: Vec<glam::Vec2> = array.electrodes.iter().map(|e| e.pos_um).collect();
        let pads = pos.len();
        let spp = r.samples_per_step();
        let rate = r.rate_hz();
        let reference = array.reference;
        let units = Units::new(culture, seed, r.amplitude_uv, r.amplitude_spread, reference);
        let sigma = (r.noise_uv_rms.powi(2) + r.background_uv_rms.powi(2)).sqrt() as f32;
        let noise_uv: Vec<f32> = (0..pads)
            .map(|e| if Some(e) == reference { 0.0 } else { sigma })
            .collect();
        let radius = array
            .electrodes
            .first()
            .map_or(15.0, |e| e.diameter_um / 2.0);
        let mut is_unit = vec![false; units.cells()];
        for (i, u) in is_unit.iter_mut().enumerate() {
            let (es, amps) = units.reach(i);
            *u = es
                .iter()
                .zip(amps)
                .any(|(&e, &a)| a >= UNIT_FLOOR_SD * noise_uv[e as usize].max(1e-3));
        }
        // Artefact windows are made only for a ground truth (`keep_truth`).
        let mut artefacts = StimArtefacts::new(&pos, radius, reference, r, noise_uv.clone());
        artefacts.keep_windows = false;
        Extracellular {
            spp,
            rate,
            pads,
            noise: Noise::new(
                &pos,
                reference,
                rate,
                seed,
                r.noise_uv_rms,
                r.background_uv_rms,
                r.background_length_um,
                (r.mains_uv, r.mains_hz),
            ),
            artefacts,
            storage: r.storage,
            uv_per_unit: r.uv_per_unit as f32,
            range_uv: r.range_uv as f32,
            ring: vec![0.0; RING_STEPS * spp * pads],
            spike_key: rng::stream_key(seed, rng::STREAM_EXTRACELLULAR_SPIKES),
            last_spike: vec![0; units.cells()],
            last_u: vec![0.0; units.cells()],
            wave: Vec::new(),
            block: vec![0.0; spp * pads],
            counts: vec![0; spp * pads],
            noise_uv,
            is_unit,
            units,
            truth_spikes: Vec::new(),
            keep_truth: false,
        }
    }

    pub fn samples_per_step(&self) -> usize {
        self.spp
    }

    pub fn rate_hz(&self) -> f64 {
        self.rate
    }

    pub fn units(&self) -> &Units {
        &self.units
    }

    /// Spike-band noise RMS of each electrode, µV.
    pub fn noise_uv(&self) -> &[f32] {
        &self.noise_uv
    }

    pub fn noise(&self) -> &Noise {
        &self.noise
    }

    /// Whether cell `i` is a ground-truth unit of some electrode.
    pub fn is_unit(&self, i: usize) -> bool {
        self.is_unit[i]
    }

    /// Keep the units' spikes and the artefact windows from now on, for a ground truth that
    /// drains them ([`truth::TruthWriter::drain`]).
    pub fn keep_truth(&mut self) {
        self.keep_truth = true;
        self.artefacts.keep_windows = true;
    }

    /// The artefacts whose windows are known so far (drained by the caller).
    pub fn artefact_windows(&mut self) -> &mut Vec<ArtefactWindow> {
        &mut self.artefacts.windows
    }

    /// Its state as it runs, to go back to with [`Extracellular::restore_state`].
    pub fn save_state(&self) -> ExtracellularState {
        ExtracellularState {
            ring: self.ring.clone(),
            last_spike: self.last_spike.clone(),
            last_u: self.last_u.clone(),
            noise: self.noise.save_state(),
            artefacts: self.artefacts.save_state(),
        }
    }

    /// Go back to a state [`Extracellular::save_state`] saved (of this readout: same sizes),
    /// so that the steps after it render the same samples again.
    pub fn restore_state(&mut self, s: &ExtracellularState) {
        self.ring.copy_from_slice(&s.ring);
        self.last_spike.copy_from_slice(&s.last_spike);
        self.last_u.copy_from_slice(&s.last_u);
        self.noise.restore_state(&s.noise);
        self.artefacts.restore_state(&s.artefacts);
    }

    /// Close the pulses still on (the run ends before step `t`).
    pub fn finish(&mut self, t: u64) {
        self.artefacts.finish(t);
    }

    /// Render step `t`: `fired` the cells that spiked in it, `stim` each pad's stimulus.
    /// Afterwards [`Extracellular::block_uv`] and [`Extracellular::counts`] hold its samples.
    pub fn step(&mut self, t: u64, fired: impl Iterator<Item = u32>, stim: &[f32]) {
        let (spp, pads) = (self.spp, self.pads);
        let ring_len = RING_STEPS * spp;
        let base = (t as usize % RING_STEPS) * spp;
        let per_ms = spp as f32;
        for i in fired {
            let c = i as usize;
            if c >= self.units.cells() {
                continue;
            }
            let (w0, w1) = rng::threefry2x32(self.spike_key.0, self.spike_key.1, i, t as u32);
            let mut u = (w0 >> 8) as f32 * rng::consts::INV_2_24;
            // Refractoriness: a cell that fired the step before fires at least 1 ms after its
            // last trough (u no earlier in its step than the last u was in its own).
            if self.last_spike[c] == t && t > 0 {
                u = u.max(self.last_u[c]);
            }
            self.last_u[c] = u;
            let (jitter, _) = rng::normal_pair_from_words(w1, w0 ^ 0x5bd1_e995);
            let mut m = 1.0 + 0.05 * jitter;
            if self.last_spike[c] > 0 {
                let isi = (t + 1 - self.last_spike[c]) as f32;
                if isi < 100.0 {
                    m *= (isi / 100.0).powf(0.2);
                }
            }
            self.last_spike[c] = t + 1;
            // Sample k of this step is at (k + 1)/n ms after the step began; the trough at
            // PRE + u ms; the waveform spans [u, u + PRE + POST] ms.
            let trough = units::PRE_MS + u;
            let first = ((u * per_ms).ceil() as usize).saturating_sub(1);
            let last = (((u + units::PRE_MS + units::POST_MS) * per_ms).floor() as usize)
                .saturating_sub(1)
                .min(ring_len - 1);
            let shape = self.units.shape[c];
            self.wave.clear();
            for k in first..=last {
                self.wave.push(shape.at((k + 1) as f32 / per_ms - trough));
            }
            let (es, amps) = self.units.reach(c);
            for (&e, &a) in es.iter().zip(amps) {
                let a = a * m;
                for (k, &w) in (first..=last).zip(&self.wave) {
                    let slot = (base + k) % ring_len;
                    self.ring[slot * pads + e as usize] += a * w;
                }
            }
            if self.keep_truth && self.is_unit[c] {
                self.truth_spikes.push(TruthSpike {
                    neuron: i,
                    trough_s: (t as f64 + trough as f64) / 1000.0,
                });
            }
        }
        // The step's samples: the waveforms, then noise, artefacts, the amplifier's range.
        let now = &mut self.ring[base * pads..(base + spp) * pads];
        self.block.copy_from_slice(now);
        now.fill(0.0);
        self.noise.add(t, spp, &mut self.block);
        self.artefacts.add(t, stim, spp, &mut self.block);
        let (range, unit) = (self.range_uv, self.uv_per_unit);
        for (x, q) in self.block.iter_mut().zip(self.counts.iter_mut()) {
            let v = x.clamp(-range, range);
            // Round half away from zero by truncation (`as` saturates; no libm call).
            let r = v / unit;
            let count = (r + if r < 0.0 { -0.5 } else { 0.5 }) as i16;
            *q = count;
            *x = match self.storage {
                SampleStorage::Int16 => count as f32 * unit,
                SampleStorage::Float => v,
            };
        }
    }

    /// The last step's samples, `n × pads`, µV.
    pub fn block_uv(&self) -> &[f32] {
        &self.block
    }

    /// The last step's samples as int16 counts of `uv_per_unit` µV.
    pub fn counts(&self) -> &[i16] {
        &self.counts
    }

    pub fn uv_per_unit(&self) -> f64 {
        self.uv_per_unit as f64
    }

    /// The last step's samples in volts, as the backend and the LVM file take them.
    pub fn fill_volts(&self, rows: &mut [f64]) {
        for (r, &x) in rows.iter_mut().zip(&self.block) {
            *r = x as f64 * 1e-6;
        }
    }
}
