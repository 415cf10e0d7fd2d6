// Stage learn_spikes: this step's spikes as postsynaptic cells. Every plastic synapse into a
// cell that fired is potentiated against its latest arrival up to this step (this step's
// included), then the cell's trace is bumped and its spike counted for scaling (cells of a
// culture that does not learn are left alone). Each cell is in the spike list once and owns
// the synapses into it, so the list's order changes nothing. Invocation 0 also empties this
// step's list of the arrival queue, which learn_arrivals has read (learn_queue fills later
// steps' lists). CPU twin: engine::cpu::learn_spikes.

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(3) var<storage, read> neurons: array<NeuronParams>;
@group(0) @binding(4) var<storage, read> counters: array<u32>;
@group(0) @binding(5) var<storage, read> spikes: array<u32>;
@group(0) @binding(6) var<storage, read> in_ptr: array<u32>;
@group(0) @binding(7) var<storage, read> in_syn: array<u32>;
@group(0) @binding(8) var<storage, read> pre: array<vec2<u32>>;
@group(0) @binding(9) var<storage, read_write> weights: array<i32>;
@group(0) @binding(10) var<storage, read_write> post: array<vec2<u32>>;
@group(0) @binding(11) var<storage, read_write> rate: array<vec2<u32>>;
@group(0) @binding(12) var<storage, read_write> queue_count: array<u32>;

@compute @workgroup_size(WORKGROUP)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let t = stp.step;
    let first = global_index(gid, nwg);
    if first == 0u {
        queue_count[t % queue_slots()] = 0u;
    }
    let count = counters[stp.list_counter];
    let stride = nwg.x * nwg.y * WORKGROUP;
    for (var s = first; s < count; s += stride) {
        let j = spikes[s];
        let c = culture_of(neurons[j].kind);
        if !learns(c) {
            continue;
        }
        let end = in_ptr[j + 1u];
        for (var q = in_ptr[j]; q < end; q++) {
            let k = in_syn[q];
            let pk = pre[k];
            let x = trace_at(c, bitcast<f32>(pk.y), pk.x, t, false);
            if x != 0.0 {
                weights[k] = potentiated(c, weights[k], x);
            }
        }
        let pj = post[j];
        let y = trace_at(c, bitcast<f32>(pj.y), pj.x, t, true);
        post[j] = vec2<u32>(t, bitcast<u32>(bumped(c, y)));
        rate[j].x = rate[j].x + 1u;
    }
}
