//! Stage 2 on the CPU, mirroring `shaders/integrate.wgsl`: one 1 ms step of every neuron. Input
//! = this step's ring slot (synaptic and stimulation current, fixed point 2⁻¹⁶, read and
//! cleared) + background noise (N(0, 1) from [`rng`] times the cell's SD); then one Izhikevich
//! 2003 step (v in two 0.5 ms half-steps, u from the new v, spike test at 30 mV and reset) or one
//! LIF step; spikes go to this step's spike list and the batch raster. Voltages in mV.
//!
//! Two forms. [`integrate_one`](super::integrate_one) (in `integrate_one.rs`) is the shader's
//! `main` for one neuron, line for line, the reference to read beside the WGSL. [`integrate`] is the engine's form: a noise pass and a
//! branch-free neuron pass per block, written so the compiler vectorises them, compiled in copies
//! for the vector units found at run time, and split across threads; a unit test holds every copy
//! to [`integrate_one`] bit for bit. Both perform the same IEEE operations in the same order
//! (Rust never fuses a multiply-add or reassociates by itself), so all forms, and the `strict` GPU
//! engine, give the same bits.

use rayon::prelude::*;

use super::NeuronSoa;
use super::neuron::{Lanes, by_model};
use super::release::release;
use super::spin::SpinPair;
use crate::engine::{COUNTER_FAULTS, COUNTER_RASTER, COUNTER_STEPS, SimParams, StepParams, rng};

/// Neurons per parallel chunk of `integrate`.
const CHUNK: usize = 16384;

/// From this many neurons, with two threads, `integrate` splits a step in two between the
/// calling thread and a spinning helper ([`SpinPair`]) instead of rayon, whose per-step
/// fork-join costs as much as the work at tens of thousands of neurons (measured on 2 cores:
/// 8 000 neurons 18 → 12 ms of `integrate` per simulated second, 20 000 75 → 31 ms; from 40 000
/// up the stage is memory-bound and both ways cost the same). With more threads the pair serves
/// up to [`PAIR_MAX`] and rayon's chunks the larger cultures.
pub(crate) const SPLIT_MIN: usize = 4096;
const PAIR_MAX: usize = 65_536;

/// Neurons per block of the noise pass (kept on the stack, in L1).
const BLOCK: usize = 256;

/// The CPU's workspace of `integrate`, built once and reused every step: one flag byte per
/// neuron (bit 0 spiked, bit 1 fault), the noise cache, and the helper thread of mid-sized steps.
#[derive(Debug, Default)]
pub struct IntegrateWork {
    flags: Vec<u8>,
    noise: NoiseCache,
    /// Started by [`IntegrateWork::start_helper`]; `None` runs every step on rayon or here.
    pair: Option<SpinPair>,
    /// Whether the adaptation or NMDA-like sections of the state may be non-zero: set by the
    /// first step that can make them so (a cell with an adaptation step, or an NMDA gain), or
    /// by [`IntegrateWork::slow_state_restored`]. Until then `integrate` skips them (their
    /// decay, their addition to the input and their stores): with both at +0 and no step or
    /// gain to move them, the skipped operations leave every bit as it is.
    slow_live: bool,
}

impl IntegrateWork {
    /// Workspace for `n` neurons, without a helper thread.
    pub fn new(n: usize) -> IntegrateWork {
        IntegrateWork {
            flags: vec![0; n],
            noise: NoiseCache::default(),
            pair: None,
            slow_live: false,
        }
    }

    /// Start the helper thread where it pays (at least [`SPLIT_MIN`] neurons and two rayon
    /// threads); without one (or if the system refuses a thread) steps run as before.
    pub fn start_helper(&mut self, n: usize) {
        if self.pair.is_none() && n >= SPLIT_MIN && rayon::current_num_threads() >= 2 {
            self.pair = SpinPair::new();
        }
    }

    /// Forget the kept odd halves of the noise pairs (after a restore: the state is another).
    pub fn forget_noise(&mut self) {
        self.noise.pair = None;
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

/// How a step gets its noise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum NoiseMode {
    /// Draw the pair, use the even half, keep the odd half.
    Even,
    /// Use the odd half kept at the previous step.
    OddCached,
    /// Draw the pair and use the odd half (after a restore at an odd step).
    OddFresh,
}

/// Which compiled copy of the chunk loop runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Simd {
    Generic,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Simd {
    /// Every copy this CPU can run, widest first.
    fn supported() -> Vec<Simd> {
        let mut v = Vec::new();
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f")
                && std::is_x86_feature_detected!("avx512bw")
                && std::is_x86_feature_detected!("avx512vl")
                && std::is_x86_feature_detected!("avx512dq")
            {
                v.push(Simd::Avx512);
            }
            if std::is_x86_feature_detected!("avx2") {
                v.push(Simd::Avx2);
            }
        }
        v.push(Simd::Generic);
        v
    }

    /// The widest copy this CPU runs (feature detection is cached by std).
    fn best() -> Simd {
        Simd::supported()[0]
    }
}

/// Stage 2: integrate every neuron one step. GPU twin: `shaders/integrate.wgsl`; arguments in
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
    )
}

/// [`integrate`] on a chosen copy of the chunk loop.
#[allow(
    clippy::too_many_arguments,
    reason = "integrate's arguments plus the copy to run"
)]
fn integrate_with(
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
) {
    let n = sim.n_neurons as usize;
    let IntegrateWork {
        flags,
        noise,
        pair,
        slow_live,
    } = work;
    *slow_live |= neurons.any_adapt || stp.g_nmda != 0.0;
    let slow = *slow_live;
    flags.resize(n, 0);
    let t = stp.step;
    let mode = if t & 1 == 0 {
        NoiseMode::Even
    } else if noise.pair == Some(t >> 1) {
        NoiseMode::OddCached
    } else {
        NoiseMode::OddFresh
    };
    noise.odd.resize(n, 0.0);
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
            v_out,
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
        };
        match pair {
            // Two halves: here and on the spinning helper.
            Some(pair)
                if n >= SPLIT_MIN && (n <= PAIR_MAX || rayon::current_num_threads() <= 2) =>
            {
                let (c0, c1) = chunk.split_at(n / 2);
                let ctx = &ctx;
                pair.join(|| integrate_chunk(ctx, c0), || integrate_chunk(ctx, c1));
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
    let spiking = Spiking {
        kind: &neurons.kind,
        state,
        last_spike,
        decay_table,
    };
    compact(sim, stp, &flags[..n], spiking, counters, spikes, raster);
}

/// What a spike changes beyond the neuron itself: its synapses' release.
struct Spiking<'a> {
    kind: &'a [u32],
    state: &'a mut [f32],
    last_spike: &'a mut [u32],
    decay_table: &'a [f32],
}

/// This step's spike list (for delivery), each spike's Tsodyks–Markram release, the batch
/// raster and the fault count from the flags, in neuron order (the shader's spike and fault
/// branches, serialised).
fn compact(
    sim: &SimParams,
    stp: &StepParams,
    flags: &[u8],
    sp: Spiking,
    counters: &mut [u32],
    spikes: &mut [u32],
    raster: &mut [u32],
) {
    let n = sim.n_neurons;
    let mut count = 0usize;
    let mut faults = 0u32;
    for (block, fl) in flags.chunks(8).enumerate() {
        // Skip eight quiet neurons at a time.
        if fl.len() == 8 && u64::from_ne_bytes(fl.try_into().unwrap_or([1; 8])) == 0 {
            continue;
        }
        for (k, &f) in fl.iter().enumerate() {
            let i = block * 8 + k;
            if f & 2 != 0 {
                faults += 1;
            } else if f & 1 != 0 {
                let delta = stp.step.wrapping_sub(sp.last_spike[i]);
                sp.last_spike[i] = stp.step;
                let kind = sp.kind[i];
                let iu = i as u32;
                release(sim, sp.state, sp.decay_table, iu, n, 2 * kind, 0, delta);
                release(sim, sp.state, sp.decay_table, iu, n, 2 * kind + 1, 1, delta);
                spikes[count] = i as u32;
                count += 1;
                let r = counters[COUNTER_RASTER] as usize;
                if r < sim.raster_capacity as usize {
                    raster[2 * r] = stp.batch_step;
                    raster[2 * r + 1] = i as u32;
                }
                counters[COUNTER_RASTER] = counters[COUNTER_RASTER].saturating_add(1);
            }
        }
    }
    counters[COUNTER_FAULTS] += faults;
    counters[COUNTER_STEPS + stp.batch_step as usize] += count as u32;
}

/// What every chunk of one `integrate` step shares.
struct StepCtx<'a> {
    simd: Simd,
    sim: &'a SimParams,
    stp: &'a StepParams,
    p: &'a NeuronSoa,
    key: (u32, u32),
    t: u32,
    mode: NoiseMode,
    /// Integrate the adaptation and NMDA-like currents (see `IntegrateWork::slow_live`).
    slow: bool,
}

/// One chunk of neurons: `first` and the chunk's slices of state, this step's ring slots and
/// direct input, and workspace.
struct Chunk<'a> {
    first: usize,
    v: &'a mut [f32],
    u: &'a mut [f32],
    v_out: &'a mut [f32],
    adapt: &'a mut [f32],
    nmda: &'a mut [f32],
    ring_e: &'a mut [i32],
    ring_i: &'a mut [i32],
    direct: &'a mut [i32],
    flags: &'a mut [u8],
    odd: &'a mut [f32],
}

impl<'a> Chunk<'a> {
    /// The first `mid` neurons and the rest.
    fn split_at(self, mid: usize) -> (Chunk<'a>, Chunk<'a>) {
        let (v0, v1) = self.v.split_at_mut(mid);
        let (u0, u1) = self.u.split_at_mut(mid);
        let (o0, o1) = self.v_out.split_at_mut(mid);
        let (a0, a1) = self.adapt.split_at_mut(mid);
        let (m0, m1) = self.nmda.split_at_mut(mid);
        let (e0, e1) = self.ring_e.split_at_mut(mid);
        let (i0, i1) = self.ring_i.split_at_mut(mid);
        let (d0, d1) = self.direct.split_at_mut(mid);
        let (f0, f1) = self.flags.split_at_mut(mid);
        let (n0, n1) = self.odd.split_at_mut(mid);
        (
            Chunk {
                first: self.first,
                v: v0,
                u: u0,
                v_out: o0,
                adapt: a0,
                nmda: m0,
                ring_e: e0,
                ring_i: i0,
                direct: d0,
                flags: f0,
                odd: n0,
            },
            Chunk {
                first: self.first + mid,
                v: v1,
                u: u1,
                v_out: o1,
                adapt: a1,
                nmda: m1,
                ring_e: e1,
                ring_i: i1,
                direct: d1,
                flags: f1,
                odd: n1,
            },
        )
    }
}

/// Integrate one chunk of neurons on the copy `ctx.simd` names; every copy performs the same
/// IEEE operations in the same order (no fused multiply-add), so all give the same bits.
fn integrate_chunk(ctx: &StepCtx, c: Chunk) {
    match ctx.simd {
        // SAFETY: `Simd::supported` lists these copies only where their features were detected.
        #[cfg(target_arch = "x86_64")]
        Simd::Avx512 => unsafe { chunk_avx512(ctx, c) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Simd::Avx2 => unsafe { chunk_avx2(ctx, c) },
        Simd::Generic => chunk_generic(ctx, c),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq")]
fn chunk_avx512(ctx: &StepCtx, c: Chunk) {
    chunk_generic(ctx, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chunk_avx2(ctx: &StepCtx, c: Chunk) {
    chunk_generic(ctx, c)
}

/// The chunk loop: a noise pass (Threefry + Box–Muller per neuron, branch-free), then the
/// neuron update; both vectorise.
#[inline(always)]
fn chunk_generic(ctx: &StepCtx, c: Chunk) {
    let StepCtx {
        sim,
        stp,
        p,
        key,
        t,
        mode,
        slow,
        ..
    } = *ctx;
    let Chunk {
        first,
        v,
        u,
        v_out,
        adapt,
        nmda,
        ring_e,
        ring_i,
        direct,
        flags,
        odd,
    } = c;
    let len = v.len();
    let mut noise = [0f32; BLOCK];
    let mut start = 0;
    while start < len {
        let m = BLOCK.min(len - start);
        let g = first + start;
        let ns = &p.noise_scale[g..g + m];
        let odd = &mut odd[start..start + m];
        // ns·z; with ns = 0 this adds ±0 to an input that is never −0, which leaves it as the
        // shader's `if (noise_scale != 0)` does.
        match mode {
            NoiseMode::Even => {
                // Two independent streams per iteration: the Threefry rounds are a chain of
                // dependent operations, and interleaving two chains keeps the vector units busy.
                let h = m / 2;
                let (n0, n1) = noise[..2 * h].split_at_mut(h);
                let (o0, o1) = odd[..2 * h].split_at_mut(h);
                let (s0, s1) = ns[..2 * h].split_at(h);
                for k in 0..h {
                    let (e, o) = rng::normal_pair(key, (g + k) as u32, t >> 1);
                    let (e2, o2) = rng::normal_pair(key, (g + h + k) as u32, t >> 1);
                    n0[k] = s0[k] * e;
                    o0[k] = s0[k] * o;
                    n1[k] = s1[k] * e2;
                    o1[k] = s1[k] * o2;
                }
                if m % 2 == 1 {
                    let i = m - 1;
                    let (e, o) = rng::normal_pair(key, (g + i) as u32, t >> 1);
                    noise[i] = ns[i] * e;
                    odd[i] = ns[i] * o;
                }
            }
            NoiseMode::OddCached => noise[..m].copy_from_slice(odd),
            NoiseMode::OddFresh => {
                for k in 0..m {
                    let (_, o) = rng::normal_pair(key, (g + k) as u32, t >> 1);
                    noise[k] = ns[k] * o;
                }
            }
        }
        let (v, u, vo) = (
            &mut v[start..start + m],
            &mut u[start..start + m],
            &mut v_out[start..start + m],
        );
        let lanes = Lanes {
            v,
            u,
            v_out: vo,
            adapt: &mut adapt[start..start + m],
            nmda: &mut nmda[start..start + m],
            ring_e: &mut ring_e[start..start + m],
            ring_i: &mut ring_i[start..start + m],
            direct: &mut direct[start..start + m],
            flags: &mut flags[start..start + m],
        };
        let stim = stp.stimulated != 0;
        let nz = &noise[..m];
        match (stim, p.any_bias, slow) {
            (false, false, true) => by_model::<false, false, true>(sim, stp, p, g, nz, lanes),
            (false, true, true) => by_model::<false, true, true>(sim, stp, p, g, nz, lanes),
            (true, false, true) => by_model::<true, false, true>(sim, stp, p, g, nz, lanes),
            (true, true, true) => by_model::<true, true, true>(sim, stp, p, g, nz, lanes),
            (false, false, false) => by_model::<false, false, false>(sim, stp, p, g, nz, lanes),
            (false, true, false) => by_model::<false, true, false>(sim, stp, p, g, nz, lanes),
            (true, false, false) => by_model::<true, false, false>(sim, stp, p, g, nz, lanes),
            (true, true, false) => by_model::<true, true, false>(sim, stp, p, g, nz, lanes),
        }
        start += m;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::cpu::integrate_one;
    use crate::engine::decay::DecayTable;
    use crate::engine::{
        CURRENT_SCALE, KIND_EXC, KIND_INH, MODEL_IZHIKEVICH, MODEL_LIF, NeuronParams, S_ADAPT,
        S_NMDA, StepGains,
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
    fn compare(simd: Simd, model: u32, n: usize, first: u32, pair: bool, slow: bool) -> (u64, u64) {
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
                );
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
                    "{simd:?}, model {model}, {n} neurons, pair {pair}, slow {slow}, step {t}"
                );
                if let Some(k) =
                    (0..state.len()).find(|&k| state[k].to_bits() != state_r[k].to_bits())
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
                "the raster never overflowed"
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
                // chunks, and the two halves of the spinning pair.
                // Each with the slow currents and without (the skipped path).
                for (n, first, pair) in [(3001, 7, false), (20_001, 0, false), (20_001, 3, true)] {
                    for slow in [true, false] {
                        let (spikes, faults) = compare(simd, model, n, first, pair, slow);
                        assert!(spikes > 100, "{simd:?} model {model}: {spikes} spikes");
                        assert!(faults > 0, "{simd:?} model {model}: no faults");
                    }
                }
            }
        }
    }
}
