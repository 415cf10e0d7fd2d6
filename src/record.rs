//! `--record FILE.mcap`: every message of a run or replay in an MCAP file (the `mcap` crate,
//! LZ4-compressed chunks), one channel per message kind, JSON messages with JSON schemas, so
//! Foxglove and the other public MCAP readers open it. Log times are the simulated time in ns.
//!
//! | topic | schema | when |
//! |---|---|---|
//! | `/dish_state` | `culturesim.DishState` {t_s, volts[]} | every dish state (1 ms) |
//! | `/spikes` | `culturesim.Spike` {t_s, channel, electrode} | each detected spike |
//! | `/activation` | `culturesim.Activation` {t_s, v[]} | each decoder instant |
//! | `/command` | `culturesim.Command` {t_s, command} | each command issued |
//! | `/arm_state` | `culturesim.ArmState` {t_s, joints_deg[], at_limit} | each decoder instant |
//! | `/stimulation` | `culturesim.Stimulation` {t_s, on, pads[]} | when the stimulated pad set changes |
//!
//! Written through a buffered file in bounded memory (chunks are flushed as they fill); the file
//! is finished (summary and footer written) at the end of the run, Ctrl-C included.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

use serde_json::json;

use crate::drivers::arm::ArmState;

/// Topics in the order their channel ids are assigned.
pub const TOPICS: [&str; 6] = [
    "/dish_state",
    "/spikes",
    "/activation",
    "/command",
    "/arm_state",
    "/stimulation",
];

fn schema(title: &str, props: serde_json::Value) -> Vec<u8> {
    json!({"title": title, "type": "object", "properties": props})
        .to_string()
        .into_bytes()
}

/// Where a run's messages go: an MCAP recording ([`Recorder`]) or the live Foxglove server
/// (`crate::live`), with the same topics and schemas.
pub trait Sink {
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
    fn camera_frame(&mut self, frame: &crate::camera::Frame) -> Result<(), RecordError>;
    /// The stimulation decision perception made of the frame at `t_s` (closed loop).
    fn perception(
        &mut self,
        t_s: f64,
        p: &crate::camera::Perceived,
    ) -> Result<(), RecordError>;
}

/// An open recording.
pub struct Recorder {
    w: mcap::Writer<BufWriter<std::fs::File>>,
    ids: [u16; 6],
    seq: u32,
    names: Vec<String>,
    last_stim: Option<Vec<usize>>,
}

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
#[error("recording {path}: {message}")]
pub struct RecordError {
    pub path: String,
    pub message: String,
}

impl Recorder {
    /// Create `path` for a run on electrodes `names`.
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
        let n = json!({"type": "number"});
        let s = json!({"type": "string"});
        let arr = |t: &serde_json::Value| json!({"type": "array", "items": t});
        let schemas = [
            ("culturesim.DishState", json!({"t_s": n, "volts": arr(&n)})),
            (
                "culturesim.Spike",
                json!({"t_s": n, "channel": n, "electrode": s}),
            ),
            ("culturesim.Activation", json!({"t_s": n, "v": arr(&n)})),
            ("culturesim.Command", json!({"t_s": n, "command": s})),
            (
                "culturesim.ArmState",
                json!({"t_s": n, "joints_deg": arr(&n), "at_limit": {"type": "boolean"}}),
            ),
            (
                "culturesim.Stimulation",
                json!({"t_s": n, "on": {"type": "boolean"}, "pads": arr(&s)}),
            ),
        ];
        let mut ids = [0u16; 6];
        let meta = BTreeMap::new();
        for (k, (name, props)) in schemas.into_iter().enumerate() {
            let sid = w
                .add_schema(name, "jsonschema", &schema(name, props))
                .map_err(|e| err(e.to_string()))?;
            ids[k] = w
                .add_channel(sid, TOPICS[k], "json", &meta)
                .map_err(|e| err(e.to_string()))?;
        }
        Ok(Recorder {
            w,
            ids,
            seq: 0,
            names: names.to_vec(),
            last_stim: None,
        })
    }

    fn write(&mut self, k: usize, t_s: f64, msg: serde_json::Value) -> Result<(), RecordError> {
        let t = (t_s * 1e9).round().max(0.0) as u64;
        self.seq = self.seq.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: self.ids[k],
            sequence: self.seq,
            log_time: t,
            publish_time: t,
        };
        self.w
            .write_to_known_channel(&header, msg.to_string().as_bytes())
            .map_err(|e| RecordError {
                path: TOPICS[k].into(),
                message: e.to_string(),
            })
    }

    pub fn dish_state(&mut self, t_s: f64, volts: &[f64]) -> Result<(), RecordError> {
        self.write(0, t_s, json!({"t_s": t_s, "volts": volts}))
    }

    pub fn spike(&mut self, t_s: f64, channel: usize) -> Result<(), RecordError> {
        let electrode = self.names.get(channel).cloned().unwrap_or_default();
        self.write(
            1,
            t_s,
            json!({"t_s": t_s, "channel": channel, "electrode": electrode}),
        )
    }

    pub fn decision(
        &mut self,
        t_s: f64,
        v: &[f64],
        command: Option<&str>,
        arm: &ArmState,
    ) -> Result<(), RecordError> {
        self.write(2, t_s, json!({"t_s": t_s, "v": v}))?;
        if let Some(c) = command {
            self.write(3, t_s, json!({"t_s": t_s, "command": c}))?;
        }
        self.write(
            4,
            t_s,
            json!({"t_s": t_s, "joints_deg": arm.joints_deg, "at_limit": arm.at_limit}),
        )
    }

    /// The pads stimulated from `t_s` on (written first, then only when the set changes).
    pub fn stimulation(&mut self, t_s: f64, pads: &[usize]) -> Result<(), RecordError> {
        if self.last_stim.as_deref() == Some(pads) {
            return Ok(());
        }
        self.last_stim = Some(pads.to_vec());
        let names: Vec<&str> = pads
            .iter()
            .filter_map(|&p| self.names.get(p).map(String::as_str))
            .collect();
        self.write(
            5,
            t_s,
            json!({"t_s": t_s, "on": !pads.is_empty(), "pads": names}),
        )
    }

    /// Write the summary and footer.
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.w.finish().map_err(|e| RecordError {
            path: "mcap".into(),
            message: e.to_string(),
        })?;
        Ok(())
    }
}
