// Stage 3, deliver: every spike of this step sends its fixed-point weight, scaled by the spike's
// Tsodyks-Markram efficacy for the target's kind, through each outgoing CSR synapse into the
// target's ring slot `delay` steps ahead: excitatory weights (>= 0) into the excitatory plane,
// inhibitory ones into the inhibitory plane (atomicAdd on i32: integer sums do not depend on
// order). A row lists its excitatory targets first, up to row_split. Work is proportional to
// spikes: invocations stride over the spike list. CPU twin: engine::cpu::deliver.

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(2) var<storage, read> counters: array<u32>;
@group(0) @binding(3) var<storage, read> spikes: array<u32>;
@group(0) @binding(4) var<storage, read> row_ptr: array<u32>;
@group(0) @binding(5) var<storage, read> row_split: array<u32>;
@group(0) @binding(6) var<storage, read> syn: array<u32>;
@group(0) @binding(7) var<storage, read> weights: array<i32>;
@group(0) @binding(8) var<storage, read> state: array<f32>;
@group(0) @binding(9) var<storage, read_write> ring: array<atomic<i32>>;

// One synapse: weight w, scaled by eff, into the plane its sign names.
fn add(td: u32, w: i32, eff: f32) {
    let n = sim.n_neurons;
    let slot = (stp.step + (td >> 24u)) % sim.ring_slots;
    let plane = select(sim.ring_slots * n, 0u, w >= 0);
    atomicAdd(&ring[plane + slot * n + (td & 0x00ffffffu)], i32(f32(w) * eff));
}

@compute @workgroup_size(WORKGROUP)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let count = counters[stp.list_counter];
    let stride = nwg.x * nwg.y * WORKGROUP;
    let n = sim.n_neurons;
    for (var k = global_index(gid, nwg); k < count; k += stride) {
        let pre = spikes[k];
        let split = row_split[pre];
        let end = row_ptr[pre + 1u];
        let eff_e = state[S_EFF_E * n + pre];
        let eff_i = state[S_EFF_I * n + pre];
        for (var j = row_ptr[pre]; j < split; j++) {
            add(syn[j], weights[j], eff_e);
        }
        for (var j = split; j < end; j++) {
            add(syn[j], weights[j], eff_i);
        }
    }
}
