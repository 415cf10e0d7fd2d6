//! Stage 3 on the CPU, mirroring `shaders/deliver.wgsl`: every spike of this step sends its
//! fixed-point weight (2⁻¹⁶), scaled by the spike's Tsodyks–Markram efficacy for the target's
//! kind, through each outgoing CSR synapse into the target's ring slot `delay` ms ahead:
//! excitatory weights (≥ 0) into the excitatory plane, inhibitory ones into the inhibitory plane.
//! A row lists its excitatory targets first, up to `row_split`. Integer sums, so the order of
//! spikes and synapses (and the thread count) does not change a bit; work is proportional to
//! spikes, not synapses.

use std::sync::atomic::{AtomicI32, Ordering};

use rayon::prelude::*;

use crate::engine::{S_EFF_E, S_EFF_I, SimParams, StepParams};

/// Synaptic events per step from which delivery is split across rayon's threads (below it, the
/// fork-join costs more than the additions).
const PARALLEL_EVENTS: usize = 50_000;

/// One synapse's ring cell and scaled weight (the shader's `add`).
#[inline(always)]
fn target(sim: &SimParams, t: u32, td: u32, w: i32, eff: f32) -> (usize, i32) {
    let n = sim.n_neurons;
    let slot = t.wrapping_add(td >> 24) % sim.ring_slots;
    let plane = if w >= 0 { 0 } else { sim.ring_slots * n };
    let cell = plane as usize + (slot * n) as usize + (td & 0x00ff_ffff) as usize;
    (cell, (w as f32 * eff) as i32)
}

/// Stage 3: deliver this step's spikes through the CSR synapses into the ring.
/// GPU twin: `shaders/deliver.wgsl`; arguments in its binding order (sim, stp, counters, spikes,
/// row_ptr, row_split, syn, weights, state, ring).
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
    row_split: &[u32],
    syn: &[u32],
    weights: &[i32],
    state: &[f32],
    ring: &mut [i32],
) {
    let n = sim.n_neurons as usize;
    let count = counters[step.list_counter as usize] as usize;
    let spikes = &spikes[..count];
    let events: usize = spikes
        .iter()
        .map(|&j| (row_ptr[j as usize + 1] - row_ptr[j as usize]) as usize)
        .sum();
    let t = step.step;
    let eff_e = &state[S_EFF_E as usize * n..(S_EFF_E as usize + 1) * n];
    let eff_i = &state[S_EFF_I as usize * n..(S_EFF_I as usize + 1) * n];
    // Each spike's synapses: (range, efficacy) for its excitatory, then inhibitory targets.
    let rows = |j: u32| {
        let j = j as usize;
        let (start, split, end) = (
            row_ptr[j] as usize,
            row_split[j] as usize,
            row_ptr[j + 1] as usize,
        );
        [(start..split, eff_e[j]), (split..end, eff_i[j])]
    };
    if events < PARALLEL_EVENTS {
        for &j in spikes {
            for (range, eff) in rows(j) {
                for k in range {
                    let (cell, w) = target(sim, t, syn[k], weights[k], eff);
                    ring[cell] = ring[cell].wrapping_add(w);
                }
            }
        }
    } else {
        // SAFETY: AtomicI32 has the size and alignment of i32, and `ring` is borrowed mutably,
        // so nothing else accesses it while these atomics exist.
        let atomic: &[AtomicI32] = unsafe {
            std::slice::from_raw_parts(ring.as_mut_ptr() as *const AtomicI32, ring.len())
        };
        spikes.par_iter().for_each(|&j| {
            for (range, eff) in rows(j) {
                for k in range {
                    let (cell, w) = target(sim, t, syn[k], weights[k], eff);
                    atomic[cell].fetch_add(w, Ordering::Relaxed);
                }
            }
        });
    }
}
