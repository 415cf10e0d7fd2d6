//! Stage 4 on the CPU, mirroring `shaders/readout.wgsl`: each pad's voltage, the
//! distance-weighted sum of nearby neurons' recorded membrane voltage (`v_out`, mV; a spike's
//! +30 mV peak on its step), accumulated in fixed point (2⁻¹⁰ mV) so the sum does not depend on
//! the order of the entries.

use crate::engine::{READOUT_SCALE, ReadoutEntry, SimParams, StepParams};

/// Stage 4: pad voltages. GPU twin: `shaders/readout.wgsl`; arguments in its binding order
/// (sim, stp, state, readout_ptr, readout_entries, pad_out).
pub fn readout(
    sim: &SimParams,
    step: &StepParams,
    state: &[f32],
    readout_ptr: &[u32],
    readout_entries: &[ReadoutEntry],
    pad_out: &mut [i32],
) {
    let n = sim.n_neurons as usize;
    // The `state` binding holds v, u, v_out, n each.
    let v_out = &state[2 * n..3 * n];
    let base = step.batch_step as usize * sim.n_pads as usize;
    for p in 0..sim.n_pads as usize {
        let mut acc = 0i32;
        for e in &readout_entries[readout_ptr[p] as usize..readout_ptr[p + 1] as usize] {
            acc = acc.wrapping_add((v_out[e.neuron as usize] * e.weight * READOUT_SCALE) as i32);
        }
        pad_out[base + p] = acc;
    }
}
