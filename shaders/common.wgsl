// Shared by every stage (prepended after the generated prelude of constants).
// Rust twins: engine::{SimParams, StepParams, NeuronParams, CultureParams, StimEntry, ReadoutEntry} in
// src/engine/layout.rs (with the constants the generated prelude writes); the random generator and polynomial functions in src/engine/rng.rs.
// Every float expression is written in the same order as its Rust twin.

struct SimParams {
    n_neurons: u32,
    n_pads: u32,
    ring_slots: u32,
    model: u32,
    key0: u32,
    key1: u32,
    n_stim_entries: u32,
    raster_capacity: u32,
    lif_v_rest: f32,
    lif_v_reset: f32,
    lif_v_threshold: f32,
    lif_decay: f32,
    lif_gain: f32,
    lif_refractory: u32,
    nmda_decay: f32,
    adapt_decay: f32,
    stp_u: vec4<f32>,
    stp_inv_u: vec4<f32>,
    stp_rec: vec4<u32>,
    stp_fac: vec4<u32>,
}

struct StepParams {
    step: u32,
    batch_step: u32,
    stimulated: u32,
    list_counter: u32,
    g_ampa: f32,
    g_nmda: f32,
    g_gaba: f32,
    g_na: f32,
}

struct NeuronParams {
    a: f32,
    b: f32,
    c: f32,
    d: f32,
    noise_scale: f32,
    adapt_step: f32,
    bias: f32,
    kind: u32,
}

// One culture of a GPU batch. Rust twin: engine::CultureParams.
struct Culture {
    neuron_base: u32,
    counter_base: u32,
    raster_base: u32,
    gains_base: u32,
    params: SimParams,
}

struct StimEntry {
    neuron: u32,
    pad: u32,
    weight: f32,
    _pad: u32,
}

struct ReadoutEntry {
    neuron: u32,
    weight: f32,
}

// Index of this invocation in a 1-D or 2-D dispatch of WORKGROUP-wide groups.
fn global_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * WORKGROUP;
}

// Threefry-2x32-13 (Random123: three groups of four rounds, each followed by a key injection,
// then a thirteenth round). Rust twin: rng::threefry2x32.
const ROT = array<u32, 8>(13u, 15u, 26u, 6u, 17u, 29u, 16u, 24u);

fn rotl(x: u32, r: u32) -> u32 {
    return (x << r) | (x >> (32u - r));
}

fn threefry2x32(k0: u32, k1: u32, c0: u32, c1: u32) -> vec2<u32> {
    let ks = array<u32, 3>(k0, k1, 0x1BD11BDAu ^ k0 ^ k1);
    var x0 = c0 + ks[0];
    var x1 = c1 + ks[1];
    var s = 0u;
    for (var group = 0u; group < 3u; group++) {
        for (var r = 0u; r < 4u; r++) {
            x0 = x0 + x1;
            x1 = rotl(x1, ROT[(group % 2u) * 4u + r]);
            x1 = x1 ^ x0;
        }
        s = s + 1u;
        x0 = x0 + ks[s % 3u];
        x1 = x1 + ks[(s + 1u) % 3u] + s;
    }
    x0 = x0 + x1;
    x1 = rotl(x1, ROT[4]);
    x1 = x1 ^ x0;
    return vec2<u32>(x0, x1);
}

// ln x for finite x > 0 (Cephes logf). Rust twin: rng::ln_poly.
fn ln_poly(x: f32) -> f32 {
    let bits = bitcast<u32>(x);
    var e = i32((bits >> 23u) & 0xffu) - 127;
    var m = bitcast<f32>((bits & 0x007fffffu) | 0x3f800000u);
    let big = m > 2.0 * SQRT_HALF;
    m = select(m, m * 0.5, big);
    e = e + select(0, 1, big);
    let z = m - 1.0;
    let zz = z * z;
    var p = LOG_P0;
    p = p * z + LOG_P1;
    p = p * z + LOG_P2;
    p = p * z + LOG_P3;
    p = p * z + LOG_P4;
    p = p * z + LOG_P5;
    p = p * z + LOG_P6;
    p = p * z + LOG_P7;
    p = p * z + LOG_P8;
    let ef = f32(e);
    var y = z * (zz * p);
    y = y + LN2_LO * ef;
    y = y + -0.5 * zz;
    let r = z + y;
    return r + LN2_HI * ef;
}

// sqrt x for finite x >= 0. Rust twin: rng::sqrt_newton.
fn sqrt_newton(x: f32) -> f32 {
    let positive = x > 0.0;
    var y = bitcast<f32>(0x5f375a86u - (bitcast<u32>(x) >> 1u));
    let h = 0.5 * x;
    y = y * (1.5 - h * y * y);
    y = y * (1.5 - h * y * y);
    y = y * (1.5 - h * y * y);
    return select(0.0, x * y, positive);
}

// (sin t, cos t) for t in [0, pi/2]. Rust twin: rng::sincos_quarter.
fn sincos_quarter(t: f32) -> vec2<f32> {
    let t2 = t * t;
    var s = SIN_C4;
    s = s * t2 + SIN_C3;
    s = s * t2 + SIN_C2;
    s = s * t2 + SIN_C1;
    s = s * t2 + SIN_C0;
    let sn = t + t * (t2 * s);
    var c = COS_C5;
    c = c * t2 + COS_C4;
    c = c * t2 + COS_C3;
    c = c * t2 + COS_C2;
    c = c * t2 + COS_C1;
    c = c * t2 + COS_C0;
    let cs = 1.0 + t2 * c;
    return vec2<f32>(sn, cs);
}

// Box-Muller pair (cosine branch = even step, sine branch = odd step).
// Rust twin: rng::normal_pair_from_words.
fn normal_pair_from_words(w0: u32, w1: u32) -> vec2<f32> {
    let u1 = f32((w0 >> 8u) + 1u) * INV_2_24;
    let r = sqrt_newton(-2.0 * ln_poly(u1));
    let quadrant = w1 >> 30u;
    let theta = f32((w1 >> 8u) & 0x003fffffu) * QUARTER_STEP;
    let sc = sincos_quarter(theta);
    let odd = (quadrant & 1u) != 0u;
    let cm = select(sc.y, sc.x, odd);
    let sm = select(sc.x, sc.y, odd);
    let c = select(cm, -cm, quadrant == 1u || quadrant == 2u);
    let s = select(sm, -sm, quadrant >= 2u);
    return vec2<f32>(r * c, r * s);
}

// N(0, 1) for (key, neuron, step). Rust twin: rng::normal.
fn rng_normal(k0: u32, k1: u32, neuron: u32, step: u32) -> f32 {
    let w = threefry2x32(k0, k1, neuron, step >> 1u);
    let z = normal_pair_from_words(w.x, w.y);
    return select(z.x, z.y, (step & 1u) != 0u);
}

// The learn kernels' parameters, one per culture of a batch. Rust twin: engine::LearnParams
// (decay: e^(-d/tau+) for d = 0 .. STDP_WINDOW - 1, then e^(-d/tau-), four per vec4).
struct LearnParams {
    enabled: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
    rule: u32,
    pairing: u32,
    w_max: i32,
    w_max_f: f32,
    amp_plus: f32,
    amp_minus: f32,
    inv_w_max: f32,
    queue_slots: u32,
    queue_cap: u32,
    scale_period: u32,
    target_rate: f32,
    inv_target: f32,
    keep: f32,
    fresh: f32,
    gain: f32,
    inv_period: f32,
    decay: array<vec4<f32>, 128>,
}
