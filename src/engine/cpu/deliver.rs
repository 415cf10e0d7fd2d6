//! Stage 3 on the CPU, mirroring `shaders/deliver.wgsl`: every spike of this step sends its
//! fixed-point weight (2⁻¹⁶) through each outgoing CSR synapse into the target's ring slot
//! `delay` ms ahead. Integer sums, so the order of spikes and synapses (and the thread count)
//! does not change a bit; work is proportional to spikes, not synapses.

use std::sync::atomic::{AtomicI32, Ordering};

use rayon::prelude::*;

use crate::engine::{COUNTER_STEPS, SimParams, StepParams};

/// Synaptic events per step from which delivery is split across rayon's threads (below it, the
/// fork-join costs more than the additions).
const PARALLEL_EVENTS: usize = 50_000;

/// Stage 3: deliver this step's spikes through the CSR synapses into the ring.
/// GPU twin: `shaders/deliver.wgsl`; arguments in its binding order (sim, stp, counters, spikes,
/// row_ptr, syn, weights, ring).
#[allow(
    clippy::too_many_arguments,
    reason = "mirrors the shader's bindings in binding order"
)]
pub fn deliver(
    sim: &SimParams,
    step: &StepParams,
    counters: &[u32],
    spikes: &[u32],
    row_ptr: &[u32],
    syn: &[u32],
    weights: &[i32],
    ring: &mut [i32],
) {
    let n = sim.n_neurons as usize;
    let count = counters[COUNTER_STEPS + step.batch_step as usize] as usize;
    let spikes = &spikes[..count];
    let events: usize = spikes
        .iter()
        .map(|&j| (row_ptr[j as usize + 1] - row_ptr[j as usize]) as usize)
        .sum();
    let slots = sim.ring_slots;
    let t = step.step;
    if events < PARALLEL_EVENTS {
        for &j in spikes {
            for k in row_ptr[j as usize] as usize..row_ptr[j as usize + 1] as usize {
                let (target, delay) = (syn[k] & 0x00ff_ffff, syn[k] >> 24);
                let slot = (t.wrapping_add(delay) % slots) as usize;
                let cell = &mut ring[slot * n + target as usize];
                *cell = cell.wrapping_add(weights[k]);
            }
        }
    } else {
        // SAFETY: AtomicI32 has the size and alignment of i32, and `ring` is borrowed mutably,
        // so nothing else accesses it while these atomics exist.
        let atomic: &[AtomicI32] = unsafe {
            std::slice::from_raw_parts(ring.as_mut_ptr() as *const AtomicI32, ring.len())
        };
        spikes.par_iter().for_each(|&j| {
            for k in row_ptr[j as usize] as usize..row_ptr[j as usize + 1] as usize {
                let (target, delay) = (syn[k] & 0x00ff_ffff, syn[k] >> 24);
                let slot = (t.wrapping_add(delay) % slots) as usize;
                atomic[slot * n + target as usize].fetch_add(weights[k], Ordering::Relaxed);
            }
        });
    }
}
