//! Unit tests of `integrate`: every compiled copy, on every path (one chunk, rayon's chunks, the
//! spinning pair, the noise drawn ahead), against `integrate_one` bit for bit.

use super::*;
use crate::engine::cpu::ahead::draw_pair_on;
use crate::engine::cpu::integrate_one;
use crate::engine::cpu::marks::CELLS;
use crate::engine::cpu::{ReadoutHalves, readout};
use crate::engine::decay::DecayTable;
use crate::engine::{
    COUNTER_FAULTS, COUNTER_RASTER, COUNTER_STEPS, CURRENT_SCALE, KIND_EXC, KIND_INH,
    MODEL_IZHIKEVICH, MODEL_LIF, NeuronParams, ReadoutEntry, S_ADAPT, S_NMDA, StepGains,
};

/// A mix of RS, FS and CH cells, a third without noise.
fn neurons(n: usize) -> Vec<NeuronParams> {
    (0..n)
        .map(|i| {
            let (a, b, c, d) = match i % 3 {
                0 => (0.02, 0.2, -65.0, 8.0),
                1 => (0.1, 0.2, -65.0, 2.0),
                _ => (0.02, 0.2, -50.0, 2.0),
            };
            let noise_scale = [0.0, 3.2, 1.28][(i / 3) % 3];
            NeuronParams {
                a,
                b,
                c,
                d,
                noise_scale,
                adapt_step: [0.0, 1.5, 0.25][(i / 5) % 3],
                bias: [0.0, 0.0, 2.5, -1.0][(i / 7) % 4],
                kind: if i % 5 == 4 { KIND_INH } else { KIND_EXC },
            }
        })
        .collect()
}

/// The decay table of [`sim`]: four classes' time constants, NMDA and adaptation.
fn table() -> (DecayTable, [u32; 4], [u32; 4], u32, u32) {
    let mut t = DecayTable::default();
    let rec = [1100.0, 125.0, 700.0, 144.0].map(|tau| t.slot(tau));
    let fac = [0.0, 1200.0, 20.0, 60.0].map(|tau| t.slot(tau));
    let nmda = t.slot(100.0);
    let adapt = t.slot(4000.0);
    (t, rec, fac, nmda, adapt)
}

fn sim(n: usize, model: u32) -> SimParams {
    let decay = (-1.0f32 / 10.0).exp();
    let (t, rec, fac, nmda, adapt) = table();
    let stp_u = [0.5, 0.05, 0.25, 0.32];
    SimParams {
        n_neurons: n as u32,
        n_pads: 1,
        ring_slots: 4,
        model,
        key0: 0x1234_5678,
        key1: 0x9abc_def0,
        n_stim_entries: 0,
        // Small, so later steps of a batch overflow the raster.
        raster_capacity: 200,
        lif_v_rest: -65.0,
        lif_v_reset: -70.0,
        lif_v_threshold: -50.0,
        lif_decay: decay,
        lif_gain: 10.0 * (1.0 - decay),
        lif_refractory: 3,
        nmda_decay: crate::engine::decay::decay(t.values(), nmda, 1),
        adapt_decay: crate::engine::decay::decay(t.values(), adapt, 1),
        stp_u,
        stp_inv_u: stp_u.map(|u| 1.0 / u),
        stp_rec: rec,
        stp_fac: fac,
    }
}

/// The gains of step t: NMDA on, and now and then drugs (sodium block included).
fn gains(t: u32) -> StepGains {
    match t % 13 {
        3..=5 => StepGains {
            ampa: 0.2,
            nmda: 0.004,
            gaba: 0.1,
            na: 0.35,
        },
        7 => StepGains {
            ampa: 0.5,
            nmda: 0.0,
            gaba: 1.0,
            na: 0.0,
        },
        _ => StepGains {
            ampa: 0.5,
            nmda: 0.005,
            gaba: 1.0,
            na: 1.0,
        },
    }
}

/// A reproducible input in fixed point: mostly a few mV, sometimes a strong kick; `plane`
/// 0 excitatory (never negative), 1 inhibitory (never positive), 2 direct.
fn input(i: usize, t: u32, plane: u32) -> i32 {
    let h = (i as u32 ^ t.wrapping_mul(0x9e37_79b9) ^ plane.wrapping_mul(0x27d4_eb2f))
        .wrapping_mul(0x85eb_ca6b);
    let h = h ^ (h >> 13);
    let mv = if h.is_multiple_of(11) {
        25.0
    } else {
        (h % 1000) as f32 / 250.0 - 1.0
    };
    let x = (mv * CURRENT_SCALE) as i32;
    match plane {
        0 => x.abs(),
        1 => -x.abs() / 2,
        _ => x / 4,
    }
}

/// The same disturbance on both sides: states that leave the finite range (the fault path),
/// now and then, on a few neurons.
fn disturb(state: &mut [f32], n: usize, t: u32) {
    if t % 9 == 4 {
        let j = (t as usize * 131) % n;
        state[j] = f32::NAN;
        state[(j + 1) % n] = 1e20;
        state[n + (j + 2) % n] = -1e31;
        state[(j + 3) % n] = f32::INFINITY;
    }
}

/// Slow currents at the edge of the normal range, on a few neurons without excitatory input
/// this step (`exc`: the step's excitatory ring slot): one decay step takes them below it
/// (flushed to 0 by both sides), and one is already subnormal.
fn tiny(state: &mut [f32], exc: &mut [i32], n: usize, t: u32) {
    if t % 7 == 2 {
        let j = (t as usize * 37) % n;
        for k in 0..4 {
            exc[(j + k) % n] = 0;
        }
        state[S_NMDA as usize * n + j] = 1.18e-38;
        state[S_ADAPT as usize * n + (j + 1) % n] = 1.175_6e-38;
        state[S_NMDA as usize * n + (j + 2) % n] = 1e-41;
        state[S_ADAPT as usize * n + (j + 3) % n] = 1e-41;
    }
}

/// `steps` steps from `first` in batches of 10: `integrate_with(simd, …)` against
/// `integrate_one` over every neuron in order, compared after every step, bit for bit.
/// With `slow` off: no cell has an adaptation step and the NMDA gain is 0 on every step
/// (the static synapses of the Brian2 peer), so `integrate` skips the slow currents.
/// With `ahead`, every step's noise comes from [`draw_pair_on`] (as the engine's helper
/// thread draws it) instead of from `integrate`'s own draw.
fn compare(
    simd: Simd,
    model: u32,
    n: usize,
    first: u32,
    pair: bool,
    slow: bool,
    ahead: bool,
) -> (u64, u64) {
    let sim = sim(n, model);
    let mut params = neurons(n);
    if !slow {
        params.iter_mut().for_each(|p| p.adapt_step = 0.0);
    }
    let soa = NeuronSoa {
        a: params.iter().map(|p| p.a).collect(),
        b: params.iter().map(|p| p.b).collect(),
        c: params.iter().map(|p| p.c).collect(),
        d: params.iter().map(|p| p.d).collect(),
        noise_scale: params.iter().map(|p| p.noise_scale).collect(),
        adapt_step: params.iter().map(|p| p.adapt_step).collect(),
        bias: params.iter().map(|p| p.bias).collect(),
        kind: params.iter().map(|p| p.kind).collect(),
        any_bias: true,
        any_adapt: slow,
    };
    let (table, ..) = table();
    let table = table.values();
    let mut state: Vec<f32> = (0..n)
        .map(|i| -65.0 + (i % 7) as f32)
        .chain((0..n).map(|i| {
            if model == MODEL_LIF {
                (i % 2) as f32
            } else {
                -13.0
            }
        }))
        .chain(std::iter::repeat_n(-65.0, n))
        .chain((0..8 * n).map(|k| [0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0][k / n]))
        .collect();
    let mut ring = vec![0i32; (2 * sim.ring_slots as usize + 1) * n];
    let mut last = vec![0u32; n];
    let mut last_r = last.clone();
    let mut work = IntegrateWork::new(n);
    if pair {
        work.pair = SpinPair::new();
        assert!(work.pair.is_some(), "no helper thread");
    }
    let (mut state_r, mut ring_r) = (state.clone(), ring.clone());
    let (mut spikes, mut spikes_r) = (vec![0u32; n], vec![0u32; n]);
    let batch = 10usize;
    let (mut total_spikes, mut total_faults) = (0u64, 0u64);
    let (mut even, mut odd) = (vec![0f32; n], vec![0f32; n]);
    // Three pads over cells of both halves, summed per half (the split step's kernel 4) and
    // held to `readout`.
    let entries: Vec<ReadoutEntry> = (0..n)
        .step_by(7)
        .map(|i| ReadoutEntry {
            neuron: i as u32,
            weight: 0.1 + (i % 5) as f32 * 0.2,
        })
        .collect();
    let e = entries.len() as u32;
    let readout_ptr = [0, e / 3, 2 * e / 3, e];
    let halves = ReadoutHalves::new(&readout_ptr, &entries, n / 2);
    // The engine stores no recorded voltage while it steps (the pads come from v and the
    // flags), and fills them in when the state is read: every other step does so here.
    let mut parts: [Vec<i32>; 2] = Default::default();
    let sim3 = SimParams { n_pads: 3, ..sim };
    let marks = RingMarks::new(sim.ring_slots as usize, n);
    for b0 in (0..60u32).step_by(batch) {
        let mut counters = vec![0u32; COUNTER_STEPS + batch];
        let mut raster = vec![0u32; 2 * sim.raster_capacity as usize];
        let (mut counters_r, mut raster_r) = (counters.clone(), raster.clone());
        for s in 0..batch as u32 {
            let t = first + b0 + s;
            let mut g = gains(t);
            if !slow {
                g.nmda = 0.0;
            }
            let stp = StepParams::new(t, s, g);
            let slot = (t % sim.ring_slots) as usize;
            let plane = sim.ring_slots as usize * n;
            for i in 0..n {
                for (p, at) in [slot * n, plane + slot * n, 2 * plane]
                    .into_iter()
                    .enumerate()
                {
                    ring[at + i] = input(i, t, p as u32);
                    ring_r[at + i] = input(i, t, p as u32);
                }
            }
            disturb(&mut state, n, t);
            disturb(&mut state_r, n, t);
            if slow {
                tiny(&mut state, &mut ring[slot * n..(slot + 1) * n], n, t);
                tiny(&mut state_r, &mut ring_r[slot * n..(slot + 1) * n], n, t);
            }
            // In the larger cultures, on even steps every third block of cells gets no synaptic
            // input (its excitatory input moves to the direct plane); the marks then leave
            // those blocks' ring cells unread (`RING = false`), as `deliver`'s would. (The
            // smaller ones keep every input, so that their rasters still overflow.)
            for first in (0..n).step_by(CELLS) {
                let cells = first..(first + CELLS).min(n);
                let rows = [slot, sim.ring_slots as usize + slot];
                if n > 10_000 && t.is_multiple_of(2) && (first / CELLS) % 3 == 1 {
                    for r in [&mut ring, &mut ring_r] {
                        for i in cells.clone() {
                            let e = std::mem::take(&mut r[slot * n + i]);
                            r[2 * plane + i] = r[2 * plane + i].wrapping_add(e);
                            r[plane + slot * n + i] = 0;
                        }
                    }
                }
                for row in rows {
                    if ring[row * n..][cells.clone()].iter().any(|&x| x != 0) {
                        marks.mark(row, first);
                    }
                }
            }
            let given = ahead.then(|| {
                if t & 1 == 0 || t == first {
                    let key = (sim.key0, sim.key1);
                    draw_pair_on(simd, key, t >> 1, &soa.noise_scale, &mut even, &mut odd);
                }
                if t & 1 == 0 { &even[..] } else { &odd[..] }
            });
            integrate_with(
                simd,
                &sim,
                &stp,
                &soa,
                &mut state,
                &mut ring,
                &mut counters,
                &mut spikes,
                &mut raster,
                &mut last,
                table,
                &mut work,
                Extras {
                    noise: given,
                    readout: Some((&halves, &mut parts)),
                    lazy_v_out: t % 2 == 1,
                    marks: Some(&marks),
                },
            );
            marks.clear_slot(slot);
            work.complete_v_out(&mut state);
            let mut want = vec![0i32; 3];
            readout(
                &sim3,
                &StepParams::new(t, 0, g),
                &state,
                &readout_ptr,
                &entries,
                &mut want,
            );
            let got: Vec<i32> = (0..3)
                .map(|p| parts[0][p].wrapping_add(parts[1][p]))
                .collect();
            for i in 0..n as u32 {
                integrate_one(
                    &sim,
                    &stp,
                    &params,
                    &mut state_r,
                    &mut ring_r,
                    &mut counters_r,
                    &mut spikes_r,
                    &mut raster_r,
                    &mut last_r,
                    table,
                    i,
                );
            }
            let what = format!(
                "{simd:?}, model {model}, {n} neurons, pair {pair}, slow {slow}, ahead \
                 {ahead}, step {t}"
            );
            if let Some(k) = (0..state.len()).find(|&k| state[k].to_bits() != state_r[k].to_bits())
            {
                panic!(
                    "{what}: state[{k}] (neuron {}, section {}) is {} vectorised, {} \
                     integrate_one",
                    k % n,
                    k / n,
                    state[k],
                    state_r[k]
                );
            }
            assert_eq!(got, want, "{what}: pad sums of the halves");
            assert_eq!(last, last_r, "{what}: last spikes");
            assert_eq!(ring, ring_r, "{what}: ring");
            assert_eq!(counters, counters_r, "{what}: counters");
            let count = counters[COUNTER_STEPS + s as usize] as usize;
            assert_eq!(spikes[..count], spikes_r[..count], "{what}: spike list");
            assert_eq!(raster, raster_r, "{what}: raster");
        }
        total_spikes += counters[COUNTER_STEPS..]
            .iter()
            .map(|&c| c as u64)
            .sum::<u64>();
        total_faults += counters[COUNTER_FAULTS] as u64;
        assert!(
            counters[COUNTER_RASTER] > sim.raster_capacity || n < 1000,
            "the raster never overflowed: {} of {} (n {n}, model {model}, b0 {b0})",
            counters[COUNTER_RASTER],
            sim.raster_capacity
        );
    }
    // No slow current is left subnormal.
    for plane in [S_NMDA, S_ADAPT] {
        let at = plane as usize * n;
        let sub = state[at..at + n]
            .iter()
            .filter(|x| x.is_subnormal())
            .count();
        assert_eq!(sub, 0, "plane {plane}: subnormal slow currents");
    }
    (total_spikes, total_faults)
}

#[test]
fn every_simd_copy_matches_integrate_one_bit_for_bit() {
    let copies = Simd::supported();
    eprintln!("copies tested: {copies:?}");
    for simd in copies {
        for model in [MODEL_IZHIKEVICH, MODEL_LIF] {
            // One chunk (odd length, odd start: the fresh odd-step noise path first), rayon's
            // chunks, the two halves of the spinning pair, and the noise drawn ahead (odd
            // start: the first pair's odd half). Each with the slow currents and without
            // (the skipped path).
            for (n, first, pair, ahead) in [
                (3001, 7, false, false),
                (20_001, 0, false, false),
                (20_001, 3, true, false),
                (3001, 5, false, true),
            ] {
                for slow in [true, false] {
                    let (spikes, faults) = compare(simd, model, n, first, pair, slow, ahead);
                    assert!(spikes > 100, "{simd:?} model {model}: {spikes} spikes");
                    assert!(faults > 0, "{simd:?} model {model}: no faults");
                }
            }
        }
    }
}
