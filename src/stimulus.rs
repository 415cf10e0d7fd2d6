//! Stimulation: a waveform (a generated pulse train, or a channel of an LVM recording played at
//! 1 sample per 1 ms step) and a schedule of epochs saying which pads receive it when. The
//! engines take, for each step, one amplitude per pad (mV-equivalent input current at the pad
//! centre; see `engine::network` for the fall-off with distance).
//!
//! Each epoch starts its waveform afresh: a pulse train starts with a pulse on the epoch's first
//! step (then one every 1/rate s from there, whatever the batching), a recording from its first
//! sample (looping if the epoch is longer than the recording).

use crate::culture::{ArrayError, ElectrodeArray};
use crate::io::lvm;
use crate::scene::{LoadedScene, Scene, StimulusSource};

/// Why a stimulus could not be set up (bad input).
#[derive(Debug, thiserror::Error)]
pub enum StimulusError {
    #[error(transparent)]
    Array(#[from] ArrayError),
    #[error("stimulus.lvm_file: {0}")]
    Lvm(#[from] lvm::LvmError),
    #[error("stimulus.lvm_channel: the recording has no channel `{name}` (it has: {have})")]
    NoChannel { name: String, have: String },
    #[error("stimulus.lvm_file: {0}")]
    Recording(String),
}

/// The waveform.
#[derive(Debug, Clone, PartialEq)]
pub enum Waveform {
    /// `amplitude` for `width` steps every `period` steps (period 0 = never).
    Pulses {
        amplitude: f32,
        width: u64,
        period: u64,
    },
    /// One amplitude per step, looped.
    Recording { samples: Vec<f32> },
}

impl Waveform {
    /// Amplitude `k` steps into an epoch.
    pub fn at(&self, k: u64) -> f32 {
        match self {
            Waveform::Pulses {
                amplitude,
                width,
                period,
            } => {
                if *period > 0 && k % period < *width {
                    *amplitude
                } else {
                    0.0
                }
            }
            Waveform::Recording { samples } => {
                if samples.is_empty() {
                    0.0
                } else {
                    samples[(k % samples.len() as u64) as usize]
                }
            }
        }
    }
}

/// One scheduled epoch in steps.
#[derive(Debug, Clone, PartialEq)]
pub struct ScheduledEpoch {
    pub start: u64,
    pub end: u64,
    /// Pad indices stimulated.
    pub pads: Vec<usize>,
    /// The epoch's pad set as written (`left`, `none`, a list), for reports.
    pub label: String,
}

/// Waveform and schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct Stimulus {
    pub waveform: Waveform,
    pub epochs: Vec<ScheduledEpoch>,
    pub pads: usize,
}

impl Stimulus {
    /// The stimulus a scene describes, on a culture's electrode array.
    pub fn from_scene(
        loaded: &LoadedScene,
        array: &ElectrodeArray,
    ) -> Result<Stimulus, StimulusError> {
        let s = &loaded.scene.stimulus;
        let waveform = match s.source {
            StimulusSource::Pulses => {
                let period = if s.pulse_rate_hz > 0.0 {
                    (1000.0 / s.pulse_rate_hz).round().max(1.0) as u64
                } else {
                    0
                };
                Waveform::Pulses {
                    amplitude: s.amplitude_mv as f32,
                    width: s.pulse_width_ms.round().max(1.0) as u64,
                    period,
                }
            }
            StimulusSource::Lvm => {
                let file = s.lvm_file.as_deref().unwrap_or_default();
                let data = lvm::read_lvm(&loaded.resolve(file))?;
                let name = s.lvm_channel.as_deref().unwrap_or_default();
                let col = data.channel(name).ok_or_else(|| StimulusError::NoChannel {
                    name: name.to_string(),
                    have: data.channels.join(", "),
                })?;
                if (data.delta_x - 0.001).abs() > 1e-9 {
                    return Err(StimulusError::Recording(format!(
                        "the recording's Delta_X is {} s; a stimulus needs 1 sample per 1 ms step \
                         (0.001 s)",
                        data.delta_x
                    )));
                }
                // NaN is a missing sample (an empty cell) and plays as silence; an infinity is
                // no recorded voltage, and a channel with no sample at all is no stimulus.
                if let Some(i) = col.iter().position(|v| v.is_infinite()) {
                    return Err(StimulusError::Recording(format!(
                        "channel `{name}`: sample {i} is {}, not a voltage",
                        col[i]
                    )));
                }
                if !col.is_empty() && col.iter().all(|v| v.is_nan()) {
                    return Err(StimulusError::Recording(format!(
                        "channel `{name}` has no samples: every one of its {} cells is empty or \
                         NaN",
                        col.len()
                    )));
                }
                let sign = if s.lvm_invert { -1.0 } else { 1.0 };
                let finite: Vec<f64> = col.iter().copied().filter(|v| v.is_finite()).collect();
                let mean = if s.lvm_ac_couple && !finite.is_empty() {
                    finite.iter().sum::<f64>() / finite.len() as f64
                } else {
                    0.0
                };
                // Missing samples (empty cells) play as silence.
                let samples: Vec<f32> = col
                    .iter()
                    .map(|&v| {
                        if v.is_finite() {
                            (sign * (v - mean) * s.lvm_gain) as f32
                        } else {
                            0.0
                        }
                    })
                    .collect();
                if let Some(i) = samples.iter().position(|v| !v.is_finite()) {
                    return Err(StimulusError::Recording(format!(
                        "channel `{name}`: sample {i} times stimulus.lvm_gain is beyond the range \
                         of a 32-bit amplitude"
                    )));
                }
                if samples.is_empty() {
                    return Err(StimulusError::Recording(
                        "the channel has no samples".into(),
                    ));
                }
                Waveform::Recording { samples }
            }
        };
        Ok(Stimulus {
            waveform,
            epochs: schedule(&loaded.scene, array)?,
            pads: array.electrodes.len(),
        })
    }

    /// Fill `out` with `steps × pads` amplitudes from global step `first`.
    pub fn fill(&self, first: u64, steps: usize, out: &mut Vec<f32>) {
        out.clear();
        out.resize(steps * self.pads, 0.0);
        for e in &self.epochs {
            if e.pads.is_empty() || e.end <= first || e.start >= first + steps as u64 {
                continue;
            }
            let lo = e.start.max(first);
            let hi = e.end.min(first + steps as u64);
            for t in lo..hi {
                let a = self.waveform.at(t - e.start);
                if a != 0.0 {
                    let row = (t - first) as usize * self.pads;
                    for &p in &e.pads {
                        out[row + p] = a;
                    }
                }
            }
        }
    }

    /// The epoch containing step `t`, if any.
    pub fn epoch_at(&self, t: u64) -> Option<&ScheduledEpoch> {
        self.epochs.iter().find(|e| e.start <= t && t < e.end)
    }
}

/// The scene's epochs in steps, pad sets resolved on the array.
pub fn schedule(scene: &Scene, array: &ElectrodeArray) -> Result<Vec<ScheduledEpoch>, ArrayError> {
    let mut t = 0u64;
    let mut out = Vec::new();
    for (i, e) in scene.stimulus.epochs.iter().enumerate() {
        let len = (e.duration_s * 1000.0).round() as u64;
        let key = format!("stimulus.epochs.{i}.pads");
        let pads = array.pads(&e.pads, &key)?;
        // Named sets leave the reference out; a list naming it would be silently ignored.
        if let Some(r) = array.reference.filter(|r| pads.contains(r)) {
            return Err(ArrayError::ReferenceStimulated {
                key,
                name: array.electrodes[r].name.clone(),
            });
        }
        let label = match &e.pads {
            crate::scene::PadSet::Named(n) => n.clone(),
            crate::scene::PadSet::List(l) => l.join(","),
        };
        out.push(ScheduledEpoch {
            start: t,
            end: t + len,
            pads,
            label,
        });
        t += len;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulses_start_each_epoch() {
        let w = Waveform::Pulses {
            amplitude: 30.0,
            width: 2,
            period: 100,
        };
        let on: Vec<u64> = (0..250).filter(|&k| w.at(k) != 0.0).collect();
        assert_eq!(on, vec![0, 1, 100, 101, 200, 201]);
        let r = Waveform::Recording {
            samples: vec![1.0, 2.0, 3.0],
        };
        assert_eq!((r.at(0), r.at(4)), (1.0, 2.0));
    }

    /// The steps and pads that `fill` stimulates from `first` for `steps` steps.
    fn stimulated(s: &Stimulus, first: u64, steps: usize) -> Vec<(u64, usize)> {
        let mut out = Vec::new();
        s.fill(first, steps, &mut out);
        let mut on = Vec::new();
        for k in 0..steps {
            for p in 0..s.pads {
                if out[k * s.pads + p] != 0.0 {
                    on.push((first + k as u64, p));
                }
            }
        }
        on
    }

    #[test]
    fn a_pulse_train_starts_with_a_pulse_at_its_epoch_start_however_batched() {
        let epoch = |start, end, pads: Vec<usize>| ScheduledEpoch {
            start,
            end,
            pads,
            label: String::new(),
        };
        // 10 Hz, 1 ms pulses: pad 0 from step 5, pad 1 from step 290 (not a multiple of the
        // period: the train follows its epoch, not the clock).
        let s = Stimulus {
            waveform: Waveform::Pulses {
                amplitude: 30.0,
                width: 1,
                period: 100,
            },
            epochs: vec![
                epoch(0, 5, vec![]),
                epoch(5, 255, vec![0]),
                epoch(255, 290, vec![]),
                epoch(290, 400, vec![1]),
            ],
            pads: 2,
        };
        let whole = stimulated(&s, 0, 400);
        assert_eq!(whole, vec![(5, 0), (105, 0), (205, 0), (290, 1), (390, 1)]);
        // Batches that split an epoch start give the same steps.
        for batch in [1, 7, 100, 289] {
            let mut batched = Vec::new();
            let mut first = 0;
            while first < 400 {
                let n = batch.min(400 - first as usize);
                batched.extend(stimulated(&s, first, n));
                first += n as u64;
            }
            assert_eq!(batched, whole, "batches of {batch}");
        }
    }
}
