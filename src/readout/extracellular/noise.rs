//! The noise every electrode records, counter-based (drawn from (seed, channel, sample), so
//! both engines and any batch size give the same samples):
//!
//! - **white** (thermal and amplifier noise), independent per electrode;
//! - **background**: the activity of the cells a model culture leaves out (a dish holds tens
//!   of thousands; far cells' spikes merge into a 1/f-like floor, Yang et al. 2009), shared
//!   between neighbouring electrodes. One latent source per electrode site, each white noise
//!   through four one-pole low-passes at 40, 200, 1 000 and 5 000 Hz with gains ∝ f⁻¹ᐟ² (a
//!   1/f spectrum between the corners), mixed into electrode e as b_e = Σ_j K_ej z_j with
//!   K_ej ∝ exp(−d_ej²/2ℓ²), ℓ = `readout.background_length_um`, rows scaled so Σ_j K_ej² = 1.
//!   The covariance between electrodes e and f is then σ_b²·Σ_j K_ej K_fj at every frequency
//!   (stated, and measured in the book: neighbours 200 µm apart share about half the
//!   background at ℓ = 150 µm);
//! - **mains** hum, common to every electrode (`readout.mains_uv`, `readout.mains_hz`).
//!
//! Both RMS keys (`noise_uv_rms`, `background_uv_rms`) are RMS in the 300–3000 Hz spike band,
//! where detection works and where published noise levels are measured: the white noise's
//! per-sample SD is scaled by √((rate/2)/2700), the background's gains by its filters' band
//! power, computed from their frequency response.

use crate::engine::rng;

/// The spike band the noise levels refer to, Hz.
pub const BAND_HZ: [f64; 2] = [300.0, 3000.0];
/// Corners of the background's low-passes, Hz.
const CORNERS_HZ: [f64; 4] = [40.0, 200.0, 1000.0, 5000.0];
/// Kernel entries below this are dropped.
const KERNEL_FLOOR: f64 = 0.05;

/// The background's filter states ([`Noise::save_state`]).
#[derive(Debug, Clone)]
pub struct NoiseState([Vec<f32>; 4]);

/// The noise of every electrode.
#[derive(Debug, Clone)]
pub struct Noise {
    pads: usize,
    rate: f64,
    reference: Option<usize>,
    white_key: (u32, u32),
    back_key: (u32, u32),
    white_sd: f32,
    /// Per pole: feedback a and output gain g·(1 − a).
    poles: [(f32, f32); 4],
    /// Filter states, `pads × 4`.
    /// Each pole's state for every latent source: `state[k][p]` (pole-major, so each pole's
    /// update runs across the sources in SIMD lanes).
    state: [Vec<f32>; 4],
    /// Mixing kernel in CSR form: electrode e sums `kernel[start[e]..start[e + 1]]`.
    start: Vec<u32>,
    source: Vec<u32>,
    weight: Vec<f32>,
    mains_uv: f64,
    mains_hz: f64,
    back_on: bool,
    // Scratch: this step's white and latent draws, `spp × pads`.
    white: Vec<f32>,
    latent: Vec<f32>,
    odd: Vec<f32>,
    /// One sample of the latent sources through their low-passes (scratch).
    mixed: Vec<f32>,
    sd_white: Vec<f32>,
    sd_one: Vec<f32>,
}

/// Band power in `band` Hz of the sum of one-pole low-passes `poles` (a, gain) driven by one
/// unit-variance white input, at `rate` samples per second: (1/π)∫|H(ω)|² dω over the band.
fn band_power(poles: &[(f64, f64)], rate: f64, band: [f64; 2]) -> f64 {
    let steps = 4000;
    let (w1, w2) = (
        std::f64::consts::TAU * band[0] / rate,
        std::f64::consts::TAU * band[1].min(rate / 2.0) / rate,
    );
    let dw = (w2 - w1) / steps as f64;
    let mut sum = 0.0;
    for k in 0..steps {
        let w = w1 + (k as f64 + 0.5) * dw;
        let (mut re, mut im) = (0.0, 0.0);
        for &(a, g) in poles {
            // g·(1 − a) / (1 − a·e^{−jω})
            let (dr, di) = (1.0 - a * w.cos(), a * w.sin());
            let den = dr * dr + di * di;
            re += g * (1.0 - a) * dr / den;
            im -= g * (1.0 - a) * di / den;
        }
        sum += (re * re + im * im) * dw;
    }
    sum / std::f64::consts::PI
}

impl Noise {
    /// The noise of electrodes at `pos_um` (the `reference` records none) at `rate` samples
    /// per second, seeded by `seed`.
    #[allow(clippy::too_many_arguments, reason = "the readout keys, each its own")]
    pub fn new(
        pos_um: &[glam::Vec2],
        reference: Option<usize>,
        rate: f64,
        seed: u64,
        white_uv: f64,
        background_uv: f64,
        length_um: f64,
        mains: (f64, f64),
    ) -> Noise {
        let pads = pos_um.len();
        let white_sd = white_uv * ((rate / 2.0) / (BAND_HZ[1] - BAND_HZ[0])).sqrt();
        let raw: Vec<(f64, f64)> = CORNERS_HZ
            .iter()
            .map(|&f| {
                let a = (-std::f64::consts::TAU * f / rate).exp();
                (a, (CORNERS_HZ[0] / f).sqrt())
            })
            .collect();
        let scale = background_uv / band_power(&raw, rate, BAND_HZ).sqrt();
        let mut poles = [(0.0f32, 0.0f32); 4];
        for (p, &(a, g)) in poles.iter_mut().zip(&raw) {
            *p = (a as f32, (g * scale * (1.0 - a)) as f32);
        }
        let (mut start, mut source, mut weight) = (vec![0u32], Vec::new(), Vec::new());
        for (e, &pe) in pos_um.iter().enumerate() {
            let row: Vec<(usize, f64)> = if Some(e) == reference || length_um <= 0.0 {
                vec![(e, 1.0)]
            } else {
                pos_um
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| Some(j) != reference)
                    .map(|(j, &pj)| {
                        let d = pe.distance(pj) as f64;
                        (j, (-(d * d) / (2.0 * length_um * length_um)).exp())
                    })
                    .filter(|&(_, w)| w >= KERNEL_FLOOR)
                    .collect()
            };
            let norm = row.iter().map(|(_, w)| w * w).sum::<f64>().sqrt();
            for (j, w) in row {
                source.push(j as u32);
                weight.push((w / norm) as f32);
            }
            start.push(source.len() as u32);
        }
        Noise {
            pads,
            rate,
            reference,
            white_key: rng::stream_key(seed, rng::STREAM_EXTRACELLULAR_WHITE),
            back_key: rng::stream_key(seed, rng::STREAM_EXTRACELLULAR_BACKGROUND),
            white_sd: white_sd as f32,
            poles,
            state: std::array::from_fn(|_| vec![0.0; pads]),
            start,
            source,
            weight,
            mains_uv: mains.0,
            mains_hz: mains.1,
            back_on: background_uv > 0.0,
            white: Vec::new(),
            latent: Vec::new(),
            odd: Vec::new(),
            mixed: Vec::new(),
            sd_white: Vec::new(),
            sd_one: Vec::new(),
        }
    }

    /// The background's correlation between electrodes `e` and `f` (Σ_j K_ej K_fj).
    pub fn correlation(&self, e: usize, f: usize) -> f64 {
        let row = |e: usize| {
            let (a, b) = (self.start[e] as usize, self.start[e + 1] as usize);
            self.source[a..b].iter().zip(&self.weight[a..b])
        };
        let mut sum = 0.0;
        for (j, w) in row(e) {
            for (k, v) in row(f) {
                if j == k {
                    sum += (*w as f64) * (*v as f64);
                }
            }
        }
        sum
    }

    /// Normal draws (scaled by `sd`) for `lanes` channels × `n` samples of step `t` under `key`
    /// (sample-major): samples 2p and 2p + 1 of channel c are the pair of counter
    /// (p·lanes + c, t), drawn on the engine's SIMD noise path.
    #[allow(clippy::too_many_arguments, reason = "scratch buffers passed in")]
    fn draw(
        key: (u32, u32),
        lanes: usize,
        n: usize,
        t: u64,
        sd: f32,
        ones: &mut Vec<f32>,
        odd: &mut Vec<f32>,
        out: &mut Vec<f32>,
    ) {
        let pairs = n.div_ceil(2);
        let len = pairs * lanes;
        if ones.len() != len {
            *ones = vec![sd; len];
        }
        out.resize(2 * len, 0.0);
        odd.resize(len, 0.0);
        // `out` holds the even samples' rows at rows 0, 2, 4, ... once interleaved below.
        let (even, _) = out.split_at_mut(len);
        crate::engine::cpu::normal_pairs(key, t as u32, ones, even, odd);
        // Interleave rows in place, from the last pair back: even row p → row 2p, odd → 2p + 1.
        for p in (0..pairs).rev() {
            out.copy_within(p * lanes..(p + 1) * lanes, 2 * p * lanes);
            out[(2 * p + 1) * lanes..(2 * p + 2) * lanes]
                .copy_from_slice(&odd[p * lanes..(p + 1) * lanes]);
        }
        out.truncate(n * lanes);
    }

    /// The state the next step starts from (the draws are counter-based: only the
    /// background's low-passes remember).
    pub fn save_state(&self) -> NoiseState {
        NoiseState(self.state.clone())
    }

    pub fn restore_state(&mut self, s: &NoiseState) {
        for (st, saved) in self.state.iter_mut().zip(&s.0) {
            st.copy_from_slice(saved);
        }
    }

    /// Add the noise of the `n` samples of step `t` (`block`: `n × pads`, µV; sample j of step t
    /// is global sample t·n + j).
    pub fn add(&mut self, t: u64, n: usize, block: &mut [f32]) {
        let pads = self.pads;
        if self.white_sd > 0.0 {
            Self::draw(
                self.white_key,
                pads,
                n,
                t,
                self.white_sd,
                &mut self.sd_white,
                &mut self.odd,
                &mut self.white,
            );
            for (x, w) in block.iter_mut().zip(&self.white) {
                *x += w;
            }
        }
        if self.back_on {
            Self::draw(
                self.back_key,
                pads,
                n,
                t,
                1.0,
                &mut self.sd_one,
                &mut self.odd,
                &mut self.latent,
            );
            // Latent sources through their low-passes, in place.
            for j in 0..n {
                let row = &mut self.latent[j * pads..(j + 1) * pads];
                self.mixed.clear();
                self.mixed.resize(pads, 0.0);
                for (st, &(a, g)) in self.state.iter_mut().zip(&self.poles) {
                    for ((s, &x), y) in st.iter_mut().zip(row.iter()).zip(self.mixed.iter_mut()) {
                        *s = a * *s + x;
                        *y += g * *s;
                    }
                }
                row.copy_from_slice(&self.mixed);
                let out = &mut block[j * pads..(j + 1) * pads];
                for (e, o) in out.iter_mut().enumerate() {
                    let (a, b) = (self.start[e] as usize, self.start[e + 1] as usize);
                    let mut sum = 0.0;
                    for (&src, &w) in self.source[a..b].iter().zip(&self.weight[a..b]) {
                        sum += w * row[src as usize];
                    }
                    *o += sum;
                }
            }
        }
        if self.mains_uv > 0.0 {
            for j in 0..n {
                let g = t * n as u64 + j as u64 + 1;
                let v = (self.mains_uv
                    * (std::f64::consts::TAU * self.mains_hz * g as f64 / self.rate).sin())
                    as f32;
                for x in &mut block[j * pads..(j + 1) * pads] {
                    *x += v;
                }
            }
        }
        if let Some(r) = self.reference {
            for j in 0..n {
                block[j * pads + r] = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    fn rms_in_band(x: &[f64], rate: f64) -> f64 {
        use biquad::{Biquad, Coefficients, DirectForm2Transposed, ToHertz, Type};
        let q = std::f64::consts::FRAC_1_SQRT_2;
        let mut hp = DirectForm2Transposed::<f64>::new(
            Coefficients::from_params(Type::HighPass, rate.hz(), BAND_HZ[0].hz(), q).unwrap(),
        );
        let mut lp = DirectForm2Transposed::<f64>::new(
            Coefficients::from_params(Type::LowPass, rate.hz(), BAND_HZ[1].hz(), q).unwrap(),
        );
        let y: Vec<f64> = x.iter().map(|&v| lp.run(hp.run(v))).collect();
        let y = &y[y.len() / 10..];
        (y.iter().map(|v| v * v).sum::<f64>() / y.len() as f64).sqrt()
    }

    fn record(noise: &mut Noise, steps: u64, spp: usize) -> Vec<Vec<f64>> {
        let pads = noise.pads;
        let mut ch = vec![Vec::new(); pads];
        let mut block = vec![0.0f32; spp * pads];
        for t in 0..steps {
            block.fill(0.0);
            noise.add(t, spp, &mut block);
            for j in 0..spp {
                for (e, c) in ch.iter_mut().enumerate() {
                    c.push(block[j * pads + e] as f64);
                }
            }
        }
        ch
    }

    #[test]
    fn band_rms_is_what_the_keys_say() {
        let pos = [Vec2::new(0.0, 0.0), Vec2::new(5000.0, 0.0)];
        for (white, back) in [(2.0, 0.0), (0.0, 3.0), (2.0, 2.0)] {
            let mut n = Noise::new(&pos, None, 25_000.0, 7, white, back, 150.0, (0.0, 0.0));
            let ch = record(&mut n, 4000, 25);
            let want = (white * white + back * back).sqrt();
            // A second-order Butterworth passes a little outside the band: within 12 %.
            let got = rms_in_band(&ch[0], 25_000.0);
            assert!(
                (got / want - 1.0).abs() < 0.12,
                "{white} {back}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn neighbours_share_the_background_as_stated() {
        let pos = [
            Vec2::new(0.0, 0.0),
            Vec2::new(200.0, 0.0),
            Vec2::new(3000.0, 0.0),
        ];
        let mut n = Noise::new(&pos, None, 25_000.0, 3, 0.0, 3.0, 150.0, (0.0, 0.0));
        let stated = n.correlation(0, 1);
        assert!((0.3..0.8).contains(&stated), "{stated}");
        assert!(n.correlation(0, 2).abs() < 1e-9);
        let ch = record(&mut n, 4000, 25);
        let corr = |a: &[f64], b: &[f64]| {
            let m = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
            let (ma, mb) = (m(a), m(b));
            let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
            let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
            let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
            cov / (va * vb).sqrt()
        };
        let measured = corr(&ch[0], &ch[1]);
        assert!((measured - stated).abs() < 0.08, "{measured} vs {stated}");
        assert!(corr(&ch[0], &ch[2]).abs() < 0.08);
    }

    #[test]
    fn the_same_samples_whatever_the_batching() {
        let pos = [Vec2::new(0.0, 0.0), Vec2::new(200.0, 0.0)];
        let mut a = Noise::new(&pos, Some(1), 10_000.0, 9, 2.0, 2.0, 150.0, (1.0, 50.0));
        let mut b = a.clone();
        let ra = record(&mut a, 20, 10);
        let mut rb = record(&mut b, 10, 10);
        let more = record(&mut b, 0, 10);
        assert!(more[0].is_empty());
        // b continues from step 10 on its own state.
        let mut block = vec![0.0f32; 20];
        for t in 10..20 {
            block.fill(0.0);
            b.add(t, 10, &mut block);
            for j in 0..10 {
                rb[0].push(block[j * 2] as f64);
                rb[1].push(block[j * 2 + 1] as f64);
            }
        }
        assert_eq!(ra, rb);
        assert!(ra[1].iter().all(|&v| v == 0.0), "the reference is flat");
    }
}
