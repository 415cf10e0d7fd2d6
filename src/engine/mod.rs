//! Engines: the culture uploaded and stepped, 1 ms per step, in batches.
//!
//! One design, two engines. Each step runs four stages, named once and used three times
//! (`shaders/<stage>.wgsl`, the GPU host code, the CPU function [`cpu::inject`] etc.):
//!
//! 1. `inject` — stimulation: each pad's amplitude this step, times each nearby neuron's
//!    distance weight, added as fixed-point input current to the neuron's slot of this step in
//!    the delay ring.
//! 2. `integrate` — every neuron: input = ring slot (synaptic + stimulation, fixed point) +
//!    background noise; one Izhikevich 2003 (or LIF) step; spikes appended to this step's spike
//!    list (compaction) and to the batch raster.
//! 3. `deliver` — every spike of this step: for each outgoing synapse, the fixed-point weight
//!    added (`atomicAdd`) to the target's ring slot `delay` ms ahead. Work ∝ spikes, not synapses.
//! 4. `readout` — every pad: the distance-weighted sum of nearby neurons' membrane voltages (a
//!    spike's +30 mV peak on its step), in fixed point.
//!
//! **Numeric conventions.** Synaptic and stimulation input accumulate as `i32` in units of
//! 2⁻¹⁶ (order-independent integer sums); pad voltages as `i32` in 2⁻¹⁰ mV. Noise comes from the
//! counter-based generator in [`rng`] keyed by (seed, stream) and counted by (neuron, step). The
//! neuron update is f32 with every operation written in the same order in Rust and WGSL; Rust
//! never fuses a multiply-add by itself, and the GPU engine's default `strict` float mode loads
//! SPIR-V whose float operations carry `NoContraction` (see [`shader`]), so the driver may neither
//! fuse nor reassociate them: the engines then agree bit for bit.

pub mod cpu;
pub mod gpu;
pub mod model;
pub mod network;
pub mod rng;
pub mod shader;
pub mod single;
pub mod spin;

pub use network::{Network, NetworkError};

use bytemuck::{Pod, Zeroable};

/// Threads per workgroup of every stage (WGSL: `WORKGROUP`).
pub const WORKGROUP: u32 = 64;
/// Fixed-point scale of input current: 1 unit = 2⁻¹⁶ (WGSL: `CURRENT_SCALE`).
pub const CURRENT_SCALE: f32 = 65536.0;
/// Fixed-point scale of pad voltages: 1 unit = 2⁻¹⁰ mV (WGSL: `READOUT_SCALE`).
pub const READOUT_SCALE: f32 = 1024.0;
/// Membrane voltage recorded on a spike's step, mV (the spike's peak).
pub const V_PEAK: f32 = 30.0;
/// Counters buffer: [0] raster entries (may exceed the raster's capacity), [1] faults (a neuron
/// whose state left the finite range and was reset), [2 + s] spikes of batch step s.
pub const COUNTER_RASTER: usize = 0;
pub const COUNTER_FAULTS: usize = 1;
pub const COUNTER_STEPS: usize = 2;
/// Most synaptic targets a packed synapse word can name (24 bits), and most delay (8 bits).
pub const MAX_NEURONS: usize = 1 << 24;
pub const MAX_DELAY_MS: u32 = 255;

/// Model selector in [`SimParams::model`].
pub const MODEL_IZHIKEVICH: u32 = 0;
pub const MODEL_LIF: u32 = 1;

/// Run-wide parameters (uniform). WGSL twin: `SimParams` in `shaders/common.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct SimParams {
    pub n_neurons: u32,
    pub n_pads: u32,
    /// Delay ring slots (a power of two above the largest delay).
    pub ring_slots: u32,
    pub model: u32,
    /// Noise stream key.
    pub key0: u32,
    pub key1: u32,
    pub n_stim_entries: u32,
    /// Raster capacity, entries of (batch step, neuron).
    pub raster_capacity: u32,
    pub lif_v_rest: f32,
    pub lif_v_reset: f32,
    pub lif_v_threshold: f32,
    pub lif_decay: f32,
    /// R·(1 − k): input current to mV per step.
    pub lif_gain: f32,
    pub lif_refractory: u32,
    pub _pad0: u32,
    pub _pad1: u32,
}

/// Per-step parameters; the GPU engine keeps one per batch step, `STEP_PARAMS_STRIDE` bytes
/// apart, bound with a dynamic uniform offset. WGSL twin: `StepParams`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct StepParams {
    /// Global step number (wraps at 2³²; the ring has a power-of-two size, so slots stay right).
    pub step: u32,
    /// Index of this step within its batch.
    pub batch_step: u32,
    pub _pad: [u32; 2],
}

/// Distance between per-step blocks (the strictest `min_uniform_buffer_offset_alignment`).
pub const STEP_PARAMS_STRIDE: u64 = 256;

impl StepParams {
    pub fn new(step: u32, batch_step: u32) -> Self {
        Self {
            step,
            batch_step,
            _pad: [0; 2],
        }
    }
}

/// One neuron's parameters. WGSL twin: `NeuronParams`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct NeuronParams {
    pub a: f32,
    pub b: f32,
    pub c: f32,
    pub d: f32,
    /// SD of the background noise current (0 = none).
    pub noise_scale: f32,
    pub _pad: [u32; 3],
}

/// A neuron reached by a pad's stimulation. WGSL twin: `StimEntry`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct StimEntry {
    pub neuron: u32,
    pub pad: u32,
    pub weight: f32,
    pub _pad: u32,
}

/// A neuron sensed by a pad. WGSL twin: `ReadoutEntry`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct ReadoutEntry {
    pub neuron: u32,
    pub weight: f32,
}

/// Which engine (`--engine` of `neuron` and `bench`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum EngineKind {
    Cpu,
    Gpu,
}

impl std::fmt::Display for EngineKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EngineKind::Cpu => "cpu",
            EngineKind::Gpu => "gpu",
        })
    }
}

/// What a batch produced.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BatchOutput {
    /// Global step of the batch's first step.
    pub first_step: u64,
    pub steps: usize,
    pub pads: usize,
    /// Pad voltages, `steps × pads`, fixed point (2⁻¹⁰ mV); see [`BatchOutput::pad_mv`].
    pub readout: Vec<i32>,
    /// Spikes per step.
    pub spike_counts: Vec<u32>,
    /// (batch step, neuron), sorted; complete unless `raster_dropped > 0`.
    pub spikes: Vec<(u32, u32)>,
    /// Raster entries that did not fit the raster buffer (counts stay exact).
    pub raster_dropped: u64,
    /// Neurons reset after leaving the finite range.
    pub faults: u64,
}

impl BatchOutput {
    /// Pad voltage of pad `p` at batch step `s`, mV (sum of weighted membrane voltages).
    pub fn pad_mv(&self, s: usize, p: usize) -> f64 {
        self.readout[s * self.pads + p] as f64 / READOUT_SCALE as f64
    }

    pub fn spikes_total(&self) -> u64 {
        self.spike_counts.iter().map(|&c| c as u64).sum()
    }
}

/// Saved simulation state (resumable on either engine).
#[derive(Debug, Clone, PartialEq)]
pub struct SimState {
    pub step: u64,
    /// `3n` floats: v, u, v_out.
    pub state: Vec<f32>,
    /// `ring_slots × n` fixed-point inputs.
    pub ring: Vec<i32>,
}

/// Why an engine could not start or step.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("no GPU adapter: {0}")]
    NoAdapter(String),
    #[error("GPU: {0}")]
    Gpu(String),
    #[error(
        "the culture needs a {what} of {needed} bytes, more than this adapter's limit of {limit} \
         bytes"
    )]
    TooLarge {
        what: String,
        needed: u64,
        limit: u64,
    },
    #[error("{0}")]
    Invalid(String),
}

/// An engine: a network uploaded once, stepped in batches.
pub trait Engine {
    fn kind(&self) -> EngineKind;
    /// The device it runs on (the CPU, or the GPU adapter's name and backend).
    fn adapter(&self) -> String;
    /// The network it runs.
    fn network(&self) -> &Network;
    /// Global step of the next step.
    fn step(&self) -> u64;
    /// Run `steps` steps; `stim` holds each pad's stimulation amplitude for each step
    /// (`steps × pads`, mV-equivalent current). Fills `out`.
    fn step_batch(
        &mut self,
        stim: &[f32],
        steps: usize,
        out: &mut BatchOutput,
    ) -> Result<(), EngineError>;
    fn save_state(&mut self) -> Result<SimState, EngineError>;
    fn restore_state(&mut self, state: &SimState) -> Result<(), EngineError>;
    /// Accumulated seconds per stage (inject, integrate, deliver, readout), where the engine
    /// measures them.
    fn stage_seconds(&self) -> Option<[f64; 4]> {
        None
    }
}

/// `stim` must hold `steps × pads` amplitudes.
pub(crate) fn check_stim(stim: &[f32], steps: usize, pads: usize) -> Result<(), EngineError> {
    if stim.len() < steps * pads {
        return Err(EngineError::Invalid(format!(
            "stimulation for {steps} steps × {pads} pads needs {} values, got {}",
            steps * pads,
            stim.len()
        )));
    }
    Ok(())
}

/// Sort a raster and split the packed GPU/CPU representation.
pub(crate) fn sorted_spikes(raster: &[u32], entries: usize) -> Vec<(u32, u32)> {
    let mut v: Vec<(u32, u32)> = raster[..2 * entries]
        .chunks_exact(2)
        .map(|c| (c[0], c[1]))
        .collect();
    v.sort_unstable();
    v
}

/// How to open an engine.
#[derive(Debug, Clone)]
pub struct EngineOptions {
    pub choice: crate::scene::EngineChoice,
    pub gpu_float: crate::scene::GpuFloat,
    pub batch_steps: usize,
    pub raster_capacity: u32,
}

impl EngineOptions {
    pub fn from_scene(scene: &crate::scene::Scene) -> Self {
        Self {
            choice: scene.run.engine,
            gpu_float: scene.run.gpu_float,
            batch_steps: scene.run.batch_steps as usize,
            raster_capacity: scene.run.raster_capacity,
        }
    }

    /// The raster capacity for `net` (the automatic value when 0).
    pub fn raster_for(&self, net: &Network) -> u32 {
        if self.raster_capacity > 0 {
            self.raster_capacity
        } else {
            let expected = net.neurons() as u64 * self.batch_steps as u64 / 50;
            expected.clamp(65_536, 1 << 24) as u32
        }
    }
}

/// Open the engine the options ask for. `auto` takes a hardware GPU when wgpu sees one and the
/// CPU otherwise (a software adapter such as llvmpipe is slower than the CPU engine). Returns the
/// engine and a one-line notice saying which and why.
pub fn open(net: Network, opts: &EngineOptions) -> Result<(Box<dyn Engine>, String), EngineError> {
    use crate::scene::EngineChoice;
    let raster = opts.raster_for(&net);
    let cpu = |net: Network, why: String| -> (Box<dyn Engine>, String) {
        let e = cpu::CpuEngine::new(net, raster);
        let line = format!("engine: cpu ({}), {why}", e.adapter());
        (Box::new(e), line)
    };
    match opts.choice {
        EngineChoice::Cpu => Ok(cpu(net, "as asked".into())),
        EngineChoice::Gpu => {
            let e = gpu::GpuEngine::new(net, opts.gpu_float, opts.batch_steps, raster)?;
            let line = format!("engine: gpu on {}, as asked", e.adapter());
            Ok((Box::new(e), line))
        }
        EngineChoice::Auto => match gpu::hardware_adapter() {
            None => Ok(cpu(
                net,
                "because wgpu sees no hardware GPU adapter (use --engine gpu for a software one)"
                    .into(),
            )),
            Some(a) => {
                match gpu::GpuEngine::new(net.clone(), opts.gpu_float, opts.batch_steps, raster) {
                    Ok(e) => {
                        let line =
                            format!("engine: gpu on {}, the hardware adapter found", e.adapter());
                        Ok((Box::new(e), line))
                    }
                    Err(err) => Ok(cpu(
                        net,
                        format!("because the GPU {} failed to open: {err}", a.name),
                    )),
                }
            }
        },
    }
}
