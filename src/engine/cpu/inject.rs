//! Kernel 1 on the CPU, mirroring `shaders/inject.wgsl`: each stimulated pad's amplitude this
//! step (mV-equivalent input current), times each nearby neuron's distance weight, added in
//! fixed point (2⁻¹⁶) to the neuron's direct input of this step (the ring's last plane, which
//! no drug acts on). Integer sums, so the entries' order (one GPU invocation each) does not
//! matter.

use crate::engine::{CURRENT_SCALE, SimParams, StepParams, StimEntry};

/// Kernel 1: stimulation into this step's direct input. GPU twin: `shaders/inject.wgsl`;
/// arguments in its binding order (sim, stp, stim_amp, stim_entries, ring).
pub fn inject(
    sim: &SimParams,
    step: &StepParams,
    stim_amp: &[f32],
    stim_entries: &[StimEntry],
    ring: &mut [i32],
) {
    let n = sim.n_neurons as usize;
    let direct = 2 * sim.ring_slots as usize * n;
    let amps = &stim_amp[step.batch_step as usize * sim.n_pads as usize..];
    for e in stim_entries {
        let amp = amps[e.pad as usize];
        if amp != 0.0 {
            // `as i32` saturates, as WGSL's i32(f32) conversion clamps.
            let add = (amp * e.weight * CURRENT_SCALE) as i32;
            let cell = &mut ring[direct + e.neuron as usize];
            *cell = cell.wrapping_add(add);
        }
    }
}
