//! Burst detection and burst statistics as pure functions of spike times (ms, ascending) and
//! binned counts: Wagenaar's per-channel bursts ([`channel_bursts`]), network bursts as chains
//! of overlapping channel bursts ([`network_bursts`]), and the statistics every summary
//! reports ([`summarize`]: rate, median duration, fraction of spikes in bursts, recruitment,
//! inter-burst intervals, the burstiness index, the Fano factor). The rules are Wagenaar's:
//! per-channel bursts and their chaining into network bursts from the `simplex`/`multix`
//! detector of the Potter lab (D. Wagenaar's "Multixburst" note, 2003, in the
//! octave-wagenaarlab code, as used by Wagenaar, Pine & Potter 2006, BMC Neurosci 7:11), and
//! the burstiness index of Wagenaar, Madhavan, Pine & Potter 2005 (J Neurosci 25:680); the
//! book's "Burst analysis" page gives each rule and its parameters.
//!
//! Conventions: an inter-spike interval (ISI) is "under" a limit when it is strictly less; an
//! interval [start, end] is closed, so two bursts that share a millisecond overlap. Binned
//! counts come in 10 ms bins from t = 0 ([`BIN_MS`]); longer bins are whole groups of them.

use serde::Serialize;

/// The base bin of every count series, ms.
pub const BIN_MS: u64 = 10;

/// Wagenaar's per-channel rule (simplex/multix; D. Wagenaar 2003, "Multixburst",
/// wagenadl/octave-wagenaarlab simmux/burstdet.tex): for a channel with mean rate f, a
/// **core** is at least `core_spikes` consecutive spikes whose every ISI is under
/// min(1/(`core_rate_factor`·f), `core_max_ms`); a core is **extended** both ways by spikes whose
/// ISI is under min(1/(`extend_rate_factor`·f), `extend_max_ms`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelRule {
    pub core_spikes: usize,
    pub core_rate_factor: f64,
    pub core_max_ms: f64,
    pub extend_rate_factor: f64,
    pub extend_max_ms: f64,
}

impl Default for ChannelRule {
    /// The published values: ≥ 4 core spikes, min(1/(4f), 100 ms), extended at
    /// min(1/(3f), 200 ms).
    fn default() -> Self {
        ChannelRule {
            core_spikes: 4,
            core_rate_factor: 4.0,
            core_max_ms: 100.0,
            extend_rate_factor: 3.0,
            extend_max_ms: 200.0,
        }
    }
}

impl ChannelRule {
    /// The core ISI limit for a channel firing at `rate_hz`, ms.
    pub fn core_isi_ms(&self, rate_hz: f64) -> f64 {
        limit(rate_hz, self.core_rate_factor, self.core_max_ms)
    }

    /// The extension ISI limit for a channel firing at `rate_hz`, ms.
    pub fn extend_isi_ms(&self, rate_hz: f64) -> f64 {
        limit(rate_hz, self.extend_rate_factor, self.extend_max_ms)
    }
}

/// min(1000/(factor·rate), max) ms; `max` for a silent (or nonsensical) rate.
fn limit(rate_hz: f64, factor: f64, max_ms: f64) -> f64 {
    let by_rate = 1000.0 / (factor * rate_hz);
    if by_rate.is_finite() && by_rate > 0.0 {
        by_rate.min(max_ms)
    } else {
        max_ms
    }
}

/// One channel's burst: spikes `first..=last` of its train, from `start_ms` to `end_ms` (the
/// first and the last spike).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelBurst {
    pub first: usize,
    pub last: usize,
    pub start_ms: u32,
    pub end_ms: u32,
}

impl ChannelBurst {
    pub fn spikes(&self) -> u64 {
        (self.last - self.first + 1) as u64
    }
}

/// The bursts of one channel's spike train (`times_ms` ascending; a pair out of order counts
/// as an ISI of 0) for the channel's mean rate over the record `rate_hz`, by `rule`.
pub fn channel_bursts(times_ms: &[u32], rate_hz: f64, rule: &ChannelRule) -> Vec<ChannelBurst> {
    let n = times_ms.len();
    let mut out: Vec<ChannelBurst> = Vec::new();
    if n < rule.core_spikes.max(2) {
        return out;
    }
    let (core, ext) = (rule.core_isi_ms(rate_hz), rule.extend_isi_ms(rate_hz));
    let isi = |i: usize| times_ms[i + 1].saturating_sub(times_ms[i]) as f64;
    let mut i = 0;
    while i + 1 < n {
        if isi(i) >= core {
            i += 1;
            continue;
        }
        // A run of short ISIs: spikes s..=e.
        let s = i;
        let mut e = i + 1;
        while e + 1 < n && isi(e) < core {
            e += 1;
        }
        if e - s + 1 < rule.core_spikes {
            i = e;
            continue;
        }
        let mut a = s;
        while a > 0 && isi(a - 1) < ext {
            a -= 1;
        }
        let mut b = e;
        while b + 1 < n && isi(b) < ext {
            b += 1;
        }
        match out.last_mut() {
            // Extensions that reach the previous burst join it.
            Some(prev) if a <= prev.last => {
                prev.last = prev.last.max(b);
                prev.end_ms = times_ms[prev.last];
            }
            _ => out.push(ChannelBurst {
                first: a,
                last: b,
                start_ms: times_ms[a],
                end_ms: times_ms[b],
            }),
        }
        i = b.max(e);
    }
    out
}

/// A network burst: a chain of channel bursts overlapping in time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NetworkBurst {
    pub start_ms: u32,
    pub end_ms: u32,
    /// The channels that took part (indices into the per-channel list), ascending.
    pub channels: Vec<usize>,
    /// Spikes of the channel bursts in the chain.
    pub spikes: u64,
}

/// Chains of overlapping channel bursts (`per_channel[c]`: channel c's bursts, in time order)
/// on at least `min_channels` distinct channels, in time order. Each channel burst belongs to
/// exactly one chain; a chain grows while the next burst (by start) starts at or before the
/// chain's latest end.
pub fn network_bursts(per_channel: &[Vec<ChannelBurst>], min_channels: usize) -> Vec<NetworkBurst> {
    let mut all: Vec<(u32, u32, usize, u64)> = per_channel
        .iter()
        .enumerate()
        .flat_map(|(c, bs)| {
            bs.iter()
                .map(move |b| (b.start_ms, b.end_ms, c, b.spikes()))
        })
        .collect();
    all.sort_unstable();
    let mut out = Vec::new();
    let mut cur: Option<NetworkBurst> = None;
    let keep = |b: NetworkBurst, out: &mut Vec<NetworkBurst>| {
        let mut b = b;
        b.channels.sort_unstable();
        b.channels.dedup();
        if b.channels.len() >= min_channels.max(1) {
            out.push(b);
        }
    };
    for (start, end, c, spikes) in all {
        match cur.as_mut() {
            Some(b) if start <= b.end_ms => {
                b.end_ms = b.end_ms.max(end);
                b.channels.push(c);
                b.spikes += spikes;
            }
            _ => {
                if let Some(b) = cur.take() {
                    keep(b, &mut out);
                }
                cur = Some(NetworkBurst {
                    start_ms: start,
                    end_ms: end,
                    channels: vec![c],
                    spikes,
                });
            }
        }
    }
    if let Some(b) = cur {
        keep(b, &mut out);
    }
    out
}

/// What [`summarize`] needs of one burst, whatever the level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Burst {
    pub start_ms: f64,
    pub end_ms: f64,
    pub spikes: u64,
    /// Fraction of the channels (or neurons) that took part.
    pub recruitment: f64,
}

/// The 10th, 50th (median) and 90th percentiles, linear between the closest ranks (numpy's
/// default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quantiles {
    pub p10: f64,
    pub p50: f64,
    pub p90: f64,
}

/// [`Quantiles`] of `values` (NaNs left out); `None` when there are none.
pub fn quantiles(values: &[f64]) -> Option<Quantiles> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
    v.sort_by(f64::total_cmp);
    Some(Quantiles {
        p10: quantile(&v, 0.1)?,
        p50: quantile(&v, 0.5)?,
        p90: quantile(&v, 0.9)?,
    })
}

/// The `q` quantile of ascending `sorted`, linear between the closest ranks.
pub fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    let h = (n - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

/// Mean (s) and coefficient of variation (SD/mean, the SD over the intervals themselves, not
/// the sample estimate) of the intervals between successive burst starts (`starts_ms`,
/// ascending). The mean needs 2 bursts, the CV 3 (two intervals).
pub fn inter_burst_intervals(starts_ms: &[f64]) -> (Option<f64>, Option<f64>) {
    let ibi: Vec<f64> = starts_ms
        .windows(2)
        .map(|w| (w[1] - w[0]) / 1000.0)
        .collect();
    if ibi.is_empty() {
        return (None, None);
    }
    let n = ibi.len() as f64;
    let mean = ibi.iter().sum::<f64>() / n;
    if ibi.len() < 2 || mean <= 0.0 {
        return (Some(mean), None);
    }
    let var = ibi.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    (Some(mean), Some(var.sqrt() / mean))
}

/// Wagenaar's burstiness index (Wagenaar et al. 2005) of counts in 1 s bins: f15, the fraction
/// of all spikes in the top 15 % of bins (round(0.15·n) bins, the fullest), gives
/// BI = (f15 − 0.15)/0.85: 0 for even firing, 1 when bursts hold every spike. `None` with no
/// spike or fewer than 4 bins (no top bin).
pub fn burstiness_index(counts: &[u64]) -> Option<f64> {
    let top = (0.15 * counts.len() as f64).round() as usize;
    let total: u64 = counts.iter().sum();
    if top == 0 || total == 0 {
        return None;
    }
    let mut sorted = counts.to_vec();
    sorted.sort_unstable_by(|a, b| b.cmp(a));
    let f15 = sorted[..top].iter().sum::<u64>() as f64 / total as f64;
    Some((f15 - 0.15) / 0.85)
}

/// Variance over mean of `counts` (the variance over the bins themselves); `None` with fewer
/// than 2 bins or no spike.
pub fn fano_factor(counts: &[u64]) -> Option<f64> {
    if counts.len() < 2 {
        return None;
    }
    let n = counts.len() as f64;
    let mean = counts.iter().sum::<u64>() as f64 / n;
    if mean <= 0.0 {
        return None;
    }
    let var = counts
        .iter()
        .map(|&c| (c as f64 - mean) * (c as f64 - mean))
        .sum::<f64>()
        / n;
    Some(var / mean)
}

/// The [`BIN_MS`] bins of `bins10` inside [lo_ms, hi_ms), summed in groups of `bin_ms`
/// (a multiple of 10) from the first whole 10 ms bin on; only whole groups.
pub fn rebin(bins10: &[u32], lo_ms: u64, hi_ms: u64, bin_ms: u64) -> Vec<u64> {
    let per = (bin_ms / BIN_MS).max(1) as usize;
    let a = lo_ms.div_ceil(BIN_MS) as usize;
    let b = ((hi_ms / BIN_MS) as usize).min(bins10.len());
    if b <= a {
        return Vec::new();
    }
    bins10[a..b]
        .chunks_exact(per)
        .map(|g| g.iter().map(|&c| c as u64).sum())
        .collect()
}

/// The statistics every summary reports for one level (electrodes or neurons) over one span
/// (key names are a contract, see the README). `null` where undefined.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BurstStats {
    /// Network bursts that started in the span.
    pub count: u64,
    pub rate_per_min: Option<f64>,
    pub median_duration_ms: Option<f64>,
    /// Spikes in those bursts over all spikes of the span.
    pub fraction_in_bursts: Option<f64>,
    /// Fraction of the channels (neurons) that took part, over the bursts.
    pub recruitment: Option<Quantiles>,
    pub ibi_mean_s: Option<f64>,
    pub ibi_cv: Option<f64>,
    /// Wagenaar 2005, on 1 s bins of the pooled counts.
    pub burstiness_index: Option<f64>,
    /// Of the pooled counts in 100 ms bins.
    pub fano_factor_100ms: Option<f64>,
}

/// [`BurstStats`] over [lo_ms, hi_ms): `bursts` are every burst of the record (those starting
/// in the span count), `spikes` the span's spike count, `bins10` the record's pooled counts in
/// 10 ms bins from 0.
pub fn summarize(
    bursts: &[Burst],
    spikes: u64,
    lo_ms: u64,
    hi_ms: u64,
    bins10: &[u32],
) -> BurstStats {
    let inside: Vec<&Burst> = bursts
        .iter()
        .filter(|b| b.start_ms >= lo_ms as f64 && b.start_ms < hi_ms as f64)
        .collect();
    let minutes = hi_ms.saturating_sub(lo_ms) as f64 / 60_000.0;
    let mut durations: Vec<f64> = inside.iter().map(|b| b.end_ms - b.start_ms).collect();
    durations.sort_by(f64::total_cmp);
    let in_bursts: u64 = inside.iter().map(|b| b.spikes).sum();
    let recruitment: Vec<f64> = inside.iter().map(|b| b.recruitment).collect();
    let starts: Vec<f64> = inside.iter().map(|b| b.start_ms).collect();
    let (ibi_mean_s, ibi_cv) = inter_burst_intervals(&starts);
    BurstStats {
        count: inside.len() as u64,
        rate_per_min: (minutes > 0.0).then(|| inside.len() as f64 / minutes),
        median_duration_ms: quantile(&durations, 0.5),
        fraction_in_bursts: (spikes > 0).then(|| in_bursts as f64 / spikes as f64),
        recruitment: quantiles(&recruitment),
        ibi_mean_s,
        ibi_cv,
        burstiness_index: burstiness_index(&rebin(bins10, lo_ms, hi_ms, 1000)),
        fano_factor_100ms: fano_factor(&rebin(bins10, lo_ms, hi_ms, 100)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// A Poisson train at `rate_hz` over [0, `ms`), seeded, as whole ms (ties dropped).
    fn poisson(rate_hz: f64, ms: u32, seed: u64) -> Vec<u32> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut t = 0.0f64;
        let mut out: Vec<u32> = Vec::new();
        loop {
            let u: f64 = rng.random();
            t += -(1.0 - u).ln() / rate_hz * 1000.0;
            if t >= ms as f64 {
                return out;
            }
            let k = t as u32;
            if out.last() != Some(&k) {
                out.push(k);
            }
        }
    }

    #[test]
    fn the_limits_follow_the_rate_and_stop_at_100_and_200_ms() {
        let r = ChannelRule::default();
        assert_eq!(r.core_isi_ms(1.0), 100.0); // 1/(4 Hz) = 250 ms, capped
        assert_eq!(r.extend_isi_ms(1.0), 200.0); // 1/(3 Hz) = 333 ms, capped
        assert_eq!(r.core_isi_ms(5.0), 50.0); // 1/(20 Hz)
        assert!((r.extend_isi_ms(5.0) - 1000.0 / 15.0).abs() < 1e-12);
        assert_eq!(r.core_isi_ms(0.0), 100.0);
    }

    #[test]
    fn a_hand_made_train_has_its_one_burst() {
        // At 1 Hz: core ISIs < 100 ms, extension ISIs < 200 ms.
        // 800 → 1000 is 200 ms (not under 200: no extension back); 1000..1060 is a core of 4;
        // 1210 is 150 ms on (extended); 1500 is 290 ms on (not). 3000, 3050, 3090: a run of
        // three spikes, no core.
        let t = [
            0, 800, 1000, 1020, 1040, 1060, 1210, 1500, 3000, 3050, 3090, 9000,
        ];
        let b = channel_bursts(&t, 1.0, &ChannelRule::default());
        assert_eq!(
            b,
            vec![ChannelBurst {
                first: 2,
                last: 6,
                start_ms: 1000,
                end_ms: 1210
            }]
        );
        assert_eq!(b[0].spikes(), 5);
        // The same train read at 5 Hz: core ISIs < 50 ms, extension < 66.7 ms: 1060 → 1210
        // no longer extends.
        let b = channel_bursts(&t, 5.0, &ChannelRule::default());
        assert_eq!((b.len(), b[0].start_ms, b[0].end_ms), (1, 1000, 1060));
        assert!(channel_bursts(&t[..3], 1.0, &ChannelRule::default()).is_empty());
    }

    #[test]
    fn planted_bursts_over_a_poisson_background_are_all_found() {
        // 300 s: a 1 Hz Poisson background, and every 5 s a burst of 6 spikes 20 ms apart.
        // Background spikes within 250 ms of a burst are removed, so no spike lies within the
        // 200 ms extension limit of one: each must be found exactly, first to sixth spike.
        let planted: Vec<u32> = (0..60).map(|k| 2_000 + 5_000 * k).collect();
        let mut t: Vec<u32> = poisson(1.0, 300_000, 7)
            .into_iter()
            .filter(|&x| planted.iter().all(|&p| x + 250 < p || x > p + 100 + 250))
            .collect();
        for &p in &planted {
            t.extend((0..6).map(|j| p + 20 * j));
        }
        t.sort_unstable();
        let rate = t.len() as f64 / 300.0;
        let found = channel_bursts(&t, rate, &ChannelRule::default());
        for &p in &planted {
            assert!(
                found
                    .iter()
                    .any(|b| b.start_ms == p && b.end_ms == p + 100 && b.spikes() == 6),
                "burst at {p} ms not found exactly: {found:?}"
            );
        }
        // The background alone, at 1 Hz with cores under 100 ms, makes a core at a spike with
        // probability about (1 − p)·p³, p = 1 − e^(−0.1) = 0.095: 0.2 expected in ~300 spikes.
        let extra = found.len() - planted.len();
        assert!(extra <= 2, "{extra} bursts beyond the planted ones");
    }

    #[test]
    fn a_poisson_train_of_the_same_rate_has_almost_none() {
        // The planted train's mean rate (1 Hz + 60 × 6 spikes / 300 s ≈ 2.2 Hz), Poisson: a core
        // needs 3 successive ISIs under 100 ms after a longer one, (1 − p)·p³ per spike with
        // p = 1 − e^(−0.22) = 0.198: 4.1 expected in 660 spikes; bound at E + 4√E ≈ 12,
        // against the planted train's 60.
        let t = poisson(2.2, 300_000, 11);
        let rate = t.len() as f64 / 300.0;
        let p = 1.0 - (-rate * 0.1f64).exp();
        let expected = t.len() as f64 * (1.0 - p) * p.powi(3);
        let found = channel_bursts(&t, rate, &ChannelRule::default());
        let bound = expected + 4.0 * expected.sqrt();
        assert!(
            (found.len() as f64) <= bound,
            "{} bursts in a Poisson train, expected about {expected:.1}",
            found.len()
        );
    }

    fn cb(start_ms: u32, end_ms: u32, spikes: usize) -> ChannelBurst {
        ChannelBurst {
            first: 0,
            last: spikes - 1,
            start_ms,
            end_ms,
        }
    }

    #[test]
    fn network_bursts_chain_overlapping_channel_bursts() {
        // 0: [0, 100] and [300, 400]; 1: [50, 150]; 2: [150, 200] (shares 150 ms with channel 1);
        // 3: [1000, 1100] alone; 1 again: [180, 190] inside the chain (counted once).
        let per = vec![
            vec![cb(0, 100, 4), cb(300, 400, 5)],
            vec![cb(50, 150, 6), cb(180, 190, 4)],
            vec![cb(150, 200, 4)],
            vec![cb(1000, 1100, 7)],
        ];
        let n = network_bursts(&per, 2);
        assert_eq!(
            n,
            vec![NetworkBurst {
                start_ms: 0,
                end_ms: 200,
                channels: vec![0, 1, 2],
                spikes: 18
            }]
        );
        let all = network_bursts(&per, 1);
        let spans: Vec<(u32, u32, usize)> = all
            .iter()
            .map(|b| (b.start_ms, b.end_ms, b.channels.len()))
            .collect();
        assert_eq!(spans, vec![(0, 200, 3), (300, 400, 1), (1000, 1100, 1)]);
        assert!(network_bursts(&per, 4).is_empty());
    }

    #[test]
    fn the_burstiness_index_of_a_hand_made_series() {
        // 20 one-second bins: 17 with 1 spike, 3 with 11. The top 15 % is round(3) bins holding
        // 33 of 50 spikes: f15 = 0.66, BI = (0.66 − 0.15)/0.85 = 0.6.
        let mut c = vec![1u64; 17];
        c.extend([11, 11, 11]);
        assert!((burstiness_index(&c).unwrap() - 0.6).abs() < 1e-12);
        // Even firing: f15 = 0.15, BI 0; every spike in one bin: f15 = 1, BI 1.
        assert!(burstiness_index(&[5; 20]).unwrap().abs() < 1e-12);
        let mut one = vec![0u64; 20];
        one[4] = 9;
        assert!((burstiness_index(&one).unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(burstiness_index(&[0; 20]), None);
        assert_eq!(burstiness_index(&[3, 4, 5]), None); // round(0.45) = 0 bins
    }

    #[test]
    fn ibi_mean_and_cv_of_a_known_sequence() {
        // Starts 0, 1, 3, 6 s: intervals 1, 2, 3 s, mean 2, SD √(2/3), CV 0.408.
        let (m, cv) = inter_burst_intervals(&[0.0, 1000.0, 3000.0, 6000.0]);
        assert!((m.unwrap() - 2.0).abs() < 1e-12);
        assert!((cv.unwrap() - (2.0f64 / 3.0).sqrt() / 2.0).abs() < 1e-12);
        assert_eq!(inter_burst_intervals(&[5.0, 1005.0]), (Some(1.0), None));
        assert_eq!(inter_burst_intervals(&[5.0]), (None, None));
    }

    #[test]
    fn fano_factor_quantiles_and_rebinning() {
        // [0, 2, 0, 2]: mean 1, variance 1. [0, 0, 0, 4]: mean 1, variance (1+1+1+9)/4 = 3.
        assert_eq!(fano_factor(&[0, 2, 0, 2]), Some(1.0));
        assert_eq!(fano_factor(&[0, 0, 0, 4]), Some(3.0));
        assert_eq!(fano_factor(&[0, 0]), None);
        let q = quantiles(&[5.0, 1.0, 3.0, 2.0, 4.0]).unwrap();
        assert!((q.p10 - 1.4).abs() < 1e-12 && q.p50 == 3.0 && (q.p90 - 4.6).abs() < 1e-12);
        assert_eq!(quantiles(&[]), None);
        // 2.5 s of 10 ms bins holding their index mod 3: two whole seconds from 0; from 5 ms
        // the first whole 10 ms bin is the second one.
        let bins: Vec<u32> = (0..250).map(|k| k % 3).collect();
        let s = rebin(&bins, 0, 2_500, 1000);
        assert_eq!(s.len(), 2);
        assert_eq!(s[0], (0..100).map(|k| (k % 3) as u64).sum::<u64>());
        assert_eq!(rebin(&bins, 5, 40, 10), vec![1, 2, 0]);
    }

    #[test]
    fn summarize_counts_the_bursts_that_start_in_the_span() {
        let b = |s: f64, e: f64, spikes: u64, r: f64| Burst {
            start_ms: s,
            end_ms: e,
            spikes,
            recruitment: r,
        };
        let bursts = [
            b(0.0, 100.0, 10, 0.5),
            b(1000.0, 1300.0, 20, 1.0),
            b(3000.0, 3050.0, 5, 0.25),
            b(6000.0, 6200.0, 5, 0.75),
            b(60_000.0, 60_100.0, 50, 1.0),
        ];
        let bins = vec![1u32; 6000];
        let s = summarize(&bursts, 80, 0, 60_000, &bins);
        assert_eq!(s.count, 4);
        assert_eq!(s.rate_per_min, Some(4.0));
        assert_eq!(s.median_duration_ms, Some(150.0)); // of 50, 100, 200, 300
        assert_eq!(s.fraction_in_bursts, Some(0.5)); // 40 of 80
        assert_eq!(s.recruitment.map(|q| q.p50), Some(0.625));
        assert_eq!(s.ibi_mean_s, Some(2.0));
        assert_eq!(s.burstiness_index, Some(0.0)); // even counts
        assert_eq!(s.fano_factor_100ms, Some(0.0)); // 10 in every 100 ms bin
    }
}
