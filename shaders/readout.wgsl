// Stage 4, readout: each pad's voltage, the distance-weighted sum of nearby neurons' recorded
// membrane voltage (a spike's peak on its step), in fixed point (2^-10 mV).
// One invocation per pad. CPU twin: engine::cpu::readout.

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(2) var<storage, read> state: array<f32>;
@group(0) @binding(3) var<storage, read> readout_ptr: array<u32>;
@group(0) @binding(4) var<storage, read> readout_entries: array<ReadoutEntry>;
@group(0) @binding(5) var<storage, read_write> pad_out: array<i32>;

@compute @workgroup_size(WORKGROUP)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let p = global_index(gid, nwg);
    if (p >= sim.n_pads) {
        return;
    }
    let base = 2u * sim.n_neurons;
    var acc = 0i;
    let end = readout_ptr[p + 1u];
    for (var k = readout_ptr[p]; k < end; k++) {
        let e = readout_entries[k];
        acc = acc + i32(state[base + e.neuron] * e.weight * READOUT_SCALE);
    }
    pad_out[stp.batch_step * sim.n_pads + p] = acc;
}
