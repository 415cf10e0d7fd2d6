//! The tetanus protocol (Jimbo, Tateno and Robinson 1999): test pulses through each test site
//! (pathway) in turn, `baseline_stimuli` per site at `rate_hz`; the tetanus (`tetanus_bursts`
//! bursts at `tetanus_burst_rate_hz` of `tetanus_pulses` pulses at `tetanus_pulse_rate_hz`)
//! at the `tetanus` electrodes; `rest_s`; and the test pulses again. The whole schedule is
//! fixed beforehand: nothing in it waits on a response.
//!
//! A pathway's response is its test pulses' detections in the window, summed over the
//! recorded electrodes: every electrode except the test sites and the tetanized ones (whose
//! signals carry the artefacts). Its prior correlation is the Pearson correlation, across those
//! electrodes, of its mean response before the tetanus with the tetanized pathway's (the first
//! tetanus electrode, when it is a test site): how much of its evoked activity fell, within the
//! window, where the tetanized pathway's did.

use serde::Serialize;

use super::Trial;
use crate::scene::Training;

/// One test pathway before and after.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PathwayReport {
    pub site: String,
    /// Mean detections per test pulse on the recorded electrodes, before and after.
    pub pre: f64,
    pub post: f64,
    /// (post − pre) / pre; absent when nothing answered before.
    pub change: Option<f64>,
    /// Correlation of its response before with the tetanized pathway's; absent for the
    /// tetanized pathway itself or when either is flat.
    pub prior_correlation: Option<f64>,
}

/// What the tetanus changed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TetanusReport {
    pub tetanized: Vec<String>,
    pub recorded_electrodes: usize,
    pub pathways: Vec<PathwayReport>,
    /// Pathways (not the tetanized one) whose response rose, or fell, by more than
    /// 20 % of its size before (`CHANGE_THRESHOLD`).
    pub potentiated: usize,
    pub depressed: usize,
    /// Pearson correlation, across the other pathways, of the prior correlation with the change.
    pub correlation_r: Option<f64>,
}

/// The relative change that counts a pathway as potentiated or depressed.
pub const CHANGE_THRESHOLD: f64 = 0.2;

#[derive(Debug, Clone, Copy)]
enum Event {
    Test(usize),
    Tetanus,
}

/// What went out at a step.
pub(super) enum Fired {
    Test(usize),
    Tetanus(Vec<usize>),
}

pub(super) struct Tetanus {
    events: Vec<(u64, Event)>,
    pos: usize,
    post_start: u64,
    tetanus: Vec<usize>,
    /// The tetanized pathway among the test sites.
    tetanized_site: Option<usize>,
    recorded: Vec<bool>,
    /// Per site, per electrode, the summed window detections; and the tests judged.
    pre: Vec<Vec<u64>>,
    post: Vec<Vec<u64>>,
    pre_n: Vec<u32>,
    post_n: Vec<u32>,
}

impl Tetanus {
    pub(super) fn new(cfg: &Training, start: u64, probe: &[usize], tetanus: Vec<usize>) -> Tetanus {
        let isi = cfg.interval_ms();
        let sites = probe.len();
        let mut events = Vec::new();
        let mut t = start;
        let tests = |t: &mut u64, events: &mut Vec<(u64, Event)>| {
            for _ in 0..cfg.baseline_stimuli {
                for s in 0..sites {
                    events.push((*t, Event::Test(s)));
                    *t += isi;
                }
            }
        };
        tests(&mut t, &mut events);
        let period = (1000.0 / cfg.tetanus_burst_rate_hz).round() as u64;
        let within = (1000.0 / cfg.tetanus_pulse_rate_hz).round().max(1.0) as u64;
        for b in 0..cfg.tetanus_bursts as u64 {
            for p in 0..cfg.tetanus_pulses as u64 {
                events.push((t + b * period + p * within, Event::Tetanus));
            }
        }
        t += cfg.tetanus_bursts as u64 * period + (cfg.rest_s * 1000.0).round() as u64;
        let post_start = t;
        tests(&mut t, &mut events);
        let pads = probe.iter().chain(&tetanus).copied().max().unwrap_or(0) + 1;
        let tetanized_site = tetanus
            .first()
            .and_then(|e| probe.iter().position(|p| p == e));
        Tetanus {
            events,
            pos: 0,
            post_start,
            tetanized_site,
            recorded: (0..pads)
                .map(|e| !probe.contains(&e) && !tetanus.contains(&e))
                .collect(),
            tetanus,
            pre: vec![Vec::new(); sites],
            post: vec![Vec::new(); sites],
            pre_n: vec![0; sites],
            post_n: vec![0; sites],
        }
    }

    pub(super) fn next(&self) -> Option<u64> {
        self.events.get(self.pos).map(|e| e.0)
    }

    pub(super) fn fire(&mut self, t: u64) -> Fired {
        let ev = self.events[self.pos];
        debug_assert_eq!(ev.0, t);
        self.pos += 1;
        match ev.1 {
            Event::Test(s) => Fired::Test(s),
            Event::Tetanus => Fired::Tetanus(self.tetanus.clone()),
        }
    }

    fn is_recorded(&self, e: usize) -> bool {
        self.recorded.get(e).copied().unwrap_or(true)
    }

    pub(super) fn judge(&mut self, trial: Trial) {
        let (sums, n) = if trial.t0 >= self.post_start {
            (&mut self.post, &mut self.post_n)
        } else {
            (&mut self.pre, &mut self.pre_n)
        };
        let s = trial.site;
        sums[s].resize(trial.window.len(), 0);
        for (e, &c) in trial.window.iter().enumerate() {
            sums[s][e] += c as u64;
        }
        n[s] += 1;
    }

    /// The mean response vector of site `s` over the recorded electrodes.
    fn vector(&self, sums: &[Vec<u64>], n: &[u32], s: usize, pads: usize) -> Vec<f64> {
        (0..pads)
            .filter(|&e| self.is_recorded(e))
            .map(|e| sums[s].get(e).copied().unwrap_or(0) as f64 / n[s].max(1) as f64)
            .collect()
    }

    pub(super) fn report(&self, names: &[String], probe: &[usize]) -> TetanusReport {
        let pads = names.len();
        let tet_vec = self
            .tetanized_site
            .map(|t| self.vector(&self.pre, &self.pre_n, t, pads));
        let mut pathways = Vec::new();
        for (s, &site) in probe.iter().enumerate() {
            let pre_v = self.vector(&self.pre, &self.pre_n, s, pads);
            let post_v = self.vector(&self.post, &self.post_n, s, pads);
            let pre: f64 = pre_v.iter().sum();
            let post: f64 = post_v.iter().sum();
            let prior = match (&tet_vec, Some(s) == self.tetanized_site) {
                (Some(t), false) => pearson(&pre_v, t),
                _ => None,
            };
            pathways.push(PathwayReport {
                site: names[site].clone(),
                pre,
                post,
                change: (pre > 0.0 && self.post_n[s] > 0).then(|| (post - pre) / pre),
                prior_correlation: prior,
            });
        }
        let others: Vec<&PathwayReport> = pathways
            .iter()
            .enumerate()
            .filter(|(s, _)| Some(*s) != self.tetanized_site)
            .map(|(_, p)| p)
            .collect();
        let count = |up: bool| {
            others
                .iter()
                .filter(|p| {
                    p.change.is_some_and(|c| {
                        if up {
                            c > CHANGE_THRESHOLD
                        } else {
                            c < -CHANGE_THRESHOLD
                        }
                    })
                })
                .count()
        };
        let (xs, ys): (Vec<f64>, Vec<f64>) = others
            .iter()
            .filter_map(|p| Some((p.prior_correlation?, p.change?)))
            .unzip();
        TetanusReport {
            tetanized: self.tetanus.iter().map(|&e| names[e].clone()).collect(),
            recorded_electrodes: (0..pads).filter(|&e| self.is_recorded(e)).count(),
            potentiated: count(true),
            depressed: count(false),
            correlation_r: pearson(&xs, &ys),
            pathways,
        }
    }
}

/// Pearson's correlation of two equal-length series; `None` with fewer than three points or
/// a flat series.
pub fn pearson(x: &[f64], y: &[f64]) -> Option<f64> {
    let n = x.len().min(y.len());
    if n < 3 {
        return None;
    }
    let mx = x[..n].iter().sum::<f64>() / n as f64;
    let my = y[..n].iter().sum::<f64>() / n as f64;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (dx, dy) = (x[i] - mx, y[i] - my);
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    (sxx > 0.0 && syy > 0.0).then(|| sxy / (sxx * syy).sqrt())
}
