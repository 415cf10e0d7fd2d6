//! The `[training]` table: a stimulation protocol that runs on top of the scene's schedule and
//! reacts to what the culture answers. Two published protocols:
//!
//! - **Contingent stimulation** (Shahaf and Marom 2001): a probe electrode is stimulated at a
//!   slow rate (0.3–1 Hz) until a response electrode answers within a window after the
//!   stimulus (50 ± 10 ms) often enough (k responses in the last n stimuli); then stimulation
//!   stops for a rest (5 min) and the cycle starts again. The learning curve is the number of
//!   stimuli each cycle needed. Its control, `yoked`, stops at times that do not depend on the
//!   response (the cycle lengths of another run, or a fixed number).
//! - **Tetanus** (Jimbo, Tateno and Robinson 1999): test pulses through a set of sites
//!   (pathways) before and after a high-frequency train at one of them.
//!
//! Times in s or ms as the key says; amplitudes in mV added at the pad centre, as
//! `[stimulus]`'s. What is measured is in the simulation's `training` module.

use serde::{Deserialize, Serialize};

use super::PadSet;

/// Which protocol `[training]` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TrainingProtocol {
    /// Stimulate until the criterion holds, then rest (Shahaf and Marom 2001).
    #[default]
    Contingent,
    /// The control: the same cycles, each `yoked_stimuli` stimuli long whatever the response.
    Yoked,
    /// Test pulses through `probe`, a tetanus at `tetanus`, test pulses again (Jimbo et al. 1999).
    Tetanus,
}

/// The `[training]` table (absent: no training).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Training {
    pub protocol: TrainingProtocol,
    /// The stimulated electrodes: all at once in `contingent`/`yoked`; in `tetanus`, the test
    /// sites, one per test pulse in turn.
    pub probe: PadSet,
    /// Pulse amplitude, mV; absent = `stimulus.amplitude_mv`. The width is
    /// `stimulus.pulse_width_ms`.
    pub amplitude_mv: Option<f64>,
    /// Test (or training) stimuli per second, Hz (Shahaf and Marom: 0.3–1 Hz).
    pub rate_hz: f64,
    /// When the protocol starts, s: after the spike detector's baseline window.
    pub start_s: f64,
    /// Where a response is looked for: a list of electrodes, or `"auto"` (contingent and
    /// yoked): after the baseline stimuli, the electrode (not a probe) with the highest
    /// baseline response ratio at most `auto_max_ratio`.
    pub response: PadSet,
    /// The response window after each stimulus's first step, ms (Shahaf and Marom: 40–60).
    pub window_start_ms: f64,
    pub window_end_ms: f64,
    /// Detected spikes on the response electrodes, within the window, that make a response.
    pub min_spikes: u32,
    /// The criterion: `criterion_responses` responses among the last `criterion_stimuli`
    /// stimuli of the cycle (Shahaf and Marom: 2 of 10).
    pub criterion_responses: u32,
    pub criterion_stimuli: u32,
    /// A cycle that has not met the criterion after this many stimuli ends anyway (Shahaf and
    /// Marom gave up after about 10 min).
    pub max_stimuli: u32,
    /// The rest after each cycle, s (Shahaf and Marom: 5 min); in `tetanus`, the rest between
    /// the tetanus and the test pulses after it.
    pub rest_s: f64,
    /// Training cycles.
    pub cycles: u32,
    /// Stimuli before the first cycle, whose responses are the baseline (and choose
    /// `response = "auto"`); in `tetanus`, the test pulses per site before and after.
    pub baseline_stimuli: u32,
    /// Highest baseline response ratio `response = "auto"` accepts (Shahaf and Marom chose
    /// sites answering at most 1 stimulus in 10).
    pub auto_max_ratio: f64,
    /// `yoked`: the stimuli of each cycle (another run's stimuli-to-criterion), one per cycle,
    /// or one number for every cycle.
    pub yoked_stimuli: Vec<u32>,
    /// `tetanus`: the tetanized electrodes.
    pub tetanus: PadSet,
    /// `tetanus`: bursts, their rate (Hz), pulses per burst and the pulse rate within a
    /// burst (Hz) (Jimbo et al.: 10 bursts at 0.2 Hz of 11 pulses at 20 Hz).
    pub tetanus_bursts: u32,
    pub tetanus_burst_rate_hz: f64,
    pub tetanus_pulses: u32,
    pub tetanus_pulse_rate_hz: f64,
}

impl Default for Training {
    /// Shahaf and Marom's protocol at 1 Hz, 2 responses of 10 in 40–60 ms, 5 min rests.
    fn default() -> Self {
        Self {
            protocol: TrainingProtocol::Contingent,
            probe: PadSet::List(Vec::new()),
            amplitude_mv: None,
            rate_hz: 1.0,
            start_s: 10.0,
            response: PadSet::Named("auto".into()),
            window_start_ms: 40.0,
            window_end_ms: 60.0,
            min_spikes: 1,
            criterion_responses: 2,
            criterion_stimuli: 10,
            max_stimuli: 600,
            rest_s: 300.0,
            cycles: 30,
            baseline_stimuli: 20,
            auto_max_ratio: 0.1,
            yoked_stimuli: Vec::new(),
            tetanus: PadSet::List(Vec::new()),
            tetanus_bursts: 10,
            tetanus_burst_rate_hz: 0.2,
            tetanus_pulses: 11,
            tetanus_pulse_rate_hz: 20.0,
        }
    }
}

impl Training {
    /// Whether `response` asks for the automatic choice.
    pub fn auto_response(&self) -> bool {
        matches!(&self.response, PadSet::Named(n) if n == "auto")
    }

    /// The steps between stimuli, ms (at least 1).
    pub fn interval_ms(&self) -> u64 {
        (1000.0 / self.rate_hz).round().max(1.0) as u64
    }

    /// The most biological time the protocol can take, s (every cycle at `max_stimuli`).
    pub fn longest_s(&self) -> f64 {
        let isi = self.interval_ms() as f64 / 1000.0;
        match self.protocol {
            TrainingProtocol::Tetanus => {
                let sites = match &self.probe {
                    PadSet::List(l) => l.len().max(1) as f64,
                    PadSet::Named(_) => 60.0,
                };
                self.start_s
                    + 2.0 * sites * self.baseline_stimuli as f64 * isi
                    + self.tetanus_bursts as f64 / self.tetanus_burst_rate_hz
                    + self.rest_s
                    + 1.0
            }
            _ => {
                let per_cycle = match self.protocol {
                    TrainingProtocol::Yoked => {
                        self.yoked_stimuli.iter().copied().max().unwrap_or(0) as f64
                    }
                    _ => self.max_stimuli as f64,
                };
                self.start_s
                    + self.baseline_stimuli as f64 * isi
                    + self.cycles as f64 * (per_cycle * isi + self.rest_s)
                    + 1.0
            }
        }
    }
}
