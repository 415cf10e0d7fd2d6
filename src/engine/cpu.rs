//! The CPU engine: the four stages as plain Rust functions, mirroring `shaders/<stage>.wgsl`
//! function by function, arguments in binding order (the neuron parameters are held as a
//! structure of arrays, the CPU's layout of the shader's `array<NeuronParams>`).
//!
//! `integrate` runs over chunks of neurons in parallel (rayon) and is written so the compiler
//! vectorises it; it never reorders float operations (Rust has no fast-math), so the vectorised,
//! threaded and scalar forms give the same bits, and so does the `strict` GPU engine. `deliver`
//! adds integer weights, so its order (and thread count) does not matter either.

use std::sync::atomic::{AtomicI32, Ordering};

use rayon::prelude::*;

use super::rng;
use super::{
    BatchOutput, COUNTER_FAULTS, COUNTER_RASTER, COUNTER_STEPS, CURRENT_SCALE, Engine, EngineError,
    EngineKind, MODEL_LIF, Network, READOUT_SCALE, ReadoutEntry, SimParams, SimState, StepParams,
    StimEntry, V_PEAK,
};

/// Izhikevich constants of v' = K2·v² + K1·v + K0 − u + I (shared with WGSL by the prelude).
pub const IZH_K2: f32 = 0.04;
pub const IZH_K1: f32 = 5.0;
pub const IZH_K0: f32 = 140.0;
/// A state beyond this magnitude (or NaN) is a fault: the neuron is reset.
pub const STATE_LIMIT: f32 = 1e30;
/// Neurons per parallel chunk of `integrate`.
const CHUNK: usize = 16384;

/// From this many neurons, with two threads, `integrate` splits a step in two between the
/// calling thread and a spinning helper ([`super::spin::SpinPair`]) instead of rayon, whose
/// per-step fork-join costs as much as the work at tens of thousands of neurons (measured on
/// 2 cores: 8 000 neurons 18 → 12 ms of `integrate` per simulated second, 20 000 75 → 31 ms;
/// from 40 000 up the stage is memory-bound and both ways cost the same). With more threads
/// the pair serves up to [`PAIR_MAX`] and rayon's chunks the larger cultures.
const SPLIT_MIN: usize = 4096;
const PAIR_MAX: usize = 65_536;

/// Neuron parameters as a structure of arrays.
#[derive(Debug, Clone, Default)]
pub struct NeuronSoa {
    pub a: Vec<f32>,
    pub b: Vec<f32>,
    pub c: Vec<f32>,
    pub d: Vec<f32>,
    pub noise_scale: Vec<f32>,
}

impl NeuronSoa {
    pub fn from_network(net: &Network) -> Self {
        let p = &net.neurons;
        Self {
            a: p.iter().map(|x| x.a).collect(),
            b: p.iter().map(|x| x.b).collect(),
            c: p.iter().map(|x| x.c).collect(),
            d: p.iter().map(|x| x.d).collect(),
            noise_scale: p.iter().map(|x| x.noise_scale).collect(),
        }
    }
}

/// Stage 1: stimulation into this step's ring slot. GPU twin: `shaders/inject.wgsl`.
pub fn inject(
    sim: &SimParams,
    step: &StepParams,
    stim_amp: &[f32],
    stim_entries: &[StimEntry],
    ring: &mut [i32],
) {
    let n = sim.n_neurons as usize;
    let slot = (step.step % sim.ring_slots) as usize;
    let amps = &stim_amp[step.batch_step as usize * sim.n_pads as usize..];
    for e in stim_entries {
        let amp = amps[e.pad as usize];
        if amp != 0.0 {
            let add = (amp * e.weight * CURRENT_SCALE) as i32;
            let cell = &mut ring[slot * n + e.neuron as usize];
            *cell = cell.wrapping_add(add);
        }
    }
}

/// One Izhikevich 2003 step of one neuron: returns (v, u, v_out, flags) with flags bit 0 =
/// spiked, bit 1 = fault (state left the finite range; the neuron is reset to v = c, u = b·c).
/// Written with selects only, so loops over it vectorise.
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "the model's parameters and state, one value each, so loops over it vectorise"
)]
fn izhikevich(
    v: f32,
    u: f32,
    a: f32,
    b: f32,
    c: f32,
    d: f32,
    current: f32,
) -> (f32, f32, f32, u32) {
    let mut v = v;
    let mut u = u;
    v = v + 0.5 * ((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current);
    v = v + 0.5 * ((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current);
    u = u + a * (b * v - u);
    let finite = v.abs() < STATE_LIMIT && u.abs() < STATE_LIMIT;
    let fault = !finite;
    let spiked = v >= V_PEAK && !fault;
    let reset = fault | spiked;
    let v_out = if fault {
        c
    } else if spiked {
        V_PEAK
    } else {
        v
    };
    let u_spiked = u + d;
    let u_fault = b * c;
    let nu = if fault {
        u_fault
    } else if spiked {
        u_spiked
    } else {
        u
    };
    let nv = if reset { c } else { v };
    (nv, nu, v_out, spiked as u32 | ((fault as u32) << 1))
}

/// Stage 2: integrate every neuron one step. GPU twin: `shaders/integrate.wgsl`.
/// Workspace: `flags` (one byte per neuron: bit 0 spiked, bit 1 fault) and `noise` (the odd
/// step's half of each neuron's noise pair, valid for the pair in `noise.pair`).
#[allow(
    clippy::too_many_arguments,
    reason = "mirrors the shader's bindings in binding order, plus CPU workspace"
)]
pub fn integrate(
    sim: &SimParams,
    step: &StepParams,
    neurons: &NeuronSoa,
    state: &mut [f32],
    ring: &mut [i32],
    counters: &mut [u32],
    spikes: &mut [u32],
    raster: &mut [u32],
    flags: &mut [u8],
    noise: &mut NoiseCache,
    pair: Option<&super::spin::SpinPair>,
) {
    let n = sim.n_neurons as usize;
    let slot = (step.step % sim.ring_slots) as usize;
    let (v, rest) = state.split_at_mut(n);
    let (u, v_out) = rest.split_at_mut(n);
    let ring_slot = &mut ring[slot * n..(slot + 1) * n];
    let key = (sim.key0, sim.key1);
    let t = step.step;
    let mode = if t & 1 == 0 {
        NoiseMode::Even
    } else if noise.pair == Some(t >> 1) {
        NoiseMode::OddCached
    } else {
        NoiseMode::OddFresh
    };
    noise.odd.resize(n, 0.0);
    let ctx = StepCtx {
        sim,
        p: neurons,
        key,
        t,
        mode,
    };
    let work = |first: usize,
                v: &mut [f32],
                u: &mut [f32],
                v_out: &mut [f32],
                ring_slot: &mut [i32],
                flags: &mut [u8],
                odd: &mut [f32]| {
        integrate_chunk(
            &ctx,
            Chunk {
                first,
                v,
                u,
                v_out,
                ring_slot,
                flags,
                odd,
            },
        )
    };
    match pair {
        // Two halves: here and on the spinning helper.
        Some(pair) if n >= SPLIT_MIN && (n <= PAIR_MAX || rayon::current_num_threads() <= 2) => {
            let mid = n / 2;
            let (v0, v1) = v.split_at_mut(mid);
            let (u0, u1) = u.split_at_mut(mid);
            let (vo0, vo1) = v_out.split_at_mut(mid);
            let (r0, r1) = ring_slot.split_at_mut(mid);
            let (f0, f1) = flags[..n].split_at_mut(mid);
            let (o0, o1) = noise.odd[..n].split_at_mut(mid);
            let work = &work;
            pair.join(
                || work(0, v0, u0, vo0, r0, f0, o0),
                || work(mid, v1, u1, vo1, r1, f1, o1),
            );
        }
        _ if n <= CHUNK => work(0, v, u, v_out, ring_slot, flags, &mut noise.odd),
        _ => v
            .par_chunks_mut(CHUNK)
            .zip(u.par_chunks_mut(CHUNK))
            .zip(v_out.par_chunks_mut(CHUNK))
            .zip(ring_slot.par_chunks_mut(CHUNK))
            .zip(flags.par_chunks_mut(CHUNK))
            .zip(noise.odd.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(ci, (((((v, u), vo), r), f), o))| work(ci * CHUNK, v, u, vo, r, f, o)),
    }
    noise.pair = if mode == NoiseMode::Even {
        Some(t >> 1)
    } else {
        None
    };
    // Compaction: this step's spike list (for delivery) and the batch raster.
    let s = step.batch_step as usize;
    let mut count = 0usize;
    let mut faults = 0u32;
    for (block, fl) in flags[..n].chunks(8).enumerate() {
        // Skip eight quiet neurons at a time.
        if fl.len() == 8 && u64::from_ne_bytes(fl.try_into().unwrap_or([1; 8])) == 0 {
            continue;
        }
        for (k, &f) in fl.iter().enumerate() {
            let i = block * 8 + k;
            if f & 2 != 0 {
                faults += 1;
            } else if f & 1 != 0 {
                spikes[count] = i as u32;
                count += 1;
                let r = counters[COUNTER_RASTER] as usize;
                if r < sim.raster_capacity as usize {
                    raster[2 * r] = step.batch_step;
                    raster[2 * r + 1] = i as u32;
                }
                counters[COUNTER_RASTER] = counters[COUNTER_RASTER].saturating_add(1);
            }
        }
    }
    counters[COUNTER_FAULTS] += faults;
    counters[COUNTER_STEPS + s] = count as u32;
}

/// The odd halves of the noise pairs drawn at the last even step (CPU workspace).
#[derive(Debug, Clone, Default)]
pub struct NoiseCache {
    pub odd: Vec<f32>,
    /// The step pair `odd` belongs to.
    pub pair: Option<u32>,
}

/// How a step gets its noise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum NoiseMode {
    /// Draw the pair, use the even half, keep the odd half.
    Even,
    /// Use the odd half kept at the previous step.
    OddCached,
    /// Draw the pair and use the odd half (after a restore at an odd step).
    OddFresh,
}

/// Neurons per block of the noise pass (kept on the stack, in L1).
const BLOCK: usize = 256;

/// What every chunk of one `integrate` step shares.
struct StepCtx<'a> {
    sim: &'a SimParams,
    p: &'a NeuronSoa,
    key: (u32, u32),
    t: u32,
    mode: NoiseMode,
}

/// One chunk of neurons: `first` and the chunk's slices of state, ring slot and workspace.
struct Chunk<'a> {
    first: usize,
    v: &'a mut [f32],
    u: &'a mut [f32],
    v_out: &'a mut [f32],
    ring_slot: &'a mut [i32],
    flags: &'a mut [u8],
    odd: &'a mut [f32],
}

/// Integrate one chunk of neurons. Dispatches to a copy compiled for the widest vector unit
/// the CPU has; every copy performs the same IEEE operations in the same order (no fused
/// multiply-add), so all give the same bits.
fn integrate_chunk(ctx: &StepCtx, c: Chunk) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512bw")
            && std::is_x86_feature_detected!("avx512vl")
            && std::is_x86_feature_detected!("avx512dq")
        {
            // SAFETY: the features were just detected.
            return unsafe { chunk_avx512(ctx, c) };
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the feature was just detected.
            return unsafe { chunk_avx2(ctx, c) };
        }
    }
    chunk_generic(ctx, c)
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
        p,
        key,
        t,
        mode,
    } = *ctx;
    let Chunk {
        first,
        v,
        u,
        v_out,
        ring_slot,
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
        // ns·z; with ns = 0 this adds +0 to a synaptic input that is never −0, which is what
        // the shader's `if (noise_scale != 0)` leaves too.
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
        let (r, f) = (
            &mut ring_slot[start..start + m],
            &mut flags[start..start + m],
        );
        if sim.model == MODEL_LIF {
            for k in 0..m {
                let current = r[k] as f32 * (1.0 / CURRENT_SCALE) + noise[k];
                r[k] = 0;
                let (nv, nu, o, fl) = lif(sim, v[k], u[k], current);
                v[k] = nv;
                u[k] = nu;
                vo[k] = o;
                f[k] = fl as u8;
            }
        } else {
            let (a, b, c, d) = (
                &p.a[g..g + m],
                &p.b[g..g + m],
                &p.c[g..g + m],
                &p.d[g..g + m],
            );
            for k in 0..m {
                let current = r[k] as f32 * (1.0 / CURRENT_SCALE) + noise[k];
                r[k] = 0;
                let (nv, nu, o, fl) = izhikevich(v[k], u[k], a[k], b[k], c[k], d[k], current);
                v[k] = nv;
                u[k] = nu;
                vo[k] = o;
                f[k] = fl as u8;
            }
        }
        start += m;
    }
}

/// One LIF step; `u` holds the refractory steps left. Returns (v, u, v_out, flags); selects
/// only, so loops over it vectorise.
#[inline(always)]
fn lif(sim: &SimParams, v: f32, u: f32, current: f32) -> (f32, f32, f32, u32) {
    let refractory = u > 0.0;
    let nv = sim.lif_v_rest + (v - sim.lif_v_rest) * sim.lif_decay + current * sim.lif_gain;
    let finite = nv.abs() < STATE_LIMIT;
    let fault = !refractory && !finite;
    let spiked = !refractory && !fault && nv >= sim.lif_v_threshold;
    let quiet = refractory | fault | spiked;
    let out_v = if quiet { sim.lif_v_reset } else { nv };
    let out_u = if refractory {
        u - 1.0
    } else if spiked {
        sim.lif_refractory as f32
    } else {
        0.0
    };
    let v_out = if spiked { V_PEAK } else { out_v };
    (out_v, out_u, v_out, spiked as u32 | ((fault as u32) << 1))
}

/// Stage 3: deliver this step's spikes through the CSR synapses into the ring.
/// GPU twin: `shaders/deliver.wgsl`.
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
    if events < 50_000 {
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

/// Stage 4: pad voltages. GPU twin: `shaders/readout.wgsl`.
pub fn readout(
    sim: &SimParams,
    step: &StepParams,
    state: &[f32],
    readout_ptr: &[u32],
    readout_entries: &[ReadoutEntry],
    out: &mut [i32],
) {
    let n = sim.n_neurons as usize;
    let v_out = &state[2 * n..3 * n];
    let base = step.batch_step as usize * sim.n_pads as usize;
    for p in 0..sim.n_pads as usize {
        let mut acc = 0i32;
        for e in &readout_entries[readout_ptr[p] as usize..readout_ptr[p + 1] as usize] {
            acc = acc.wrapping_add((v_out[e.neuron as usize] * e.weight * READOUT_SCALE) as i32);
        }
        out[base + p] = acc;
    }
}

/// The CPU engine: state and workspace built once, stepped in batches.
pub struct CpuEngine {
    net: Network,
    sim: SimParams,
    soa: NeuronSoa,
    state: Vec<f32>,
    ring: Vec<i32>,
    counters: Vec<u32>,
    spikes: Vec<u32>,
    raster: Vec<u32>,
    flags: Vec<u8>,
    noise: NoiseCache,
    /// The helper thread of mid-sized steps (started on first use; none with one rayon thread).
    pair: Option<super::spin::SpinPair>,
    step: u64,
    /// Accumulated seconds per stage (inject, integrate, deliver, readout) when `timing` is on.
    pub stage_seconds: [f64; 4],
    pub timing: bool,
}

impl CpuEngine {
    /// Upload `net`; `raster_capacity` bounds the spikes kept per batch.
    pub fn new(net: Network, raster_capacity: u32) -> CpuEngine {
        let n = net.neurons();
        let sim = net.sim_params(raster_capacity);
        CpuEngine {
            soa: NeuronSoa::from_network(&net),
            state: net.initial_state(),
            ring: vec![0; net.ring_slots as usize * n],
            counters: Vec::new(),
            spikes: vec![0; n],
            raster: vec![0; 2 * raster_capacity as usize],
            flags: vec![0; n],
            noise: NoiseCache::default(),
            pair: None,
            step: 0,
            stage_seconds: [0.0; 4],
            timing: false,
            sim,
            net,
        }
    }
}

impl Engine for CpuEngine {
    fn kind(&self) -> EngineKind {
        EngineKind::Cpu
    }

    fn adapter(&self) -> String {
        format!("CPU, {} threads", rayon::current_num_threads())
    }

    fn network(&self) -> &Network {
        &self.net
    }

    fn step(&self) -> u64 {
        self.step
    }

    fn step_batch(
        &mut self,
        stim: &[f32],
        steps: usize,
        out: &mut BatchOutput,
    ) -> Result<(), EngineError> {
        let pads = self.net.pads();
        super::check_stim(stim, steps, pads)?;
        let n = self.net.neurons();
        if self.pair.is_none() && n >= SPLIT_MIN && rayon::current_num_threads() >= 2 {
            self.pair = super::spin::SpinPair::new();
        }
        self.counters.clear();
        self.counters.resize(COUNTER_STEPS + steps, 0);
        out.first_step = self.step;
        out.steps = steps;
        out.pads = pads;
        out.readout.clear();
        out.readout.resize(steps * pads, 0);
        let timing = self.timing;
        let mut clock = std::time::Instant::now();
        let mut acc = self.stage_seconds;
        let mut lap = |k: usize, acc: &mut [f64; 4]| {
            if timing {
                let now = std::time::Instant::now();
                acc[k] += (now - clock).as_secs_f64();
                clock = now;
            }
        };
        for s in 0..steps {
            let sp = StepParams::new(self.step as u32, s as u32);
            let amps = &stim[s * pads..(s + 1) * pads];
            if amps.iter().any(|&a| a != 0.0) {
                inject(&self.sim, &sp, stim, &self.net.stim_entries, &mut self.ring);
            }
            lap(0, &mut acc);
            integrate(
                &self.sim,
                &sp,
                &self.soa,
                &mut self.state,
                &mut self.ring,
                &mut self.counters,
                &mut self.spikes,
                &mut self.raster,
                &mut self.flags,
                &mut self.noise,
                self.pair.as_ref(),
            );
            lap(1, &mut acc);
            deliver(
                &self.sim,
                &sp,
                &self.counters,
                &self.spikes,
                &self.net.row_ptr,
                &self.net.syn,
                &self.net.weights,
                &mut self.ring,
            );
            lap(2, &mut acc);
            readout(
                &self.sim,
                &sp,
                &self.state,
                &self.net.readout_ptr,
                &self.net.readout_entries,
                &mut out.readout,
            );
            lap(3, &mut acc);
            self.step += 1;
        }
        self.stage_seconds = acc;
        let entries =
            (self.counters[COUNTER_RASTER] as usize).min(self.sim.raster_capacity as usize);
        out.spikes = super::sorted_spikes(&self.raster, entries);
        out.raster_dropped = (self.counters[COUNTER_RASTER] as u64).saturating_sub(entries as u64);
        out.faults = self.counters[COUNTER_FAULTS] as u64;
        out.spike_counts = self.counters[COUNTER_STEPS..COUNTER_STEPS + steps].to_vec();
        Ok(())
    }

    fn stage_seconds(&self) -> Option<[f64; 4]> {
        self.timing.then_some(self.stage_seconds)
    }

    fn save_state(&mut self) -> Result<SimState, EngineError> {
        Ok(SimState {
            step: self.step,
            state: self.state.clone(),
            ring: self.ring.clone(),
        })
    }

    fn restore_state(&mut self, state: &SimState) -> Result<(), EngineError> {
        if state.state.len() != self.state.len() || state.ring.len() != self.ring.len() {
            return Err(EngineError::Invalid(
                "the saved state belongs to another network".into(),
            ));
        }
        self.state.copy_from_slice(&state.state);
        self.ring.copy_from_slice(&state.ring);
        self.step = state.step;
        self.noise.pair = None;
        Ok(())
    }
}
