//! Stage 2 of the backend: the threshold-crossing spike detector. Per channel, the mean and SD
//! of the first `window` dish states (no detection meanwhile); afterwards a spike is each
//! crossing from below to beyond `threshold_sd` SDs from the mean (upward for `positive`,
//! downward for `negative`, either for `both`). Samples in mV at the pad, one per ms.

use crate::scene::Polarity;

/// Stage 2: threshold-crossing spike detector.
pub struct Detector {
    window: u64,
    threshold_sd: f64,
    polarity: Polarity,
    seen: u64,
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
    mean: Vec<f64>,
    sd: Vec<f64>,
    beyond: Vec<bool>,
}

impl Detector {
    pub fn new(channels: usize, window: u64, threshold_sd: f64, polarity: Polarity) -> Self {
        Self {
            window: window.max(1),
            threshold_sd,
            polarity,
            seen: 0,
            sum: vec![0.0; channels],
            sum_sq: vec![0.0; channels],
            mean: vec![0.0; channels],
            sd: vec![0.0; channels],
            beyond: vec![false; channels],
        }
    }

    /// Feed one dish state; `spikes` receives the channels that spiked at it.
    pub fn push(&mut self, state: &[f64], spikes: &mut Vec<usize>) {
        self.push_blanked(state, &[], spikes)
    }

    /// As [`Detector::push`], with `blanked[c]` channels ignored at this dish state: a blanked
    /// sample is skipped as if it had not been recorded (no detection, and the channel keeps its
    /// state from before the window, so a crossing is judged against the last sample before
    /// the blank).
    pub fn push_blanked(&mut self, state: &[f64], blanked: &[bool], spikes: &mut Vec<usize>) {
        spikes.clear();
        if self.seen < self.window {
            for (c, &x) in state.iter().enumerate() {
                if x.is_finite() {
                    self.sum[c] += x;
                    self.sum_sq[c] += x * x;
                }
            }
            self.seen += 1;
            if self.seen == self.window {
                let n = self.window as f64;
                for c in 0..state.len() {
                    self.mean[c] = self.sum[c] / n;
                    self.sd[c] = (self.sum_sq[c] / n - self.mean[c] * self.mean[c])
                        .max(0.0)
                        .sqrt();
                }
            }
            return;
        }
        for (c, &x) in state.iter().enumerate() {
            if blanked.get(c).copied().unwrap_or(false) {
                continue;
            }
            if self.sd[c].is_nan() || self.sd[c] <= 0.0 || !x.is_finite() {
                continue;
            }
            let z = (x - self.mean[c]) / self.sd[c];
            let beyond = match self.polarity {
                Polarity::Positive => z > self.threshold_sd,
                Polarity::Negative => z < -self.threshold_sd,
                Polarity::Both => z.abs() > self.threshold_sd,
            };
            if beyond && !self.beyond[c] {
                spikes.push(c);
            }
            self.beyond[c] = beyond;
        }
    }

    /// Mean and SD of a channel (after the window).
    pub fn stats(&self, c: usize) -> (f64, f64) {
        (self.mean[c], self.sd[c])
    }

    pub fn learning(&self) -> bool {
        self.seen < self.window
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detector_finds_known_crossings_after_its_window() {
        let mut d = Detector::new(1, 100, 3.0, Polarity::Positive);
        let mut spikes = Vec::new();
        let mut found = Vec::new();
        // ±1 alternating baseline: mean 0, SD 1. Then crossings at known samples.
        for k in 0..300u64 {
            let x = if k < 100 {
                if k % 2 == 0 { 1.0 } else { -1.0 }
            } else if k == 150 || k == 151 || k == 200 {
                5.0
            } else if k == 250 {
                -5.0
            } else {
                0.0
            };
            d.push(&[x], &mut spikes);
            if !spikes.is_empty() {
                found.push(k);
            }
        }
        // 150–151 is one crossing (it stays beyond); 250 is downward.
        assert_eq!(found, vec![150, 200]);
        let mut both = Detector::new(1, 2, 1.0, Polarity::Both);
        let mut n = 0;
        for x in [1.0, -1.0, 0.0, 3.0, 0.0, -3.0, 0.0] {
            both.push(&[x], &mut spikes);
            n += spikes.len();
        }
        assert_eq!(n, 2);
    }
}
