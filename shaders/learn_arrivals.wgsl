// Stage learn_arrivals: the presynaptic spikes arriving this step, the synapses of list
// step mod queue_slots of the arrival queue (filled by learn_queue when their spikes were
// fired; every culture of a batch in one queue): each is depressed against its target's latest
// spike before this step, then its presynaptic trace is bumped. Each synapse is in a list at
// most once, and touches only its own weight and trace, so the order of the list changes
// nothing. CPU twin: engine::cpu::learn_arrivals.

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(3) var<storage, read> neurons: array<NeuronParams>;
@group(0) @binding(4) var<storage, read> syn: array<u32>;
@group(0) @binding(5) var<storage, read> queue_count: array<u32>;
@group(0) @binding(6) var<storage, read> queue: array<u32>;
@group(0) @binding(7) var<storage, read> post: array<vec2<u32>>;
@group(0) @binding(8) var<storage, read_write> weights: array<i32>;
@group(0) @binding(9) var<storage, read_write> pre: array<vec2<u32>>;

@compute @workgroup_size(WORKGROUP)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let t = stp.step;
    let cap = queue_cap();
    let list = t % queue_slots();
    let count = min(queue_count[list], cap);
    let stride = nwg.x * nwg.y * WORKGROUP;
    for (var e = global_index(gid, nwg); e < count; e += stride) {
        let k = queue[list * cap + e];
        let j = syn[k] & 0x00ffffffu;
        let c = culture_of(neurons[j].kind);
        let pj = post[j];
        let y = trace_at(c, bitcast<f32>(pj.y), pj.x, t, true);
        if y != 0.0 {
            weights[k] = depressed(c, weights[k], y);
        }
        let pk = pre[k];
        let x = trace_at(c, bitcast<f32>(pk.y), pk.x, t, false);
        pre[k] = vec2<u32>(t, bitcast<u32>(bumped(c, x)));
    }
}
