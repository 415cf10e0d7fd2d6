//! Kernel 3 on the CPU, mirroring `shaders/deliver.wgsl`: every spike of this step sends its
//! fixed-point weight (2⁻¹⁶), scaled by the spike's Tsodyks–Markram efficacy for the target's
//! kind, through each outgoing CSR synapse into the target's ring slot `delay` ms ahead:
//! excitatory weights (≥ 0) into the excitatory plane, inhibitory ones into the inhibitory plane.
//! A row lists its excitatory targets first, up to `row_split`. Integer sums, so the order of
//! spikes and synapses (and the thread count) does not change a bit; work is proportional to
//! spikes, not synapses.

use std::sync::atomic::{AtomicI32, Ordering};

use rayon::prelude::*;

use super::marks::RingMarks;
use super::spin::SpinPair;
use crate::engine::{S_EFF_E, S_EFF_I, SimParams, StepParams};

/// Synaptic events per step from which delivery is split across rayon's threads (below it, the
/// fork-join costs more than the additions).
const PARALLEL_EVENTS: usize = 50_000;

/// One synapse's ring row (plane and slot: `row · n` is where it starts) and its target (the
/// shader's `add`).
#[inline(always)]
fn target_row(sim: &SimParams, t: u32, td: u32, w: i32) -> (usize, usize) {
    let (at, slots) = (t.wrapping_add(td >> 24), sim.ring_slots);
    // The network's ring has a power-of-two size (`Network::from_culture`): a mask, not a
    // division (the same slot: x mod 2^k is x & (2^k − 1)).
    let slot = if slots.is_power_of_two() {
        at & (slots - 1)
    } else {
        at % slots
    };
    let plane = if w >= 0 { 0 } else { sim.ring_slots };
    ((plane + slot) as usize, (td & 0x00ff_ffff) as usize)
}

/// A weight scaled by its spike's efficacy as the shader scales it, `i32(f32(w) · eff)`.
#[inline(always)]
fn scaled(w: i32, eff: f32) -> i32 {
    (w as f32 * eff) as i32
}

/// Each synapse of one range (`syn`, `weights`: a spike's excitatory or inhibitory targets,
/// efficacy `eff`) as `add(ring row, target, scaled weight)`. With an efficacy of exactly 1
/// (static synapses) the scaled weight is w itself wherever f32(w) is exact (|w| ≤ 2²⁴), so
/// those weights are added as they are — the same integers, without the conversions.
#[inline(always)]
fn each_target(
    sim: &SimParams,
    t: u32,
    syn: &[u32],
    weights: &[i32],
    eff: f32,
    mut add: impl FnMut(usize, usize, i32),
) {
    if eff == 1.0 {
        for (&td, &w) in syn.iter().zip(weights) {
            let (row, neuron) = target_row(sim, t, td, w);
            // A branch, not a select: the conversions are left out, not computed and dropped.
            if w.unsigned_abs() <= 1 << 24 {
                add(row, neuron, w);
            } else {
                add(row, neuron, scaled(w, eff));
            }
        }
    } else {
        for (&td, &w) in syn.iter().zip(weights) {
            let (row, neuron) = target_row(sim, t, td, w);
            add(row, neuron, scaled(w, eff));
        }
    }
}

/// Kernel 3: deliver this step's spikes through the CSR synapses into the ring.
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
    deliver_on(
        None, None, sim, step, counters, spikes, row_ptr, row_split, syn, weights, state, ring,
    )
}

/// [`deliver`], or with `halves` on two threads, here and on the helper: each adds the
/// synapses whose targets are on its side of neuron `mid` (its rows of the ring), reading every
/// spike's row. The same integer sums, so the same bits; no atomics, and each side's ring rows
/// stay in its own core's cache where the step is split at `mid` too. With `marks`, every
/// block of a slot it adds to is marked (see `marks`).
#[allow(
    clippy::too_many_arguments,
    reason = "deliver's arguments plus the helper, the split and the ring's marks"
)]
pub(crate) fn deliver_on(
    halves: Option<(&mut SpinPair, usize)>,
    marks: Option<&RingMarks>,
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

    if let Some((pair, mid)) = halves {
        // The delay planes' rows (the direct input after them is not deliver's), each cut at
        // mid.
        let planes = 2 * sim.ring_slots as usize;
        let (mut low, mut high): (Vec<&mut [i32]>, Vec<&mut [i32]>) = ring[..planes * n]
            .chunks_mut(n)
            .map(|row| row.split_at_mut(mid))
            .unzip();
        let side = |ring_rows: &mut [&mut [i32]], lo: usize, hi: usize| {
            for &j in spikes {
                for (range, eff) in rows(j) {
                    let (syn, weights) = (&syn[range.clone()], &weights[range]);
                    let mut add = |row: usize, neuron: usize, w: i32| {
                        let cell = &mut ring_rows[row][neuron - lo];
                        *cell = cell.wrapping_add(w);
                    };
                    // Marking or not, chosen once per range rather than per synapse.
                    match marks {
                        Some(marks) => each_target(sim, t, syn, weights, eff, |row, neuron, w| {
                            if (lo..hi).contains(&neuron) {
                                add(row, neuron, w);
                                marks.mark(row, neuron);
                            }
                        }),
                        None => each_target(sim, t, syn, weights, eff, |row, neuron, w| {
                            if (lo..hi).contains(&neuron) {
                                add(row, neuron, w);
                            }
                        }),
                    }
                }
            }
        };
        pair.join(|| side(&mut low, 0, mid), || side(&mut high, mid, n));
        return;
    }
    let events: usize = spikes
        .iter()
        .map(|&j| (row_ptr[j as usize + 1] - row_ptr[j as usize]) as usize)
        .sum();
    if events < PARALLEL_EVENTS {
        for &j in spikes {
            for (range, eff) in rows(j) {
                let (syn, weights) = (&syn[range.clone()], &weights[range]);
                let mut add = |row: usize, neuron: usize, w: i32| {
                    let cell = row * n + neuron;
                    ring[cell] = ring[cell].wrapping_add(w);
                };
                match marks {
                    Some(marks) => each_target(sim, t, syn, weights, eff, |row, neuron, w| {
                        add(row, neuron, w);
                        marks.mark(row, neuron);
                    }),
                    None => each_target(sim, t, syn, weights, eff, &mut add),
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
                    let (row, neuron) = target_row(sim, t, syn[k], weights[k]);
                    atomic[row * n + neuron].fetch_add(scaled(weights[k], eff), Ordering::Relaxed);
                    if let Some(marks) = marks {
                        marks.mark(row, neuron);
                    }
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::{COUNTER_STEPS, StepGains};

    /// One thread, two halves at four split points and a plain reference (each synapse's cell
    /// by `%`) agree, with a power-of-two ring (the mask) and another size.
    #[test]
    fn delivering_on_two_halves_adds_what_one_thread_adds() {
        let n = 1001usize;
        // Every neuron a row of 30 targets (unsorted, both halves, delays 1–7 ms), excitatory
        // targets first; weights of both signs.
        let mut h = 0x9e37_79b9u32;
        let mut next = || {
            h ^= h << 13;
            h ^= h >> 17;
            h ^= h << 5;
            h
        };
        let (mut row_ptr, mut row_split, mut syn, mut weights) =
            (vec![0u32], vec![], vec![], vec![]);
        for _ in 0..n {
            for k in 0..30 {
                if k == 20 {
                    row_split.push(syn.len() as u32);
                }
                syn.push((next() % n as u32) | ((1 + next() % 7) << 24));
                // A few weights beyond 2^24, which f32 does not hold exactly.
                let w = if k % 13 == 3 {
                    (1 << 24) + 1 + (next() % 50_000) as i32
                } else {
                    (next() % 50_000) as i32
                };
                weights.push(if k < 20 { w } else { -w });
            }
            row_ptr.push(syn.len() as u32);
        }
        let mut state = vec![1.0f32; crate::engine::STATE_SECTIONS * n];
        for (i, x) in state[S_EFF_E as usize * n..(S_EFF_I as usize + 1) * n]
            .iter_mut()
            .enumerate()
        {
            // Every fifth neuron's spikes at efficacy 1, as static synapses have.
            *x = if i % 5 == 0 {
                1.0
            } else {
                0.25 + (i % 7) as f32 * 0.1
            };
        }
        let spikes: Vec<u32> = (0..n as u32).filter(|i| i % 3 == 1).collect();
        let mut counters = vec![0u32; COUNTER_STEPS + 1];
        counters[COUNTER_STEPS] = spikes.len() as u32;
        let gains = StepGains {
            ampa: 1.0,
            nmda: 0.0,
            gaba: 1.0,
            na: 1.0,
        };
        let t = 13u32;
        let step = StepParams::new(t, 0, gains);
        let mut pair = SpinPair::new().expect("a thread");
        for slots in [8u32, 6] {
            let sim = SimParams {
                n_neurons: n as u32,
                ring_slots: slots,
                ..bytemuck::Zeroable::zeroed()
            };
            let len = (2 * slots as usize + 1) * n;
            let mut want = vec![0i32; len];
            for &j in &spikes {
                let j = j as usize;
                for k in row_ptr[j] as usize..row_ptr[j + 1] as usize {
                    let eff = if k < row_split[j] as usize {
                        state[S_EFF_E as usize * n + j]
                    } else {
                        state[S_EFF_I as usize * n + j]
                    };
                    let slot = (t + (syn[k] >> 24)) % slots;
                    let plane = if weights[k] >= 0 { 0 } else { slots };
                    let cell = ((plane + slot) as usize) * n + (syn[k] & 0xff_ffff) as usize;
                    want[cell] = want[cell].wrapping_add((weights[k] as f32 * eff) as i32);
                }
            }
            let (mut one, mut two) = (vec![0i32; len], vec![0i32; len]);
            let args = (&row_ptr, &row_split, &syn, &weights);
            deliver(
                &sim, &step, &counters, &spikes, args.0, args.1, args.2, args.3, &state, &mut one,
            );
            assert_eq!(one, want, "{slots} slots: one thread");
            // With marks: the same sums, and every block holding a non-zero cell marked.
            let covered = |ring: &[i32], marks: &RingMarks| {
                (0..slots as usize).all(|slot| {
                    (0..n).step_by(64).all(|first| {
                        let len = 64.min(n - first);
                        let zero = [slot, slots as usize + slot].iter().all(|&row| {
                            ring[row * n + first..row * n + first + len]
                                .iter()
                                .all(|&x| x == 0)
                        });
                        zero || !marks.clean(slot, first, len)
                    })
                })
            };
            // `deliver_on` with fresh marks into a zeroed `out`; the marks.
            let marked = |halves: Option<(&mut SpinPair, usize)>,
                          counters: &[u32],
                          spikes: &[u32],
                          out: &mut [i32]| {
                let marks = RingMarks::new(slots as usize, n);
                out.fill(0);
                deliver_on(
                    halves,
                    Some(&marks),
                    &sim,
                    &step,
                    counters,
                    spikes,
                    args.0,
                    args.1,
                    args.2,
                    args.3,
                    &state,
                    out,
                );
                marks
            };
            let marks = marked(None, &counters, &spikes, &mut two);
            assert_eq!(one, two, "{slots} slots: one thread, marking");
            assert!(
                covered(&two, &marks),
                "{slots} slots: an unmarked block holds input"
            );
            // The slot of this step itself receives nothing (delays 1–7 of 8 slots).
            if slots == 8 {
                assert!(marks.clean((t % slots) as usize, 0, n));
            }
            // Enough events for rayon's atomic path (every spike listed 7 times: 70 000).
            let many: Vec<u32> = (0..7).flat_map(|_| spikes.iter().copied()).collect();
            let mut counters7 = counters.clone();
            counters7[COUNTER_STEPS] = many.len() as u32;
            let (mut seven, mut seven_marked) = (vec![0i32; len], vec![0i32; len]);
            deliver(
                &sim, &step, &counters7, &many, args.0, args.1, args.2, args.3, &state, &mut seven,
            );
            let marks = marked(None, &counters7, &many, &mut seven_marked);
            assert_eq!(seven, seven_marked, "{slots} slots: atomic path, marking");
            assert!(covered(&seven_marked, &marks), "{slots} slots: atomic path");
            for mid in [0, 1, n / 2, n - 1] {
                let marks = marked(Some((&mut pair, mid)), &counters, &spikes, &mut two);
                assert_eq!(one, two, "{slots} slots: split at {mid}");
                assert!(
                    covered(&two, &marks),
                    "{slots} slots: split at {mid}, marks"
                );
            }
            assert!(one.iter().filter(|&&x| x != 0).count() > n);
        }
    }
}
