//! `--lsl-stim NAME`: stimulation commands from any LSL program.
//!
//! The inlet reads a one-channel string stream (type `Markers` by convention) named `NAME`.
//! Each sample is one command, a JSON object:
//!
//! | key | value | default |
//! |---|---|---|
//! | `electrodes` | a list of electrode names, or `"left"`, `"right"`, `"all"` | required |
//! | `amplitude_mv` | the pulse's amplitude (mV, as `stimulus.amplitude_mv`), \|a\| ≤ 1000 | the scene's `stimulus.amplitude_mv` |
//! | `width_ms` | a rectangular pulse's width, whole steps, 1–1000 | the scene's `stimulus.pulse_width_ms` |
//! | `waveform_mv` | any pulse shape instead: one value per 1 ms step, at most 10 000 | — |
//! | `at_ms` | when: the simulated step to start at (not in the past) | the next step the dish computes |
//! | `id` | any JSON value, echoed in the reply | — |
//!
//! Every command gets a reply on the run's marker stream (`--lsl NAME-OUT` → `NAME-OUT-markers`)
//! and a log line: `{"event": "stimulated", "id", "t_s", "electrodes", "latency_ms"}` once its
//! first step has been computed, or `{"event": "refused", "id", "reason"}` (not JSON, an
//! unknown key or electrode, a value out of range, a time in the past, a full queue). A
//! refused command changes nothing; nothing a sender writes stops the run.
//!
//! **Latency** (command → pulse in the dish): from the command's LSL timestamp (the sender's
//! clock, corrected onto this machine's by the inlet's clock offset) to the moment the engine
//! has computed the step that carries the pulse's first sample, on liblsl's clock. Commands
//! with `at_ms` are scheduled, so they are not counted.

use std::collections::VecDeque;

use serde::Deserialize;
use serde_json::{Value, json};

use super::publish::Markers;
use super::{Inlet, LslError, local_clock, resolve};
use crate::culture::ElectrodeArray;
use crate::scene::PadSet;

/// Most commands waiting for their step.
pub const MAX_QUEUED: usize = 10_000;
/// Longest `waveform_mv`.
pub const MAX_WAVEFORM: usize = 10_000;
/// Largest |amplitude| (mV).
pub const MAX_AMPLITUDE_MV: f64 = 1000.0;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Command {
    electrodes: PadSet,
    amplitude_mv: Option<f64>,
    width_ms: Option<u32>,
    waveform_mv: Option<Vec<f64>>,
    at_ms: Option<u64>,
    #[allow(
        dead_code,
        reason = "read from the raw JSON (echoed even when the rest is refused); here so that the key is known"
    )]
    id: Option<Value>,
}

/// A pulse waiting for, or in, its steps.
#[derive(Debug, Clone)]
pub struct Pulse {
    /// The command's `id` (null without one).
    pub id: Value,
    /// The electrodes (indices into the array).
    pub pads: Vec<usize>,
    /// mV per step from `start`.
    pub waveform: Vec<f32>,
    /// Its first step.
    pub start: u64,
    /// The command's LSL time on this machine's clock, for ASAP commands.
    pub sent: Option<f64>,
}

/// Latencies in ms, kept exactly (at most [`LatencyLog::CAP`] values; then only count and max).
#[derive(Debug, Clone, Default)]
pub struct LatencyLog {
    values: Vec<f64>,
    count: u64,
    max: f64,
}

/// A latency's distribution (ms; `null` when none was measured).
#[derive(Debug, Clone, serde::Serialize, PartialEq)]
pub struct LatencyReport {
    pub count: u64,
    pub median: Option<f64>,
    pub p99: Option<f64>,
    pub max: Option<f64>,
}

impl LatencyLog {
    pub const CAP: usize = 1_000_000;

    pub fn add(&mut self, ms: f64) {
        if !ms.is_finite() {
            return;
        }
        self.count += 1;
        self.max = if self.count == 1 {
            ms
        } else {
            self.max.max(ms)
        };
        if self.values.len() < Self::CAP {
            self.values.push(ms);
        }
    }

    pub fn report(&self) -> LatencyReport {
        if self.values.is_empty() {
            return LatencyReport {
                count: self.count,
                median: None,
                p99: None,
                max: None,
            };
        }
        let mut v = self.values.clone();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        LatencyReport {
            count: self.count,
            median: Some(q(0.5)),
            p99: Some(q(0.99)),
            max: Some(self.max),
        }
    }
}

/// The accepted pulses: waiting for their first step, or in their steps.
#[derive(Debug, Default)]
struct Schedule {
    queue: VecDeque<Pulse>,
    /// Pulses whose steps have started and not ended.
    active: Vec<Pulse>,
}

impl Schedule {
    /// Add the pulses due in steps `b0 .. b0 + n` to `amps` (`n × pads`, mV): a pad's value
    /// is the sum of the scene's stimulus and every command's.
    fn overlay(&mut self, b0: u64, n: u64, pads: usize, amps: &mut [f32]) {
        let end = b0 + n;
        // Start the queued pulses due in this batch (the queue is in arrival order; scheduled
        // ones may be later: keep those).
        let mut keep = VecDeque::with_capacity(self.queue.len());
        while let Some(p) = self.queue.pop_front() {
            if p.start < end {
                self.active.push(p);
            } else {
                keep.push_back(p);
            }
        }
        self.queue = keep;
        for p in &self.active {
            for k in p.start.max(b0)..end.min(p.start + p.waveform.len() as u64) {
                let a = p.waveform[(k - p.start) as usize];
                let row = &mut amps[(k - b0) as usize * pads..(k - b0 + 1) as usize * pads];
                for &pad in &p.pads {
                    row[pad] += a;
                }
            }
        }
    }

    /// The pulses whose first step is in `b0 .. end`.
    fn started(&self, b0: u64, end: u64) -> impl Iterator<Item = &Pulse> {
        self.active
            .iter()
            .filter(move |p| p.start >= b0 && p.start < end)
    }

    /// Drop the pulses that have ended by step `end`.
    fn retire(&mut self, end: u64) {
        self.active
            .retain(|p| p.start + p.waveform.len() as u64 > end);
    }
}

/// The stimulation inlet: commands in, pulses into the batches, replies out.
pub struct StimInlet {
    inlet: Inlet,
    correction: f64,
    rules: Rules,
    replies: Option<Markers>,
    schedule: Schedule,
    pub latency: LatencyLog,
    pub accepted: u64,
    pub refused: u64,
    /// The sender's stream was lost for good (logged once; no more commands).
    lost: bool,
}

/// What the inlet did, for the summary (`lsl_stimulation`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct StimSummary {
    pub stream: String,
    pub accepted: u64,
    pub refused: u64,
    /// Command → pulse in the dish (ms).
    pub latency_ms: LatencyReport,
}

impl StimInlet {
    /// Find the stream `name` (waiting up to `timeout_s`) and connect to it.
    pub fn open(
        name: &str,
        timeout_s: f64,
        array: &ElectrodeArray,
        default_amplitude_mv: f64,
        default_width_ms: u32,
        replies: Option<Markers>,
    ) -> Result<StimInlet, LslError> {
        let info = resolve(name, timeout_s)?;
        if info.channels() != 1 || info.format() != super::Format::String {
            return Err(LslError::Unfit {
                stream: name.to_string(),
                what: format!(
                    "stimulation commands come as one string channel (JSON); this stream has {} \
                     channels of {:?}",
                    info.channels(),
                    info.format()
                ),
            });
        }
        let inlet = Inlet::open(&info, 30, timeout_s, true)?;
        let correction = inlet.time_correction(timeout_s).unwrap_or(0.0);
        Ok(StimInlet {
            inlet,
            correction,
            rules: Rules {
                array: array.clone(),
                default_amplitude_mv,
                default_width_ms: default_width_ms.max(1),
            },
            replies,
            schedule: Schedule::default(),
            latency: LatencyLog::default(),
            accepted: 0,
            refused: 0,
            lost: false,
        })
    }

    pub fn name(&self) -> &str {
        self.inlet.name()
    }

    /// Read every command waiting (never blocks); refusals are answered and logged through
    /// `log` now. `next_step` is the first step not yet computed.
    pub fn poll(&mut self, next_step: u64, log: &mut dyn FnMut(&str)) -> Result<(), LslError> {
        if self.lost {
            return Ok(());
        }
        loop {
            let (text, stamp) = match self.inlet.pull_str(0.0) {
                Ok(Some(x)) => x,
                Ok(None) => break,
                // A sender that goes away ends its commands, not the run.
                Err(e) => {
                    self.lost = true;
                    log(&format!("lsl-stim: {e}; no more commands"));
                    break;
                }
            };
            match self.parse(&text, next_step, stamp + self.correction) {
                Ok(p) => {
                    self.accepted += 1;
                    self.schedule.queue.push_back(p);
                }
                Err((id, reason)) => {
                    self.refused += 1;
                    log(&format!(
                        "lsl-stim {}: command refused: {reason}",
                        self.inlet.name()
                    ));
                    if let Some(r) = &self.replies {
                        r.push_now(&json!({"event": "refused", "id": id, "reason": reason}))?;
                    }
                }
            }
        }
        Ok(())
    }

    fn parse(&self, text: &str, next_step: u64, sent: f64) -> Result<Pulse, (Value, String)> {
        if self.schedule.queue.len() >= MAX_QUEUED {
            let id = serde_json::from_str::<Value>(text)
                .ok()
                .and_then(|v| v.get("id").cloned())
                .unwrap_or(Value::Null);
            return Err((
                id,
                format!("{MAX_QUEUED} commands are already waiting for their steps"),
            ));
        }
        self.rules.parse(text, next_step, sent)
    }
}

/// How a command's text becomes a pulse: the array and the scene's defaults.
#[derive(Debug, Clone)]
pub struct Rules {
    pub array: ElectrodeArray,
    pub default_amplitude_mv: f64,
    pub default_width_ms: u32,
}

impl Rules {
    /// A command's text as the pulse it asks for (`next_step`: the first step not computed;
    /// `sent`: its LSL time), or why it is refused, with its `id` where it has one.
    pub fn parse(&self, text: &str, next_step: u64, sent: f64) -> Result<Pulse, (Value, String)> {
        let v: Value = serde_json::from_str(text)
            .map_err(|e| (Value::Null, format!("not JSON ({e}): {}", clip(text))))?;
        if !v.is_object() {
            return Err((
                Value::Null,
                format!("a command is a JSON object, not {}", clip(text)),
            ));
        }
        let id = v.get("id").cloned().unwrap_or(Value::Null);
        // The key at fault is named (serde alone says only what was wrong).
        let c: Command = serde_path_to_error::deserialize(v).map_err(|e| {
            let key = e.path().to_string();
            let why = e.into_inner().to_string();
            let msg = match key.as_str() {
                "." | "" => why,
                k => format!("{k}: {why}"),
            };
            (id.clone(), msg)
        })?;
        let fail = |s: String| (id.clone(), s);
        let pads = self
            .array
            .pads(&c.electrodes, "electrodes")
            .map_err(|e| fail(e.to_string()))?;
        if pads.is_empty() {
            return Err(fail("electrodes: no electrode to stimulate".into()));
        }
        let waveform: Vec<f32> = match (&c.waveform_mv, c.amplitude_mv, c.width_ms) {
            (Some(_), Some(_), _) | (Some(_), _, Some(_)) => {
                return Err(fail(
                    "give waveform_mv, or amplitude_mv and width_ms, not both".into(),
                ));
            }
            (Some(w), None, None) => {
                if w.is_empty() || w.len() > MAX_WAVEFORM {
                    return Err(fail(format!(
                        "waveform_mv: {} steps; give 1 to {MAX_WAVEFORM}",
                        w.len()
                    )));
                }
                if let Some(x) = w.iter().find(|x| !in_range(**x)) {
                    return Err(fail(format!(
                        "waveform_mv: {x} mV is not a number within ±{MAX_AMPLITUDE_MV}"
                    )));
                }
                w.iter().map(|&x| x as f32).collect()
            }
            (None, a, w) => {
                let a = a.unwrap_or(self.default_amplitude_mv);
                if !in_range(a) {
                    return Err(fail(format!(
                        "amplitude_mv: {a} is not a number within ±{MAX_AMPLITUDE_MV}"
                    )));
                }
                let w = w.unwrap_or(self.default_width_ms);
                if !(1..=1000).contains(&w) {
                    return Err(fail(format!("width_ms: {w}; give 1 to 1000 (whole ms)")));
                }
                vec![a as f32; w as usize]
            }
        };
        let (start, sent) = match c.at_ms {
            Some(at) if at < next_step => {
                return Err(fail(format!(
                    "at_ms {at} is past: the dish has computed up to {next_step} ms"
                )));
            }
            Some(at) => (at, None),
            None => (next_step, Some(sent)),
        };
        Ok(Pulse {
            id,
            pads,
            waveform,
            start,
            sent,
        })
    }
}

impl StimInlet {
    /// Add the pulses due in steps `b0 .. b0 + n` to `amps` (`n × pads`, mV): a pad's value
    /// is the sum of the scene's stimulus and every command's.
    pub fn overlay(&mut self, b0: u64, n: u64, pads: usize, amps: &mut [f32]) {
        self.schedule.overlay(b0, n, pads, amps);
    }

    /// The batch `b0 .. b0 + n` has been computed: the pulses that started in it are in the
    /// dish (their latency is now), and those that ended are dropped.
    pub fn delivered(&mut self, b0: u64, n: u64) -> Result<(), LslError> {
        let end = b0 + n;
        let now = local_clock()?;
        for p in self.schedule.started(b0, end) {
            let latency = p.sent.map(|s| (now - s) * 1000.0);
            if let Some(l) = latency {
                self.latency.add(l);
            }
            if let Some(r) = &self.replies {
                let names: Vec<&str> = p
                    .pads
                    .iter()
                    .map(|&i| self.rules.array.electrodes[i].name.as_str())
                    .collect();
                r.push(
                    p.start as f64 / 1000.0,
                    &json!({"event": "stimulated", "id": p.id, "t_s": p.start as f64 / 1000.0,
                        "electrodes": names, "latency_ms": latency}),
                )?;
            }
        }
        self.schedule.retire(end);
        Ok(())
    }

    pub fn summary(&self) -> StimSummary {
        StimSummary {
            stream: self.inlet.name().to_string(),
            accepted: self.accepted,
            refused: self.refused,
            latency_ms: self.latency.report(),
        }
    }
}

/// A finite amplitude within ±[`MAX_AMPLITUDE_MV`].
fn in_range(a: f64) -> bool {
    a.is_finite() && a.abs() <= MAX_AMPLITUDE_MV
}

/// At most 80 characters of a text, for a log line.
fn clip(s: &str) -> String {
    let c: String = s.chars().take(80).collect();
    if c.len() < s.len() {
        format!("{c}…")
    } else {
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::culture::Electrode;
    use glam::Vec2;

    fn rules() -> Rules {
        let electrodes = ["12", "13", "44"]
            .iter()
            .enumerate()
            .map(|(i, n)| Electrode {
                name: n.to_string(),
                pos_um: Vec2::new(200.0 * i as f32, 0.0),
                diameter_um: 30.0,
            })
            .collect();
        Rules {
            array: ElectrodeArray {
                electrodes,
                radius_um: 50.0,
                reference: None,
            },
            default_amplitude_mv: 30.0,
            default_width_ms: 1,
        }
    }

    fn refused(text: &str) -> (Value, String) {
        rules().parse(text, 100, 1.0).expect_err(text)
    }

    #[test]
    fn a_command_becomes_a_pulse_with_the_scenes_defaults() {
        let p = rules()
            .parse(r#"{"electrodes": ["44", "12"], "id": 7}"#, 100, 2.5)
            .unwrap();
        assert_eq!((p.pads, p.waveform, p.start), (vec![2, 0], vec![30.0], 100));
        assert_eq!((p.id, p.sent), (json!(7), Some(2.5)));
        let p = rules()
            .parse(
                r#"{"electrodes": "all", "amplitude_mv": -5, "width_ms": 3, "at_ms": 250}"#,
                100,
                0.0,
            )
            .unwrap();
        assert_eq!(
            (p.pads.len(), p.waveform, p.start, p.sent),
            (3, vec![-5.0; 3], 250, None)
        );
        let p = rules()
            .parse(
                r#"{"electrodes": ["13"], "waveform_mv": [10, -10, 0.5]}"#,
                100,
                0.0,
            )
            .unwrap();
        assert_eq!(p.waveform, vec![10.0, -10.0, 0.5]);
    }

    #[test]
    fn bad_commands_are_refused_with_the_reason_and_their_id() {
        let cases = [
            ("{", "not JSON"),
            ("[1, 2]", "a JSON object"),
            (r#"{"id": 1}"#, "missing field `electrodes`"),
            (
                r#"{"electrodes": ["99"], "id": 1}"#,
                "no electrode named `99`",
            ),
            (
                r#"{"electrodes": [], "id": 1}"#,
                "no electrode to stimulate",
            ),
            (
                r#"{"electrodes": ["12"], "volts": 1, "id": 1}"#,
                "unknown field `volts`",
            ),
            (
                r#"{"electrodes": ["12"], "amplitude_mv": 1e9, "id": 1}"#,
                "amplitude_mv",
            ),
            (
                r#"{"electrodes": ["12"], "width_ms": 0, "id": 1}"#,
                "width_ms",
            ),
            (
                r#"{"electrodes": ["12"], "width_ms": 5000, "id": 1}"#,
                "width_ms",
            ),
            (
                r#"{"electrodes": ["12"], "waveform_mv": [], "id": 1}"#,
                "waveform_mv",
            ),
            (
                r#"{"electrodes": ["12"], "waveform_mv": [1], "width_ms": 2, "id": 1}"#,
                "not both",
            ),
            (r#"{"electrodes": ["12"], "at_ms": 99, "id": 1}"#, "past"),
            (r#"{"electrodes": ["12"], "at_ms": -1, "id": 1}"#, "at_ms"),
        ];
        for (text, why) in cases {
            let (id, reason) = refused(text);
            assert!(reason.contains(why), "{text}: {reason}");
            if text.contains("\"id\"") {
                assert_eq!(id, json!(1), "{text}");
            }
        }
        let long = format!(
            r#"{{"electrodes": ["12"], "waveform_mv": [{}]}}"#,
            vec!["1"; MAX_WAVEFORM + 1].join(",")
        );
        assert!(refused(&long).1.contains("waveform_mv"));
    }

    #[test]
    fn pulses_land_in_their_steps_and_add_up() {
        let r = rules();
        let mut s = Schedule::default();
        s.queue.push_back(
            r.parse(r#"{"electrodes": ["12"], "width_ms": 3}"#, 8, 0.0)
                .unwrap(),
        );
        s.queue.push_back(
            r.parse(
                r#"{"electrodes": ["12", "44"], "amplitude_mv": 5, "at_ms": 9}"#,
                8,
                0.0,
            )
            .unwrap(),
        );
        s.queue.push_back(
            r.parse(r#"{"electrodes": ["13"], "at_ms": 20}"#, 8, 0.0)
                .unwrap(),
        );
        // Batch 8..10 (2 steps × 3 pads).
        let mut amps = vec![1.0f32; 6];
        s.overlay(8, 2, 3, &mut amps);
        assert_eq!(amps, vec![31.0, 1.0, 1.0, 36.0, 1.0, 6.0]);
        assert_eq!(s.started(8, 10).count(), 2);
        s.retire(10);
        // The 3 ms pulse goes on into the next batch; the 1 ms one has ended.
        let mut amps = vec![0.0f32; 6];
        s.overlay(10, 2, 3, &mut amps);
        assert_eq!(amps, vec![30.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(s.started(10, 12).count(), 0);
        s.retire(12);
        assert!(s.active.is_empty());
        assert_eq!(s.queue.len(), 1, "the pulse at 20 ms still waits");
    }

    #[test]
    fn latency_quantiles() {
        let mut l = LatencyLog::default();
        assert_eq!(l.report().p99, None);
        for k in 1..=100 {
            l.add(k as f64);
        }
        l.add(f64::NAN);
        let r = l.report();
        assert_eq!(
            (r.count, r.median, r.p99, r.max),
            (100, Some(51.0), Some(99.0), Some(100.0))
        );
    }
}
