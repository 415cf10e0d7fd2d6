//! The CPU engine: the four kernels as plain Rust functions of the shaders' names, each in its own
//! file mirroring `shaders/<kernel>.wgsl` function by function, arguments in binding order
//! ([`inject`], [`integrate`], [`deliver`], [`readout`]; the neuron parameters are held as a
//! structure of arrays, the CPU's layout of the shader's `array<NeuronParams>`).
//!
//! `integrate` runs over chunks of neurons in parallel (rayon, or a spinning helper thread for
//! mid-sized cultures, see `spin`) and is written so the compiler vectorises it; it never
//! reorders float operations (Rust has no fast-math), so the vectorised, threaded and scalar
//! forms give the same bits, and so does the `strict` GPU engine. `deliver` adds integer
//! weights, so its order (and thread count) does not matter either.

mod ahead;
mod chunk;
mod deliver;
mod inject;
mod integrate;
mod integrate_one;
mod learn;
mod marks;
mod neuron;
mod readout;
mod release;
mod spikes;
pub(crate) mod spin;

pub use deliver::deliver;
pub use inject::inject;
pub use integrate::{IntegrateWork, integrate};
pub use integrate_one::integrate_one;
pub use learn::{NEVER, Plastic, learn, learn_arrivals, learn_queue, learn_scale, learn_spikes};
pub use readout::{ReadoutHalves, readout};
pub use release::{release, sodium};

/// `even[k], odd[k] = sd[k] · rng::normal_pair(key, k, pair)` for every k < `sd.len()`, on the
/// widest SIMD copy this CPU runs (the engine's own noise draw; the extracellular readout's
/// noise uses it too).
pub fn normal_pairs(key: (u32, u32), pair: u32, sd: &[f32], even: &mut [f32], odd: &mut [f32]) {
    ahead::draw_pair(key, pair, sd, even, odd)
}

/// The Izhikevich constants and the fault limit, where they were first published (they live
/// with the other constants shared with WGSL in [`crate::engine::structs`]).
pub use crate::engine::structs::{IZH_K0, IZH_K1, IZH_K2, STATE_LIMIT};

use std::time::Instant;

use super::{
    BatchOutput, COUNTER_FAULTS, COUNTER_RASTER, COUNTER_STEPS, Engine, EngineError, EngineKind,
    Kernel, KernelTimes, Network, S_ADAPT, S_NMDA, SimParams, SimState,
};

/// Bytes the CPU engine's `integrate` moves per neuron on an unstimulated step where the neuron
/// does not spike and its ring block has input, with the slow currents live (the default
/// culture), counted from `neuron.rs`, `chunk.rs` and `spikes.rs`: the excitatory and inhibitory
/// ring cells read and cleared (16), a, b and the noise scale read (12), v, u, the adaptation
/// and NMDA-like currents read and written (32), the spike flag written and scanned (2). The
/// noise itself is computed, not loaded; `deliver`'s writes go per synaptic event, not per
/// neuron. `bench` turns it into `integrate_gbytes_per_s`, the number to hold against the
/// machine's memory bandwidth (`triad_gbytes_per_s`).
pub const INTEGRATE_BYTES_PER_NEURON_STEP: u64 = 62;

/// Neuron parameters as a structure of arrays.
#[derive(Debug, Clone, Default)]
pub struct NeuronSoa {
    pub a: Vec<f32>,
    pub b: Vec<f32>,
    pub c: Vec<f32>,
    pub d: Vec<f32>,
    pub noise_scale: Vec<f32>,
    pub adapt_step: Vec<f32>,
    pub bias: Vec<f32>,
    pub kind: Vec<u32>,
    /// Whether any cell has a bias current (else `integrate` skips adding the zeros).
    pub any_bias: bool,
    /// Whether any cell has an adaptation step (else, with no NMDA gain either, `integrate`
    /// skips the slow currents: see `IntegrateWork`).
    pub any_adapt: bool,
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
            adapt_step: p.iter().map(|x| x.adapt_step).collect(),
            bias: p.iter().map(|x| x.bias).collect(),
            kind: p.iter().map(|x| x.kind & 1).collect(),
            any_bias: p.iter().any(|x| x.bias != 0.0),
            any_adapt: p.iter().any(|x| x.adapt_step != 0.0),
        }
    }
}

/// The CPU engine: state and workspace built once, stepped in batches.
pub struct CpuEngine {
    net: Network,
    sim: SimParams,
    soa: NeuronSoa,
    /// The sections of the shaders' `state` binding (`n` each).
    state: Vec<f32>,
    ring: Vec<i32>,
    last_spike: Vec<u32>,
    counters: Vec<u32>,
    spikes: Vec<u32>,
    raster: Vec<u32>,
    work: IntegrateWork,
    /// The noise the helper thread draws ahead, where it does (see `ahead`).
    ahead: ahead::NoiseAhead,
    /// Where a step is split between the threads: the pads' entries per half (built at the
    /// first such batch) and each half's partial sums of the step.
    halves: Option<ReadoutHalves>,
    parts: [Vec<i32>; 2],
    /// Which blocks of the ring's slots `deliver` added to, from [`marks::MARKS_MIN`] neurons
    /// (see `marks`).
    marks: Option<marks::RingMarks>,
    /// The learned weights and STDP's traces, where the network has STDP (`learn`).
    plastic: Option<Plastic>,
    step: u64,
    /// Accumulated seconds per kernel, kept when `timing` is on.
    kernel_seconds: KernelTimes,
    timing: bool,
}

impl CpuEngine {
    /// Upload `net`; `raster_capacity` bounds the spikes kept per batch.
    pub fn new(net: Network, raster_capacity: u32) -> CpuEngine {
        Self::with_timing(net, raster_capacity, false)
    }

    /// As [`CpuEngine::new`]; with `timing`, the clock is read around each kernel function
    /// (`Engine::kernel_seconds`).
    pub fn with_timing(net: Network, raster_capacity: u32, timing: bool) -> CpuEngine {
        let n = net.neurons();
        let sim = net.sim_params(raster_capacity);
        CpuEngine {
            soa: NeuronSoa::from_network(&net),
            state: net.initial_state(),
            ring: vec![0; net.ring_len()],
            last_spike: vec![0; n],
            counters: Vec::new(),
            spikes: vec![0; n],
            raster: vec![0; 2 * raster_capacity as usize],
            work: IntegrateWork::new(n),
            ahead: ahead::NoiseAhead::default(),
            halves: None,
            parts: Default::default(),
            marks: (n >= marks::MARKS_MIN)
                .then(|| marks::RingMarks::new(sim.ring_slots as usize, n)),
            plastic: net
                .learning
                .as_ref()
                .map(|l| Plastic::new(l, &net.weights, n, sim.ring_slots)),
            step: 0,
            kernel_seconds: KernelTimes::default(),
            timing,
            sim,
            net,
        }
    }
}

impl CpuEngine {
    /// This engine without the ring's marks: `integrate` reads every ring cell, as the shader
    /// does (the reference the marks are tested against; the same bits).
    #[doc(hidden)]
    pub fn without_ring_marks(mut self) -> CpuEngine {
        self.marks = None;
        self
    }

    /// Whether the engine keeps marks of the ring blocks `deliver` adds to (from
    /// 32 768 neurons; see `marks`).
    #[doc(hidden)]
    pub fn has_ring_marks(&self) -> bool {
        self.marks.is_some()
    }
}

/// Adds the time since the last lap to a kernel, when timing.
struct Laps {
    on: bool,
    clock: Instant,
}

impl Laps {
    fn lap(&mut self, kernel: Kernel, acc: &mut KernelTimes) {
        if self.on {
            let now = Instant::now();
            *acc.get_mut(kernel) += (now - self.clock).as_secs_f64();
            self.clock = now;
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
        self.work.start_helper(self.net.neurons());
        self.counters.clear();
        self.counters.resize(COUNTER_STEPS + steps, 0);
        out.first_step = self.step;
        out.steps = steps;
        out.pads = pads;
        out.readout.clear();
        out.readout.resize(steps * pads, 0);
        let mut laps = Laps {
            on: self.timing,
            clock: Instant::now(),
        };
        let mut acc = self.kernel_seconds;
        let first = self.step;
        let CpuEngine {
            net,
            sim,
            soa,
            state,
            ring,
            last_spike,
            counters,
            spikes,
            raster,
            work,
            ahead,
            halves,
            parts,
            marks,
            plastic,
            ..
        } = self;
        let marks = marks.as_ref();
        // Every step of the batch; with `given`, its noise comes from the helper thread, and
        // with `halves` each thread of a split step sums its own cells' share of the pads.
        let mut run = |mut given: Option<ahead::Consumer>,
                       halves: Option<&ReadoutHalves>,
                       work: &mut IntegrateWork| {
            for s in 0..steps {
                let step = first + s as u64;
                let sp = net.step_params(step, s, &stim[s * pads..(s + 1) * pads]);
                // The GPU engine skips the dispatch on an unstimulated step too.
                if sp.stimulated != 0 {
                    inject(sim, &sp, stim, &net.stim_entries, ring);
                }
                laps.lap(Kernel::Inject, &mut acc);
                let extras = integrate::Extras {
                    noise: given.as_mut().map(|c| c.noise(sp.step)),
                    readout: halves.map(|h| (h, &mut *parts)),
                    lazy_v_out: true,
                    marks,
                };
                integrate::integrate_with(
                    chunk::Simd::best(),
                    sim,
                    &sp,
                    soa,
                    state,
                    ring,
                    counters,
                    spikes,
                    raster,
                    last_spike,
                    net.dynamics.table.values(),
                    work,
                    extras,
                );
                // Integrate left this step's slot all 0.
                if let Some(marks) = marks {
                    marks.clear_slot((sp.step % sim.ring_slots) as usize);
                }
                laps.lap(Kernel::Integrate, &mut acc);
                // A split step: each thread delivers to its own half of the cells.
                let split = halves.zip(work.helper()).map(|(h, pair)| (pair, h.mid));
                deliver::deliver_on(
                    split,
                    marks,
                    sim,
                    &sp,
                    counters,
                    spikes,
                    &net.row_ptr,
                    &net.row_split,
                    &net.syn,
                    plastic.as_ref().map_or(&net.weights, |p| &p.weights),
                    state,
                    ring,
                );
                laps.lap(Kernel::Deliver, &mut acc);
                // STDP after delivery: this step's spikes went out with the weights before
                // this step's changes (the GPU runs these kernels after readout, which reads
                // none of their state).
                if let (Some(l), Some(p)) = (&net.learning, plastic.as_mut()) {
                    learn_arrivals(sim, &sp, &net.syn, l, p);
                    laps.lap(Kernel::LearnArrivals, &mut acc);
                    learn_spikes(&sp, counters, spikes, l, p);
                    laps.lap(Kernel::LearnSpikes, &mut acc);
                    learn_queue(sim, &sp, counters, spikes, &net.row_ptr, &net.syn, l, p);
                    laps.lap(Kernel::LearnQueue, &mut acc);
                    if l.scales_at(sp.step) {
                        learn_scale(l, p);
                    }
                    laps.lap(Kernel::LearnScale, &mut acc);
                }
                if halves.is_some() {
                    let pad_out = &mut out.readout[s * pads..(s + 1) * pads];
                    for (p, o) in pad_out.iter_mut().enumerate() {
                        *o = parts[0][p].wrapping_add(parts[1][p]);
                    }
                } else {
                    // The recorded voltages are not stored while stepping: the pads come
                    // from v and the flags (the same sums as `readout`'s).
                    let n = net.neurons();
                    readout::readout_lean(
                        sim,
                        &sp,
                        &state[..n],
                        work.flags(),
                        &net.readout_ptr,
                        &net.readout_entries,
                        &mut out.readout,
                    );
                }
                laps.lap(Kernel::Readout, &mut acc);
            }
        };
        let n = net.neurons();
        match work.plan(n, steps) {
            integrate::Plan::Ahead => {
                let mut pair = work.take_helper().expect("a helper to draw ahead");
                ahead.start_batch();
                let ahead = &*ahead;
                let key = (sim.key0, sim.key1);
                let ns = &soa.noise_scale[..];
                pair.join(
                    || run(Some(ahead.consumer()), None, work),
                    || ahead.produce(key, ns, first, steps),
                );
                work.return_helper(pair);
            }
            integrate::Plan::Split => {
                let h = halves.get_or_insert_with(|| {
                    ReadoutHalves::new(&net.readout_ptr, &net.readout_entries, n / 2)
                });
                run(None, Some(h), work)
            }
            integrate::Plan::Alone => run(None, None, work),
        }
        self.step += steps as u64;
        self.kernel_seconds = acc;
        let entries =
            (self.counters[COUNTER_RASTER] as usize).min(self.sim.raster_capacity as usize);
        out.spikes = super::sorted_spikes(&self.raster, entries);
        out.raster_dropped = (self.counters[COUNTER_RASTER] as u64).saturating_sub(entries as u64);
        out.faults = self.counters[COUNTER_FAULTS] as u64;
        out.spike_counts = self.counters[COUNTER_STEPS..COUNTER_STEPS + steps].to_vec();
        Ok(())
    }

    fn kernel_seconds(&self) -> Option<KernelTimes> {
        self.timing.then_some(self.kernel_seconds)
    }

    fn save_state(&mut self) -> Result<SimState, EngineError> {
        self.work.complete_v_out(&mut self.state);
        let mut saved = SimState::from_packed(
            self.step,
            &self.state,
            self.last_spike.clone(),
            self.ring.clone(),
        );
        saved.plastic = self.plastic.as_ref().map(Plastic::canonical);
        Ok(saved)
    }

    fn restore_state(&mut self, state: &SimState) -> Result<(), EngineError> {
        let packed = state.packed_for(&self.net)?;
        // A state with STDP goes back into an engine with STDP of the same network only; a
        // state without it starts this engine's learning afresh from the grown weights.
        let plastic = match (&self.plastic, &state.plastic) {
            (None, None) => None,
            (Some(_), None) => Some(Plastic::new(
                self.net
                    .learning
                    .as_ref()
                    .expect("an engine with STDP has its learning"),
                &self.net.weights,
                self.net.neurons(),
                self.sim.ring_slots,
            )),
            (Some(mine), Some(theirs))
                if mine.weights.len() == theirs.weights.len()
                    && mine.arrivals.len() == theirs.arrivals.len() =>
            {
                Some(theirs.clone())
            }
            _ => return Err(EngineError::ForeignState),
        };
        self.plastic = plastic;
        self.state.copy_from_slice(&packed);
        self.last_spike.copy_from_slice(&state.last_spike);
        self.ring.copy_from_slice(&state.ring);
        if let Some(marks) = &self.marks {
            marks.mark_all();
        }
        self.step = state.step;
        self.work.forget_noise();
        self.work.v_out_restored();
        self.ahead.forget();
        let n = self.net.neurons();
        let at = |section: u32| section as usize * n..(section as usize + 1) * n;
        self.work
            .slow_state_restored(&self.state[at(S_ADAPT)], &self.state[at(S_NMDA)]);
        Ok(())
    }
}
