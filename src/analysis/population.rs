//! Network bursts of the neuron-level spike trains, found as the spikes stream by
//! ([`PopulationDetector`]): the rule the project's numpy prototype of this culture scored
//! bursts with (pooled 10 ms bins against a baseline, in the spirit of MEABench's
//! `burstdet_timeclust`, Wagenaar's MEABench), made causal so that each burst is known when it
//! ends.
//!
//! Pooled spikes of all neurons in 10 ms bins ([`BIN_MS`]). A bin is **active** when its count
//! is at least [`PopulationRule::factor`] (5) × the baseline and at least
//! [`PopulationRule::min_active_fraction`] (0.5 %) of the neurons (and at least 1); the
//! baseline is the median count of every bin before it (the record so far), and no bin is
//! active in the first [`PopulationRule::warmup_bins`] (1 s). Runs of active bins less than
//! [`PopulationRule::merge_gap_ms`] (50 ms) apart are one burst, from the start of its first
//! active bin to the end of its last; it counts when at least
//! [`PopulationRule::min_recruitment`] (5 %) of the neurons spiked in it (its **recruitment**).
//! Its spikes are those of every bin from the first to the last active one. Its **start** is the
//! centroid of the somata of its first [`PopulationRule::start_spikes`] (20) spikes.
//!
//! Memory: one `u32` per neuron (the last burst it was counted in) and per 10 ms bin (kept for
//! the statistics: 1.4 MB per hour), the spikes of at most five bins, and the bursts found.

use std::collections::BTreeMap;

use glam::Vec2;

use super::bursts::BIN_MS;

/// The neuron-level rule; [`Default`] is the prototype's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PopulationRule {
    pub factor: f64,
    pub min_active_fraction: f64,
    pub merge_gap_ms: u64,
    pub min_recruitment: f64,
    pub warmup_bins: usize,
    pub start_spikes: usize,
}

impl Default for PopulationRule {
    fn default() -> Self {
        PopulationRule {
            factor: 5.0,
            min_active_fraction: 0.005,
            merge_gap_ms: 50,
            min_recruitment: 0.05,
            warmup_bins: 100,
            start_spikes: 20,
        }
    }
}

/// One neuron-level network burst.
#[derive(Debug, Clone, PartialEq)]
pub struct NeuronBurst {
    /// Start of its first active bin and end of its last, ms (multiples of 10).
    pub start_ms: u64,
    pub end_ms: u64,
    pub spikes: u64,
    /// Neurons that spiked in it.
    pub neurons: u64,
    pub recruitment: f64,
    /// Centroid of the somata of its first spikes, µm in dish coordinates.
    pub start_um: Vec2,
}

/// A burst still open.
#[derive(Debug, Clone)]
struct Open {
    id: u32,
    start_bin: u64,
    last_active: u64,
    spikes: u64,
    neurons: u64,
    first: Vec<u32>,
}

/// The streaming detector: feed spikes in step order ([`PopulationDetector::spike`]), tell it
/// how far the record has got ([`PopulationDetector::advance_to`]), take the bursts that ended
/// ([`PopulationDetector::take_ended`]).
#[derive(Debug, Clone)]
pub struct PopulationDetector {
    rule: PopulationRule,
    pos: Vec<Vec2>,
    /// Last burst id each neuron was counted in (0: none).
    mark: Vec<u32>,
    next_id: u32,
    /// Counts of every closed bin.
    bins: Vec<u32>,
    /// How many closed bins had each count (for the running median).
    hist: BTreeMap<u32, u64>,
    /// The bin being filled: its neurons, one entry per spike.
    cur: Vec<u32>,
    /// Inactive bins since the open burst's last active one.
    gap: Vec<Vec<u32>>,
    open: Option<Open>,
    bursts: Vec<NeuronBurst>,
    ended: usize,
    spikes: u64,
}

impl PopulationDetector {
    /// For neurons at `pos` (µm; neuron i at `pos[i]`).
    pub fn new(pos: &[Vec2], rule: PopulationRule) -> PopulationDetector {
        PopulationDetector {
            rule,
            pos: pos.to_vec(),
            mark: vec![0; pos.len()],
            next_id: 1,
            bins: Vec::new(),
            hist: BTreeMap::new(),
            cur: Vec::new(),
            gap: Vec::new(),
            open: None,
            bursts: Vec::new(),
            ended: 0,
            spikes: 0,
        }
    }

    pub fn neurons(&self) -> usize {
        self.pos.len()
    }

    /// A spike of `neuron` produced by `step`, not before the last one fed; a neuron the
    /// culture does not have is ignored.
    pub fn spike(&mut self, step: u64, neuron: u32) {
        if neuron as usize >= self.pos.len() {
            return;
        }
        self.advance_to(step);
        self.cur.push(neuron);
        self.spikes += 1;
    }

    /// Every step before `step` has been fed: close the bins that ended by then.
    pub fn advance_to(&mut self, step: u64) {
        while (self.bins.len() as u64 + 1) * BIN_MS <= step {
            self.close_bin();
        }
    }

    /// The record ends at `steps`: close its bins (a last partial one too) and the open burst.
    pub fn finish(&mut self, steps: u64) {
        self.advance_to(steps);
        if (self.bins.len() as u64) * BIN_MS < steps {
            self.close_bin();
        }
        self.close_burst();
    }

    /// Bursts that ended since the last call.
    pub fn take_ended(&mut self) -> &[NeuronBurst] {
        let from = self.ended;
        self.ended = self.bursts.len();
        &self.bursts[from..]
    }

    /// Every burst found so far.
    pub fn bursts(&self) -> &[NeuronBurst] {
        &self.bursts
    }

    /// Pooled counts of the closed 10 ms bins.
    pub fn bins(&self) -> &[u32] {
        &self.bins
    }

    pub fn spikes(&self) -> u64 {
        self.spikes
    }

    /// The median count of the closed bins (the lower middle one for an even number).
    fn baseline(&self) -> f64 {
        let n: u64 = self.bins.len() as u64;
        let mut seen = 0u64;
        for (&c, &k) in &self.hist {
            seen += k;
            if 2 * seen >= n {
                return c as f64;
            }
        }
        0.0
    }

    fn close_bin(&mut self) {
        let k = self.bins.len() as u64;
        let count = self.cur.len() as u32;
        let threshold = (self.rule.factor * self.baseline())
            .max(self.rule.min_active_fraction * self.pos.len() as f64)
            .max(1.0);
        let active = k as usize >= self.rule.warmup_bins && count as f64 >= threshold;
        self.bins.push(count);
        *self.hist.entry(count).or_default() += 1;
        let spikes = std::mem::take(&mut self.cur);
        if active {
            if self.open.is_none() {
                self.open = Some(Open {
                    id: self.next_id,
                    start_bin: k,
                    last_active: k,
                    spikes: 0,
                    neurons: 0,
                    first: Vec::new(),
                });
                self.next_id = self.next_id.wrapping_add(1).max(1);
            }
            for g in std::mem::take(&mut self.gap) {
                self.count_in(&g);
            }
            self.count_in(&spikes);
            if let Some(o) = self.open.as_mut() {
                o.last_active = k;
            }
            self.cur = Vec::new();
        } else if self.open.is_some() {
            self.gap.push(spikes);
            if self.gap.len() as u64 * BIN_MS >= self.rule.merge_gap_ms {
                self.close_burst();
            }
        } else {
            // Reuse the allocation for the next bin.
            self.cur = spikes;
            self.cur.clear();
        }
    }

    /// Count the spikes of one bin into the open burst.
    fn count_in(&mut self, spikes: &[u32]) {
        let Some(o) = self.open.as_mut() else { return };
        for &n in spikes {
            let m = &mut self.mark[n as usize];
            if *m != o.id {
                *m = o.id;
                o.neurons += 1;
            }
            o.spikes += 1;
            if o.first.len() < self.rule.start_spikes {
                o.first.push(n);
            }
        }
    }

    fn close_burst(&mut self) {
        self.gap.clear();
        let Some(o) = self.open.take() else { return };
        let n = self.pos.len().max(1) as f64;
        let recruitment = o.neurons as f64 / n;
        if recruitment < self.rule.min_recruitment {
            return;
        }
        let sum = o
            .first
            .iter()
            .fold(Vec2::ZERO, |s, &i| s + self.pos[i as usize]);
        self.bursts.push(NeuronBurst {
            start_ms: o.start_bin * BIN_MS,
            end_ms: (o.last_active + 1) * BIN_MS,
            spikes: o.spikes,
            neurons: o.neurons,
            recruitment,
            start_um: sum / o.first.len().max(1) as f32,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1000 neurons on a line, x = i µm.
    fn line(n: usize) -> Vec<Vec2> {
        (0..n).map(|i| Vec2::new(i as f32, 0.0)).collect()
    }

    /// A baseline of 2 spikes per 10 ms bin (neurons cycling), plus `bursts`: (start step,
    /// length ms, neurons from, neurons to) each neuron of the range spiking once, spread
    /// over the length.
    fn feed(d: &mut PopulationDetector, steps: u64, bursts: &[(u64, u64, u32, u32)]) {
        let mut spikes: Vec<(u64, u32)> = (0..steps)
            .filter(|s| s.is_multiple_of(5))
            .map(|s| (s, ((s / 5) % 1000) as u32))
            .collect();
        for &(at, len, a, b) in bursts {
            for n in a..b {
                spikes.push((at + (n - a) as u64 % len, n));
            }
        }
        spikes.sort_unstable();
        for (s, n) in spikes {
            d.spike(s, n);
        }
        d.finish(steps);
    }

    #[test]
    fn planted_population_bursts_are_found_with_their_extent_and_start() {
        let mut d = PopulationDetector::new(&line(1000), PopulationRule::default());
        // 10 s; bursts at 2 s (300 neurons 0..300 over 40 ms) and 6 s (500 neurons 400..900
        // over 60 ms). Baseline median 2 per bin: active from 10 spikes (5 × 2; 0.5 % of 1000
        // is 5). The first burst holds 75 spikes per bin, the second 83.
        feed(
            &mut d,
            10_000,
            &[(2_000, 40, 0, 300), (6_000, 60, 400, 900)],
        );
        let b = d.bursts();
        assert_eq!(b.len(), 2, "{b:?}");
        assert_eq!((b[0].start_ms, b[0].end_ms), (2_000, 2_040));
        assert_eq!((b[1].start_ms, b[1].end_ms), (6_000, 6_060));
        // 300 burst neurons + the baseline neurons of those 4 bins (2 each), all distinct.
        assert_eq!(b[0].neurons, 308);
        assert!((b[0].recruitment - 0.308).abs() < 1e-12);
        assert_eq!(b[0].spikes, 308);
        // The first 20 spikes: the first step holds burst neurons 0, 40, 80, ... (one per
        // 40 ms slot) and baseline neuron 400 at step 2000; centroid from those.
        assert!(b[0].start_um.x < 400.0, "{:?}", b[0].start_um);
        assert_eq!(d.bins().len(), 1000);
        assert_eq!(d.take_ended().len(), 2);
        assert!(d.take_ended().is_empty());
    }

    #[test]
    fn runs_closer_than_50_ms_merge_and_small_events_do_not_count() {
        let mut d = PopulationDetector::new(&line(1000), PopulationRule::default());
        // Two runs 40 ms apart (merged into one of 120 ms), then one 60 ms after (apart), and a
        // 30-neuron event (3 % < 5 %) that is active but too small.
        feed(
            &mut d,
            10_000,
            &[
                (2_000, 40, 0, 200),
                (2_080, 40, 200, 400),
                (2_180, 20, 500, 600),
                (5_000, 10, 0, 30),
            ],
        );
        let spans: Vec<(u64, u64)> = d.bursts().iter().map(|b| (b.start_ms, b.end_ms)).collect();
        assert_eq!(spans, vec![(2_000, 2_120), (2_180, 2_200)]);
    }

    #[test]
    fn nothing_is_active_in_the_warm_up_or_in_steady_firing() {
        let mut d = PopulationDetector::new(&line(1000), PopulationRule::default());
        feed(&mut d, 10_000, &[(500, 40, 0, 500)]);
        assert!(d.bursts().is_empty(), "{:?}", d.bursts());
        assert_eq!(d.spikes(), 2_000 + 500);
    }
}
