//! `--lsl NAME`: a run's streams on the lab's LSL network.
//!
//! | stream | type | channels | rate | content |
//! |---|---|---|---|---|
//! | `NAME` | `EEG` | one per electrode, float32 µV | the readout's (25 kHz, 1 kHz), or `lsl.signal_rate_hz` | every sample of the electrode signal |
//! | `NAME-markers` | `Markers` | 1 string | irregular | JSON: detected spikes, stimulation (pad set changes and pulse onsets), network bursts, replies to stimulation commands |
//! | `NAME-commands` | `Markers` | 1 string | irregular | JSON: each command the decoder sends the arm |
//!
//! The signal's type is `EEG` because that is what generic LSL viewers and recorders look for
//! a multi-channel voltage under; its description says what it is: `desc/acquisition`
//! (manufacturer `culturesim`, model: the simulated MEA) and, per channel (the XDF meta-data
//! convention), `desc/channels/channel/{label, unit, type, location/{X, Y, Z}}`: the electrode
//! name, `microvolts`, `MEA`, and the electrode's centre in dish coordinates in millimetres
//! (XDF's unit for locations; the chip plane, Z = 0).
//!
//! Timestamps are simulated time mapped once onto liblsl's clock: the first step pushed fixes
//! the offset, so sample k of a rate r stream is stamped `t0 + k / r`. In a real-time loop the
//! stamps follow the wall clock; a `run` faster than real time stamps ahead of it, as its
//! simulated time runs ahead. Decimation (`lsl.signal_rate_hz` below the readout's rate) averages
//! each block of samples (a boxcar, the simplest anti-alias filter; say so in a paper).
//!
//! Every chunk is pushed at once ([`Outlet::push_chunk`] sends through), `lsl.chunk_ms` steps
//! at a time; an outlet keeps `lsl.buffer_s` seconds for a slow consumer and then drops the
//! oldest, so publishing never blocks or grows the simulation. At the end the outlets stay up
//! [`LINGER_S`] while a consumer is connected, so the last chunk reaches it.

use std::sync::Arc;

use serde_json::json;

use super::{Format, LslError, Outlet, StreamInfo, local_clock};
use crate::analysis::BurstEvent;
use crate::camera::{Frame, Perceived};
use crate::culture::ElectrodeArray;
use crate::drivers::arm::ArmState;
use crate::io::record::{RecordError, Sink};
use crate::scene::ArmCommand;

/// How long the outlets stay up at the end while a consumer is connected (s).
pub const LINGER_S: f64 = 0.5;

/// What to publish.
#[derive(Debug, Clone)]
pub struct PublishOptions {
    /// The signal stream's name; the marker streams are `NAME-markers`, `NAME-commands`.
    pub name: String,
    /// The readout's sample rate (Hz: 1000 for the paper model).
    pub readout_rate_hz: f64,
    /// The signal's rate (Hz): the readout's, or a whole divisor of it.
    pub signal_rate_hz: f64,
    /// Steps (ms) per pushed chunk.
    pub chunk_ms: u32,
    /// Seconds an outlet keeps for a slow consumer.
    pub buffer_s: u32,
    /// Written into the description.
    pub seed: u64,
    /// Publish the signal stream (a live source's loop publishes only the markers and
    /// commands: the rig's own stream carries the signal).
    pub signal: bool,
}

impl PublishOptions {
    /// `--lsl NAME` with the scene's `[lsl]` keys and readout rate.
    pub fn from_scene(name: &str, scene: &crate::scene::Scene, seed: u64) -> PublishOptions {
        let readout = scene.readout.rate_hz();
        PublishOptions {
            name: name.to_string(),
            readout_rate_hz: readout,
            signal_rate_hz: match scene.lsl.signal_rate_hz {
                0.0 => readout,
                r => r,
            },
            chunk_ms: scene.lsl.chunk_ms,
            buffer_s: scene.lsl.buffer_s,
            seed,
            signal: true,
        }
    }
}

/// A clock shared by a run's LSL streams: simulated seconds → liblsl's clock, fixed at the
/// first use.
#[derive(Debug, Default)]
pub struct Clock {
    t0: std::sync::OnceLock<f64>,
}

impl Clock {
    /// The liblsl time of simulated time `t_s` (fixing the offset now, at `t_s`, the first
    /// time).
    pub fn at(&self, t_s: f64) -> f64 {
        *self.t0.get_or_init(|| local_clock().unwrap_or(0.0) - t_s) + t_s
    }
}

/// The marker stream, shared with the stimulation inlet (its replies go there too).
#[derive(Clone)]
pub struct Markers {
    outlet: Arc<Outlet>,
    pub clock: Arc<Clock>,
}

impl Markers {
    /// Push one JSON marker stamped at simulated time `t_s`.
    pub fn push(&self, t_s: f64, v: &serde_json::Value) -> Result<(), LslError> {
        self.outlet.push_str(&v.to_string(), self.clock.at(t_s))
    }

    /// Push one JSON marker stamped now on liblsl's clock.
    pub fn push_now(&self, v: &serde_json::Value) -> Result<(), LslError> {
        self.outlet.push_str(&v.to_string(), local_clock()?)
    }
}

/// The publishing [`Sink`].
pub struct LslSink {
    signal: Option<Outlet>,
    markers: Markers,
    commands: Outlet,
    names: Vec<String>,
    /// Readout samples per published sample.
    decimate: usize,
    /// Published samples per step.
    per_step: f64,
    chunk_steps: u32,
    /// The chunk being filled (µV, sample-major) and its stamps.
    chunk: Vec<f32>,
    stamps: Vec<f64>,
    /// The block being averaged (decimation), and how many samples are in it.
    block: Vec<f64>,
    in_block: usize,
    steps_in_chunk: u32,
    /// Published samples so far.
    sent: u64,
    /// The stimulated pad set last reported, and the pads pulsing at the last step.
    last_pads: Option<Vec<usize>>,
    pulsing: Vec<bool>,
}

fn err(e: LslError) -> RecordError {
    RecordError::Lsl {
        error: e.to_string(),
    }
}

impl LslSink {
    /// Open the three outlets (discoverable from now).
    pub fn open(opts: &PublishOptions, array: &ElectrodeArray) -> Result<LslSink, LslError> {
        let name = opts.name.as_str();
        let n = array.electrodes.len();
        let decimate = (opts.readout_rate_hz / opts.signal_rate_hz).round() as usize;
        let fits = decimate >= 1
            && (decimate as f64 * opts.signal_rate_hz - opts.readout_rate_hz).abs() < 1e-6;
        if !fits {
            return Err(LslError::Unfit {
                stream: name.to_string(),
                what: format!(
                    "lsl.signal_rate_hz = {} does not divide the readout's {} Hz",
                    opts.signal_rate_hz, opts.readout_rate_hz
                ),
            });
        }
        let mut info = StreamInfo::new(
            name,
            "EEG",
            n,
            opts.signal_rate_hz,
            Format::Float32,
            &format!("culturesim/{name}/signal"),
        )?;
        {
            let desc = info.desc();
            desc.append("acquisition")?
                .value("manufacturer", "culturesim")?
                .value(
                    "model",
                    &format!(
                        "simulated MEA, {n} electrodes, {} µm sensing radius",
                        array.radius_um
                    ),
                )?
                .value("software_version", env!("CARGO_PKG_VERSION"))?
                .value("seed", &opts.seed.to_string())?
                .value("readout_rate_hz", &opts.readout_rate_hz.to_string())?
                .value(
                    "decimation",
                    &if decimate == 1 {
                        "none".to_string()
                    } else {
                        format!("mean of each {decimate} samples")
                    },
                )?;
            let channels = desc.append("channels")?;
            for e in &array.electrodes {
                let ch = channels
                    .append("channel")?
                    .value("label", &e.name)?
                    .value("unit", "microvolts")?
                    .value("type", "MEA")?;
                ch.append("location")?
                    .value("X", &format!("{}", e.pos_um.x as f64 / 1000.0))?
                    .value("Y", &format!("{}", e.pos_um.y as f64 / 1000.0))?
                    .value("Z", "0")?;
            }
            if let Some(r) = array.reference {
                desc.value("reference", &array.electrodes[r].name)?;
            }
        }
        let signal = match opts.signal {
            true => Some(Outlet::new(&info, 0, opts.buffer_s)?),
            false => None,
        };
        let marker_info = |suffix: &str| {
            StreamInfo::new(
                &format!("{name}-{suffix}"),
                "Markers",
                1,
                0.0,
                Format::String,
                &format!("culturesim/{name}/{suffix}"),
            )
        };
        let markers = Outlet::new(&marker_info("markers")?, 0, opts.buffer_s)?;
        let commands = Outlet::new(&marker_info("commands")?, 0, opts.buffer_s)?;
        let per_step = opts.signal_rate_hz / 1000.0;
        Ok(LslSink {
            signal,
            markers: Markers {
                outlet: Arc::new(markers),
                clock: Arc::new(Clock::default()),
            },
            commands,
            names: array.electrodes.iter().map(|e| e.name.clone()).collect(),
            decimate,
            per_step,
            chunk_steps: opts.chunk_ms.max(1),
            chunk: Vec::new(),
            stamps: Vec::new(),
            block: vec![0.0; n],
            in_block: 0,
            steps_in_chunk: 0,
            sent: 0,
            last_pads: None,
            pulsing: vec![false; n],
        })
    }

    /// Wait up to `timeout_s` for a consumer of the signal (of the markers, where no signal is
    /// published); whether one came.
    pub fn wait_for_consumer(&self, timeout_s: f64) -> bool {
        match &self.signal {
            Some(o) => o.wait_for_consumers(timeout_s),
            None => self.markers.outlet.wait_for_consumers(timeout_s),
        }
    }

    /// The marker stream, for the stimulation inlet's replies.
    pub fn markers(&self) -> Markers {
        self.markers.clone()
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        if let Some(o) = &self.signal {
            o.push_chunk(&self.chunk, &self.stamps).map_err(err)?;
        }
        self.chunk.clear();
        self.stamps.clear();
        self.steps_in_chunk = 0;
        Ok(())
    }

    fn names_of(&self, pads: &[usize]) -> Vec<&str> {
        pads.iter()
            .filter_map(|&p| self.names.get(p).map(String::as_str))
            .collect()
    }
}

impl Sink for LslSink {
    fn samples(&mut self, t: u64, rows: &[f64], stim: &[f32]) -> Result<(), RecordError> {
        let n = self.names.len();
        if n == 0 {
            return Ok(());
        }
        let rate = self.per_step * 1000.0;
        // Fix the clock at the start of this step.
        let t0 = self.markers.clock.at(t as f64 / 1000.0) - t as f64 / 1000.0;
        for row in rows.chunks_exact(n).filter(|_| self.signal.is_some()) {
            for (b, &x) in self.block.iter_mut().zip(row) {
                *b += x;
            }
            self.in_block += 1;
            if self.in_block == self.decimate {
                let k = 1e6 / self.decimate as f64;
                self.chunk
                    .extend(self.block.iter().map(|&b| (b * k) as f32));
                self.stamps.push(t0 + self.sent as f64 / rate);
                self.sent += 1;
                self.block.fill(0.0);
                self.in_block = 0;
            }
        }
        // Pulse onsets: a pad whose stimulus turns non-zero.
        let mut onset = Vec::new();
        let mut amp = 0.0f32;
        for (p, (&a, was)) in stim.iter().zip(self.pulsing.iter_mut()).enumerate() {
            let on = a != 0.0;
            if on && !*was {
                onset.push(p);
                amp = amp.max(a.abs());
            }
            *was = on;
        }
        if !onset.is_empty() {
            let m = json!({"event": "pulse", "t_s": t as f64 / 1000.0,
                "electrodes": self.names_of(&onset), "amplitude_mv": amp});
            self.markers.push(t as f64 / 1000.0, &m).map_err(err)?;
        }
        self.steps_in_chunk += 1;
        if self.steps_in_chunk >= self.chunk_steps {
            self.flush()?;
        }
        Ok(())
    }

    fn dish_state(&mut self, _t_s: f64, _volts: &[f64]) -> Result<(), RecordError> {
        // Every sample goes out through `samples`.
        Ok(())
    }

    fn spike(&mut self, t_s: f64, channel: usize) -> Result<(), RecordError> {
        let m = json!({"event": "spike", "t_s": t_s, "channel": channel,
            "electrode": self.names.get(channel)});
        self.markers.push(t_s, &m).map_err(err)
    }

    fn decision(
        &mut self,
        t_s: f64,
        _v: &[f64],
        command: Option<ArmCommand>,
        arm: &ArmState,
    ) -> Result<(), RecordError> {
        let Some(c) = command else {
            return Ok(());
        };
        let m = json!({"t_s": t_s, "command": c.name(), "yaw_deg": arm.joints_deg[0]});
        self.commands
            .push_str(&m.to_string(), self.markers.clock.at(t_s))
            .map_err(err)
    }

    fn stimulation(&mut self, t_s: f64, pads: &[usize]) -> Result<(), RecordError> {
        if self.last_pads.as_deref() == Some(pads) {
            return Ok(());
        }
        self.last_pads = Some(pads.to_vec());
        let m = json!({"event": "stimulation", "t_s": t_s, "on": !pads.is_empty(),
            "electrodes": self.names_of(pads)});
        self.markers.push(t_s, &m).map_err(err)
    }

    fn camera_frame(&mut self, _frame: &Frame) -> Result<(), RecordError> {
        Ok(())
    }

    fn perception(&mut self, _t_s: f64, _p: &Perceived) -> Result<(), RecordError> {
        Ok(())
    }

    fn burst(&mut self, b: &BurstEvent) -> Result<(), RecordError> {
        let m = json!({"event": "burst", "t_s": b.end_s, "level": b.level,
            "start_s": b.start_s, "end_s": b.end_s, "spikes": b.spikes, "members": b.members,
            "electrodes": b.electrodes});
        self.markers.push(b.end_s, &m).map_err(err)
    }

    fn finish(mut self: Box<Self>) -> Result<(), RecordError> {
        let flushed = self.flush();
        let consumers = self.signal.as_ref().is_some_and(|o| o.have_consumers())
            || self.markers.outlet.have_consumers()
            || self.commands.have_consumers();
        if consumers {
            std::thread::sleep(std::time::Duration::from_secs_f64(LINGER_S));
        }
        flushed
    }
}
