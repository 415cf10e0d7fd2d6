// Stage learn_scale, dispatched on the last step of each scaling period only: each neuron's
// average rate from its count (weight keep on the old average, fresh on the period's), then
// every plastic synapse onto it scaled by 1 + gain * (target - rate) / target (a product with
// reciprocals made on the host), clamped to [0, w_max]. CPU twin: engine::cpu::learn_scale.

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(3) var<storage, read> in_ptr: array<u32>;
@group(0) @binding(4) var<storage, read> in_syn: array<u32>;
@group(0) @binding(5) var<storage, read_write> weights: array<i32>;
@group(0) @binding(6) var<storage, read_write> rate: array<vec2<u32>>;

@compute @workgroup_size(WORKGROUP)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let j = global_index(gid, nwg);
    if j >= sim.n_neurons {
        return;
    }
    let cr = rate[j];
    let now = f32(cr.x) * lp.inv_period;
    let r = bitcast<f32>(cr.y) * lp.keep + now * lp.fresh;
    rate[j] = vec2<u32>(0u, bitcast<u32>(r));
    let factor = 1.0 + lp.gain * ((lp.target_rate - r) * lp.inv_target);
    let end = in_ptr[j + 1u];
    for (var q = in_ptr[j]; q < end; q++) {
        let k = in_syn[q];
        weights[k] = clamp(i32(f32(weights[k]) * factor), 0, lp.w_max);
    }
}
