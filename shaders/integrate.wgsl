// Stage 2, integrate: one step of every neuron. Input = this step's excitatory and inhibitory
// ring slots and its direct (stimulation) input, all fixed point, read and cleared; the
// excitatory input splits into a fast (AMPA-like) pulse and a slow (NMDA-like) current that
// decays per step; minus the cell's slow adaptation current; plus its constant bias and the
// background noise. The culture's gains of this step carry the pharmacology. Then Izhikevich
// 2003 (two 0.5 ms half-steps of v, then u from the new v, then spike test and reset; with
// sodium block, the regenerative part of the quadratic scaled down) or LIF. A spike adds the cell's adaptation
// step and releases its synapses (Tsodyks-Markram, one state per target kind, decays from the
// shared table), and goes to this step's spike list (for deliver) and the batch raster.
// A GPU batch steps K cultures in one dispatch: the neuron's culture (the bits of its kind above
// bit 0) gives its own parameters, noise key, gains, counters and raster (`cultures`, `gains`);
// its noise and raster use its index within its culture, so each culture is its own single run.
// One invocation per neuron. CPU twin: engine::cpu::integrate (scalar form: integrate_one).

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(2) var<storage, read> neurons: array<NeuronParams>;
@group(0) @binding(3) var<storage, read_write> state: array<f32>;
@group(0) @binding(4) var<storage, read_write> ring: array<atomic<i32>>;
@group(0) @binding(5) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(6) var<storage, read_write> spikes: array<u32>;
@group(0) @binding(7) var<storage, read_write> raster: array<u32>;
@group(0) @binding(8) var<storage, read_write> last_spike: array<u32>;
@group(0) @binding(9) var<storage, read> decay_table: array<f32>;
@group(0) @binding(10) var<storage, read> cultures: array<Culture>;
@group(0) @binding(11) var<storage, read> gains: array<vec4<f32>>;

// e^(-delta/tau) of a table slot. Rust twin: engine::decay::decay.
fn decay(slot: u32, delta: u32) -> f32 {
    if (delta >= DECAY_SPAN) {
        return 0.0;
    }
    let base = slot * DECAY_SLOT_LEN;
    return decay_table[base + (DECAY_LO + (delta >> DECAY_LO_BITS))] * decay_table[base + (delta & DECAY_LO_MASK)];
}

// Tsodyks-Markram release of neuron i onto targets of kind t (class k), delta steps after its
// previous spike: u decays toward 0 and jumps by U(1 - u); x recovers toward 1; r = u x is
// released; the efficacy is r / U (1 for a first spike). Rust twin: engine::cpu::release.
fn release(c: u32, i: u32, n: u32, k: u32, t: u32, delta: u32) {
    let xs = (S_X_E + 2u * t) * n + i;
    let us = xs + n;
    let uf = state[us] * decay(cultures[c].params.stp_fac[k], delta);
    let u1 = uf + cultures[c].params.stp_u[k] * (1.0 - uf);
    let x1 = 1.0 - (1.0 - state[xs]) * decay(cultures[c].params.stp_rec[k], delta);
    let r = u1 * x1;
    state[xs] = x1 - r;
    state[us] = u1;
    state[(S_EFF_E + t) * n + i] = r * cultures[c].params.stp_inv_u[k];
}

// The regenerative part of the quadratic above the parabola's vertex (what TTX scales).
fn sodium(v: f32) -> f32 {
    let w = select(0.0, v - IZH_VMIN, v > IZH_VMIN);
    return (IZH_K2 * w) * w;
}

@compute @workgroup_size(WORKGROUP)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = global_index(gid, nwg);
    let n = sim.n_neurons;
    if (i >= n) {
        return;
    }
    let slot = stp.step % sim.ring_slots;
    let plane = sim.ring_slots * n;
    let e_in = atomicExchange(&ring[slot * n + i], 0);
    let i_in = atomicExchange(&ring[plane + slot * n + i], 0);
    var d_in = 0;
    if (stp.stimulated != 0u) {
        d_in = atomicExchange(&ring[2u * plane + i], 0);
    }
    let p = neurons[i];
    let c = p.kind >> KIND_CULTURE_SHIFT;
    let kind = p.kind & 1u;
    let cu = cultures[c];
    let g = gains[cu.gains_base + stp.batch_step];
    let exc = f32(e_in) * INV_CURRENT_SCALE;
    // Subnormal slow currents are flushed to 0 (SLOW_FLOOR; the CPU twin's flush_slow).
    var nmda = state[S_NMDA * n + i] * cu.params.nmda_decay + exc * g.y;
    nmda = select(nmda, 0.0, abs(nmda) < SLOW_FLOOR);
    var adapt = state[S_ADAPT * n + i] * cu.params.adapt_decay;
    adapt = select(adapt, 0.0, abs(adapt) < SLOW_FLOOR);
    var current = exc * g.x + nmda;
    current = current + (f32(i_in) * INV_CURRENT_SCALE) * g.z;
    current = current + f32(d_in) * INV_CURRENT_SCALE;
    current = current + p.bias;
    current = current - adapt;
    if (p.noise_scale != 0.0) {
        current = current + p.noise_scale * rng_normal(cu.params.key0, cu.params.key1, i - cu.neuron_base, stp.step);
    }
    var v = state[i];
    var u = state[n + i];
    var v_out = v;
    var flags = 0u;
    if (cu.params.model == MODEL_LIF) {
        if (u > 0.0) {
            v = cu.params.lif_v_reset;
            u = u - 1.0;
            v_out = cu.params.lif_v_reset;
        } else {
            let nv = cu.params.lif_v_rest + (v - cu.params.lif_v_rest) * cu.params.lif_decay + current * cu.params.lif_gain;
            if (!(abs(nv) < STATE_LIMIT)) {
                v = cu.params.lif_v_reset;
                u = 0.0;
                v_out = cu.params.lif_v_reset;
                flags = 2u;
            } else if (nv >= cu.params.lif_v_threshold) {
                v = cu.params.lif_v_reset;
                u = f32(cu.params.lif_refractory);
                v_out = V_PEAK;
                flags = 1u;
            } else {
                v = nv;
                u = 0.0;
                v_out = nv;
            }
        }
    } else {
        if (g.w < 1.0) {
            let block = 1.0 - g.w;
            v = v + 0.5 * (((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current) - block * sodium(v));
            v = v + 0.5 * (((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current) - block * sodium(v));
        } else {
            v = v + 0.5 * ((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current);
            v = v + 0.5 * ((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current);
        }
        u = u + p.a * (p.b * v - u);
        let fault = !(abs(v) < STATE_LIMIT && abs(u) < STATE_LIMIT);
        let spiked = v >= V_PEAK && !fault;
        v_out = v;
        if (spiked) {
            v_out = V_PEAK;
        }
        if (fault) {
            v = p.c;
            u = p.b * p.c;
            v_out = p.c;
            flags = 2u;
        } else if (spiked) {
            v = p.c;
            u = u + p.d;
            flags = 1u;
        }
    }
    if (flags == 2u) {
        nmda = 0.0;
        adapt = 0.0;
    } else if (flags == 1u) {
        adapt = adapt + p.adapt_step;
    }
    state[i] = v;
    state[n + i] = u;
    state[2u * n + i] = v_out;
    state[S_ADAPT * n + i] = adapt;
    state[S_NMDA * n + i] = nmda;
    if (flags == 2u) {
        atomicAdd(&counters[cu.counter_base + COUNTER_FAULTS], 1u);
    }
    if (flags == 1u) {
        let delta = stp.step - last_spike[i];
        last_spike[i] = stp.step;
        release(c, i, n, 2u * kind, 0u, delta);
        release(c, i, n, 2u * kind + 1u, 1u, delta);
        let k = atomicAdd(&counters[stp.list_counter], 1u);
        spikes[k] = i;
        atomicAdd(&counters[cu.counter_base + COUNTER_STEPS + stp.batch_step], 1u);
        let r = atomicAdd(&counters[cu.counter_base + COUNTER_RASTER], 1u);
        if (r < sim.raster_capacity) {
            let e = cu.raster_base + r;
            raster[2u * e] = stp.batch_step;
            raster[2u * e + 1u] = i - cu.neuron_base;
        }
    }
}
