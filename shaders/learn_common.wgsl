// Shared by the four learn kernels (pair-based STDP timed at the synapse; homeostatic
// scaling). Rust twins: the helpers of engine::cpu::learn. Per synapse `pre` holds (step of the
// latest arrival, presynaptic trace then); per neuron `post` holds (step of its latest spike,
// postsynaptic trace then) and `rate` (spikes this scaling period, average rate): a step of
// NEVER is "none yet". Each culture of a batch has its own LearnParams (c: the culture index in
// its neurons' kind); the queue's shape is the batch's, in every culture's entry. Every float
// expression is written in the same order as its Rust twin.

@group(0) @binding(2) var<storage, read> lps: array<LearnParams>;

const NEVER: u32 = 0xffffffffu;
const RULE_MULTIPLICATIVE: u32 = 1u;
const PAIRING_NEAREST: u32 = 0u;

fn decay_at(c: u32, k: u32) -> f32 {
    return lps[c].decay[k >> 2u][k & 3u];
}

// The culture of neuron j, and whether it learns.
fn culture_of(kind: u32) -> u32 {
    return kind >> KIND_CULTURE_SHIFT;
}

fn learns(c: u32) -> bool {
    return lps[c].enabled != 0u;
}

fn queue_slots() -> u32 {
    return lps[0].queue_slots;
}

fn queue_cap() -> u32 {
    return lps[0].queue_cap;
}

// A trace last set at step `then` (to `value`), seen at step t: decayed by the table, 0 beyond
// the window or before any spike. `minus` picks the postsynaptic table. Twin: trace_at.
fn trace_at(c: u32, value: f32, then: u32, t: u32, minus: bool) -> f32 {
    if then == NEVER {
        return 0.0;
    }
    let d = t - then;
    if d >= STDP_WINDOW {
        return 0.0;
    }
    return value * decay_at(c, select(d, d + STDP_WINDOW, minus));
}

// The trace after a spike: reset to 1 (nearest pairs) or 1 added (all pairs). Twin: bumped.
fn bumped(c: u32, seen: f32) -> f32 {
    if lps[c].pairing == PAIRING_NEAREST {
        return 1.0;
    }
    return seen + 1.0;
}

// Depression of weight w by a pair with postsynaptic trace y. Twin: depressed.
fn depressed(c: u32, w: i32, y: f32) -> i32 {
    var dw = lps[c].amp_minus * y;
    if lps[c].rule == RULE_MULTIPLICATIVE {
        dw = dw * (f32(w) * lps[c].inv_w_max);
    }
    return clamp(w - i32(min(dw, lps[c].w_max_f)), 0, lps[c].w_max);
}

// Potentiation of weight w by a pair with presynaptic trace x. Twin: potentiated.
fn potentiated(c: u32, w: i32, x: f32) -> i32 {
    var dw = lps[c].amp_plus * x;
    if lps[c].rule == RULE_MULTIPLICATIVE {
        dw = dw * (f32(max(lps[c].w_max - w, 0)) * lps[c].inv_w_max);
    }
    return clamp(w + i32(min(dw, lps[c].w_max_f)), 0, lps[c].w_max);
}
