//! `loop --source lsl:NAME`: a real dish's live stream into the backend, in place of the
//! simulator (the role of the paper's DAQ node, for today's rigs).
//!
//! The stream is found by name and read whole: any numeric channel format (read as float32),
//! a regular rate that is a whole number of samples per 1 ms step and equal to the scene's
//! readout rate (1000 Hz for `readout.model = "paper"`, `readout.sample_rate_hz` for the
//! extracellular model: the backend's filters and windows are set for that rate). Channels are
//! matched to the array's electrodes by label (`desc/channels/channel/label`, the XDF
//! convention every LSL acquisition program writes); an electrode without a channel is an
//! error that lists them; channels without an electrode are ignored. Units come from each
//! channel's `unit` (microvolts, millivolts or volts; µV where none is given).
//!
//! Samples are taken one 1 ms step at a time ([`LiveSource::next_step`]), blocking until the
//! step's samples have arrived; a stream that sends nothing for [`STARVED_S`] seconds, or is
//! lost, ends the loop with an error (the outputs finished, the arm stopped).

use super::{Inlet, LslError, StreamInfo, resolve};
use crate::culture::ElectrodeArray;

/// Seconds without a sample before the stream counts as gone.
pub const STARVED_S: f64 = 2.0;

/// An open live stream, mapped onto the array.
pub struct LiveSource {
    inlet: Inlet,
    /// Stream channel of each electrode.
    map: Vec<usize>,
    /// Volts per stream unit, per electrode.
    scale: Vec<f64>,
    channels: usize,
    per_step: usize,
    rate_hz: f64,
    correction: f64,
    /// Pulled samples not yet handed out (sample-major, stream channels) and their stamps.
    buf: Vec<f32>,
    stamps: Vec<f64>,
    pos: usize,
    filled: usize,
    /// Samples handed out so far.
    pub samples: u64,
    /// Extra stream channels no electrode matched.
    pub ignored: Vec<String>,
    name: String,
}

/// Volts per unit of a channel's `unit` text.
fn volts_per(unit: &str) -> Option<f64> {
    match unit.trim().to_ascii_lowercase().as_str() {
        "" | "microvolts" | "microvolt" | "uv" | "µv" | "μv" => Some(1e-6),
        "millivolts" | "millivolt" | "mv" => Some(1e-3),
        "volts" | "volt" | "v" => Some(1.0),
        _ => None,
    }
}

impl LiveSource {
    /// Find the stream `name` (waiting up to `timeout_s`), check it against the array and the
    /// readout rate, and connect.
    pub fn open(
        name: &str,
        timeout_s: f64,
        array: &ElectrodeArray,
        readout_rate_hz: f64,
    ) -> Result<LiveSource, LslError> {
        let found = resolve(name, timeout_s)?;
        let unfit = |what: String| LslError::Unfit {
            stream: name.to_string(),
            what,
        };
        if !found.format().numeric() {
            return Err(unfit(format!(
                "a {:?} stream is not a signal (give a numeric multi-channel stream)",
                found.format()
            )));
        }
        let rate = found.rate_hz();
        if (rate - readout_rate_hz).abs() > 1e-6 {
            return Err(unfit(format!(
                "it runs at {rate} Hz and the scene's readout at {readout_rate_hz} Hz; the backend \
                 is set for the readout's rate: use a scene (or --set readout.model=extracellular \
                 --set readout.sample_rate_hz=…, or readout.model=paper for 1000 Hz) that matches"
            )));
        }
        let per_step = (rate / 1000.0).round() as usize;
        if per_step == 0 || (per_step as f64 * 1000.0 - rate).abs() > 1e-6 {
            return Err(unfit(format!(
                "{rate} Hz is not a whole number of samples per 1 ms step"
            )));
        }
        let inlet = Inlet::create(&found, 10, false)?;
        let mut info: StreamInfo = inlet.info(timeout_s)?;
        let labels = info.channel_labels();
        let channels = info.channels();
        if labels.len() != channels {
            return Err(unfit(format!(
                "its description labels {} of its {channels} channels (desc/channels/channel/label \
                 is how channels are matched to electrodes)",
                labels.len()
            )));
        }
        let mut map = Vec::new();
        let mut scale = Vec::new();
        let mut missing = Vec::new();
        for e in &array.electrodes {
            match labels.iter().position(|(l, _)| l.trim() == e.name) {
                Some(c) => {
                    let unit = &labels[c].1;
                    let s = volts_per(unit).ok_or_else(|| {
                        unfit(format!(
                            "channel {} has unit {unit:?}: give microvolts, millivolts or volts",
                            e.name
                        ))
                    })?;
                    map.push(c);
                    scale.push(s);
                }
                None => missing.push(e.name.clone()),
            }
        }
        if !missing.is_empty() {
            return Err(unfit(format!(
                "no channel labelled {} (the array's electrodes; the stream's labels: {})",
                missing.join(", "),
                labels
                    .iter()
                    .map(|(l, _)| l.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        let ignored = labels
            .iter()
            .enumerate()
            .filter(|(c, _)| !map.contains(c))
            .map(|(_, (l, _))| l.clone())
            .collect();
        let correction = inlet.time_correction(timeout_s).unwrap_or(0.0);
        // The data feed last: from here every sample is buffered for the loop.
        inlet.open_stream(timeout_s)?;
        let room = per_step * 64;
        Ok(LiveSource {
            inlet,
            map,
            scale,
            channels,
            per_step,
            rate_hz: rate,
            correction,
            buf: vec![0.0; room * channels],
            stamps: vec![0.0; room],
            pos: 0,
            filled: 0,
            samples: 0,
            ignored,
            name: name.to_string(),
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    pub fn channels(&self) -> usize {
        self.channels
    }

    /// The next 1 ms step: its samples into `rows` (samples per step × electrodes, volts,
    /// sample-major), blocking until they have arrived; the LSL time of the step's last
    /// sample on this machine's clock. `Ok(None)` when `stopped()` says so while waiting.
    pub fn next_step(
        &mut self,
        rows: &mut Vec<f64>,
        stopped: &dyn Fn() -> bool,
    ) -> Result<Option<f64>, LslError> {
        let pads = self.map.len();
        rows.clear();
        let mut last = 0.0;
        let mut waited = 0.0;
        for _ in 0..self.per_step {
            while self.pos == self.filled {
                // What has arrived, at once; else wait for the next sample (no longer).
                let mut n = self.inlet.pull_chunk(&mut self.buf, &mut self.stamps)?;
                if n == 0 {
                    let one = &mut self.buf[..self.channels];
                    if let Some(t) = self.inlet.pull_sample(one, 0.05)? {
                        self.stamps[0] = t;
                        n = 1;
                    }
                }
                if n == 0 {
                    if stopped() {
                        return Ok(None);
                    }
                    waited += 0.05;
                    if waited >= STARVED_S {
                        return Err(LslError::Lost {
                            stream: self.name.clone(),
                            what: format!(
                                "no sample for {STARVED_S} s after {} samples",
                                self.samples
                            ),
                        });
                    }
                }
                self.pos = 0;
                self.filled = n;
            }
            let s = &self.buf[self.pos * self.channels..(self.pos + 1) * self.channels];
            for e in 0..pads {
                rows.push(s[self.map[e]] as f64 * self.scale[e]);
            }
            last = self.stamps[self.pos] + self.correction;
            self.pos += 1;
            self.samples += 1;
        }
        Ok(Some(last))
    }
}
