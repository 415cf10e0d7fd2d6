//! Where a run's messages go: `--record FILE.mcap` ([`Recorder`]: an MCAP file, the `mcap`
//! crate, LZ4-compressed chunks) and `loop --live` (`crate::io::live::LiveServer`: the Foxglove
//! WebSocket server). Both are a [`Sink`], and both take their topics, schemas and message JSON
//! from this module ([`Topic`] and the encoder below), so the file and the live view cannot
//! drift. One channel per message kind, JSON messages with JSON schemas, so Foxglove and the
//! other public MCAP readers open it. Log times are the simulated time in ns.
//!
//! | topic | schema | when |
//! |---|---|---|
//! | `/dish_state` | `culturesim.DishState` {t_s, volts[]} | every dish state (1 ms) |
//! | `/spikes` | `culturesim.Spike` {t_s, channel, electrode} | each detected spike |
//! | `/activation` | `culturesim.Activation` {t_s, v[]} | each decoder instant |
//! | `/command` | `culturesim.Command` {t_s, command} | each command issued |
//! | `/arm_state` | `culturesim.ArmState` {t_s, joints_deg[], at_limit} | each decoder instant |
//! | `/stimulation` | `culturesim.Stimulation` {t_s, on, pads[]} | when the stimulated pad set changes |
//! | `/camera` | `foxglove.CompressedImage` {timestamp {sec, nsec}, frame_id, data (base64 PNG), format} | each camera frame (closed loop) |
//! | `/perception` | `culturesim.Perception` {t_s, left_fraction, right_fraction, left, right} | each perceived frame (closed loop) |
//! | `/bursts` | `culturesim.Burst` {t_s (= end_s), level, start_s, end_s, spikes, members, recruitment, electrodes[], start_um} | each network burst, logged at its end (see below) |
//!
//! Every channel is declared in every file; a topic a command never produces (`/camera` and
//! `/perception` in `run` and `replay`) is simply empty. `/bursts` (`crate::analysis`):
//! a neuron-level burst (`level: "neurons"`, `start_um` where it started) is sent when it ends;
//! the electrode-level network bursts (`level: "electrodes"`, `electrodes` the channels in it)
//! need each channel's mean rate over the whole record (Wagenaar's rule), so they are sent when
//! the session ends, each logged at its end time: in the file they sit in time like the others,
//! a live viewer receives them at the end.
//!
//! The recording is written through a buffered file in bounded memory (chunks are flushed as
//! they fill); the file is finished (summary and footer written) at the end of the run, Ctrl-C
//! included.
//!
//! Files: `record/topic.rs` ([`Topic`]: names, schemas, log times), `record/encoder.rs` (the
//! JSON of each message, shared by every sink); this file the [`Sink`] trait, [`RecordError`]
//! and the MCAP [`Recorder`].

use crate::scene::ArmCommand;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

use crate::analysis::BurstEvent;
use crate::camera::{Frame, Perceived};
use crate::drivers::arm::ArmState;

mod encoder;
mod topic;

pub(crate) use encoder::Encoder;
pub use topic::{CAMERA_FRAME_ID, MESSAGE_ENCODING, SCHEMA_ENCODING, TOPICS, Topic, log_time_ns};

/// Where a run's messages go: an MCAP recording ([`Recorder`]) or the live Foxglove server
/// (`crate::io::live::LiveServer`), with the same topics and schemas. Object safe: a command may
/// hold a `Vec<Box<dyn Sink>>` and finish each with [`Sink::finish`].
pub trait Sink: Send {
    /// Every sample of step `t` (`rows`: sample-major, volts; one row for the paper model) and
    /// each pad's stimulus then (mV): the streams that carry the whole signal (LSL) take them;
    /// the others take the step's one row ([`Sink::dish_state`]).
    fn samples(&mut self, _t: u64, _rows: &[f64], _stim: &[f32]) -> Result<(), RecordError> {
        Ok(())
    }
    fn dish_state(&mut self, t_s: f64, volts: &[f64]) -> Result<(), RecordError>;
    fn spike(&mut self, t_s: f64, channel: usize) -> Result<(), RecordError>;
    /// A decoder instant: the activation vector, the command issued (if any), the arm's state.
    fn decision(
        &mut self,
        t_s: f64,
        v: &[f64],
        command: Option<ArmCommand>,
        arm: &ArmState,
    ) -> Result<(), RecordError>;
    /// The pads stimulated from `t_s` on (the first call, then only when the set changes).
    fn stimulation(&mut self, t_s: f64, pads: &[usize]) -> Result<(), RecordError>;
    /// A camera frame (closed loop).
    fn camera_frame(&mut self, frame: &Frame) -> Result<(), RecordError>;
    /// The stimulation decision perception made of the frame at `t_s` (closed loop).
    fn perception(&mut self, t_s: f64, p: &Perceived) -> Result<(), RecordError>;
    /// A network burst, at its end.
    fn burst(&mut self, b: &BurstEvent) -> Result<(), RecordError>;
    /// End: the recording's summary and footer written, the live server stopped.
    fn finish(self: Box<Self>) -> Result<(), RecordError>;
}

/// Why a recording (or publishing a message) failed: names the file (or the topic) and the
/// step that failed. The display is `recording PATH: …` for every variant but [`RecordError::Lsl`]
/// (`LSL stream NAME: …`).
///
/// The underlying error is a field named `error`, written into the display and not exposed as
/// `source()`: the binary prints error chains with `{:#}`, which would otherwise say it twice.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The MCAP file could not be created.
    #[error("recording {path}: {error}")]
    Create { path: String, error: std::io::Error },
    /// The MCAP writer failed setting the file up (header, schemas, channels) or finishing it
    /// (summary and footer).
    #[error("recording {path}: {error}")]
    Mcap {
        path: String,
        error: mcap::McapError,
    },
    /// A message on `topic` could not be written.
    #[error("recording {path}: {topic}: {error}")]
    Write {
        path: String,
        topic: &'static str,
        error: mcap::McapError,
    },
    /// An LSL stream could not be published to (`--lsl`).
    #[error("{error}")]
    Lsl { error: String },
    /// A camera frame (`width`×`height` pixels) could not be PNG-encoded.
    #[error(
        "recording {}: PNG encoding of a {width}x{height} frame: {error}",
        Topic::Camera.name()
    )]
    CameraPng {
        width: u32,
        height: u32,
        error: image::ImageError,
    },
}

/// A sink that is an [`Encoder`] in front of a [`Transport`] (the recorder, the live
/// server): every [`Sink`] method comes from these two, so the sinks cannot drift apart.
pub(crate) trait Encoding: Send {
    type Out: Transport;
    fn parts(&mut self) -> (&mut Encoder, &mut Self::Out);
    /// Finish the sink (the recording's footer, the server stopped).
    fn close(self) -> Result<(), RecordError>;
}

impl<S: Encoding> Sink for S {
    fn dish_state(&mut self, t_s: f64, volts: &[f64]) -> Result<(), RecordError> {
        let (enc, out) = self.parts();
        enc.dish_state(out, t_s, volts)
    }

    fn spike(&mut self, t_s: f64, channel: usize) -> Result<(), RecordError> {
        let (enc, out) = self.parts();
        enc.spike(out, t_s, channel)
    }

    fn decision(
        &mut self,
        t_s: f64,
        v: &[f64],
        command: Option<ArmCommand>,
        arm: &ArmState,
    ) -> Result<(), RecordError> {
        let (enc, out) = self.parts();
        enc.decision(out, t_s, v, command, arm)
    }

    fn stimulation(&mut self, t_s: f64, pads: &[usize]) -> Result<(), RecordError> {
        let (enc, out) = self.parts();
        enc.stimulation(out, t_s, pads)
    }

    fn camera_frame(&mut self, frame: &Frame) -> Result<(), RecordError> {
        let (enc, out) = self.parts();
        enc.camera_frame(out, frame)
    }

    fn perception(&mut self, t_s: f64, p: &Perceived) -> Result<(), RecordError> {
        let (enc, out) = self.parts();
        enc.perception(out, t_s, p)
    }

    fn burst(&mut self, b: &BurstEvent) -> Result<(), RecordError> {
        let (enc, out) = self.parts();
        enc.burst(out, b)
    }

    fn finish(self: Box<Self>) -> Result<(), RecordError> {
        (*self).close()
    }
}

/// What a [`Sink`] writes encoded messages to.
pub(crate) trait Transport {
    /// Whether anyone takes `topic` now; when not, its message is not even built.
    fn wants(&self, topic: Topic) -> bool;
    fn send(&mut self, topic: Topic, t_s: f64, json: &[u8]) -> Result<(), RecordError>;
}

/// The MCAP file under a [`Recorder`].
pub(crate) struct McapOut {
    w: mcap::Writer<BufWriter<std::fs::File>>,
    ids: [u16; 9],
    seq: u32,
    path: String,
}

impl Transport for McapOut {
    fn wants(&self, _topic: Topic) -> bool {
        true
    }

    fn send(&mut self, topic: Topic, t_s: f64, json: &[u8]) -> Result<(), RecordError> {
        let t = log_time_ns(t_s);
        self.seq = self.seq.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: self.ids[topic.index()],
            sequence: self.seq,
            log_time: t,
            publish_time: t,
        };
        self.w
            .write_to_known_channel(&header, json)
            .map_err(|error| RecordError::Write {
                path: self.path.clone(),
                topic: topic.name(),
                error,
            })
    }
}

/// An open recording.
pub struct Recorder {
    out: McapOut,
    enc: Encoder,
}

impl Recorder {
    /// Create `path` for a run on electrodes `names`, with every topic's channel declared.
    pub fn create(path: &Path, names: &[String]) -> Result<Recorder, RecordError> {
        let err = |error: mcap::McapError| RecordError::Mcap {
            path: path.display().to_string(),
            error,
        };
        let f = std::fs::File::create(path).map_err(|error| RecordError::Create {
            path: path.display().to_string(),
            error,
        })?;
        let mut w = mcap::WriteOptions::new()
            .profile("culturesim")
            .compression(Some(mcap::Compression::Lz4))
            .create(BufWriter::with_capacity(1 << 20, f))
            .map_err(err)?;
        let mut ids = [0u16; 9];
        let meta = BTreeMap::new();
        for topic in Topic::ALL {
            let sid = w
                .add_schema(topic.schema_name(), SCHEMA_ENCODING, &topic.schema())
                .map_err(err)?;
            ids[topic.index()] = w
                .add_channel(sid, topic.name(), MESSAGE_ENCODING, &meta)
                .map_err(err)?;
        }
        Ok(Recorder {
            out: McapOut {
                w,
                ids,
                seq: 0,
                path: path.display().to_string(),
            },
            enc: Encoder::new(names),
        })
    }

    /// Write the summary and footer.
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.out.w.finish().map_err(|error| RecordError::Mcap {
            path: self.out.path.clone(),
            error,
        })?;
        Ok(())
    }
}

impl Encoding for Recorder {
    type Out = McapOut;

    fn parts(&mut self) -> (&mut Encoder, &mut McapOut) {
        (&mut self.enc, &mut self.out)
    }

    fn close(self) -> Result<(), RecordError> {
        self.finish()
    }
}
