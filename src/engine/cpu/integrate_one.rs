//! The scalar twin of `shaders/integrate.wgsl`: [`integrate_one`] is the shader's `main` for one
//! neuron, statement for statement, so the two read side by side. The
//! engine runs the vectorised [`integrate`](super::integrate); a unit test there holds every copy
//! of it to this function bit for bit. Voltages in mV, input current fixed point 2⁻¹⁶.

use super::release::{release, sodium};
use crate::engine::{
    COUNTER_FAULTS, COUNTER_RASTER, COUNTER_STEPS, CURRENT_SCALE, IZH_K0, IZH_K1, IZH_K2,
    MODEL_LIF, NeuronParams, S_ADAPT, S_NMDA, STATE_LIMIT, SimParams, StepParams, V_PEAK,
    flush_slow, rng,
};

/// One neuron's step, as the shader's `main` does it for invocation `i`, statement for
/// statement; arguments in the shader's binding order. Run over `i = 0..n` in
/// order it gives exactly what `integrate` gives (the CPU's spike list is in neuron order; the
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
    last_spike: &mut [u32],
    decay_table: &[f32],
    i: u32,
) {
    let n = sim.n_neurons;
    if i >= n {
        return;
    }
    let (iu, nu) = (i as usize, n as usize);
    let slot = stp.step % sim.ring_slots;
    let plane = sim.ring_slots * n;
    // atomicExchange(…, 0)
    let e_in = std::mem::take(&mut ring[(slot * n + i) as usize]);
    let i_in = std::mem::take(&mut ring[(plane + slot * n + i) as usize]);
    let mut d_in = 0;
    if stp.stimulated != 0 {
        d_in = std::mem::take(&mut ring[(2 * plane + i) as usize]);
    }
    let p = neurons[iu];
    let exc = e_in as f32 * (1.0 / CURRENT_SCALE); // INV_CURRENT_SCALE
    let mut nmda = flush_slow(state[S_NMDA as usize * nu + iu] * sim.nmda_decay + exc * stp.g_nmda);
    let mut adapt = flush_slow(state[S_ADAPT as usize * nu + iu] * sim.adapt_decay);
    let mut current = exc * stp.g_ampa + nmda;
    current = current + (i_in as f32 * (1.0 / CURRENT_SCALE)) * stp.g_gaba;
    current = current + d_in as f32 * (1.0 / CURRENT_SCALE);
    current = current + p.bias;
    current = current - adapt;
    if p.noise_scale != 0.0 {
        current = current + p.noise_scale * rng::normal((sim.key0, sim.key1), i, stp.step);
    }
    let mut v = state[iu];
    let mut u = state[nu + iu];
    let mut v_out; // (its initial value, v, is overwritten on every path below)
    let mut flags = 0u32;
    if sim.model == MODEL_LIF {
        if u > 0.0 {
            // refractory
            v = sim.lif_v_reset;
            u = u - 1.0;
            v_out = sim.lif_v_reset;
        } else {
            let nv = sim.lif_v_rest + (v - sim.lif_v_rest) * sim.lif_decay + current * sim.lif_gain;
            if !(nv.abs() < STATE_LIMIT) {
                // fault
                v = sim.lif_v_reset;
                u = 0.0;
                v_out = sim.lif_v_reset;
                flags = 2;
            } else if nv >= sim.lif_v_threshold {
                // spike
                v = sim.lif_v_reset;
                u = sim.lif_refractory as f32;
                v_out = V_PEAK;
                flags = 1;
            } else {
                v = nv;
                u = 0.0;
                v_out = nv;
            }
        }
    } else {
        if stp.g_na < 1.0 {
            let block = 1.0 - stp.g_na;
            v = v + 0.5
                * (((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current) - block * sodium(v));
            v = v + 0.5
                * (((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current) - block * sodium(v));
        } else {
            v = v + 0.5 * ((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current);
            v = v + 0.5 * ((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current);
        }
        u = u + p.a * (p.b * v - u);
        let fault = !(v.abs() < STATE_LIMIT && u.abs() < STATE_LIMIT);
        let spiked = v >= V_PEAK && !fault;
        v_out = v;
        if spiked {
            v_out = V_PEAK;
        }
        if fault {
            v = p.c;
            u = p.b * p.c;
            v_out = p.c;
            flags = 2;
        } else if spiked {
            v = p.c;
            u = u + p.d;
            flags = 1;
        }
    }
    if flags == 2 {
        nmda = 0.0;
        adapt = 0.0;
    } else if flags == 1 {
        adapt = adapt + p.adapt_step;
    }
    state[iu] = v;
    state[nu + iu] = u;
    state[2 * nu + iu] = v_out;
    state[S_ADAPT as usize * nu + iu] = adapt;
    state[S_NMDA as usize * nu + iu] = nmda;
    if flags == 2 {
        counters[COUNTER_FAULTS] += 1;
    }
    if flags == 1 {
        let delta = stp.step.wrapping_sub(last_spike[iu]);
        last_spike[iu] = stp.step;
        let kind = p.kind & 1;
        release(sim, state, decay_table, i, n, 2 * kind, 0, delta);
        release(sim, state, decay_table, i, n, 2 * kind + 1, 1, delta);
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
