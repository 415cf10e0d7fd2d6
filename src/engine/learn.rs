//! Long-term plasticity as the engines use it: pair-based spike-timing-dependent plasticity
//! (STDP) on every synapse of an excitatory cell, built once from `[plasticity.stdp]` and the
//! network's synapses. The stage that applies it is four kernels, each a WGSL shader and a CPU
//! function of the same name (`shaders/learn_*.wgsl`, [`super::cpu::learn`]):
//! `learn_arrivals` (depression at the presynaptic spikes arriving this step), `learn_spikes`
//! (potentiation at this step's postsynaptic spikes), `learn_queue` (this step's excitatory
//! spikes queued, synapse by synapse, for the step each arrives in) and `learn_scale`
//! (homeostatic scaling, at the end of each period only).
//!
//! **Timing at the synapse.** A presynaptic spike of step s counts at the synapse when it
//! arrives, at step s + d (d: the synapse's axonal delay, ms), the step whose ring slot it was
//! added to. Each step t, after `deliver`, `learn` first takes the arrivals of step t
//! (depression against the postsynaptic cell's spikes before t), then the postsynaptic spikes
//! of step t (potentiation against the arrivals up to t, this step's included: an input that
//! arrives in the step its target fires took part in the firing, Δ = 0). Pairs Δ ≥
//! [`STDP_WINDOW`] ms apart are not counted.
//!
//! **Numbers.** Traces are f32 and decay by a table of e^(−Δ/τ) for Δ = 0 … window − 1 built
//! here in f64 and rounded once, so every engine multiplies the same f32 values; a change is
//! `i32(amplitude · trace [· bound factor])` in the weights' fixed point (2⁻¹⁶ current units,
//! truncated toward 0), and the weight is clamped to [0, w_max]. Each synapse changes at most
//! once per phase of a step (one arrival per step, one postsynaptic cell), so the result does
//! not depend on the order of spikes or synapses, nor on the thread count — nor on the order in
//! which the GPU's atomics queue the arrivals. A change is capped at w_max before it is made an
//! integer (`min(dw, w_max)`: the same result as an unbounded change, clamped, without an
//! integer overflow the GPU could not saturate). Scaling multiplies by reciprocals made on the
//! host (no division, which WGSL does not round exactly).

use super::structs::{
    CURRENT_SCALE, LearnParams, PAIRING_ALL_TO_ALL, PAIRING_NEAREST, RULE_ADDITIVE,
    RULE_MULTIPLICATIVE, STDP_WINDOW,
};
use crate::scene::{Stdp, StdpPairing, StdpRule};

/// STDP of one network, in the engines' units.
#[derive(Debug, Clone, PartialEq)]
pub struct Learning {
    pub rule: StdpRule,
    pub pairing: StdpPairing,
    /// a_plus · w_max and a_minus · w_max in fixed point (2⁻¹⁶).
    pub amp_plus: f32,
    pub amp_minus: f32,
    /// e^(−Δ/τ+) and e^(−Δ/τ−) for Δ = 0 … [`STDP_WINDOW`] − 1 ms.
    pub decay_plus: Vec<f32>,
    pub decay_minus: Vec<f32>,
    /// The bound in fixed point, and 1 / it (for the multiplicative rule's factors).
    pub w_max: i32,
    pub w_max_f: f32,
    pub inv_w_max: f32,
    /// Whether each neuron's outgoing synapses are plastic (it is excitatory).
    pub plastic: Vec<bool>,
    /// The plastic synapses into each neuron: `in_syn[in_ptr[j]..in_ptr[j + 1]]` are their
    /// indices in the CSR arrays, in increasing order.
    pub in_ptr: Vec<u32>,
    pub in_syn: Vec<u32>,
    /// Homeostatic scaling, where it is on.
    pub scaling: Option<Scaling>,
}

/// Homeostatic synaptic scaling in the engines' units: every `period` steps, each neuron's
/// rate r (spikes per step, its count over the period averaged with weight `keep` on the old
/// value) scales the plastic synapses onto it by 1 + gain·(target − r)/target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling {
    pub period: u32,
    /// 1 / period.
    pub inv_period: f32,
    /// The target rate, spikes per step, and 1 / it.
    pub target: f32,
    pub inv_target: f32,
    /// e^(−period/τ): the old average's weight, and 1 − it, the new count's.
    pub keep: f32,
    pub fresh: f32,
    pub gain: f32,
}

/// e^(−Δ/τ) for Δ = 0 … [`STDP_WINDOW`] − 1, computed in f64 and rounded once.
fn decays(tau_ms: f64) -> Vec<f32> {
    (0..STDP_WINDOW)
        .map(|d| (-(d as f64) / tau_ms).exp() as f32)
        .collect()
}

impl Learning {
    /// STDP of the network with these synapses (CSR `row_ptr`, `syn` = target | delay << 24)
    /// and cell kinds, or `None` where `stdp.enabled` is off.
    pub fn new(stdp: &Stdp, row_ptr: &[u32], syn: &[u32], excitatory: &[bool]) -> Option<Self> {
        if !stdp.enabled {
            return None;
        }
        let n = excitatory.len();
        let mut count = vec![0u32; n + 1];
        for (i, &exc) in excitatory.iter().enumerate() {
            if exc {
                for &td in &syn[row_ptr[i] as usize..row_ptr[i + 1] as usize] {
                    count[(td & 0x00ff_ffff) as usize + 1] += 1;
                }
            }
        }
        for j in 0..n {
            count[j + 1] += count[j];
        }
        let in_ptr = count.clone();
        let mut in_syn = vec![0u32; in_ptr[n] as usize];
        let mut next = count;
        for (i, &exc) in excitatory.iter().enumerate() {
            if exc {
                for k in row_ptr[i]..row_ptr[i + 1] {
                    let j = (syn[k as usize] & 0x00ff_ffff) as usize;
                    in_syn[next[j] as usize] = k;
                    next[j] += 1;
                }
            }
        }
        let w_max = (stdp.w_max * CURRENT_SCALE as f64).round() as i32;
        let scale = stdp.w_max * CURRENT_SCALE as f64;
        Some(Learning {
            rule: stdp.rule,
            pairing: stdp.pairing,
            amp_plus: (stdp.a_plus * scale) as f32,
            amp_minus: (stdp.a_minus * scale) as f32,
            decay_plus: decays(stdp.tau_plus_ms),
            decay_minus: decays(stdp.tau_minus_ms),
            w_max,
            w_max_f: w_max as f32,
            inv_w_max: (1.0 / w_max as f64) as f32,
            plastic: excitatory.to_vec(),
            in_ptr,
            in_syn,
            scaling: stdp.scaling.then(|| {
                let period = (stdp.scaling_period_s * 1000.0).round().max(1.0);
                let target = stdp.scaling_target_hz / 1000.0;
                let keep = (-period / (stdp.scaling_tau_s * 1000.0)).exp() as f32;
                Scaling {
                    period: period as u32,
                    inv_period: (1.0 / period) as f32,
                    target: target as f32,
                    inv_target: (1.0 / target) as f32,
                    keep,
                    fresh: 1.0 - keep,
                    gain: stdp.scaling_gain as f32,
                }
            }),
        })
    }
}

impl Learning {
    /// Whether step `t` ends a scaling period (`learn_scale` runs after it).
    pub fn scales_at(&self, t: u32) -> bool {
        self.scaling
            .is_some_and(|h| t.wrapping_add(1).is_multiple_of(h.period))
    }

    /// The learn kernels' parameters of this culture, for an arrival queue of `queue_slots` lists of `queue_cap`
    /// entries.
    pub fn params(&self, queue_slots: u32, queue_cap: u32) -> LearnParams {
        let mut decay = [[0f32; 4]; STDP_WINDOW / 2];
        for (k, &x) in self.decay_plus.iter().chain(&self.decay_minus).enumerate() {
            decay[k / 4][k % 4] = x;
        }
        let h = self.scaling;
        LearnParams {
            enabled: 1,
            _pad: [0; 3],
            rule: match self.rule {
                StdpRule::Additive => RULE_ADDITIVE,
                StdpRule::Multiplicative => RULE_MULTIPLICATIVE,
            },
            pairing: match self.pairing {
                StdpPairing::Nearest => PAIRING_NEAREST,
                StdpPairing::AllToAll => PAIRING_ALL_TO_ALL,
            },
            w_max: self.w_max,
            w_max_f: self.w_max_f,
            amp_plus: self.amp_plus,
            amp_minus: self.amp_minus,
            inv_w_max: self.inv_w_max,
            queue_slots,
            queue_cap,
            scale_period: h.map_or(0, |h| h.period),
            target_rate: h.map_or(0.0, |h| h.target),
            inv_target: h.map_or(0.0, |h| h.inv_target),
            keep: h.map_or(0.0, |h| h.keep),
            fresh: h.map_or(0.0, |h| h.fresh),
            gain: h.map_or(0.0, |h| h.gain),
            inv_period: h.map_or(0.0, |h| h.inv_period),
            decay,
        }
    }
}
