// Stage learn_queue: this step's excitatory spikes through every synapse, each synapse
// appended (atomically) to the arrival queue's list for the step it arrives in,
// (step + delay) mod queue_slots. A list holds queue_cap entries; one more is counted in
// queue_count[queue_slots], which the host reads after every batch and reports as an error
// (never a silent loss). CPU twin: engine::cpu::learn_queue.

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(3) var<storage, read> counters: array<u32>;
@group(0) @binding(4) var<storage, read> spikes: array<u32>;
@group(0) @binding(5) var<storage, read> neurons: array<NeuronParams>;
@group(0) @binding(6) var<storage, read> row_ptr: array<u32>;
@group(0) @binding(7) var<storage, read> syn: array<u32>;
@group(0) @binding(8) var<storage, read_write> queue_count: array<atomic<u32>>;
@group(0) @binding(9) var<storage, read_write> queue: array<u32>;

@compute @workgroup_size(WORKGROUP)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let t = stp.step;
    let count = counters[stp.list_counter];
    let slots = queue_slots();
    let cap = queue_cap();
    let stride = nwg.x * nwg.y * WORKGROUP;
    for (var s = global_index(gid, nwg); s < count; s += stride) {
        let i = spikes[s];
        // Only excitatory cells' synapses are plastic (Learning::plastic), and only in a
        // culture that learns.
        let kind = neurons[i].kind;
        if (kind & 1u) != 0u || !learns(culture_of(kind)) {
            continue;
        }
        let end = row_ptr[i + 1u];
        for (var k = row_ptr[i]; k < end; k++) {
            let list = (t + (syn[k] >> 24u)) % slots;
            let e = atomicAdd(&queue_count[list], 1u);
            if e < cap {
                queue[list * cap + e] = k;
            } else {
                atomicAdd(&queue_count[slots], 1u);
            }
        }
    }
}
