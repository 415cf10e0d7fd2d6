// Stage 3, deliver: every spike of this step sends its fixed-point weight through each outgoing
// CSR synapse into the target's ring slot `delay` steps ahead (atomicAdd on i32: integer sums do
// not depend on order). Work is proportional to spikes: invocations stride over the spike list.
// CPU twin: engine::cpu::deliver.

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(2) var<storage, read> counters: array<u32>;
@group(0) @binding(3) var<storage, read> spikes: array<u32>;
@group(0) @binding(4) var<storage, read> row_ptr: array<u32>;
@group(0) @binding(5) var<storage, read> syn: array<u32>;
@group(0) @binding(6) var<storage, read> weights: array<i32>;
@group(0) @binding(7) var<storage, read_write> ring: array<atomic<i32>>;

@compute @workgroup_size(WORKGROUP)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let count = counters[COUNTER_STEPS + stp.batch_step];
    let stride = nwg.x * nwg.y * WORKGROUP;
    let n = sim.n_neurons;
    for (var k = global_index(gid, nwg); k < count; k += stride) {
        let pre = spikes[k];
        let end = row_ptr[pre + 1u];
        for (var j = row_ptr[pre]; j < end; j++) {
            let td = syn[j];
            let slot = (stp.step + (td >> 24u)) % sim.ring_slots;
            atomicAdd(&ring[slot * n + (td & 0x00ffffffu)], weights[j]);
        }
    }
}
