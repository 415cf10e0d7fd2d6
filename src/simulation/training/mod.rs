//! The `[training]` protocols ([`crate::scene::Training`]) as a simulation runs them: a
//! [`Trainer`] says when the next stimulus is due and on which pads, is shown every step's
//! detected spikes (the backend's spike detector, what a rig sees on its electrodes), and
//! judges each stimulus once its response window has closed, before the next stimulus is due
//! (the scene check keeps the window shorter than the interval). The simulation ends an engine
//! batch at every due stimulus, so the protocol's decisions do not depend on `run.batch_steps`.
//!
//! Times are steps (1 ms); a detection at step `t` answers a stimulus that began at step `t0`
//! when `window_start_ms ≤ t − t0 ≤ window_end_ms`. What is measured: [`TrainingReport`].

mod cycles;
mod tetanus;

use serde::Serialize;

use crate::culture::ElectrodeArray;
use crate::scene::{PadSet, Training, TrainingProtocol};

pub use cycles::{Baseline, CycleReport, Learning};
pub use tetanus::{PathwayReport, TetanusReport};

/// Why a training protocol could not start.
#[derive(Debug, thiserror::Error)]
#[error("training.{key}: {message}")]
pub struct TrainingError {
    pub key: &'static str,
    pub message: String,
}

/// What a training protocol measured so far (`training` in the run summary).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TrainingReport {
    pub protocol: String,
    /// The stimulated electrodes (test sites under `tetanus`).
    pub probe: Vec<String>,
    /// The response electrodes (contingent, yoked; chosen after the baseline under `"auto"`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub response: Vec<String>,
    /// The response window, ms after the stimulus.
    pub window_ms: [f64; 2],
    /// Whether every stage of the protocol has run.
    pub complete: bool,
    /// Stimuli delivered (training and test pulses, not tetanus pulses).
    pub stimuli: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baseline: Option<Baseline>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub cycles: Vec<CycleReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub learning: Option<Learning>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tetanus: Option<TetanusReport>,
}

/// One stimulus whose window is still open: its first step, what it stimulated, and the
/// detections per electrode in the window and from its start to the next stimulus.
#[derive(Debug, Clone)]
struct Trial {
    t0: u64,
    /// The test site (tetanus) or 0.
    site: usize,
    window: Vec<u32>,
    wide: Vec<u32>,
}

/// A protocol in progress.
pub struct Trainer {
    cfg: Training,
    names: Vec<String>,
    probe: Vec<usize>,
    amplitude_mv: f32,
    width: u64,
    isi: u64,
    window: (u64, u64),
    open: Vec<Trial>,
    stimuli: u64,
    kind: Kind,
}

enum Kind {
    Cycles(cycles::Cycles),
    Tetanus(tetanus::Tetanus),
}

/// A stimulus the protocol wants now.
pub struct Pulse {
    pub pads: Vec<usize>,
    pub amplitude_mv: f32,
    pub width: u64,
}

/// Electrode indices of a list of names (validated with the scene on the built-in array; a
/// file's array is checked here).
fn indices(
    array: &ElectrodeArray,
    set: &PadSet,
    key: &'static str,
) -> Result<Vec<usize>, TrainingError> {
    let bad = |message: String| TrainingError { key, message };
    let idx = array.pads(set, key).map_err(|e| bad(e.to_string()))?;
    if idx.is_empty() {
        return Err(bad("names no electrode".into()));
    }
    if let Some(r) = array.reference.filter(|r| idx.contains(r)) {
        return Err(bad(format!(
            "electrode {} is the reference electrode",
            array.electrodes[r].name
        )));
    }
    Ok(idx)
}

impl Trainer {
    /// The protocol `cfg` on `array`, pulses `width` ms wide at `default_amplitude_mv` unless
    /// the table gives its own.
    pub fn new(
        cfg: &Training,
        array: &ElectrodeArray,
        default_amplitude_mv: f64,
        width: u64,
    ) -> Result<Trainer, TrainingError> {
        let probe = indices(array, &cfg.probe, "probe")?;
        let names: Vec<String> = array.electrodes.iter().map(|e| e.name.clone()).collect();
        let start = (cfg.start_s * 1000.0).round() as u64;
        let kind = match cfg.protocol {
            TrainingProtocol::Contingent | TrainingProtocol::Yoked => {
                let response = if cfg.auto_response() {
                    Vec::new()
                } else {
                    let r = indices(array, &cfg.response, "response")?;
                    if let Some(&p) = r.iter().find(|p| probe.contains(p)) {
                        return Err(TrainingError {
                            key: "response",
                            message: format!("electrode {} is also a probe electrode", names[p]),
                        });
                    }
                    r
                };
                Kind::Cycles(cycles::Cycles::new(
                    cfg,
                    start,
                    response,
                    array.reference,
                    probe.clone(),
                ))
            }
            TrainingProtocol::Tetanus => {
                let tet = indices(array, &cfg.tetanus, "tetanus")?;
                Kind::Tetanus(tetanus::Tetanus::new(cfg, start, &probe, tet))
            }
        };
        Ok(Trainer {
            names,
            probe,
            amplitude_mv: cfg.amplitude_mv.unwrap_or(default_amplitude_mv) as f32,
            width: width.max(1),
            isi: cfg.interval_ms(),
            window: (
                cfg.window_start_ms.round() as u64,
                cfg.window_end_ms.round() as u64,
            ),
            open: Vec::new(),
            stimuli: 0,
            kind,
            cfg: cfg.clone(),
        })
    }

    /// The step of the next stimulus, if any is left.
    pub fn next_pulse(&self) -> Option<u64> {
        match &self.kind {
            Kind::Cycles(c) => c.next,
            Kind::Tetanus(t) => t.next(),
        }
    }

    /// Whether the protocol has run to its end (every window judged).
    pub fn done(&self) -> bool {
        self.next_pulse().is_none() && self.open.is_empty()
    }

    /// The stimulus due at step `t` (the caller asks at [`Trainer::next_pulse`]; one due
    /// earlier, as after a state restored from later, goes out now).
    pub fn pulse(&mut self, t: u64) -> Option<Pulse> {
        if self.next_pulse().is_none_or(|n| n > t) {
            return None;
        }
        let n = self.electrodes();
        let (pads, site, trial) = match &mut self.kind {
            Kind::Cycles(c) => {
                c.delivered(t, self.isi);
                (self.probe.clone(), 0, true)
            }
            Kind::Tetanus(tt) => match tt.fire(t) {
                tetanus::Fired::Test(site) => (vec![self.probe[site]], site, true),
                tetanus::Fired::Tetanus(p) => (p, 0, false),
            },
        };
        if trial {
            self.stimuli += 1;
            self.open.push(Trial {
                t0: t,
                site,
                window: vec![0; n],
                wide: vec![0; n],
            });
        }
        Some(Pulse {
            pads,
            amplitude_mv: self.amplitude_mv,
            width: self.width,
        })
    }

    fn electrodes(&self) -> usize {
        self.names.len()
    }

    /// The electrodes whose detector fired at step `t`.
    pub fn detected(&mut self, t: u64, electrodes: &[usize]) {
        let (ws, we, isi) = (self.window.0, self.window.1, self.isi);
        for trial in &mut self.open {
            let Some(lag) = t.checked_sub(trial.t0) else {
                continue;
            };
            for &e in electrodes {
                if lag < isi && e < trial.wide.len() {
                    trial.wide[e] += 1;
                    if (ws..=we).contains(&lag) {
                        trial.window[e] += 1;
                    }
                }
            }
        }
    }

    /// Judge every stimulus whose interval (window and wide count) closed before step `now`:
    /// at the latest at the next stimulus, which comes an interval or more later.
    pub fn settle(&mut self, now: u64) {
        let isi = self.isi;
        let mut i = 0;
        while i < self.open.len() {
            if self.open[i].t0 + isi <= now {
                let trial = self.open.remove(i);
                match &mut self.kind {
                    Kind::Cycles(c) => c.judge(&self.cfg, trial, isi),
                    Kind::Tetanus(t) => t.judge(trial),
                }
            } else {
                i += 1;
            }
        }
    }

    /// What has been measured so far.
    pub fn report(&self) -> TrainingReport {
        let name = |i: &usize| self.names[*i].clone();
        let mut r = TrainingReport {
            protocol: match self.cfg.protocol {
                TrainingProtocol::Contingent => "contingent",
                TrainingProtocol::Yoked => "yoked",
                TrainingProtocol::Tetanus => "tetanus",
            }
            .into(),
            probe: self.probe.iter().map(name).collect(),
            window_ms: [self.window.0 as f64, self.window.1 as f64],
            complete: self.done(),
            stimuli: self.stimuli,
            ..Default::default()
        };
        match &self.kind {
            Kind::Cycles(c) => c.report(&self.names, &mut r),
            Kind::Tetanus(t) => r.tetanus = Some(t.report(&self.names, &self.probe)),
        }
        r
    }
}
