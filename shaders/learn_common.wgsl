// Shared by the four learn kernels (pair-based STDP timed at the synapse; homeostatic
// scaling). Rust twins: the helpers of engine::cpu::learn. Per synapse `pre` holds (step of the
// latest arrival, presynaptic trace then); per neuron `post` holds (step of its latest spike,
// postsynaptic trace then) and `rate` (spikes this scaling period, average rate): a step of
// NEVER is "none yet". Every float expression is written in the same order as its Rust twin.

@group(0) @binding(2) var<uniform> lp: LearnParams;

const NEVER: u32 = 0xffffffffu;
const RULE_MULTIPLICATIVE: u32 = 1u;
const PAIRING_NEAREST: u32 = 0u;

fn decay_at(k: u32) -> f32 {
    return lp.decay[k >> 2u][k & 3u];
}

// A trace last set at step `then` (to `value`), seen at step t: decayed by the table, 0 beyond
// the window or before any spike. `minus` picks the postsynaptic table. Twin: trace_at.
fn trace_at(value: f32, then: u32, t: u32, minus: bool) -> f32 {
    if then == NEVER {
        return 0.0;
    }
    let d = t - then;
    if d >= STDP_WINDOW {
        return 0.0;
    }
    return value * decay_at(select(d, d + STDP_WINDOW, minus));
}

// The trace after a spike: reset to 1 (nearest pairs) or 1 added (all pairs). Twin: bumped.
fn bumped(seen: f32) -> f32 {
    if lp.pairing == PAIRING_NEAREST {
        return 1.0;
    }
    return seen + 1.0;
}

// Depression of weight w by a pair with postsynaptic trace y. Twin: depressed.
fn depressed(w: i32, y: f32) -> i32 {
    var dw = lp.amp_minus * y;
    if lp.rule == RULE_MULTIPLICATIVE {
        dw = dw * (f32(w) * lp.inv_w_max);
    }
    return clamp(w - i32(min(dw, lp.w_max_f)), 0, lp.w_max);
}

// Potentiation of weight w by a pair with presynaptic trace x. Twin: potentiated.
fn potentiated(w: i32, x: f32) -> i32 {
    var dw = lp.amp_plus * x;
    if lp.rule == RULE_MULTIPLICATIVE {
        dw = dw * (f32(max(lp.w_max - w, 0)) * lp.inv_w_max);
    }
    return clamp(w + i32(min(dw, lp.w_max_f)), 0, lp.w_max);
}
