//! Stimulation artefacts as an MEA amplifier records them. A stimulated step of pad p with
//! amplitude a (mV, the stimulus as the engine injects it) drives the pad with a biphasic pulse
//! filling the step, negative phase first (current-controlled stimulation, the order the MEA
//! manual advises for TiN electrodes), of P = `readout.artefact_uv_per_mv`·|a| µV — far beyond
//! the amplifier's range, so the pad saturates. After the pulse the electrode's residual
//! polarisation, P/2, recovers exponentially with τ = `readout.artefact_recovery_ms` (0.6 ms:
//! the pad stays at the rail for about 1.2 ms and is back within noise about 5 ms after the
//! pulse, inside the 1–4 ms at the rail and 0.5–2 ms of return reported for MEAs).
//!
//! Other electrodes see the pulse through the medium, scaled by (r/d)², r the stimulating
//! pad's radius (15 µm) and d the distance between the pads: about 0.6 % 200 µm away, a bump
//! of a few hundred µV during the pulse that decays with τ = 0.2 ms after it. One pad's pickup
//! on a far electrode is below the noise, but the pickups of pads pulsing together add up: a
//! pattern of many pads puts 0.4–1.7 mV on electrodes far from all of them. Clipping at
//! ±`readout.range_uv` is the readout's, after the sum. The ground truth's windows are the
//! summed raw signal's (above 5 σ of the noise to back within 1 σ); a filter rings past them.

use crate::scene::Readout;

/// Neighbour couplings below this are dropped.
const COUPLING_FLOOR: f32 = 1e-4;
/// Residual polarisation after a pulse, as a share of the pulse.
const RESIDUAL: f32 = 0.5;
/// Recovery of the pickup on other electrodes, ms.
const NEAR_RECOVERY_MS: f32 = 0.2;

/// One artefact, for the ground truth: an electrode, the pulse's start, the end of the
/// electrode's saturation and of its recovery (back within the noise's RMS), s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArtefactWindow {
    pub electrode: usize,
    pub start_s: f64,
    pub saturated_until_s: Option<f64>,
    pub end_s: f64,
}

/// The artefacts' residuals and pulses on ([`StimArtefacts::save_state`]).
#[derive(Debug, Clone)]
pub struct ArtefactState {
    residual_self: Vec<f32>,
    residual_near: Vec<f32>,
    pulse_from: Vec<Option<(u64, f32)>>,
    active: bool,
}

#[derive(Debug, Clone)]
pub struct StimArtefacts {
    pads: usize,
    gain: f32,
    range_uv: f32,
    decay_self: f32,
    decay_near: f32,
    tau_self_ms: f64,
    /// Couplings in CSR form: pulses on pad p reach `target[start[p]..start[p + 1]]`.
    start: Vec<u32>,
    target: Vec<u32>,
    coupling: Vec<f32>,
    residual_self: Vec<f32>,
    residual_near: Vec<f32>,
    /// Step each pad's current pulse began (None: not pulsing) and its largest |P|.
    pulse_from: Vec<Option<(u64, f32)>>,
    reference: Option<usize>,
    active: bool,
    /// The noise RMS per electrode, µV (where an artefact's recovery ends).
    noise_uv: Vec<f32>,
    pub windows: Vec<ArtefactWindow>,
    /// Whether `windows` are kept (for a ground truth); off, none is made and memory stays
    /// bounded however long the run.
    pub keep_windows: bool,
    /// Where this step's windows begin in `windows`.
    mark: usize,
}

impl StimArtefacts {
    /// The artefacts of readout `r` on pads at `pos_um` of radius `radius_um` (the reference
    /// pad, if any, records none), `noise_uv` each electrode's noise RMS.
    pub fn new(
        pos_um: &[glam::Vec2],
        radius_um: f32,
        reference: Option<usize>,
        r: &Readout,
        noise_uv: Vec<f32>,
    ) -> StimArtefacts {
        let (gain_uv_per_mv, recovery_ms) = (r.artefact_uv_per_mv, r.artefact_recovery_ms);
        let (rate, range_uv) = (r.rate_hz(), r.range_uv);
        let pads = pos_um.len();
        let (mut start, mut target, mut coupling) = (vec![0u32], Vec::new(), Vec::new());
        for (p, &pp) in pos_um.iter().enumerate() {
            for (e, &pe) in pos_um.iter().enumerate() {
                if Some(e) == reference {
                    continue;
                }
                let c = if e == p {
                    1.0
                } else {
                    (radius_um / pp.distance(pe).max(radius_um)).powi(2)
                };
                if c >= COUPLING_FLOOR {
                    target.push(e as u32);
                    coupling.push(c);
                }
            }
            start.push(target.len() as u32);
        }
        let per_sample = |tau_ms: f64| (-1000.0 / (tau_ms * rate)).exp() as f32;
        StimArtefacts {
            pads,
            gain: gain_uv_per_mv as f32,
            range_uv: range_uv as f32,
            decay_self: per_sample(recovery_ms),
            decay_near: per_sample(NEAR_RECOVERY_MS as f64),
            tau_self_ms: recovery_ms,
            start,
            target,
            coupling,
            residual_self: vec![0.0; pads],
            residual_near: vec![0.0; pads],
            pulse_from: vec![None; pads],
            reference,
            active: false,
            noise_uv,
            windows: Vec::new(),
            keep_windows: true,
            mark: 0,
        }
    }

    /// The artefact windows of the pulses that end at step `end` (exclusive): `closing` holds
    /// each pad's (pad, first step, largest |P| µV). Pickups of pads pulsing together add up on
    /// every electrode before its saturation and recovery are found, so a far electrode that
    /// sees many small pickups at once gets the window its summed signal needs.
    fn close_pulses(&mut self, closing: &[(usize, u64, f32)], end: u64) {
        let pads = self.pads;
        let mut own = vec![0.0f64; pads];
        let mut near = vec![0.0f64; pads];
        let mut from = vec![u64::MAX; pads];
        for &(p, first, p_uv) in closing {
            for k in self.start[p] as usize..self.start[p + 1] as usize {
                let e = self.target[k] as usize;
                if e == p {
                    own[e] += p_uv as f64;
                } else {
                    near[e] += (self.coupling[k] * p_uv) as f64;
                }
                from[e] = from[e].min(first);
            }
        }
        let (tau_own, tau_near) = (self.tau_self_ms, NEAR_RECOVERY_MS as f64);
        let range = self.range_uv as f64;
        let end_ms = end as f64;
        for e in 0..pads {
            let pulse = own[e] + near[e];
            let floor = self.noise_uv[e].max(0.1) as f64;
            // Only what rises above the detector's 5 σ is an artefact a sorter sees.
            if from[e] == u64::MAX || pulse < 5.0 * floor {
                continue;
            }
            let (r_own, r_near) = (RESIDUAL as f64 * own[e], RESIDUAL as f64 * near[e]);
            let residual = |t: f64| r_own * (-t / tau_own).exp() + r_near * (-t / tau_near).exp();
            let saturated_until_s =
                (pulse > range).then(|| (end_ms + time_below(&residual, range)) / 1000.0);
            let w = ArtefactWindow {
                electrode: e,
                start_s: from[e] as f64 / 1000.0,
                saturated_until_s,
                end_s: (end_ms + time_below(&residual, floor)) / 1000.0,
            };
            // A pulse still running on another pad of the same start makes one window.
            match self.windows[self.mark..]
                .iter_mut()
                .find(|o| o.electrode == e && o.start_s == w.start_s)
            {
                Some(o) => {
                    o.end_s = o.end_s.max(w.end_s);
                    o.saturated_until_s = match (o.saturated_until_s, w.saturated_until_s) {
                        (Some(a), Some(b)) => Some(a.max(b)),
                        (a, b) => a.or(b),
                    };
                }
                None => self.windows.push(w),
            }
        }
    }

    /// Add step `t`'s artefacts (`stim`: each pad's stimulus amplitude this step) to `block`
    /// (`n × pads` µV).
    pub fn add(&mut self, t: u64, stim: &[f32], n: usize, block: &mut [f32]) {
        let pads = self.pads;
        let any = stim.iter().any(|&s| s != 0.0);
        self.mark = self.windows.len();
        let mut closing = Vec::new();
        for p in 0..pads {
            let s = stim.get(p).copied().unwrap_or(0.0);
            match (s != 0.0, self.pulse_from[p]) {
                (true, None) => self.pulse_from[p] = Some((t, self.gain * s.abs())),
                (true, Some((from, big))) => {
                    self.pulse_from[p] = Some((from, big.max(self.gain * s.abs())))
                }
                (false, Some((from, big))) => {
                    closing.push((p, from, big));
                    self.pulse_from[p] = None;
                }
                (false, None) => {}
            }
        }
        if !closing.is_empty() && self.keep_windows {
            self.close_pulses(&closing, t);
        }
        if !any && !self.active {
            return;
        }
        let half = n / 2;
        for j in 0..n {
            let row = &mut block[j * pads..(j + 1) * pads];
            for p in 0..pads {
                let s = stim.get(p).copied().unwrap_or(0.0);
                let (a, b) = (self.start[p] as usize, self.start[p + 1] as usize);
                if s != 0.0 {
                    let amp = self.gain * s.abs();
                    let v = if j < half { -amp } else { amp };
                    for k in a..b {
                        row[self.target[k] as usize] += self.coupling[k] * v;
                    }
                    if j + 1 == n {
                        // The reference pad records nothing, its own residual included.
                        if Some(p) != self.reference {
                            self.residual_self[p] = RESIDUAL * amp;
                        }
                        self.residual_near[p] = RESIDUAL * amp;
                    }
                } else {
                    // Each residual until it is below a thousandth of a µV: the pad's own
                    // (τ 0.6 ms) on the pad alone, the neighbours' (τ 0.2 ms, gone 3 times
                    // sooner) over every target.
                    if self.residual_self[p] != 0.0 {
                        self.residual_self[p] *= self.decay_self;
                        row[p] += self.residual_self[p];
                        if self.residual_self[p].abs() < 1e-3 {
                            self.residual_self[p] = 0.0;
                        }
                    }
                    if self.residual_near[p] != 0.0 {
                        self.residual_near[p] *= self.decay_near;
                        let r = self.residual_near[p];
                        for k in a..b {
                            let e = self.target[k] as usize;
                            if e != p {
                                row[e] += self.coupling[k] * r;
                            }
                        }
                        if r.abs() < 1e-3 {
                            self.residual_near[p] = 0.0;
                        }
                    }
                }
            }
        }
        self.active = self.residual_self.iter().any(|&r| r != 0.0)
            || self.residual_near.iter().any(|&r| r != 0.0);
    }

    /// Close the pulses still running at the end of the run (step `t`, the next step).
    /// The state the next step starts from (the ground truth's windows are not in it: a run
    /// that keeps them writes files, and cannot go back).
    pub fn save_state(&self) -> ArtefactState {
        ArtefactState {
            residual_self: self.residual_self.clone(),
            residual_near: self.residual_near.clone(),
            pulse_from: self.pulse_from.clone(),
            active: self.active,
        }
    }

    pub fn restore_state(&mut self, s: &ArtefactState) {
        self.residual_self.copy_from_slice(&s.residual_self);
        self.residual_near.copy_from_slice(&s.residual_near);
        self.pulse_from.copy_from_slice(&s.pulse_from);
        self.active = s.active;
    }

    pub fn finish(&mut self, t: u64) {
        self.mark = self.windows.len();
        let closing: Vec<_> = (0..self.pads)
            .filter_map(|p| self.pulse_from[p].take().map(|(from, big)| (p, from, big)))
            .collect();
        if !closing.is_empty() && self.keep_windows {
            self.close_pulses(&closing, t);
        }
    }
}

/// The time (ms) after which the decreasing `residual` stays at or below `level`: 0 where it
/// starts there, else found by bisection to 1 ns.
fn time_below(residual: &dyn Fn(f64) -> f64, level: f64) -> f64 {
    if residual(0.0) <= level {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    while residual(hi) > level {
        hi *= 2.0;
    }
    while hi - lo > 1e-6 {
        let mid = 0.5 * (lo + hi);
        if residual(mid) > level {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    #[test]
    fn a_pulse_saturates_its_pad_recovers_and_barely_touches_far_pads() {
        let pos = [
            Vec2::new(0.0, 0.0),
            Vec2::new(200.0, 0.0),
            Vec2::new(2000.0, 0.0),
        ];
        let r = Readout {
            artefact_uv_per_mv: 3000.0,
            artefact_recovery_ms: 0.6,
            sample_rate_hz: 25_000.0,
            range_uv: 6000.0,
            ..Readout::default()
        };
        let mut a = StimArtefacts::new(&pos, 15.0, None, &r, vec![3.0; 3]);
        let mut trace = vec![Vec::new(); 3];
        let mut block = vec![0.0f32; 25 * 3];
        for t in 0..10u64 {
            block.fill(0.0);
            let stim = if t == 2 { [30.0, 0.0, 0.0] } else { [0.0; 3] };
            a.add(t, &stim, 25, &mut block);
            for j in 0..25 {
                for e in 0..3 {
                    trace[e].push(block[j * 3 + e]);
                }
            }
        }
        a.finish(10);
        // Pulse: step 2 = samples 50..75, negative then positive.
        assert_eq!(trace[0][50], -90_000.0);
        assert_eq!(trace[0][74], 90_000.0);
        assert!(trace[0][..50].iter().all(|&v| v == 0.0));
        // Recovery: decays monotonically, within 3 µV 6 ms after the pulse.
        assert!(trace[0][75] > 0.0 && trace[0][76] < trace[0][75]);
        assert!(trace[0][75 + 150] < 3.0, "{}", trace[0][75 + 150]);
        let near = trace[1][50].abs();
        assert!((400.0..700.0).contains(&near), "{near}");
        assert!(trace[2][50].abs() < 10.0);
        // Windows: the pad (saturated) and its neighbour; not the far pad.
        let w: Vec<_> = a.windows.iter().map(|w| w.electrode).collect();
        assert_eq!(w, vec![0, 1]);
        let own = a.windows[0];
        assert_eq!(own.start_s, 0.002);
        let sat = own.saturated_until_s.unwrap();
        assert!((0.0041..0.0045).contains(&sat), "{sat}");
        assert!((0.0085..0.009).contains(&own.end_s), "{}", own.end_s);
    }

    #[test]
    fn pickups_of_pads_pulsing_together_add_up_to_a_window_none_of_them_makes_alone() {
        // Electrode 0 and four pads 1000 µm from it: each pad's pickup there is
        // 3000 µV/mV · 10 mV · (15/1000)² ≈ 6.8 µV, under 5 σ (15 µV); four of them are 27 µV.
        let mut pos = vec![Vec2::ZERO];
        for k in 0..4 {
            let a = k as f32 * std::f32::consts::FRAC_PI_2;
            pos.push(1000.0 * Vec2::new(a.cos(), a.sin()));
        }
        let r = Readout {
            artefact_uv_per_mv: 3000.0,
            sample_rate_hz: 25_000.0,
            ..Readout::default()
        };
        let windows_on_0 = |pulsing: usize| {
            let mut a = StimArtefacts::new(&pos, 15.0, None, &r, vec![3.0; 5]);
            let mut block = vec![0.0f32; 25 * 5];
            let mut stim = [0.0f32; 5];
            stim[1..1 + pulsing].fill(10.0);
            a.add(3, &stim, 25, &mut block);
            a.add(4, &[0.0; 5], 25, &mut block);
            a.windows.iter().filter(|w| w.electrode == 0).count()
        };
        assert_eq!(windows_on_0(1), 0);
        assert_eq!(windows_on_0(4), 1);
    }

    #[test]
    fn without_a_ground_truth_no_window_accumulates() {
        let pos = [Vec2::ZERO, Vec2::new(200.0, 0.0)];
        let r = Readout {
            sample_rate_hz: 25_000.0,
            ..Readout::default()
        };
        let mut a = StimArtefacts::new(&pos, 15.0, None, &r, vec![3.0; 2]);
        a.keep_windows = false;
        let mut block = vec![0.0f32; 25 * 2];
        for t in 0..1000u64 {
            let stim = if t % 100 == 0 { [30.0, 0.0] } else { [0.0; 2] };
            a.add(t, &stim, 25, &mut block);
        }
        a.finish(1000);
        assert!(a.windows.is_empty());
    }
}
