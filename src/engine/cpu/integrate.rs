//! Kernel 2 on the CPU, mirroring `shaders/integrate.wgsl`: one 1 ms step of every neuron. Input
//! = this step's ring slot (synaptic and stimulation current, fixed point 2⁻¹⁶, read and
//! cleared) + background noise (N(0, 1) from `engine::rng` times the cell's SD); then one Izhikevich
//! 2003 step (v in two 0.5 ms half-steps, u from the new v, spike test at 30 mV and reset) or one
//! LIF step; spikes go to this step's spike list and the batch raster. Voltages in mV.
//!
//! Two forms. [`integrate_one`](super::integrate_one) (in `integrate_one.rs`) is the shader's
//! `main` for one neuron, line for line, the reference to read beside the WGSL. [`integrate`] is
//! the engine's form: a noise pass and a branch-free neuron pass per block, written so the
//! compiler vectorises them and compiled in copies for the vector units found at run time (the
//! block loop is in `chunk.rs`), here split across threads or fed noise drawn ahead, with the
//! spike branch in `spikes.rs` (which also resets the flagged cells: the vector pass leaves the
//! reset to it, see `neuron::update`); a unit test holds every copy and path to
//! [`integrate_one`] bit for bit. Both perform the same IEEE operations in the same order
//! (Rust never fuses a multiply-add or reassociates by itself), so all forms, and the `strict` GPU
//! engine, give the same bits.

use rayon::prelude::*;

use super::NeuronSoa;
use super::chunk::{Chunk, NoiseMode, Simd, StepCtx, integrate_chunk};
use super::marks::RingMarks;
use super::neuron::Cell;
use super::readout::{ReadoutHalves, recorded};
use super::spikes::{Found, Reset, Spiking, record, scan};
use super::spin::SpinPair;
use crate::engine::{MODEL_LIF, SimParams, StepParams};

/// Neurons per parallel chunk of `integrate`.
const CHUNK: usize = 16384;

/// From this many neurons (and above [`AHEAD_MAX`]), with two threads, `integrate` splits a
/// step in two between the calling thread and a spinning helper ([`SpinPair`]) instead of rayon, whose per-step
/// fork-join costs as much as the work at tens of thousands of neurons (measured on 2 cores:
/// 8 000 neurons 18 → 12 ms of `integrate` per simulated second, 20 000 75 → 31 ms; from 40 000
/// up the kernel is memory-bound and both ways cost the same). With more threads the pair serves
/// up to [`PAIR_MAX`] and rayon's chunks the larger cultures. Each half also finds its own
/// spikes and sums its own cells' share of the pads, and the engine splits `deliver` by target
/// at the same neuron, so little crosses between the cores (README, "Benchmarks").
pub(crate) const SPLIT_MIN: usize = 4096;
const PAIR_MAX: usize = 65_536;

/// From this many neurons up to [`AHEAD_MAX`], with two threads, the helper thread draws the
/// noise of the steps to come while the calling thread does everything else (see `ahead`),
/// instead of the two splitting each step. Measured on 2 cores (`bench`, alternating): 603
/// neurons 395–436× → 502–505× real time, 2 989 110× → 161–166×, 8 024 58–60× → 70–73×; at
/// 15 916 and 19 910 neurons (`run`, three rounds) the two ways are even, and from there the
/// split, which also halves the update (the calling thread's share here), wins.
pub(crate) const AHEAD_MIN: usize = 512;
/// Fewest steps in a batch whose noise is drawn ahead: a shorter batch (the closed loop's 10 ms)
/// gives the helper too little to run ahead of, and its start-up (waking the helper, the first
/// pair) would land on the loop's latency; such batches run as below [`AHEAD_MIN`] would (on
/// the two-thread split from [`SPLIT_MIN`], else on this thread alone).
pub(crate) const AHEAD_MIN_STEPS: usize = 32;

/// How a batch uses the helper thread (see [`IntegrateWork::plan`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Plan {
    /// The helper draws the noise ahead; every step runs on the calling thread.
    Ahead,
    /// Each step is split between the two threads.
    Split,
    /// No helper: every step here.
    Alone,
}
pub(crate) const AHEAD_MAX: usize = 16_384;

/// The CPU's workspace of `integrate`, built once and reused every step: one flag byte per
/// neuron (bit 0 spiked, bit 1 fault), the noise cache, and the helper thread of mid-sized steps.
#[derive(Debug, Default)]
pub struct IntegrateWork {
    flags: Vec<u8>,
    /// The step's spikes and faults per half (the second empty where the step is not split).
    found: [Found; 2],
    noise: NoiseCache,
    /// Started by [`IntegrateWork::start_helper`]; `None` runs every step on rayon or here.
    pair: Option<SpinPair>,
    /// Whether the adaptation or NMDA-like sections of the state may be non-zero: set by the
    /// first step that can make them so (a cell with an adaptation step, or an NMDA gain), or
    /// by [`IntegrateWork::slow_state_restored`]. Until then `integrate` skips them (their
    /// decay, their addition to the input and their stores): with both at +0 and no step or
    /// gain to move them, the skipped operations leave every bit as it is.
    slow_live: bool,
    /// Whether the state's recorded-voltage section (`v_out`) is older than the last step (see
    /// [`Extras::lazy_v_out`]); [`IntegrateWork::complete_v_out`] fills it in.
    v_out_partial: bool,
}

impl IntegrateWork {
    /// Workspace for `n` neurons, without a helper thread.
    pub fn new(n: usize) -> IntegrateWork {
        IntegrateWork {
            flags: vec![0; n],
            found: Default::default(),
            noise: NoiseCache::default(),
            pair: None,
            slow_live: false,
            v_out_partial: false,
        }
    }

    /// Start the helper thread where it pays (at least `AHEAD_MIN` neurons and two rayon
    /// threads); without one (or if the system refuses a thread) steps run as before.
    pub fn start_helper(&mut self, n: usize) {
        if self.pair.is_none() && n >= AHEAD_MIN && rayon::current_num_threads() >= 2 {
            self.pair = SpinPair::new();
        }
    }

    /// How a batch of `steps` steps of `n` neurons uses the helper thread.
    pub(crate) fn plan(&self, n: usize, steps: usize) -> Plan {
        if self.pair.is_none() {
            Plan::Alone
        } else if (AHEAD_MIN..=AHEAD_MAX).contains(&n) && steps >= AHEAD_MIN_STEPS {
            Plan::Ahead
        } else if n >= SPLIT_MIN {
            Plan::Split
        } else {
            Plan::Alone
        }
    }

    /// The helper thread, taken out for a batch whose noise it draws ahead (see `ahead`). Give
    /// it back with [`IntegrateWork::return_helper`].
    pub(crate) fn take_helper(&mut self) -> Option<SpinPair> {
        self.pair.take()
    }

    /// The helper thread, where it is here.
    pub(crate) fn helper(&mut self) -> Option<&mut SpinPair> {
        self.pair.as_mut()
    }

    pub(crate) fn return_helper(&mut self, pair: SpinPair) {
        self.pair = Some(pair);
    }

    /// Forget the kept odd halves of the noise pairs (after a restore: the state is another).
    pub fn forget_noise(&mut self) {
        self.noise.pair = None;
    }

    /// Fill in the recorded voltage of every cell where the last step left it unstored (`state`
    /// as that step left it): V_PEAK after a spike, v otherwise — what the shader stores for
    /// every cell.
    pub fn complete_v_out(&mut self, state: &mut [f32]) {
        if std::mem::take(&mut self.v_out_partial) {
            let n = self.flags.len();
            let (v, rest) = state.split_at_mut(n);
            record_v_out(&self.flags, v, &mut rest[n..2 * n]);
        }
    }

    /// The last step's flags (bit 0 spiked, bit 1 fault), one per neuron.
    pub(crate) fn flags(&self) -> &[u8] {
        &self.flags
    }

    /// The state was restored whole: its recorded voltages are every cell's.
    pub fn v_out_restored(&mut self) {
        self.v_out_partial = false;
    }

    /// The state now holds `adapt` and `nmda` sections from elsewhere (a restore): from the
    /// first non-zero value on, every step integrates them.
    pub fn slow_state_restored(&mut self, adapt: &[f32], nmda: &[f32]) {
        if adapt.iter().chain(nmda).any(|&x| x.to_bits() != 0) {
            self.slow_live = true;
        }
    }
}

/// The odd halves of the noise pairs drawn at the last even step: each Box–Muller draw gives two
/// normals, the even step's and the odd step's.
#[derive(Debug, Clone, Default)]
struct NoiseCache {
    odd: Vec<f32>,
    /// The step pair `odd` belongs to.
    pair: Option<u32>,
}

/// Kernel 2: integrate every neuron one step. GPU twin: `shaders/integrate.wgsl`; arguments in
/// its binding order (sim, stp, neurons, state, ring, counters, spikes, raster, last_spike,
/// decay_table), the neuron parameters as a structure of arrays, then the CPU's workspace.
#[allow(
    clippy::too_many_arguments,
    reason = "mirrors the shader's bindings in binding order, plus CPU workspace"
)]
pub fn integrate(
    sim: &SimParams,
    stp: &StepParams,
    neurons: &NeuronSoa,
    state: &mut [f32],
    ring: &mut [i32],
    counters: &mut [u32],
    spikes: &mut [u32],
    raster: &mut [u32],
    last_spike: &mut [u32],
    decay_table: &[f32],
    work: &mut IntegrateWork,
) {
    integrate_with(
        Simd::best(),
        sim,
        stp,
        neurons,
        state,
        ring,
        counters,
        spikes,
        raster,
        last_spike,
        decay_table,
        work,
        Extras::default(),
    )
}

/// What the CPU engine may hand [`integrate`] beyond the shader's bindings.
#[derive(Default)]
pub(crate) struct Extras<'a> {
    /// This step's scaled noise for every cell, drawn ahead (`ahead::draw_pair`, by the engine's
    /// helper thread: see `ahead`): then every cell is integrated on this thread.
    pub(crate) noise: Option<&'a [f32]>,
    /// Kernel 4's partial pad sums of each half of the cells, into `parts` (see
    /// [`ReadoutHalves`]): where the step is split, each on the thread that integrated the half.
    pub(crate) readout: Option<(&'a ReadoutHalves, &'a mut [Vec<i32>; 2])>,
    /// Leave the recorded voltages (`v_out`) unstored: the engine reads the pads from v and
    /// the flags ([`readout_lean`](super::readout::readout_lean)), and
    /// [`IntegrateWork::complete_v_out`] fills them in when the state is read. Without it every
    /// cell's is stored, as the shader does.
    pub(crate) lazy_v_out: bool,
    /// The ring's marks (`deliver` keeps them): the blocks of this step's slot it did not mark
    /// are all 0 and left untouched (see `marks`). Without them every cell is read.
    pub(crate) marks: Option<&'a RingMarks>,
}

/// Store the recorded voltage of every cell from its flag and its v after the reset (see
/// [`recorded`]).
fn record_v_out(flags: &[u8], v: &[f32], v_out: &mut [f32]) {
    for ((o, &x), &f) in v_out.iter_mut().zip(v).zip(flags) {
        *o = recorded(x, f);
    }
}

/// [`integrate`] on a chosen copy of the chunk loop (the engine's is `Simd::best()`), with
/// the CPU engine's [`Extras`]: the same bits.
#[allow(
    clippy::too_many_arguments,
    reason = "integrate's arguments plus the copy to run and the engine's extras"
)]
pub(crate) fn integrate_with(
    simd: Simd,
    sim: &SimParams,
    stp: &StepParams,
    neurons: &NeuronSoa,
    state: &mut [f32],
    ring: &mut [i32],
    counters: &mut [u32],
    spikes: &mut [u32],
    raster: &mut [u32],
    last_spike: &mut [u32],
    decay_table: &[f32],
    work: &mut IntegrateWork,
    extras: Extras,
) {
    let n = sim.n_neurons as usize;
    let IntegrateWork {
        flags,
        found,
        noise,
        pair,
        slow_live,
        v_out_partial,
    } = work;
    let Extras {
        noise: given,
        mut readout,
        lazy_v_out,
        marks,
    } = extras;
    *v_out_partial = lazy_v_out;
    let lif = sim.model == MODEL_LIF;
    *slow_live |= neurons.any_adapt || stp.g_nmda != 0.0;
    let slow = *slow_live;
    flags.resize(n, 0);
    let t = stp.step;
    let mode = if let Some(given) = given {
        NoiseMode::Given(&given[..n])
    } else if t & 1 == 0 {
        NoiseMode::Even
    } else if noise.pair == Some(t >> 1) {
        NoiseMode::OddCached
    } else {
        NoiseMode::OddFresh
    };
    noise.odd.resize(n, 0.0);
    let mut split = false;
    {
        let slot = (t % sim.ring_slots) as usize;
        let plane = sim.ring_slots as usize * n;
        let (v, rest) = state.split_at_mut(n);
        let (u, rest) = rest.split_at_mut(n);
        let (v_out, rest) = rest.split_at_mut(n);
        let (adapt, rest) = rest.split_at_mut(n);
        let nmda = &mut rest[..n];
        let (exc_plane, rest) = ring.split_at_mut(plane);
        let (inh_plane, direct) = rest.split_at_mut(plane);
        let chunk = Chunk {
            first: 0,
            v,
            u,
            adapt,
            nmda,
            ring_e: &mut exc_plane[slot * n..(slot + 1) * n],
            ring_i: &mut inh_plane[slot * n..(slot + 1) * n],
            direct: &mut direct[..n],
            flags: &mut flags[..n],
            odd: &mut noise.odd[..n],
        };
        let ctx = StepCtx {
            simd,
            sim,
            stp,
            p: neurons,
            key: (sim.key0, sim.key1),
            t,
            mode,
            slow,
            marks: marks.map(|m| (m, slot)),
        };
        match pair {
            // The helper draws the noise ahead: every neuron here.
            _ if given.is_some() => integrate_chunk(&ctx, chunk),
            // Two halves: here and on the spinning helper.
            // Each also finds its half's spikes and sums its half's pads.
            Some(pair)
                if n >= SPLIT_MIN && (n <= PAIR_MAX || rayon::current_num_threads() <= 2) =>
            {
                let (c0, c1) = chunk.split_at(n / 2);
                let (o0, o1) = v_out.split_at_mut(n / 2);
                let ctx = &ctx;
                let (f0, f1) = found.split_at_mut(1);
                let (r0, r1) = match readout.take() {
                    Some((halves, parts)) => {
                        assert_eq!(halves.mid, n / 2, "readout halves split elsewhere");
                        let (p0, p1) = parts.split_at_mut(1);
                        (Some((halves, &mut p0[0])), Some((halves, &mut p1[0])))
                    }
                    None => (None, None),
                };
                let (o0, o1) = if lazy_v_out {
                    (None, None)
                } else {
                    (Some(o0), Some(o1))
                };
                let h0 = Half {
                    found: &mut f0[0],
                    readout: r0,
                    h: 0,
                    v_out: o0,
                };
                let h1 = Half {
                    found: &mut f1[0],
                    readout: r1,
                    h: 1,
                    v_out: o1,
                };
                pair.join(
                    || integrate_half(ctx, c0, h0),
                    || integrate_half(ctx, c1, h1),
                );
                split = true;
            }
            _ if n <= CHUNK => integrate_chunk(&ctx, chunk),
            _ => {
                let mut chunks = Vec::with_capacity(n.div_ceil(CHUNK));
                let mut rest = chunk;
                while rest.v.len() > CHUNK {
                    let (c, r) = rest.split_at(CHUNK);
                    chunks.push(c);
                    rest = r;
                }
                chunks.push(rest);
                chunks
                    .into_par_iter()
                    .for_each(|c| integrate_chunk(&ctx, c));
            }
        }
    }
    noise.pair = if mode == NoiseMode::Even {
        Some(t >> 1)
    } else {
        None
    };
    if !split {
        let (v, rest) = state.split_at_mut(n);
        let (u, rest) = rest.split_at_mut(n);
        let (v_out, rest) = rest.split_at_mut(n);
        let (adapt, rest) = rest.split_at_mut(n);
        let mut fix = Reset {
            p: neurons,
            lif,
            slow,
            cell: Cell {
                v: &mut *v,
                u,
                adapt,
                nmda: &mut rest[..n],
            },
        };
        scan(&flags[..n], 0, &mut found[0], &mut fix);
        found[1].spikes.clear();
        found[1].faults = 0;
        if !lazy_v_out {
            record_v_out(&flags[..n], v, v_out);
        }
        if let Some((halves, parts)) = readout {
            let (m, fl) = (halves.mid, &flags[..n]);
            halves.part(0, &v[..m], &fl[..m], 0, &mut parts[0]);
            halves.part(1, &v[m..], &fl[m..], m, &mut parts[1]);
        }
    }
    let spiking = Spiking {
        kind: &neurons.kind,
        state,
        last_spike,
        decay_table,
    };
    record(sim, stp, &found[..], spiking, counters, spikes, raster);
}

/// What one half of a split step returns beside its cells: its spikes and faults, its part of
/// the pads (half `h` of the readout's halves), and its recorded voltages where they are
/// stored.
struct Half<'a> {
    found: &'a mut Found,
    readout: Option<(&'a ReadoutHalves, &'a mut Vec<i32>)>,
    h: usize,
    v_out: Option<&'a mut [f32]>,
}

/// One half of a split step on this thread: integrate it, find and reset its spiking and
/// faulted cells, store its recorded voltages and, with a readout, sum its cells' share of
/// every pad.
fn integrate_half(ctx: &StepCtx, mut c: Chunk, out: Half) {
    let first = c.first;
    let flags = std::mem::take(&mut c.flags);
    let v = std::mem::take(&mut c.v);
    let u = std::mem::take(&mut c.u);
    let adapt = std::mem::take(&mut c.adapt);
    let nmda = std::mem::take(&mut c.nmda);
    integrate_chunk(
        ctx,
        Chunk {
            v: &mut *v,
            u: &mut *u,
            adapt: &mut *adapt,
            nmda: &mut *nmda,
            flags: &mut *flags,
            ..c
        },
    );
    let mut fix = Reset {
        p: ctx.p,
        lif: ctx.sim.model == MODEL_LIF,
        slow: ctx.slow,
        cell: Cell {
            v: &mut *v,
            u,
            adapt,
            nmda,
        },
    };
    scan(flags, first, out.found, &mut fix);
    if let Some(v_out) = out.v_out {
        record_v_out(flags, v, v_out);
    }
    if let Some((halves, part)) = out.readout {
        halves.part(out.h, v, flags, first, part);
    }
}

#[cfg(test)]
#[path = "integrate_tests.rs"]
mod tests;
