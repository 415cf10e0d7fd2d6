// Stage learn_scale, dispatched on a step that ends a scaling period of some culture: for the
// cells of each culture whose period ends at this step, the average rate from its count
// (weight keep on the old average, fresh on the period's), then every plastic synapse onto the
// cell scaled by 1 + gain * (target - rate) / target (a product with reciprocals made on the
// host), clamped to [0, w_max]. CPU twin: engine::cpu::learn_scale.

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(3) var<storage, read> neurons: array<NeuronParams>;
@group(0) @binding(4) var<storage, read> in_ptr: array<u32>;
@group(0) @binding(5) var<storage, read> in_syn: array<u32>;
@group(0) @binding(6) var<storage, read_write> weights: array<i32>;
@group(0) @binding(7) var<storage, read_write> rate: array<vec2<u32>>;

@compute @workgroup_size(WORKGROUP)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let j = global_index(gid, nwg);
    if j >= sim.n_neurons {
        return;
    }
    let c = culture_of(neurons[j].kind);
    let period = lps[c].scale_period;
    if !learns(c) || period == 0u || (stp.step + 1u) % period != 0u {
        return;
    }
    let lp = &lps[c];
    let cr = rate[j];
    let now = f32(cr.x) * (*lp).inv_period;
    let r = bitcast<f32>(cr.y) * (*lp).keep + now * (*lp).fresh;
    rate[j] = vec2<u32>(0u, bitcast<u32>(r));
    let factor = 1.0 + (*lp).gain * (((*lp).target_rate - r) * (*lp).inv_target);
    let end = in_ptr[j + 1u];
    for (var q = in_ptr[j]; q < end; q++) {
        let k = in_syn[q];
        weights[k] = clamp(i32(f32(weights[k]) * factor), 0, (*lp).w_max);
    }
}
