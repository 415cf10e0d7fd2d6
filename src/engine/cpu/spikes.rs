//! The spike branch of `integrate`, in two passes: [`scan`] finds a range's spikes and faults
//! in its flags and resets those cells (`neuron::reset`; on the thread that integrated the
//! range, so its flags and cells never cross to another core), and [`record`] does what a spike changes beyond the neuron — its Tsodyks–Markram
//! release, the time of its last spike, the step's spike list for `deliver`, the batch raster,
//! the counters — for every spike of the step in neuron order (the shader's spike and fault
//! branches, serialised).

use super::NeuronSoa;
use super::neuron::{Cell, reset};
use super::release::release;
use crate::engine::{COUNTER_FAULTS, COUNTER_RASTER, COUNTER_STEPS, SimParams, StepParams};

/// What [`scan`] found in one range of neurons: its spikes (neuron indices, ascending) and its
/// faults.
#[derive(Debug, Clone, Default)]
pub(super) struct Found {
    pub(super) spikes: Vec<u32>,
    pub(super) faults: u32,
}

/// How [`scan`] resets the cells it finds: the parameters, the model, whether the slow
/// currents are live, and the range's state (its first cell is neuron `first`).
pub(super) struct Reset<'a> {
    pub(super) p: &'a NeuronSoa,
    pub(super) lif: bool,
    pub(super) slow: bool,
    pub(super) cell: Cell<'a>,
}

/// The spikes and faults of neurons `first..first + flags.len()` from their flags (bit 0
/// spiked, bit 1 fault: a fault is not a spike), each cell reset as it is found.
pub(super) fn scan(flags: &[u8], first: usize, found: &mut Found, fix: &mut Reset) {
    found.spikes.clear();
    found.faults = 0;
    let mut at = 0;
    let mut found_one = |at: usize, f: u8| {
        reset(fix.p, fix.lif, fix.slow, &mut fix.cell, first + at, at, f);
        if f & 2 != 0 {
            found.faults += 1;
        } else {
            found.spikes.push((first + at) as u32);
        }
    };
    let mut lines = flags.chunks_exact(QUIET);
    for line in &mut lines {
        // A cache line of flags as eight words: skip it if all are 0, else find each non-zero
        // byte of each non-zero word, lowest first (little-endian: the lowest byte is the
        // lowest neuron).
        let mut w = [0u64; QUIET / 8];
        for (k, b) in line.chunks_exact(8).enumerate() {
            w[k] = u64::from_le_bytes(b.try_into().expect("eight bytes"));
        }
        if w.iter().fold(0, |a, &x| a | x) != 0 {
            for (k, &x) in w.iter().enumerate() {
                let mut x = x;
                while x != 0 {
                    let byte = (x.trailing_zeros() / 8) as usize;
                    found_one(at + 8 * k + byte, line[8 * k + byte]);
                    x &= !(0xff << (8 * byte));
                }
            }
        }
        at += QUIET;
    }
    for (k, &f) in lines.remainder().iter().enumerate() {
        if f != 0 {
            found_one(at + k, f);
        }
    }
}

/// Flags [`scan`] tests at once (one cache line).
const QUIET: usize = 64;

/// What a spike changes beyond the neuron itself: its synapses' release.
pub(super) struct Spiking<'a> {
    pub(super) kind: &'a [u32],
    pub(super) state: &'a mut [f32],
    pub(super) last_spike: &'a mut [u32],
    pub(super) decay_table: &'a [f32],
}

/// The step's spikes from `found` (ranges in neuron order): release, last spike, spike list,
/// raster and counters, in neuron order.
pub(super) fn record(
    sim: &SimParams,
    stp: &StepParams,
    found: &[Found],
    sp: Spiking,
    counters: &mut [u32],
    spikes: &mut [u32],
    raster: &mut [u32],
) {
    let n = sim.n_neurons;
    let mut count = 0usize;
    for &i in found.iter().flat_map(|f| &f.spikes) {
        let iu = i;
        let i = i as usize;
        let delta = stp.step.wrapping_sub(sp.last_spike[i]);
        sp.last_spike[i] = stp.step;
        let kind = sp.kind[i];
        release(sim, sp.state, sp.decay_table, iu, n, 2 * kind, 0, delta);
        release(sim, sp.state, sp.decay_table, iu, n, 2 * kind + 1, 1, delta);
        spikes[count] = iu;
        count += 1;
        let r = counters[COUNTER_RASTER] as usize;
        if r < sim.raster_capacity as usize {
            raster[2 * r] = stp.batch_step;
            raster[2 * r + 1] = iu;
        }
        counters[COUNTER_RASTER] = counters[COUNTER_RASTER].saturating_add(1);
    }
    counters[COUNTER_FAULTS] += found.iter().map(|f| f.faults).sum::<u32>();
    counters[COUNTER_STEPS + stp.batch_step as usize] += count as u32;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scan_finds_every_spike_in_order_and_counts_faults_apart() {
        // Spikes at the edges of words and lines and in the last, partial line; faults (bit
        // 1, with or without bit 0) are not spikes.
        let mut flags = vec![0u8; 1001];
        let spikes = [0usize, 7, 8, 63, 64, 127, 128, 500, 999, 1000];
        for &i in &spikes {
            flags[i] = 1;
        }
        for &i in &[9usize, 65, 998] {
            flags[i] = if i % 2 == 0 { 2 } else { 3 };
        }
        // Cells 40..1041 of 1041, Izhikevich with the slow currents: each found cell is reset
        // (v = c, u += d or u = b·c, adaptation step or slow currents cleared), the others
        // are left as they are.
        let n = 1041;
        let p = NeuronSoa {
            a: vec![0.02; n],
            b: vec![0.25; n],
            c: (0..n).map(|i| -60.0 - (i % 5) as f32).collect(),
            d: vec![4.0; n],
            noise_scale: vec![0.0; n],
            adapt_step: vec![0.5; n],
            bias: vec![0.0; n],
            kind: vec![0; n],
            any_bias: false,
            any_adapt: true,
        };
        let m = flags.len();
        let (mut v, mut u) = (vec![31.0f32; m], vec![-10.0f32; m]);
        let (mut adapt, mut nmda) = (vec![1.0f32; m], vec![2.0f32; m]);
        let mut fix = Reset {
            p: &p,
            lif: false,
            slow: true,
            cell: Cell {
                v: &mut v,
                u: &mut u,
                adapt: &mut adapt,
                nmda: &mut nmda,
            },
        };
        let mut found = Found::default();
        scan(&flags, 40, &mut found, &mut fix);
        let want: Vec<u32> = spikes.iter().map(|&i| (i + 40) as u32).collect();
        assert_eq!(found.spikes, want);
        assert_eq!(found.faults, 3);
        for k in 0..m {
            let c = p.c[k + 40];
            let got = (v[k], u[k], adapt[k], nmda[k]);
            let want = match flags[k] {
                0 => (31.0, -10.0, 1.0, 2.0),
                1 => (c, -6.0, 1.5, 2.0),
                _ => (c, 0.25 * c, 0.0, 0.0),
            };
            assert_eq!(got, want, "cell {k}, flag {}", flags[k]);
        }
        let (mut v, mut u) = (vec![0.0f32; 200], vec![0.0f32; 200]);
        let (mut adapt, mut nmda) = (vec![0.0f32; 200], vec![0.0f32; 200]);
        let mut fix = Reset {
            p: &p,
            lif: true,
            slow: false,
            cell: Cell {
                v: &mut v,
                u: &mut u,
                adapt: &mut adapt,
                nmda: &mut nmda,
            },
        };
        scan(&[0u8; 200], 0, &mut found, &mut fix);
        assert!(found.spikes.is_empty() && found.faults == 0);
    }
}
