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
//!
//! Every channel is declared in every file; a topic a command never produces (`/camera` and
//! `/perception` in `run` and `replay`) is simply empty.
//!
//! The recording is written through a buffered file in bounded memory (chunks are flushed as
//! they fill); the file is finished (summary and footer written) at the end of the run, Ctrl-C
//! included.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

use base64::Engine as _;
use serde_json::{Value, json};

use crate::camera::{Frame, Perceived};
use crate::drivers::arm::ArmState;

/// A message kind: one channel of the recording and of the live server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    DishState,
    Spikes,
    Activation,
    Command,
    ArmState,
    Stimulation,
    Camera,
    Perception,
}

/// Topic names, in the order of [`Topic::ALL`] (the order channel ids are assigned).
pub const TOPICS: [&str; 8] = [
    "/dish_state",
    "/spikes",
    "/activation",
    "/command",
    "/arm_state",
    "/stimulation",
    "/camera",
    "/perception",
];

/// Encoding of every message.
pub const MESSAGE_ENCODING: &str = "json";
/// Encoding of every schema.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// `frame_id` of the camera images.
pub const CAMERA_FRAME_ID: &str = "camera";

impl Topic {
    pub const ALL: [Topic; 8] = [
        Topic::DishState,
        Topic::Spikes,
        Topic::Activation,
        Topic::Command,
        Topic::ArmState,
        Topic::Stimulation,
        Topic::Camera,
        Topic::Perception,
    ];

    /// Position in [`Topic::ALL`] and [`TOPICS`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The topic name, e.g. `/dish_state`.
    pub fn name(self) -> &'static str {
        TOPICS[self.index()]
    }

    /// The topic of a name, if it is one of ours.
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The schema name, e.g. `culturesim.DishState`.
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::DishState => "culturesim.DishState",
            Topic::Spikes => "culturesim.Spike",
            Topic::Activation => "culturesim.Activation",
            Topic::Command => "culturesim.Command",
            Topic::ArmState => "culturesim.ArmState",
            Topic::Stimulation => "culturesim.Stimulation",
            Topic::Camera => "foxglove.CompressedImage",
            Topic::Perception => "culturesim.Perception",
        }
    }

    /// The JSON schema of the topic's messages ([`SCHEMA_ENCODING`]).
    pub fn schema(self) -> Vec<u8> {
        let n = json!({"type": "number"});
        let int = json!({"type": "integer", "minimum": 0});
        let s = json!({"type": "string"});
        let b = json!({"type": "boolean"});
        let arr = |t: &Value| json!({"type": "array", "items": t});
        let props = match self {
            Topic::DishState => json!({"t_s": n, "volts": arr(&n)}),
            Topic::Spikes => json!({"t_s": n, "channel": int, "electrode": s}),
            Topic::Activation => json!({"t_s": n, "v": arr(&n)}),
            Topic::Command => json!({"t_s": n, "command": s}),
            Topic::ArmState => json!({"t_s": n, "joints_deg": arr(&n), "at_limit": b}),
            Topic::Stimulation => json!({"t_s": n, "on": b, "pads": arr(&s)}),
            // Foxglove's well-known schema, in its JSON form (bytes as base64 strings).
            Topic::Camera => json!({
                "timestamp": {
                    "type": "object",
                    "title": "time",
                    "properties": {
                        "sec": {"type": "integer", "minimum": 0},
                        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
                    },
                    "description": "Timestamp of image",
                },
                "frame_id": {"type": "string", "description": "Frame of reference for the image"},
                "data": {"type": "string", "contentEncoding": "base64", "description": "Compressed image data"},
                "format": {"type": "string", "description": "Image format: png"},
            }),
            Topic::Perception => json!({
                "t_s": n,
                "left_fraction": n,
                "right_fraction": n,
                "left": b,
                "right": b,
            }),
        };
        json!({"title": self.schema_name(), "type": "object", "properties": props})
            .to_string()
            .into_bytes()
    }
}

/// Simulated seconds as the log time in ns (negative and NaN times clamp to 0).
pub fn log_time_ns(t_s: f64) -> u64 {
    (t_s * 1e9).round().max(0.0) as u64
}

/// Where a run's messages go: an MCAP recording ([`Recorder`]) or the live Foxglove server
/// (`crate::io::live::LiveServer`), with the same topics and schemas. Object safe: a command may
/// hold a `Vec<Box<dyn Sink>>` and finish each with [`Sink::finish`].
pub trait Sink: Send {
    fn dish_state(&mut self, t_s: f64, volts: &[f64]) -> Result<(), RecordError>;
    fn spike(&mut self, t_s: f64, channel: usize) -> Result<(), RecordError>;
    /// A decoder instant: the activation vector, the command issued (if any), the arm's state.
    fn decision(
        &mut self,
        t_s: f64,
        v: &[f64],
        command: Option<&str>,
        arm: &ArmState,
    ) -> Result<(), RecordError>;
    /// The pads stimulated from `t_s` on (the first call, then only when the set changes).
    fn stimulation(&mut self, t_s: f64, pads: &[usize]) -> Result<(), RecordError>;
    /// A camera frame (closed loop).
    fn camera_frame(&mut self, frame: &Frame) -> Result<(), RecordError>;
    /// The stimulation decision perception made of the frame at `t_s` (closed loop).
    fn perception(&mut self, t_s: f64, p: &Perceived) -> Result<(), RecordError>;
    /// End: the recording's summary and footer written, the live server stopped.
    fn finish(self: Box<Self>) -> Result<(), RecordError>;
}

/// Why a recording (or publishing a message) failed.
#[derive(Debug, thiserror::Error)]
#[error("recording {path}: {message}")]
pub struct RecordError {
    pub path: String,
    pub message: String,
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
        command: Option<&str>,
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

/// Builds each topic's JSON message, the same for every sink; keeps what the messages need
/// (electrode names, the last stimulated pad set).
#[derive(Debug, Clone)]
pub(crate) struct Encoder {
    names: Vec<String>,
    last_stim: Option<Vec<usize>>,
}

impl Encoder {
    pub(crate) fn new(names: &[String]) -> Encoder {
        Encoder {
            names: names.to_vec(),
            last_stim: None,
        }
    }

    fn emit(
        out: &mut impl Transport,
        topic: Topic,
        t_s: f64,
        build: impl FnOnce() -> Result<Value, RecordError>,
    ) -> Result<(), RecordError> {
        if !out.wants(topic) {
            return Ok(());
        }
        let msg = build()?;
        out.send(topic, t_s, msg.to_string().as_bytes())
    }

    pub(crate) fn dish_state(
        &mut self,
        out: &mut impl Transport,
        t_s: f64,
        volts: &[f64],
    ) -> Result<(), RecordError> {
        Self::emit(out, Topic::DishState, t_s, || {
            Ok(json!({"t_s": t_s, "volts": volts}))
        })
    }

    pub(crate) fn spike(
        &mut self,
        out: &mut impl Transport,
        t_s: f64,
        channel: usize,
    ) -> Result<(), RecordError> {
        let electrode = self.names.get(channel).map(String::as_str).unwrap_or("");
        Self::emit(out, Topic::Spikes, t_s, || {
            Ok(json!({"t_s": t_s, "channel": channel, "electrode": electrode}))
        })
    }

    pub(crate) fn decision(
        &mut self,
        out: &mut impl Transport,
        t_s: f64,
        v: &[f64],
        command: Option<&str>,
        arm: &ArmState,
    ) -> Result<(), RecordError> {
        Self::emit(out, Topic::Activation, t_s, || {
            Ok(json!({"t_s": t_s, "v": v}))
        })?;
        if let Some(c) = command {
            Self::emit(out, Topic::Command, t_s, || {
                Ok(json!({"t_s": t_s, "command": c}))
            })?;
        }
        Self::emit(out, Topic::ArmState, t_s, || {
            Ok(json!({"t_s": t_s, "joints_deg": arm.joints_deg, "at_limit": arm.at_limit}))
        })
    }

    pub(crate) fn stimulation(
        &mut self,
        out: &mut impl Transport,
        t_s: f64,
        pads: &[usize],
    ) -> Result<(), RecordError> {
        if self.last_stim.as_deref() == Some(pads) {
            return Ok(());
        }
        self.last_stim = Some(pads.to_vec());
        let names = &self.names;
        Self::emit(out, Topic::Stimulation, t_s, || {
            let pad_names: Vec<&str> = pads
                .iter()
                .filter_map(|&p| names.get(p).map(String::as_str))
                .collect();
            Ok(json!({"t_s": t_s, "on": !pads.is_empty(), "pads": pad_names}))
        })
    }

    pub(crate) fn camera_frame(
        &mut self,
        out: &mut impl Transport,
        frame: &Frame,
    ) -> Result<(), RecordError> {
        Self::emit(out, Topic::Camera, frame.t_s, || camera_message(frame))
    }

    pub(crate) fn perception(
        &mut self,
        out: &mut impl Transport,
        t_s: f64,
        p: &Perceived,
    ) -> Result<(), RecordError> {
        Self::emit(out, Topic::Perception, t_s, || {
            Ok(json!({
                "t_s": t_s,
                "left_fraction": p.left_fraction,
                "right_fraction": p.right_fraction,
                "left": p.left,
                "right": p.right,
            }))
        })
    }
}

/// A frame as a JSON `foxglove.CompressedImage`: the image PNG-encoded, then base64.
fn camera_message(frame: &Frame) -> Result<Value, RecordError> {
    use image::ImageEncoder as _;
    let img = &frame.image;
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| RecordError {
            path: Topic::Camera.name().into(),
            message: format!(
                "PNG encoding of a {}x{} frame: {e}",
                img.width(),
                img.height()
            ),
        })?;
    let ns = log_time_ns(frame.t_s);
    Ok(json!({
        "timestamp": {"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000},
        "frame_id": CAMERA_FRAME_ID,
        "data": base64::engine::general_purpose::STANDARD.encode(&png),
        "format": "png",
    }))
}

/// The MCAP file under a [`Recorder`].
pub(crate) struct McapOut {
    w: mcap::Writer<BufWriter<std::fs::File>>,
    ids: [u16; 8],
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
            .map_err(|e| RecordError {
                path: self.path.clone(),
                message: format!("{}: {e}", topic.name()),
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
        let err = |m: String| RecordError {
            path: path.display().to_string(),
            message: m,
        };
        let f = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
        let mut w = mcap::WriteOptions::new()
            .profile("culturesim")
            .compression(Some(mcap::Compression::Lz4))
            .create(BufWriter::with_capacity(1 << 20, f))
            .map_err(|e| err(e.to_string()))?;
        let mut ids = [0u16; 8];
        let meta = BTreeMap::new();
        for topic in Topic::ALL {
            let sid = w
                .add_schema(topic.schema_name(), SCHEMA_ENCODING, &topic.schema())
                .map_err(|e| err(e.to_string()))?;
            ids[topic.index()] = w
                .add_channel(sid, topic.name(), MESSAGE_ENCODING, &meta)
                .map_err(|e| err(e.to_string()))?;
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
        self.out.w.finish().map_err(|e| RecordError {
            path: self.out.path.clone(),
            message: e.to_string(),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Collects what it is sent.
    #[derive(Default)]
    struct Collect {
        refuse: Vec<Topic>,
        got: Vec<(Topic, u64, Value)>,
    }

    impl Transport for Collect {
        fn wants(&self, topic: Topic) -> bool {
            !self.refuse.contains(&topic)
        }
        fn send(&mut self, topic: Topic, t_s: f64, json: &[u8]) -> Result<(), RecordError> {
            let v = serde_json::from_slice(json).expect("valid JSON");
            self.got.push((topic, log_time_ns(t_s), v));
            Ok(())
        }
    }

    #[test]
    fn topics_names_and_schemas_agree() {
        for (k, t) in Topic::ALL.into_iter().enumerate() {
            assert_eq!(t.index(), k);
            assert_eq!(Topic::from_name(TOPICS[k]), Some(t));
            let s: Value = serde_json::from_slice(&t.schema()).unwrap();
            assert_eq!(s["title"], t.schema_name());
            assert_eq!(s["type"], "object");
            assert!(s["properties"].as_object().unwrap().len() >= 2);
        }
        assert_eq!(Topic::from_name("/nope"), None);
    }

    #[test]
    fn camera_frame_is_a_base64_png_of_the_same_pixels() {
        let mut img = image::RgbImage::new(5, 3);
        img.put_pixel(4, 2, image::Rgb([200, 10, 20]));
        img.put_pixel(0, 1, image::Rgb([1, 2, 3]));
        let frame = Frame {
            t_s: 2.25,
            image: img.clone(),
        };
        let mut out = Collect::default();
        Encoder::new(&[]).camera_frame(&mut out, &frame).unwrap();
        let (topic, t, v) = &out.got[0];
        assert_eq!((*topic, *t), (Topic::Camera, 2_250_000_000));
        assert_eq!(v["timestamp"], json!({"sec": 2, "nsec": 250_000_000}));
        assert_eq!(v["format"], "png");
        assert_eq!(v["frame_id"], CAMERA_FRAME_ID);
        let png = base64::engine::general_purpose::STANDARD
            .decode(v["data"].as_str().unwrap())
            .unwrap();
        let back = image::load_from_memory_with_format(&png, image::ImageFormat::Png)
            .unwrap()
            .to_rgb8();
        assert_eq!(back, img);
    }

    #[test]
    fn an_empty_camera_frame_is_an_error_not_a_panic() {
        let frame = Frame {
            t_s: -1.0,
            image: image::RgbImage::new(0, 0),
        };
        let mut out = Collect::default();
        let e = Encoder::new(&[])
            .camera_frame(&mut out, &frame)
            .expect_err("a 0x0 PNG");
        assert!(e.to_string().contains("0x0 frame"), "{e}");
        assert!(out.got.is_empty());
    }

    #[test]
    fn unwanted_topics_are_not_built_and_stimulation_is_sent_on_change_only() {
        let names = vec!["11".to_string(), "12".to_string()];
        let mut enc = Encoder::new(&names);
        let mut out = Collect {
            refuse: vec![Topic::DishState],
            ..Default::default()
        };
        enc.dish_state(&mut out, 0.0, &[1.0]).unwrap();
        enc.stimulation(&mut out, 0.0, &[]).unwrap();
        enc.stimulation(&mut out, 0.001, &[]).unwrap();
        enc.stimulation(&mut out, 0.002, &[1, 7]).unwrap();
        enc.stimulation(&mut out, 0.003, &[1, 7]).unwrap();
        enc.spike(&mut out, 0.004, 9).unwrap();
        let arm = ArmState {
            joints_deg: [1.0; 6],
            at_limit: false,
        };
        enc.decision(&mut out, 0.005, &[0.5, -0.5], None, &arm)
            .unwrap();
        let topics: Vec<Topic> = out.got.iter().map(|g| g.0).collect();
        assert_eq!(
            topics,
            [
                Topic::Stimulation,
                Topic::Stimulation,
                Topic::Spikes,
                Topic::Activation,
                Topic::ArmState
            ]
        );
        assert_eq!(out.got[0].2, json!({"t_s": 0.0, "on": false, "pads": []}));
        // An index without an electrode name is left out of the names, not a panic.
        assert_eq!(
            out.got[1].2,
            json!({"t_s": 0.002, "on": true, "pads": ["12"]})
        );
        assert_eq!(out.got[2].2["electrode"], "");
    }
}
