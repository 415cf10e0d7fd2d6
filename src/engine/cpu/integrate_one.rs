//! The scalar twin of `shaders/integrate.wgsl`: [`integrate_one`] is the shader's `main` for one
//! neuron, line for line (comments give the shader's lines), so the two read side by side. The
//! engine runs the vectorised [`integrate`](super::integrate); a unit test there holds every copy
//! of it to this function bit for bit. Voltages in mV, input current fixed point 2⁻¹⁶.

use crate::engine::{
    COUNTER_FAULTS, COUNTER_RASTER, COUNTER_STEPS, CURRENT_SCALE, IZH_K0, IZH_K1, IZH_K2,
    MODEL_LIF, NeuronParams, STATE_LIMIT, SimParams, StepParams, V_PEAK, rng,
};

/// One neuron's step, as the shader's `main` does it for invocation `i` (comments give the lines
/// of `shaders/integrate.wgsl`); arguments in the shader's binding order. Run over `i = 0..n` in
/// order it gives exactly what [`integrate`] gives (the CPU's spike list is in neuron order; the
/// GPU's in whatever order its atomics run, which `deliver`'s integer sums do not see).
#[allow(
    clippy::too_many_arguments,
    reason = "mirrors the shader's bindings in binding order, plus the invocation index"
)]
#[allow(
    clippy::assign_op_pattern,
    clippy::neg_cmp_op_on_partial_ord,
    reason = "spelt as the shader spells it, so the two read side by side (`!(x < l)` is also \
              true for NaN, which is the point)"
)]
pub fn integrate_one(
    sim: &SimParams,
    stp: &StepParams,
    neurons: &[NeuronParams],
    state: &mut [f32],
    ring: &mut [i32],
    counters: &mut [u32],
    spikes: &mut [u32],
    raster: &mut [u32],
    i: u32,
) {
    let n = sim.n_neurons; // 19
    if i >= n {
        return; // 20–22
    }
    let (iu, nu) = (i as usize, n as usize);
    let slot = stp.step % sim.ring_slots; // 23
    let syn = std::mem::take(&mut ring[slot as usize * nu + iu]); // 24: atomicExchange(…, 0)
    let p = neurons[iu]; // 25
    let mut current = syn as f32 * (1.0 / CURRENT_SCALE); // 26: INV_CURRENT_SCALE
    if p.noise_scale != 0.0 {
        // 27–29
        current = current + p.noise_scale * rng::normal((sim.key0, sim.key1), i, stp.step);
    }
    let mut v = state[iu]; // 30
    let mut u = state[nu + iu]; // 31
    let mut v_out; // 32 (its initial value, v, is overwritten on every path below)
    let mut flags = 0u32; // 33
    if sim.model == MODEL_LIF {
        // 34
        if u > 0.0 {
            // 35–38: refractory
            v = sim.lif_v_reset;
            u = u - 1.0;
            v_out = sim.lif_v_reset;
        } else {
            // 40
            let nv = sim.lif_v_rest + (v - sim.lif_v_rest) * sim.lif_decay + current * sim.lif_gain;
            if !(nv.abs() < STATE_LIMIT) {
                // 41–45: fault
                v = sim.lif_v_reset;
                u = 0.0;
                v_out = sim.lif_v_reset;
                flags = 2;
            } else if nv >= sim.lif_v_threshold {
                // 46–50: spike
                v = sim.lif_v_reset;
                u = sim.lif_refractory as f32;
                v_out = V_PEAK;
                flags = 1;
            } else {
                // 51–55
                v = nv;
                u = 0.0;
                v_out = nv;
            }
        }
    } else {
        v = v + 0.5 * ((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current); // 58
        v = v + 0.5 * ((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current); // 59
        u = u + p.a * (p.b * v - u); // 60
        let fault = !(v.abs() < STATE_LIMIT && u.abs() < STATE_LIMIT); // 61
        let spiked = v >= V_PEAK && !fault; // 62
        v_out = v; // 63
        if spiked {
            v_out = V_PEAK; // 64–66
        }
        if fault {
            // 67–71
            v = p.c;
            u = p.b * p.c;
            v_out = p.c;
            flags = 2;
        } else if spiked {
            // 72–75
            v = p.c;
            u = u + p.d;
            flags = 1;
        }
    }
    state[iu] = v; // 78
    state[nu + iu] = u; // 79
    state[2 * nu + iu] = v_out; // 80
    if flags == 2 {
        counters[COUNTER_FAULTS] += 1; // 81–83
    }
    if flags == 1 {
        // 84–92
        let s = COUNTER_STEPS + stp.batch_step as usize;
        let k = counters[s];
        counters[s] += 1;
        spikes[k as usize] = i;
        let r = counters[COUNTER_RASTER];
        counters[COUNTER_RASTER] = r.saturating_add(1);
        if r < sim.raster_capacity {
            raster[2 * r as usize] = stp.batch_step;
            raster[2 * r as usize + 1] = i;
        }
    }
}
