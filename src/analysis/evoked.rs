//! Evoked responses to single pulses: which steps are pulses ([`PulseFinder`]), and the rate of
//! a spike train in three windows around each pulse ([`Windows`]): **pre** (the 500 ms before
//! it), **early** (0–25 ms after its onset, Jimbo et al. 2000's direct, precisely timed phase)
//! and **late** (25–300 ms, the reverberating network phase); plus the post-stimulus time
//! histogram ([`psth`]). Times are steps (1 ms): a spike "at step s" was produced by step s
//! (stamped s + 1 ms), a pulse "at step t" is on during step t, so the early window is steps
//! [t, t + 25) and the late one [t + 25, t + 300). Windows are cut at the record's start and
//! end; each rate divides by the time its windows actually covered.
//!
//! A **pulse** is a step at which the stimulus of one or more pads turns on (from exactly 0)
//! and turns off again within [`MAX_PULSE_STEPS`] (10 ms): pulse trains qualify, a recording
//! played as a stimulus does not. The pads that turn on at that step are its pad set.

use std::collections::VecDeque;

/// The longest stimulus a pulse may be, steps.
pub const MAX_PULSE_STEPS: u64 = 10;

/// The windows around a pulse, ms after its onset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Windows {
    pub pre_ms: u64,
    pub early_ms: u64,
    pub late_ms: u64,
}

impl Default for Windows {
    /// 500 ms before; 0–25 ms and 25–300 ms after (Jimbo et al. 2000, Biol Cybern 83:1).
    fn default() -> Self {
        Windows {
            pre_ms: 500,
            early_ms: 25,
            late_ms: 300,
        }
    }
}

/// Pre, early, late.
pub const PRE: usize = 0;
pub const EARLY: usize = 1;
pub const LATE: usize = 2;

impl Windows {
    /// The window a spike at `step` falls in for a pulse at `onset`, if any.
    pub fn window(&self, onset: u64, step: u64) -> Option<usize> {
        if step < onset {
            (onset - step <= self.pre_ms).then_some(PRE)
        } else if step - onset < self.early_ms {
            Some(EARLY)
        } else if step - onset < self.late_ms {
            Some(LATE)
        } else {
            None
        }
    }

    /// Steps each window of a pulse at `onset` covers in a record of `steps`.
    pub fn exposure(&self, onset: u64, steps: u64) -> [u64; 3] {
        let after = steps.saturating_sub(onset);
        [
            onset.min(self.pre_ms),
            after.min(self.early_ms),
            after.min(self.late_ms).saturating_sub(self.early_ms),
        ]
    }
}

/// Spikes in each window, summed over `onsets`, for `spikes` (steps, ascending); and the
/// steps the windows covered in a record of `steps`.
pub fn window_counts(
    spikes: &[u32],
    onsets: &[u64],
    w: &Windows,
    steps: u64,
) -> ([u64; 3], [u64; 3]) {
    let mut counts = [0u64; 3];
    let mut exposure = [0u64; 3];
    let between = |a: u64, b: u64| {
        let lo = spikes.partition_point(|&s| (s as u64) < a);
        let hi = spikes.partition_point(|&s| (s as u64) < b);
        (hi - lo) as u64
    };
    for &t in onsets {
        let e = w.exposure(t, steps);
        counts[PRE] += between(t - e[PRE], t);
        counts[EARLY] += between(t, t + e[EARLY]);
        counts[LATE] += between(t + w.early_ms, t + w.early_ms + e[LATE]);
        for (x, add) in exposure.iter_mut().zip(e) {
            *x += add;
        }
    }
    (counts, exposure)
}

/// Rate in Hz of `count` spikes of `members` trains over `exposure_steps` ms each; `None`
/// where nothing was covered.
pub fn rate_hz(count: u64, exposure_steps: u64, members: usize) -> Option<f64> {
    let secs = exposure_steps as f64 / 1000.0 * members as f64;
    (secs > 0.0).then(|| count as f64 / secs)
}

/// The post-stimulus time histogram of `spikes` (steps, ascending) around `onsets`: rate in
/// Hz per `bin_ms` bin from `from_ms` (negative: before the onset) to `to_ms`, over the pulses
/// whose whole span lies inside the record of `steps`.
pub fn psth(
    spikes: &[u32],
    onsets: &[u64],
    from_ms: i64,
    to_ms: i64,
    bin_ms: i64,
    steps: u64,
) -> Vec<f64> {
    let bin_ms = bin_ms.max(1);
    let bins = ((to_ms - from_ms) / bin_ms).max(0) as usize;
    let mut counts = vec![0u64; bins];
    let mut used = 0u64;
    for &t in onsets {
        let (a, b) = (
            t as i64 + from_ms,
            t as i64 + from_ms + bins as i64 * bin_ms,
        );
        if a < 0 || b > steps as i64 {
            continue;
        }
        used += 1;
        let lo = spikes.partition_point(|&s| (s as i64) < a);
        for &s in spikes[lo..].iter().take_while(|&&s| (s as i64) < b) {
            counts[((s as i64 - a) / bin_ms) as usize] += 1;
        }
    }
    let secs = used as f64 * bin_ms as f64 / 1000.0;
    counts
        .iter()
        .map(|&c| if secs > 0.0 { c as f64 / secs } else { 0.0 })
        .collect()
}

/// One pulse: its onset step and the pads that turned on then.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pulse {
    pub onset: u64,
    pub pads: Vec<usize>,
}

/// Finds pulses in the per-step stimulus; a pulse is known [`MAX_PULSE_STEPS`] steps after its
/// onset at the latest.
#[derive(Debug, Clone, Default)]
pub struct PulseFinder {
    on: Vec<bool>,
    /// Onsets not yet decided: the pulse, and which of its pads have turned off.
    pending: Vec<(Pulse, Vec<bool>)>,
    found: Vec<Pulse>,
}

impl PulseFinder {
    /// Step `t`'s stimulus, one value per pad (steps in order from 0).
    pub fn push(&mut self, t: u64, stim: &[f32]) {
        if self.on.len() < stim.len() {
            self.on.resize(stim.len(), false);
        }
        let now: Vec<usize> = (0..stim.len())
            .filter(|&p| stim[p] != 0.0 && !self.on[p])
            .collect();
        for (pulse, off) in self.pending.iter_mut() {
            for (k, &p) in pulse.pads.iter().enumerate() {
                off[k] |= stim.get(p).is_none_or(|&v| v == 0.0);
            }
        }
        let found = &mut self.found;
        self.pending.retain(|(pulse, off)| {
            if off.iter().all(|&o| o) {
                found.push(pulse.clone());
                false
            } else {
                t - pulse.onset < MAX_PULSE_STEPS
            }
        });
        for (p, on) in self.on.iter_mut().enumerate() {
            *on = stim.get(p).is_some_and(|&v| v != 0.0);
        }
        if !now.is_empty() {
            let off = vec![false; now.len()];
            self.pending.push((
                Pulse {
                    onset: t,
                    pads: now,
                },
                off,
            ));
        }
    }

    /// Pulses found since the last call, in onset order.
    pub fn take(&mut self) -> Vec<Pulse> {
        self.found.sort_by_key(|p| p.onset);
        std::mem::take(&mut self.found)
    }
}

/// The neuron side of the evoked response, as the spikes stream by: per pulse group, the
/// spikes of the neurons near (class 0) and far (class 1) from its pads in each window. Keeps
/// the spikes of the last [`Windows::pre_ms`] steps, for the pre-window of a pulse yet to come.
#[derive(Debug, Clone, Default)]
pub struct NeuronWindows {
    w: Windows,
    recent: VecDeque<(u64, u32)>,
    /// Per group: each neuron's class (0 near, 1 far, 2 neither).
    classes: Vec<Vec<u8>>,
    /// Pulses whose windows are open: onset and group.
    open: Vec<(u64, usize)>,
    /// Per group, per class, per window: spikes.
    pub counts: Vec<[[u64; 3]; 2]>,
}

impl NeuronWindows {
    pub fn new(w: Windows) -> NeuronWindows {
        NeuronWindows {
            w,
            ..Default::default()
        }
    }

    /// A new pulse group with each neuron's class (0 near, 1 far, 2 neither); its index.
    pub fn add_group(&mut self, classes: Vec<u8>) -> usize {
        self.classes.push(classes);
        self.counts.push([[0; 3]; 2]);
        self.classes.len() - 1
    }

    /// A pulse of `group` at `onset`, before any spike of step `onset` is fed.
    pub fn pulse(&mut self, onset: u64, group: usize) {
        let Some(classes) = self.classes.get(group) else {
            return;
        };
        let from = onset.saturating_sub(self.w.pre_ms);
        for &(_, n) in self.recent.iter().filter(|&&(s, _)| s >= from && s < onset) {
            if let Some(&c @ 0..=1) = classes.get(n as usize) {
                self.counts[group][c as usize][PRE] += 1;
            }
        }
        self.open.push((onset, group));
    }

    /// A spike of `neuron` at `step` (in step order).
    pub fn spike(&mut self, step: u64, neuron: u32) {
        let w = self.w;
        self.open.retain(|&(t, _)| step < t + w.late_ms);
        for &(t, g) in &self.open {
            if let (Some(k), Some(&c @ 0..=1)) = (
                w.window(t, step).filter(|&k| k != PRE),
                self.classes[g].get(neuron as usize),
            ) {
                self.counts[g][c as usize][k] += 1;
            }
        }
        while self
            .recent
            .front()
            .is_some_and(|&(s, _)| s + w.pre_ms < step)
        {
            self.recent.pop_front();
        }
        self.recent.push_back((step, neuron));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_of_a_hand_made_train() {
        // Pulses at 1000 and 3000 in a record of 3200 steps. Spikes: 600 (pre of 1000),
        // 999 (pre), 1000 and 1024 (early), 1025 and 1299 (late), 1300 (none), 2600 (pre of
        // 3000), 3010 (early), 3100 (late).
        let spikes = [600, 999, 1000, 1024, 1025, 1299, 1300, 2600, 3010, 3100];
        let (c, e) = window_counts(&spikes, &[1000, 3000], &Windows::default(), 3200);
        assert_eq!(c, [3, 3, 3]);
        // The second pulse's late window is cut at 3200: 175 of its 275 steps.
        assert_eq!(e, [1000, 50, 275 + 175]);
        assert_eq!(rate_hz(c[0], e[0], 1), Some(3.0)); // 3 spikes in 1 s
        assert_eq!(rate_hz(c[1], e[1], 1), Some(60.0)); // 3 in 50 ms
        assert_eq!(rate_hz(1, 0, 3), None);
        let w = Windows::default();
        assert_eq!(w.window(1000, 500), Some(PRE));
        assert_eq!(w.window(1000, 499), None);
        assert_eq!(w.exposure(200, 10_000), [200, 25, 275]);
    }

    #[test]
    fn the_psth_of_a_hand_made_train() {
        // Two pulses (1000, 2000), 10 ms bins from −20 to +30 ms: spikes at −15 (bin 0),
        // +5 twice (bin 2), +25 (bin 4) after the first; +5 after the second. Rates are
        // count / (2 pulses × 10 ms).
        let spikes = [985, 1005, 1005, 1025, 2005];
        let h = psth(&spikes, &[1000, 2000], -20, 30, 10, 5000);
        assert_eq!(h, vec![50.0, 0.0, 150.0, 0.0, 50.0]);
        // A pulse whose span leaves the record is not used.
        assert_eq!(psth(&spikes, &[10], -20, 30, 10, 5000), vec![0.0; 5]);
    }

    #[test]
    fn pulses_are_short_onsets_and_a_recording_is_none() {
        let mut f = PulseFinder::default();
        // Pads 0 and 2 on at step 5 for 1 ms; pad 1 on from step 8 for 20 ms (too long);
        // pad 0 again at 40 for 2 ms.
        for t in 0..100u64 {
            let s = [
                if t == 5 || (40..42).contains(&t) {
                    30.0
                } else {
                    0.0
                },
                if (8..28).contains(&t) { 30.0 } else { 0.0 },
                if t == 5 { 30.0 } else { 0.0 },
            ];
            f.push(t, &s);
        }
        let got = f.take();
        assert_eq!(
            got,
            vec![
                Pulse {
                    onset: 5,
                    pads: vec![0, 2]
                },
                Pulse {
                    onset: 40,
                    pads: vec![0]
                }
            ]
        );
        let mut f = PulseFinder::default();
        for t in 0..100u64 {
            f.push(t, &[0.1 + (t as f32 * 0.7).sin().abs()]);
        }
        assert!(f.take().is_empty());
    }

    #[test]
    fn neuron_windows_count_near_and_far_spikes() {
        let mut n = NeuronWindows::new(Windows::default());
        // Neurons 0 near, 1 far, 2 neither.
        let g = n.add_group(vec![0, 1, 2]);
        n.spike(100, 0); // more than 500 before the pulse: forgotten
        n.spike(700, 1); // pre, far
        n.spike(1000, 2); // neither
        n.pulse(1100, g);
        n.spike(1100, 0); // early, near
        n.spike(1200, 1); // late, far
        n.spike(1400, 0); // after
        assert_eq!(n.counts[g], [[0, 1, 0], [1, 0, 1]]);
    }
}
