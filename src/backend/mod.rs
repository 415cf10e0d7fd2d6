//! The backend: the paper's acquisition and control chain, the same whatever produces the dish
//! states (the simulator, an LVM playback, a DAQ). A dish state is one voltage per electrode at
//! one instant, 1000 per second. Stages, each a small unit with its own tests:
//!
//! 1. [`Notch`] — optional IIR biquad notch per channel at 50 or 60 Hz (and harmonics below
//!    Nyquist), before detection;
//! 2. [`Detector`] — per channel, mean and SD of the first `window` dish states (no detection
//!    meanwhile); afterwards a spike is each crossing from below to beyond `threshold_sd` SDs
//!    from the mean (upward for `positive`, downward for `negative`, either for `both`);
//! 3. [`Activation`] — at each spike on channel n, A ← A·e^(−β·Δt) + 1; V = tanh(δ·A), decaying
//!    between spikes;
//! 4. [`Decoder`] — every `control.period_s`, the Euclidean distance from V to each template; the
//!    nearest wins when the next is farther by more than `control.deadband`, else no command;
//! 5. total motion — −1 per `left` command, +1 per `right` command, summed (Figure 3).

use std::collections::BTreeMap;

pub mod plots;

use biquad::{Biquad, Coefficients, DirectForm2Transposed, ToHertz, Type};
use serde::Serialize;

use crate::culture::{Layout, LayoutError};
use crate::scene::{Polarity, Scene};

/// Dish states per second.
pub const RATE_HZ: f64 = 1000.0;

/// Why a backend could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    #[error(transparent)]
    Layout(#[from] LayoutError),
    #[error("backend.notch_hz: {0}")]
    Notch(String),
}

/// Stage 1: notch filters, one chain per channel.
pub struct Notch {
    chains: Vec<Vec<DirectForm2Transposed<f64>>>,
}

impl Notch {
    /// Notches at `f0` (and its harmonics below Nyquist when `harmonics`), Q = 30.
    pub fn new(channels: usize, f0: f64, harmonics: bool) -> Result<Notch, BackendError> {
        let mut coeffs = Vec::new();
        if f0 > 0.0 {
            let mut f = f0;
            while f < RATE_HZ / 2.0 {
                let c = Coefficients::<f64>::from_params(Type::Notch, RATE_HZ.hz(), f.hz(), 30.0)
                    .map_err(|e| BackendError::Notch(format!("{f} Hz: {e:?}")))?;
                coeffs.push(c);
                if !harmonics {
                    break;
                }
                f += f0;
            }
        }
        Ok(Notch {
            chains: (0..channels)
                .map(|_| {
                    coeffs
                        .iter()
                        .map(|&c| DirectForm2Transposed::<f64>::new(c))
                        .collect()
                })
                .collect(),
        })
    }

    /// Filter one dish state in place.
    pub fn filter(&mut self, state: &mut [f64]) {
        for (x, chain) in state.iter_mut().zip(&mut self.chains) {
            for f in chain.iter_mut() {
                *x = f.run(*x);
            }
        }
    }
}

/// Stage 2: threshold-crossing spike detector.
pub struct Detector {
    window: u64,
    threshold_sd: f64,
    polarity: Polarity,
    seen: u64,
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
    mean: Vec<f64>,
    sd: Vec<f64>,
    beyond: Vec<bool>,
}

impl Detector {
    pub fn new(channels: usize, window: u64, threshold_sd: f64, polarity: Polarity) -> Self {
        Self {
            window: window.max(1),
            threshold_sd,
            polarity,
            seen: 0,
            sum: vec![0.0; channels],
            sum_sq: vec![0.0; channels],
            mean: vec![0.0; channels],
            sd: vec![0.0; channels],
            beyond: vec![false; channels],
        }
    }

    /// Feed one dish state; `spikes` receives the channels that spiked at it.
    pub fn push(&mut self, state: &[f64], spikes: &mut Vec<usize>) {
        self.push_blanked(state, &[], spikes)
    }

    /// As [`Detector::push`], with `blanked[c]` channels ignored at this dish state: a blanked
    /// sample is skipped as if it had not been recorded (no detection, and the channel keeps its
    /// state from before the window, so a crossing is judged against the last sample before
    /// the blank).
    pub fn push_blanked(&mut self, state: &[f64], blanked: &[bool], spikes: &mut Vec<usize>) {
        spikes.clear();
        if self.seen < self.window {
            for (c, &x) in state.iter().enumerate() {
                if x.is_finite() {
                    self.sum[c] += x;
                    self.sum_sq[c] += x * x;
                }
            }
            self.seen += 1;
            if self.seen == self.window {
                let n = self.window as f64;
                for c in 0..state.len() {
                    self.mean[c] = self.sum[c] / n;
                    self.sd[c] = (self.sum_sq[c] / n - self.mean[c] * self.mean[c])
                        .max(0.0)
                        .sqrt();
                }
            }
            return;
        }
        for (c, &x) in state.iter().enumerate() {
            if blanked.get(c).copied().unwrap_or(false) {
                continue;
            }
            if self.sd[c].is_nan() || self.sd[c] <= 0.0 || !x.is_finite() {
                continue;
            }
            let z = (x - self.mean[c]) / self.sd[c];
            let beyond = match self.polarity {
                Polarity::Positive => z > self.threshold_sd,
                Polarity::Negative => z < -self.threshold_sd,
                Polarity::Both => z.abs() > self.threshold_sd,
            };
            if beyond && !self.beyond[c] {
                spikes.push(c);
            }
            self.beyond[c] = beyond;
        }
    }

    /// Mean and SD of a channel (after the window).
    pub fn stats(&self, c: usize) -> (f64, f64) {
        (self.mean[c], self.sd[c])
    }

    pub fn learning(&self) -> bool {
        self.seen < self.window
    }
}

/// Artefact removal on the stimulated pads. Blanking (pulse stimuli): a pad is ignored for
/// `blank_ms` from each stimulus sample on (1 = the stimulus samples themselves). Subtraction
/// (any stimulus, the one that works for continuous stimuli such as a recording): gain ×
/// stimulus is taken off each stimulated sample, the gain the least-squares slope of the signal
/// on the stimulus over an exponential window of about a second, means removed, so a pad's
/// resting level does not leak into the gain. The backend knows what it stimulated, not how the
/// artefact couples into the signal.
pub struct Artefacts {
    blank_steps: u64,
    subtract: bool,
    blank_left: Vec<u64>,
    fit: Vec<SlopeFit>,
    blanked: Vec<bool>,
}

/// Exponentially weighted least-squares slope of x on s.
#[derive(Debug, Clone, Copy, Default)]
struct SlopeFit {
    w: f64,
    x: f64,
    s: f64,
    xs: f64,
    ss: f64,
}

impl SlopeFit {
    const KEEP: f64 = 0.999;

    fn push(&mut self, x: f64, s: f64) {
        let k = Self::KEEP;
        self.w = k * self.w + 1.0;
        self.x = k * self.x + x;
        self.s = k * self.s + s;
        self.xs = k * self.xs + x * s;
        self.ss = k * self.ss + s * s;
    }

    fn slope(&self) -> Option<f64> {
        if self.w <= 0.0 {
            return None;
        }
        let var = self.ss - self.s * self.s / self.w;
        (var > 1e-12 * self.ss.max(f64::MIN_POSITIVE))
            .then(|| (self.xs - self.x * self.s / self.w) / var)
    }
}

impl Artefacts {
    pub fn new(channels: usize, blank_ms: f64, subtract: bool) -> Self {
        Self {
            blank_steps: blank_ms.round().max(0.0) as u64,
            subtract,
            blank_left: vec![0; channels],
            fit: vec![SlopeFit::default(); channels],
            blanked: vec![false; channels],
        }
    }

    /// Clean `state` in place given this dish state's stimulus per channel (mV at the pad);
    /// returns which channels are blanked.
    pub fn clean(&mut self, state: &mut [f64], stim: &[f32]) -> &[bool] {
        for (c, x) in state.iter_mut().enumerate() {
            let s = stim.get(c).copied().unwrap_or(0.0) as f64;
            if s != 0.0 {
                self.blank_left[c] = self.blank_steps;
            }
            if self.subtract && x.is_finite() {
                let fit = &mut self.fit[c];
                // Channels never stimulated keep an empty fit and are left alone.
                if s != 0.0 || fit.ss > 0.0 {
                    fit.push(*x, s);
                }
                if s != 0.0
                    && let Some(g) = fit.slope()
                {
                    *x -= g * s;
                }
            }
            self.blanked[c] = self.blank_left[c] > 0;
            self.blank_left[c] = self.blank_left[c].saturating_sub(1);
        }
        &self.blanked
    }
}

/// Stage 3: the activation vector.
pub struct Activation {
    beta_per_s: f64,
    delta: f64,
    a: Vec<f64>,
    last_s: Vec<f64>,
}

impl Activation {
    pub fn new(channels: usize, beta_per_s: f64, delta: f64) -> Self {
        Self {
            beta_per_s,
            delta,
            a: vec![0.0; channels],
            last_s: vec![0.0; channels],
        }
    }

    /// A spike on channel `c` at time `t_s`.
    pub fn spike(&mut self, c: usize, t_s: f64) {
        self.a[c] = self.a[c] * (-self.beta_per_s * (t_s - self.last_s[c])).exp() + 1.0;
        self.last_s[c] = t_s;
    }

    /// V at time `t_s`: tanh(δ·A decayed to t).
    pub fn vector(&self, t_s: f64, out: &mut Vec<f64>) {
        out.clear();
        out.extend(self.a.iter().zip(&self.last_s).map(|(&a, &l)| {
            (self.delta * a * (-self.beta_per_s * (t_s - l).max(0.0)).exp()).tanh()
        }));
    }
}

/// A decoder template.
#[derive(Debug, Clone, PartialEq)]
pub struct Template {
    pub name: String,
    pub command: String,
    pub vector: Vec<f64>,
}

/// Stage 4: nearest template with a dead band.
pub struct Decoder {
    pub templates: Vec<Template>,
    pub deadband: f64,
}

impl Decoder {
    /// The command for activation vector `v`, if the nearest template beats the next by more
    /// than the dead band; with the distances to every template.
    pub fn decide(&self, v: &[f64]) -> (Option<&str>, Vec<f64>) {
        let d: Vec<f64> = self
            .templates
            .iter()
            .map(|t| {
                t.vector
                    .iter()
                    .zip(v)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        let mut order: Vec<usize> = (0..d.len()).collect();
        order.sort_by(|&a, &b| d[a].total_cmp(&d[b]));
        let cmd = match order.as_slice() {
            [best, next, ..] if d[*next] - d[*best] > self.deadband => {
                Some(self.templates[*best].command.as_str())
            }
            [best] if d[*best] < self.deadband => Some(self.templates[*best].command.as_str()),
            _ => None,
        };
        (cmd, d)
    }
}

/// Motion of a command on the left/right axis (Figure 3).
pub fn motion_of(command: &str) -> f64 {
    match command {
        "left" => -1.0,
        "right" => 1.0,
        _ => 0.0,
    }
}

/// One command the decoder issued.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Command {
    pub t_s: f64,
    pub command: String,
}

/// The backend's record of a run (key names are a contract).
#[derive(Debug, Clone, Serialize)]
pub struct BackendSummary {
    pub channel_spike_counts: BTreeMap<String, u64>,
    pub commands: Vec<Command>,
    pub total_motion: Vec<(f64, f64)>,
    pub final_total_motion: f64,
}

/// What the plots need, collected while running (bounded: envelopes per 100 ms bin, at most
/// `MAX_SPIKES_KEPT` detected spikes).
#[derive(Debug, Clone, Default)]
pub struct PlotData {
    pub names: Vec<String>,
    /// (t_s, channel) of detected spikes.
    pub spikes: Vec<(f64, usize)>,
    pub spikes_dropped: u64,
    /// Per 100 ms bin: per channel (min, max) of the dish state.
    pub envelope: Vec<Vec<(f64, f64)>>,
    /// At each decoder instant: t_s, mean V of the left-half pads, of the right-half pads.
    pub activation: Vec<(f64, f64, f64)>,
    pub left: Vec<usize>,
    pub right: Vec<usize>,
}

/// Most detected spikes kept for the raster plot.
pub const MAX_SPIKES_KEPT: usize = 2_000_000;

/// What the decoder saw and decided at one of its instants; the session carries the command
/// out (the arm moves for one control period), the backend only decides.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub t_s: f64,
    /// The activation vector V.
    pub v: Vec<f64>,
    /// The command issued, if a template won by more than the dead band.
    pub command: Option<String>,
    /// How long the command lasts: one control period, s.
    pub period_s: f64,
}

/// The whole chain.
pub struct Backend {
    names: Vec<String>,
    notch: Notch,
    artefacts: Artefacts,
    detector: Detector,
    activation: Activation,
    decoder: Decoder,
    period_steps: u64,
    t: u64,
    counts: Vec<u64>,
    commands: Vec<Command>,
    motion: f64,
    total_motion: Vec<(f64, f64)>,
    scratch: Vec<f64>,
    spikes: Vec<usize>,
    v: Vec<f64>,
    plot: Option<PlotData>,
    decision: Option<Decision>,
}

impl Backend {
    /// The backend a scene configures, for a culture's electrode layout. The default templates
    /// are `left` (1 on the pads left of the array's centre, 0 elsewhere) and `right`;
    /// `control.templates` configures others.
    pub fn new(scene: &Scene, layout: &Layout) -> Result<Backend, BackendError> {
        let n = layout.electrodes.len();
        let mut templates = Vec::new();
        for (i, t) in scene.control.templates.iter().enumerate() {
            let pads = layout.pads(&t.pads, &format!("control.templates.{i}.pads"))?;
            let mut v = vec![0.0; n];
            for p in pads {
                v[p] = t.value;
            }
            templates.push(Template {
                name: t.name.clone(),
                command: t.command.clone().unwrap_or_else(|| t.name.clone()),
                vector: v,
            });
        }
        Ok(Backend {
            names: layout.electrodes.iter().map(|e| e.name.clone()).collect(),
            notch: Notch::new(n, scene.backend.notch_hz, scene.backend.notch_harmonics)?,
            // Blanking is for pulses: a recording is stimulated at every sample.
            artefacts: Artefacts::new(
                n,
                if scene.stimulus.source == crate::scene::StimulusSource::Pulses {
                    scene.detector.blank_ms
                } else {
                    0.0
                },
                scene.detector.artefact_subtraction,
            ),
            detector: Detector::new(
                n,
                scene.detector.window as u64,
                scene.detector.threshold_sd,
                scene.detector.polarity,
            ),
            activation: Activation::new(n, scene.activation.beta_per_s, scene.activation.delta),
            decoder: Decoder {
                templates,
                deadband: scene.control.deadband,
            },
            period_steps: (scene.control.period_s * RATE_HZ).round().max(1.0) as u64,
            t: 0,
            counts: vec![0; n],
            commands: Vec::new(),
            motion: 0.0,
            total_motion: Vec::new(),
            scratch: Vec::with_capacity(n),
            spikes: Vec::new(),
            v: Vec::new(),
            plot: None,
            decision: None,
        })
    }

    /// Collect what `--plots` draws.
    pub fn collect_plot_data(&mut self, layout: &Layout) -> Result<(), BackendError> {
        let set = |name: &str| layout.pads(&crate::scene::PadSet::Named(name.into()), "plots");
        self.plot = Some(PlotData {
            names: self.names.clone(),
            left: set("left")?,
            right: set("right")?,
            ..Default::default()
        });
        Ok(())
    }

    /// Channels that spiked at the last dish state.
    pub fn last_spikes(&self) -> &[usize] {
        &self.spikes
    }

    /// The decoder's decision at the last dish state, if it was a decoder instant.
    pub fn last_decision(&self) -> Option<&Decision> {
        self.decision.as_ref()
    }

    /// Time of the last dish state, s.
    pub fn time_s(&self) -> f64 {
        self.t as f64 / RATE_HZ
    }

    pub fn plot_data(&self) -> Option<&PlotData> {
        self.plot.as_ref()
    }

    /// Feed one dish state (volts per electrode, the layout's order). Returns the command issued
    /// at this instant, if any.
    pub fn push(&mut self, state: &[f64]) -> Option<&Command> {
        self.push_stimulated(state, &[])
    }

    /// As [`Backend::push`], knowing the stimulus delivered at this dish state (amplitude per
    /// electrode, mV; empty = none), for artefact blanking and subtraction.
    pub fn push_stimulated(&mut self, state: &[f64], stim: &[f32]) -> Option<&Command> {
        self.decision = None;
        self.scratch.clear();
        self.scratch.extend_from_slice(state);
        let blanked = self.artefacts.clean(&mut self.scratch, stim);
        self.notch.filter(&mut self.scratch);
        self.detector
            .push_blanked(&self.scratch, blanked, &mut self.spikes);
        // Dish state k covers the instant (k + 1) ms, as an engine step does.
        self.t += 1;
        let t_s = self.t as f64 / RATE_HZ;
        for &c in &self.spikes {
            self.counts[c] += 1;
            self.activation.spike(c, t_s);
        }
        if let Some(p) = self.plot.as_mut() {
            for &c in &self.spikes {
                if p.spikes.len() < MAX_SPIKES_KEPT {
                    p.spikes.push((t_s, c));
                } else {
                    p.spikes_dropped += 1;
                }
            }
            let bin = ((self.t - 1) / 100) as usize;
            if p.envelope.len() <= bin {
                p.envelope.push(state.iter().map(|&x| (x, x)).collect());
            } else {
                for (e, &x) in p.envelope[bin].iter_mut().zip(state) {
                    *e = (e.0.min(x), e.1.max(x));
                }
            }
        }
        if self.t.is_multiple_of(self.period_steps) {
            self.activation.vector(t_s, &mut self.v);
            let (cmd, _) = self.decoder.decide(&self.v);
            let issued = cmd.map(str::to_string);
            if let Some(c) = &issued {
                self.motion += motion_of(c);
            }
            self.total_motion.push((t_s, self.motion));
            self.decision = Some(Decision {
                t_s,
                v: self.v.clone(),
                command: issued.clone(),
                period_s: self.period_steps as f64 / RATE_HZ,
            });
            if let Some(p) = self.plot.as_mut() {
                let mean = |idx: &[usize]| {
                    idx.iter().map(|&i| self.v[i]).sum::<f64>() / idx.len().max(1) as f64
                };
                p.activation.push((t_s, mean(&p.left), mean(&p.right)));
            }
            if let Some(command) = issued {
                self.commands.push(Command { t_s, command });
                return self.commands.last();
            }
        }
        None
    }

    pub fn summary(&self) -> BackendSummary {
        BackendSummary {
            channel_spike_counts: self
                .names
                .iter()
                .cloned()
                .zip(self.counts.iter().copied())
                .collect(),
            commands: self.commands.clone(),
            total_motion: self.total_motion.clone(),
            final_total_motion: self.motion,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn activation_follows_the_formula_on_a_known_train() {
        let mut a = Activation::new(1, 1.0, 0.1);
        a.spike(0, 1.0);
        a.spike(0, 2.0);
        a.spike(0, 2.5);
        // A = ((1·e^-1 + 1)·e^-0.5 + 1) at 2.5 s.
        let want_a = ((1.0f64 * (-1.0f64).exp() + 1.0) * (-0.5f64).exp()) + 1.0;
        let mut v = Vec::new();
        a.vector(2.5, &mut v);
        assert!((v[0] - (0.1 * want_a).tanh()).abs() < 1e-12);
        a.vector(4.5, &mut v);
        assert!((v[0] - (0.1 * want_a * (-2.0f64).exp()).tanh()).abs() < 1e-12);
    }

    #[test]
    fn detector_finds_known_crossings_after_its_window() {
        let mut d = Detector::new(1, 100, 3.0, Polarity::Positive);
        let mut spikes = Vec::new();
        let mut found = Vec::new();
        // ±1 alternating baseline: mean 0, SD 1. Then crossings at known samples.
        for k in 0..300u64 {
            let x = if k < 100 {
                if k % 2 == 0 { 1.0 } else { -1.0 }
            } else if k == 150 || k == 151 || k == 200 {
                5.0
            } else if k == 250 {
                -5.0
            } else {
                0.0
            };
            d.push(&[x], &mut spikes);
            if !spikes.is_empty() {
                found.push(k);
            }
        }
        // 150–151 is one crossing (it stays beyond); 250 is downward.
        assert_eq!(found, vec![150, 200]);
        let mut both = Detector::new(1, 2, 1.0, Polarity::Both);
        let mut n = 0;
        for x in [1.0, -1.0, 0.0, 3.0, 0.0, -3.0, 0.0] {
            both.push(&[x], &mut spikes);
            n += spikes.len();
        }
        assert_eq!(n, 2);
    }

    #[test]
    fn dead_band_decides_between_a_move_and_none() {
        let t = |name: &str, v: Vec<f64>| Template {
            name: name.into(),
            command: name.into(),
            vector: v,
        };
        let d = Decoder {
            templates: vec![t("left", vec![1.0, 0.0]), t("right", vec![0.0, 1.0])],
            deadband: 0.5,
        };
        assert_eq!(d.decide(&[0.9, 0.1]).0, Some("left"));
        assert_eq!(d.decide(&[0.5, 0.45]).0, None);
        let three = Decoder {
            templates: vec![
                t("left", vec![1.0, 0.0, 0.0]),
                t("right", vec![0.0, 1.0, 0.0]),
                t("up", vec![0.0, 0.0, 1.0]),
            ],
            deadband: 0.2,
        };
        assert_eq!(three.decide(&[0.0, 0.1, 0.9]).0, Some("up"));
        assert_eq!(three.decide(&[0.5, 0.5, 0.0]).0, None);
    }

    #[test]
    fn notch_removes_a_60_hz_sine() {
        let mut n = Notch::new(1, 60.0, false).unwrap();
        let mut max_after = 0.0f64;
        for k in 0..5000 {
            let mut x = [(2.0 * std::f64::consts::PI * 60.0 * k as f64 / RATE_HZ).sin()];
            n.filter(&mut x);
            if k > 2000 {
                max_after = max_after.max(x[0].abs());
            }
        }
        // Amplitude 1 in, below 1 % out once settled.
        assert!(max_after < 0.01, "{max_after}");
        // A 10 Hz sine passes.
        let mut n = Notch::new(1, 60.0, true).unwrap();
        let mut max_10 = 0.0f64;
        for k in 0..5000 {
            let mut x = [(2.0 * std::f64::consts::PI * 10.0 * k as f64 / RATE_HZ).sin()];
            n.filter(&mut x);
            if k > 2000 {
                max_10 = max_10.max(x[0].abs());
            }
        }
        assert!(max_10 > 0.95, "{max_10}");
    }

    #[test]
    fn subtraction_removes_a_scaled_stimulus_on_a_resting_offset() {
        // Pad signal: a resting level of −250 mV-sum, a slow wave, and 0.8 × a broadband
        // stimulus. The fit must find the 0.8 despite the offset.
        let mut a = Artefacts::new(1, 0.0, true);
        let mut worst: f64 = 0.0;
        for k in 0..5000u64 {
            let stim = ((k * 7919 % 101) as f64 - 50.0) / 5.0;
            let neural = -250.0 + 3.0 * (k as f64 * 0.013).sin();
            let mut x = [neural + 0.8 * stim];
            a.clean(&mut x, &[stim as f32]);
            if k > 2000 {
                worst = worst.max((x[0] - neural).abs());
            }
        }
        assert!(worst < 0.05, "residual artefact {worst} mV");
    }

    #[test]
    fn blanking_skips_the_pulse_and_a_response_after_it_counts() {
        let mut d = Detector::new(1, 4, 3.0, Polarity::Positive);
        let mut a = Artefacts::new(1, 2.0, false);
        let mut spikes = Vec::new();
        let mut found = Vec::new();
        // Window: ±1. Then a pulse at 10 (artefact 50, blanked with 11), a response at 12 that
        // began during the blank window, and an artefact-only pulse at 20 followed by nothing.
        for k in 0..30u64 {
            let stim = if k == 10 || k == 20 { 30.0f32 } else { 0.0 };
            let mut x = [match k {
                0..4 => [1.0, -1.0][k as usize % 2],
                10 | 20 => 50.0,
                11 | 12 => 8.0,
                _ => 0.0,
            }];
            let blanked = a.clean(&mut x, &[stim]).to_vec();
            d.push_blanked(&x, &blanked, &mut spikes);
            if !spikes.is_empty() {
                found.push(k);
            }
        }
        assert_eq!(found, vec![12]);
    }
}
