//! The `learn` stage on the CPU: pair-based STDP of the excitatory cells' synapses, timed at
//! the synapse (see [`crate::engine::learn`] for the rule, its conventions and its numbers).
//! It runs after `deliver`, as four kernels, each the twin of `shaders/<name>.wgsl`: the
//! arrivals of this step (depression, [`learn_arrivals`]), this step's postsynaptic spikes
//! (potentiation, [`learn_spikes`]), this step's excitatory spikes queued, synapse by synapse,
//! for the step each will arrive in ([`learn_queue`]), and at the end of each scaling period
//! [`learn_scale`]. Work is proportional to synaptic events, as `deliver`'s.

use crate::engine::{Learning, SimParams, StepParams};
use crate::scene::{StdpPairing, StdpRule};

/// "No spike yet" in the step fields.
pub const NEVER: u32 = u32::MAX;

/// The state STDP adds to an engine: the learned weights and the traces.
#[derive(Debug, Clone, PartialEq)]
pub struct Plastic {
    /// Every synapse's weight (the network's at the start), fixed point 2⁻¹⁶.
    pub weights: Vec<i32>,
    /// Per synapse: the step of the latest arrival ([`NEVER`] before the first) and the
    /// presynaptic trace then.
    pub arrival: Vec<u32>,
    pub pre_trace: Vec<f32>,
    /// Per neuron: the step of its latest spike ([`NEVER`] before the first) and the
    /// postsynaptic trace then.
    pub last_post: Vec<u32>,
    pub post_trace: Vec<f32>,
    /// The synapses whose presynaptic spike arrives at step t, in list t mod ring_slots (the
    /// delays are shorter than the ring), in the order they were queued.
    pub arrivals: Vec<Vec<u32>>,
    /// Homeostatic scaling: each neuron's spikes in the current period, and its average rate
    /// (spikes per step; the target before the first period).
    pub count: Vec<u32>,
    pub rate: Vec<f32>,
}

impl Plastic {
    /// Nothing learned yet: the grown weights, no spikes, every rate at the scaling's target.
    pub fn new(learning: &Learning, weights: &[i32], n: usize, ring_slots: u32) -> Plastic {
        let rate0 = learning.scaling.map_or(0.0, |h| h.target);
        Plastic {
            weights: weights.to_vec(),
            arrival: vec![NEVER; weights.len()],
            pre_trace: vec![0.0; weights.len()],
            last_post: vec![NEVER; n],
            post_trace: vec![0.0; n],
            arrivals: vec![Vec::new(); ring_slots as usize],
            count: vec![0; n],
            rate: vec![rate0; n],
        }
    }
}

impl Plastic {
    /// This state with each arrival list in increasing synapse order: the lists' order does
    /// not change what is learned (each synapse arrives at most once per step), and a saved
    /// state is then the same whichever engine, thread count or queue order made it.
    pub fn canonical(&self) -> Plastic {
        let mut c = self.clone();
        for list in &mut c.arrivals {
            list.sort_unstable();
        }
        c
    }
}

/// A trace last set at step `then` (to `value`), seen at step `t`: decayed by the table, 0
/// beyond the window or before any spike.
#[inline(always)]
fn trace_at(value: f32, then: u32, t: u32, decay: &[f32]) -> f32 {
    if then == NEVER {
        return 0.0;
    }
    match decay.get(t.wrapping_sub(then) as usize) {
        Some(&k) => value * k,
        None => 0.0,
    }
}

/// The trace after a spike: reset to 1 (nearest pairs) or 1 added (all pairs).
#[inline(always)]
fn bumped(pairing: StdpPairing, seen: f32) -> f32 {
    match pairing {
        StdpPairing::Nearest => 1.0,
        StdpPairing::AllToAll => seen + 1.0,
    }
}

/// Depression of weight `w` by a pair with postsynaptic trace `y`.
#[inline(always)]
fn depressed(l: &Learning, w: i32, y: f32) -> i32 {
    let dw = match l.rule {
        StdpRule::Additive => l.amp_minus * y,
        StdpRule::Multiplicative => (l.amp_minus * y) * (w as f32 * l.inv_w_max),
    };
    w.saturating_sub(dw.min(l.w_max_f) as i32).clamp(0, l.w_max)
}

/// Potentiation of weight `w` by a pair with presynaptic trace `x`.
#[inline(always)]
fn potentiated(l: &Learning, w: i32, x: f32) -> i32 {
    let dw = match l.rule {
        StdpRule::Additive => l.amp_plus * x,
        StdpRule::Multiplicative => {
            (l.amp_plus * x) * (l.w_max.saturating_sub(w).max(0) as f32 * l.inv_w_max)
        }
    };
    w.saturating_add(dw.min(l.w_max_f) as i32).clamp(0, l.w_max)
}

/// The whole stage of one step: [`learn_arrivals`], [`learn_spikes`], [`learn_queue`], and
/// [`learn_scale`] where the step ends a scaling period (the order the engines run them in).
#[allow(
    clippy::too_many_arguments,
    reason = "the step's inputs as deliver takes them, plus the learning and its state"
)]
pub fn learn(
    sim: &SimParams,
    step: &StepParams,
    counters: &[u32],
    spikes: &[u32],
    row_ptr: &[u32],
    syn: &[u32],
    learning: &Learning,
    p: &mut Plastic,
) {
    learn_arrivals(sim, step, syn, learning, p);
    learn_spikes(step, counters, spikes, learning, p);
    learn_queue(sim, step, counters, spikes, row_ptr, syn, learning, p);
    if learning.scales_at(step.step) {
        learn_scale(learning, p);
    }
}

/// Kernel `learn_arrivals`: the presynaptic spikes arriving this step (the synapses queued
/// for it), each depressed against its target's latest spike before this step, then its
/// presynaptic trace bumped.
pub fn learn_arrivals(
    sim: &SimParams,
    step: &StepParams,
    syn: &[u32],
    l: &Learning,
    p: &mut Plastic,
) {
    let t = step.step;
    let row = (t % sim.ring_slots) as usize;
    let mut due = std::mem::take(&mut p.arrivals[row]);
    for &k in &due {
        let k = k as usize;
        let j = (syn[k] & 0x00ff_ffff) as usize;
        let y = trace_at(p.post_trace[j], p.last_post[j], t, &l.decay_minus);
        if y != 0.0 {
            p.weights[k] = depressed(l, p.weights[k], y);
        }
        let x = trace_at(p.pre_trace[k], p.arrival[k], t, &l.decay_plus);
        p.pre_trace[k] = bumped(l.pairing, x);
        p.arrival[k] = t;
    }
    due.clear();
    p.arrivals[row] = due;
}

/// Kernel `learn_spikes`: this step's spikes (`spikes`, counted by
/// `counters[step.list_counter]`) as postsynaptic cells: every plastic synapse into them
/// potentiated against its latest arrival up to this step, then the cell's trace bumped and
/// its spike counted for scaling.
pub fn learn_spikes(
    step: &StepParams,
    counters: &[u32],
    spikes: &[u32],
    l: &Learning,
    p: &mut Plastic,
) {
    let t = step.step;
    let count = counters[step.list_counter as usize] as usize;
    for &j in &spikes[..count] {
        let j = j as usize;
        for &k in &l.in_syn[l.in_ptr[j] as usize..l.in_ptr[j + 1] as usize] {
            let k = k as usize;
            let x = trace_at(p.pre_trace[k], p.arrival[k], t, &l.decay_plus);
            if x != 0.0 {
                p.weights[k] = potentiated(l, p.weights[k], x);
            }
        }
        let y = trace_at(p.post_trace[j], p.last_post[j], t, &l.decay_minus);
        p.post_trace[j] = bumped(l.pairing, y);
        p.last_post[j] = t;
        p.count[j] = p.count[j].wrapping_add(1);
    }
}

/// Kernel `learn_queue`: this step's excitatory spikes through every synapse, queued for the
/// step each arrives in (list (t + delay) mod ring slots).
#[allow(
    clippy::too_many_arguments,
    reason = "the step's spikes and synapses as deliver takes them, plus the learning and its state"
)]
pub fn learn_queue(
    sim: &SimParams,
    step: &StepParams,
    counters: &[u32],
    spikes: &[u32],
    row_ptr: &[u32],
    syn: &[u32],
    l: &Learning,
    p: &mut Plastic,
) {
    let (slots, t) = (sim.ring_slots, step.step);
    let count = counters[step.list_counter as usize] as usize;
    for &i in &spikes[..count] {
        let i = i as usize;
        if !l.plastic[i] {
            continue;
        }
        let (start, end) = (row_ptr[i] as usize, row_ptr[i + 1] as usize);
        for (k, &td) in (start..end).zip(&syn[start..end]) {
            let at = (t.wrapping_add(td >> 24) % slots) as usize;
            p.arrivals[at].push(k as u32);
        }
    }
}

/// Kernel `learn_scale`, at the end of a period: each neuron's average rate from its count,
/// then every plastic synapse onto it scaled by 1 + gain·(target − rate)/target, clamped to
/// [0, w_max]. Without scaling it does nothing.
pub fn learn_scale(l: &Learning, p: &mut Plastic) {
    let Some(h) = l.scaling else { return };
    for j in 0..p.count.len() {
        let now = p.count[j] as f32 * h.inv_period;
        let r = p.rate[j] * h.keep + now * h.fresh;
        p.rate[j] = r;
        p.count[j] = 0;
        let factor = 1.0 + h.gain * ((h.target - r) * h.inv_target);
        for &k in &l.in_syn[l.in_ptr[j] as usize..l.in_ptr[j + 1] as usize] {
            let w = &mut p.weights[k as usize];
            *w = ((*w as f32 * factor) as i32).clamp(0, l.w_max);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::{COUNTER_STEPS, StepGains};
    use crate::scene::Stdp;

    /// Two excitatory cells, 0 → 1 with a delay of 3 ms, weight `w0` (fixed point); `pre` and
    /// `post` the steps each fires in. Returns the weight after the last step.
    fn pair_weight(stdp: &Stdp, w0: i32, pre: &[u32], post: &[u32], steps: u32) -> i32 {
        let (row_ptr, syn) = (vec![0u32, 1, 1], vec![1u32 | (3 << 24)]);
        let l = Learning::new(stdp, &row_ptr, &syn, &[true, true]).expect("stdp on");
        let sim = SimParams {
            n_neurons: 2,
            ring_slots: 4,
            ..bytemuck::Zeroable::zeroed()
        };
        let mut p = Plastic::new(&l, &[w0], 2, sim.ring_slots);
        let gains = StepGains {
            ampa: 1.0,
            nmda: 0.0,
            gaba: 1.0,
            na: 1.0,
        };
        for t in 0..steps {
            let spikes: Vec<u32> = [(0u32, pre), (1, post)]
                .iter()
                .filter(|(_, at)| at.contains(&t))
                .map(|&(i, _)| i)
                .collect();
            let mut counters = vec![0u32; COUNTER_STEPS + 1];
            counters[COUNTER_STEPS] = spikes.len() as u32;
            let step = StepParams::new(t, 0, gains);
            learn(&sim, &step, &counters, &spikes, &row_ptr, &syn, &l, &mut p);
        }
        p.weights[0]
    }

    fn on() -> Stdp {
        Stdp {
            enabled: true,
            w_max: 10.0,
            ..Stdp::default()
        }
    }

    /// A postsynaptic spike Δ ms after the arrival (pre step + delay) adds A+·w_max·e^(−Δ/τ+);
    /// one Δ ms before it takes A−·w_max·e^(−Δ/τ−); the times are the arrival's, not the
    /// presynaptic spike's.
    #[test]
    fn a_pair_changes_the_weight_by_the_window_at_the_arrival() {
        let s = on();
        let w0 = 5 << 16;
        let unit = s.w_max * 65536.0;
        for delta in [0u32, 1, 5, 17] {
            let got = pair_weight(&s, w0, &[10], &[13 + delta], 60) - w0;
            let want = (s.a_plus * unit * (-(delta as f64) / s.tau_plus_ms).exp()) as f32 as i32;
            assert!(
                (got - want).abs() <= 1,
                "LTP at Δ = {delta}: {got} vs {want}"
            );
        }
        for delta in [1u32, 4, 12] {
            let got = pair_weight(&s, w0, &[20], &[23 - delta], 60) - w0;
            let want = -((s.a_minus * unit * (-(delta as f64) / s.tau_minus_ms).exp()) as i32);
            assert!(
                (got - want).abs() <= 1,
                "LTD at Δ = −{delta}: {got} vs {want}"
            );
        }
        // Post fires after the presynaptic spike but before its arrival: depression.
        assert!(pair_weight(&s, w0, &[20], &[21], 60) < w0);
        // No pair, no change; a pair beyond the window, no change.
        assert_eq!(pair_weight(&s, w0, &[10], &[], 60), w0);
        assert_eq!(pair_weight(&s, w0, &[0], &[300], 310), w0);
    }

    /// Nearest pairs count the latest arrival only; all pairs add every earlier one; the
    /// weights stay within [0, w_max]; the multiplicative rule's potentiation vanishes at the
    /// bound and its depression at 0.
    #[test]
    fn pairings_rules_and_bounds() {
        let w0 = 5 << 16;
        let nearest = on();
        let all = Stdp {
            pairing: StdpPairing::AllToAll,
            ..on()
        };
        let one = pair_weight(&nearest, w0, &[10], &[14], 40);
        let two_nearest = pair_weight(&nearest, w0, &[5, 10], &[14], 40);
        let two_all = pair_weight(&all, w0, &[5, 10], &[14], 40);
        assert_eq!(one, two_nearest);
        assert!(two_all > one, "{two_all} vs {one}");
        let strong = Stdp {
            a_plus: 0.5,
            a_minus: 0.5,
            ..on()
        };
        let pres: Vec<u32> = (0..20).map(|k| 10 * k).collect();
        let posts: Vec<u32> = pres.iter().map(|t| t + 3).collect();
        let w_max = 10 << 16;
        assert_eq!(pair_weight(&strong, w0, &pres, &posts, 220), w_max);
        let early: Vec<u32> = pres.iter().map(|t| t + 2).collect();
        assert_eq!(pair_weight(&strong, w0, &pres, &early, 220), 0);
        let soft = Stdp {
            rule: StdpRule::Multiplicative,
            ..strong
        };
        assert_eq!(pair_weight(&soft, w_max, &[10], &[14], 40), w_max);
        assert_eq!(pair_weight(&soft, 0, &[10], &[12], 40), 0);
        let up = pair_weight(&soft, w0, &[10], &[14], 40) - w0;
        let up_additive = pair_weight(&strong, w0, &[10], &[14], 40) - w0;
        assert!(
            (2 * up - up_additive).abs() <= 2,
            "{up} vs {up_additive} / 2"
        );
    }

    /// Scaling: a cell firing above its target has its plastic inputs scaled down, one below
    /// it up, by the factor of the rule; off, nothing changes. No pairs here (the presynaptic
    /// cell is silent), so only the scaling moves the weight.
    #[test]
    fn scaling_moves_the_inputs_of_a_cell_toward_its_target_rate() {
        let w0 = 5 << 16;
        let scaled = Stdp {
            scaling: true,
            scaling_target_hz: 10.0,
            scaling_period_s: 0.1,
            scaling_tau_s: 0.1,
            scaling_gain: 0.1,
            ..on()
        };
        // 5 spikes in 100 ms (50 Hz) and none: one period each.
        let busy: Vec<u32> = (0..5).map(|k| 10 + 20 * k).collect();
        let high = pair_weight(&scaled, w0, &[], &busy, 100);
        let low = pair_weight(&scaled, w0, &[], &[], 100);
        assert!(high < w0 && low > w0, "{high} {low}");
        // The first period's average: the target's weight e^(−1), the period's the rest.
        let keep = (-1.0f64).exp() as f32;
        let r = (0.01f32 * keep) + (0.0f32 * (1.0 - keep));
        let factor = 1.0 + 0.1f32 * ((0.01f32 - r) * (1.0f64 / 0.01) as f32);
        assert_eq!(low, (w0 as f32 * factor) as i32);
        assert_eq!(pair_weight(&on(), w0, &[], &busy, 100), w0);
    }
}
