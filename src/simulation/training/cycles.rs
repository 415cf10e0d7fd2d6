//! Contingent stimulation (Shahaf and Marom 2001) and its yoked control: baseline stimuli,
//! then cycles of stimulation at `rate_hz` that end when the criterion holds (contingent) or
//! after a count fixed beforehand (yoked), each followed by `rest_s` without stimulation.

use std::collections::VecDeque;

use serde::Serialize;

use super::{TrainingReport, Trial};
use crate::scene::{Training, TrainingProtocol};

/// The responses to the stimuli before the first cycle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Baseline {
    pub stimuli: u32,
    /// Stimuli answered on the response electrodes.
    pub responses: u32,
    pub response_ratio: f64,
}

/// One training cycle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CycleReport {
    /// 1 for the first cycle.
    pub cycle: u32,
    /// Its first stimulus, s.
    pub start_s: f64,
    pub stimuli: u32,
    pub responses: u32,
    pub response_ratio: f64,
    /// Whether the criterion held within the cycle.
    pub reached: bool,
    /// The stimuli it took the criterion to first hold (in `yoked`, where it would have
    /// stopped a contingent cycle); absent when it never held.
    pub stimuli_to_criterion: Option<u32>,
}

/// The learning curve in numbers: least-squares slopes over the cycles, and the halves'
/// means. A cycle that never met the criterion counts its stimuli (censored at its length).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Learning {
    pub cycles: usize,
    /// Stimuli to criterion per cycle.
    pub slope_per_cycle: f64,
    pub first_half_mean: f64,
    pub second_half_mean: f64,
    /// Response ratio per cycle.
    pub ratio_slope_per_cycle: f64,
    /// Cycles whose criterion held.
    pub reached_fraction: f64,
}

/// Least-squares slope of `y` over 0, 1, 2, …; 0 with fewer than two points.
pub fn slope(y: &[f64]) -> f64 {
    let n = y.len() as f64;
    if y.len() < 2 {
        return 0.0;
    }
    let mx = (n - 1.0) / 2.0;
    let my = y.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in y.iter().enumerate() {
        let dx = i as f64 - mx;
        sxy += dx * (v - my);
        sxx += dx * dx;
    }
    sxy / sxx
}

fn mean(y: &[f64]) -> f64 {
    if y.is_empty() {
        0.0
    } else {
        y.iter().sum::<f64>() / y.len() as f64
    }
}

/// The cycle in progress.
#[derive(Debug, Clone)]
struct Current {
    start: u64,
    judged: u32,
    responses: u32,
    recent: VecDeque<bool>,
    met_at: Option<u32>,
}

impl Current {
    fn at(start: u64) -> Current {
        Current {
            start,
            judged: 0,
            responses: 0,
            recent: VecDeque::new(),
            met_at: None,
        }
    }
}

pub(super) struct Cycles {
    pub(super) next: Option<u64>,
    response: Vec<usize>,
    reference: Option<usize>,
    probe: Vec<usize>,
    /// Baseline stimuli judged, and per electrode the stimuli it answered and its detections
    /// until the next stimulus.
    baseline_judged: u32,
    answered: Vec<u32>,
    wide: Vec<u64>,
    /// Baseline stimuli answered on a response set given in the scene.
    group_answers: u32,
    baseline: Option<Baseline>,
    current: Option<Current>,
    done: Vec<CycleReport>,
}

impl Cycles {
    pub(super) fn new(
        cfg: &Training,
        start: u64,
        response: Vec<usize>,
        reference: Option<usize>,
        probe: Vec<usize>,
    ) -> Cycles {
        let current = (cfg.baseline_stimuli == 0).then(|| Current::at(start));
        Cycles {
            next: Some(start),
            response,
            reference,
            probe,
            baseline_judged: 0,
            answered: Vec::new(),
            wide: Vec::new(),
            group_answers: 0,
            baseline: None,
            current,
            done: Vec::new(),
        }
    }

    /// A stimulus went out at `t`: the next is due an interval later unless its judgement
    /// ends the cycle.
    pub(super) fn delivered(&mut self, t: u64, isi: u64) {
        self.next = Some(t + isi);
    }

    /// Responses on the response electrodes of one trial.
    fn answered(&self, cfg: &Training, trial: &Trial) -> bool {
        let n: u32 = self.response.iter().map(|&e| trial.window[e]).sum();
        n >= cfg.min_spikes
    }

    pub(super) fn judge(&mut self, cfg: &Training, trial: Trial, isi: u64) {
        if self.current.is_none() {
            self.baseline_trial(cfg, trial, isi);
            return;
        }
        let yes = self.answered(cfg, &trial);
        let Some(cur) = self.current.as_mut() else {
            return;
        };
        cur.judged += 1;
        cur.responses += yes as u32;
        cur.recent.push_back(yes);
        if cur.recent.len() > cfg.criterion_stimuli as usize {
            cur.recent.pop_front();
        }
        if cur.met_at.is_none()
            && cur.recent.iter().filter(|&&r| r).count() >= cfg.criterion_responses as usize
        {
            cur.met_at = Some(cur.judged);
        }
        let k = self.done.len();
        let end = match cfg.protocol {
            TrainingProtocol::Yoked => {
                let len = cfg
                    .yoked_stimuli
                    .get(k)
                    .or(cfg.yoked_stimuli.last())
                    .copied()
                    .unwrap_or(1);
                cur.judged >= len
            }
            _ => cur.met_at.is_some() || cur.judged >= cfg.max_stimuli,
        };
        if !end {
            return;
        }
        self.done.push(CycleReport {
            cycle: k as u32 + 1,
            start_s: cur.start as f64 / 1000.0,
            stimuli: cur.judged,
            responses: cur.responses,
            response_ratio: cur.responses as f64 / cur.judged.max(1) as f64,
            reached: cur.met_at.is_some(),
            stimuli_to_criterion: cur.met_at,
        });
        if self.done.len() >= cfg.cycles as usize {
            self.current = None;
            self.next = None;
        } else {
            let rest = ((cfg.rest_s * 1000.0).round() as u64).max(isi);
            let start = trial.t0 + rest;
            self.current = Some(Current::at(start));
            self.next = Some(start);
        }
    }

    /// A baseline stimulus judged; after the last, the response electrodes are chosen (under
    /// `"auto"`) and the first cycle starts an interval later.
    fn baseline_trial(&mut self, cfg: &Training, trial: Trial, isi: u64) {
        if self.done.len() >= cfg.cycles as usize {
            return;
        }
        let pads = trial.window.len();
        self.answered.resize(pads, 0);
        self.wide.resize(pads, 0);
        for e in 0..pads {
            self.answered[e] += (trial.window[e] >= cfg.min_spikes) as u32;
            self.wide[e] += trial.wide[e] as u64;
        }
        if !self.response.is_empty() {
            self.group_answers += self.answered(cfg, &trial) as u32;
        }
        self.baseline_judged += 1;
        if self.baseline_judged < cfg.baseline_stimuli {
            return;
        }
        if self.response.is_empty() {
            self.response = vec![self.choose(cfg)];
        }
        let n = self.baseline_judged;
        // A set given in the scene was judged trial by trial; the automatic choice (one
        // electrode) by the count kept per electrode.
        let responses = if cfg.auto_response() {
            self.answered[self.response[0]]
        } else {
            self.group_answers
        };
        self.baseline = Some(Baseline {
            stimuli: n,
            responses,
            response_ratio: responses as f64 / n.max(1) as f64,
        });
        let start = trial.t0 + isi;
        self.current = Some(Current::at(start));
        self.next = Some(start);
    }

    /// The automatic response electrode: not a probe nor the reference, the highest baseline
    /// ratio at most `auto_max_ratio` (the most detections between stimuli breaking ties, then
    /// the lowest index); the lowest ratio if none is low enough.
    fn choose(&self, cfg: &Training) -> usize {
        let n = self.baseline_judged.max(1) as f64;
        let candidates: Vec<usize> = (0..self.answered.len())
            .filter(|e| !self.probe.contains(e) && Some(*e) != self.reference)
            .collect();
        let ratio = |e: usize| self.answered[e] as f64 / n;
        let low: Vec<usize> = candidates
            .iter()
            .copied()
            .filter(|&e| ratio(e) <= cfg.auto_max_ratio)
            .collect();
        let best = |set: &[usize], higher: bool| {
            let mut best: Option<usize> = None;
            for &e in set {
                let better = match best {
                    None => true,
                    Some(b) => {
                        let (re, rb) = (ratio(e), ratio(b));
                        if re != rb {
                            (re > rb) == higher
                        } else {
                            self.wide[e] > self.wide[b]
                        }
                    }
                };
                if better {
                    best = Some(e);
                }
            }
            best
        };
        best(&low, true)
            .or_else(|| best(&candidates, false))
            .unwrap_or(0)
    }

    pub(super) fn report(&self, names: &[String], r: &mut TrainingReport) {
        r.response = self.response.iter().map(|&e| names[e].clone()).collect();
        r.baseline = self.baseline.clone();
        r.cycles = self.done.clone();
        if !self.done.is_empty() {
            let curve: Vec<f64> = self
                .done
                .iter()
                .map(|c| c.stimuli_to_criterion.unwrap_or(c.stimuli) as f64)
                .collect();
            let ratios: Vec<f64> = self.done.iter().map(|c| c.response_ratio).collect();
            let half = curve.len() / 2;
            r.learning = Some(Learning {
                cycles: curve.len(),
                slope_per_cycle: slope(&curve),
                first_half_mean: mean(&curve[..half.max(1).min(curve.len())]),
                second_half_mean: mean(&curve[half..]),
                ratio_slope_per_cycle: slope(&ratios),
                reached_fraction: self.done.iter().filter(|c| c.reached).count() as f64
                    / self.done.len() as f64,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_is_the_least_squares_fit() {
        assert_eq!(slope(&[3.0, 2.0, 1.0]), -1.0);
        assert_eq!(slope(&[5.0]), 0.0);
        assert!((slope(&[1.0, 3.0, 2.0, 4.0]) - 0.8).abs() < 1e-12);
    }

    #[test]
    fn pearson_is_one_for_a_line_and_none_when_flat() {
        use super::super::tetanus::pearson;
        assert!((pearson(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.0]).unwrap() - 1.0).abs() < 1e-12);
        assert!((pearson(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]).unwrap() + 1.0).abs() < 1e-12);
        assert_eq!(pearson(&[1.0, 2.0, 3.0], &[1.0, 1.0, 1.0]), None);
        assert_eq!(pearson(&[1.0, 2.0], &[1.0, 2.0]), None);
    }
}
