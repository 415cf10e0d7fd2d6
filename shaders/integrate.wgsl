// Stage 2, integrate: one step of every neuron. Input = this step's ring slot (synaptic and
// stimulation current, fixed point, read and cleared) + background noise; Izhikevich 2003 (two
// 0.5 ms half-steps of v, then u from the new v, then spike test and reset) or LIF. Spikes go to
// this step's spike list (compaction, for deliver) and the batch raster.
// One invocation per neuron. CPU twin: engine::cpu::integrate.

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(2) var<storage, read> neurons: array<NeuronParams>;
@group(0) @binding(3) var<storage, read_write> state: array<f32>;
@group(0) @binding(4) var<storage, read_write> ring: array<atomic<i32>>;
@group(0) @binding(5) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(6) var<storage, read_write> spikes: array<u32>;
@group(0) @binding(7) var<storage, read_write> raster: array<u32>;

@compute @workgroup_size(WORKGROUP)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = global_index(gid, nwg);
    let n = sim.n_neurons;
    if (i >= n) {
        return;
    }
    let slot = stp.step % sim.ring_slots;
    let syn = atomicExchange(&ring[slot * n + i], 0);
    let p = neurons[i];
    var current = f32(syn) * INV_CURRENT_SCALE;
    if (p.noise_scale != 0.0) {
        current = current + p.noise_scale * rng_normal(sim.key0, sim.key1, i, stp.step);
    }
    var v = state[i];
    var u = state[n + i];
    var v_out = v;
    var flags = 0u;
    if (sim.model == MODEL_LIF) {
        if (u > 0.0) {
            v = sim.lif_v_reset;
            u = u - 1.0;
            v_out = sim.lif_v_reset;
        } else {
            let nv = sim.lif_v_rest + (v - sim.lif_v_rest) * sim.lif_decay + current * sim.lif_gain;
            if (!(abs(nv) < STATE_LIMIT)) {
                v = sim.lif_v_reset;
                u = 0.0;
                v_out = sim.lif_v_reset;
                flags = 2u;
            } else if (nv >= sim.lif_v_threshold) {
                v = sim.lif_v_reset;
                u = f32(sim.lif_refractory);
                v_out = V_PEAK;
                flags = 1u;
            } else {
                v = nv;
                u = 0.0;
                v_out = nv;
            }
        }
    } else {
        v = v + 0.5 * ((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current);
        v = v + 0.5 * ((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current);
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
    state[i] = v;
    state[n + i] = u;
    state[2u * n + i] = v_out;
    if (flags == 2u) {
        atomicAdd(&counters[COUNTER_FAULTS], 1u);
    }
    if (flags == 1u) {
        let k = atomicAdd(&counters[COUNTER_STEPS + stp.batch_step], 1u);
        spikes[k] = i;
        let r = atomicAdd(&counters[COUNTER_RASTER], 1u);
        if (r < sim.raster_capacity) {
            raster[2u * r] = stp.batch_step;
            raster[2u * r + 1u] = i;
        }
    }
}
