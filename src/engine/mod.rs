//! Engines: the culture uploaded and stepped, 1 ms per step, in batches.
//!
//! One design, two engines. Each step runs four kernels, named once and used three times
//! (`shaders/<kernel>.wgsl`, the GPU host code, the CPU function [`cpu::inject`] etc.; the one
//! table of them is [`kernels::KERNELS`]; the structs and constants shared with WGSL are in
//! [`structs`]):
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
pub mod decay;
pub mod gpu;
pub mod kernels;
pub mod learn;
pub mod model;
pub mod network;
pub mod rng;
pub mod shader;
pub mod single;
pub mod structs;

pub use kernels::{Kernel, KernelTimes};
pub use learn::Learning;
pub use network::{Dynamics, Network, NetworkError};
pub use structs::*;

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
    /// Global step of the next step.
    pub step: u64,
    /// Membrane voltage of every neuron, mV (for LIF cells, the LIF voltage).
    pub v: Vec<f32>,
    /// Recovery variable of every neuron (for LIF cells, refractory steps left).
    pub u: Vec<f32>,
    /// The voltage the last step recorded (a spike's +30 mV peak on its step), mV.
    pub v_out: Vec<f32>,
    /// The slow state, sections `S_ADAPT` to `S_EFF_I` of the `state` binding (`n` each):
    /// adaptation, NMDA-like current, the synapses' Tsodyks–Markram state and efficacies.
    pub slow: Vec<f32>,
    /// Step of every neuron's last spike (0 before its first).
    pub last_spike: Vec<u32>,
    /// The ring: excitatory and inhibitory planes (`ring_slots × n` each), then the direct
    /// input (`n`), fixed point (2⁻¹⁶).
    pub ring: Vec<i32>,
    /// The learned weights and STDP's traces, where the network has STDP.
    pub plastic: Option<cpu::Plastic>,
}

impl SimState {
    /// From the engines' packed state buffer (the sections of the shaders' `state` binding,
    /// `n` each).
    pub(crate) fn from_packed(
        step: u64,
        packed: &[f32],
        last_spike: Vec<u32>,
        ring: Vec<i32>,
    ) -> SimState {
        let n = packed.len() / STATE_SECTIONS;
        SimState {
            step,
            v: packed[..n].to_vec(),
            u: packed[n..2 * n].to_vec(),
            v_out: packed[2 * n..3 * n].to_vec(),
            slow: packed[3 * n..].to_vec(),
            last_spike,
            ring,
            plastic: None,
        }
    }

    /// The packed state buffer, after checking that the state fits `net`.
    pub(crate) fn packed_for(&self, net: &Network) -> Result<Vec<f32>, EngineError> {
        let n = net.neurons();
        if self.v.len() != n
            || self.u.len() != n
            || self.v_out.len() != n
            || self.slow.len() != (STATE_SECTIONS - 3) * n
            || self.last_spike.len() != n
            || self.ring.len() != net.ring_len()
        {
            return Err(EngineError::ForeignState);
        }
        let mut packed = Vec::with_capacity(STATE_SECTIONS * n);
        packed.extend_from_slice(&self.v);
        packed.extend_from_slice(&self.u);
        packed.extend_from_slice(&self.v_out);
        packed.extend_from_slice(&self.slow);
        Ok(packed)
    }
}

/// Why an engine could not start or step.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// wgpu sees no adapter at all.
    #[error(
        "no GPU adapter: wgpu found no Vulkan, Metal or DX12 adapter (on Linux without a GPU, \
         install mesa-vulkan-drivers for the llvmpipe software adapter)"
    )]
    NoAdapter,
    /// `run.gpu_float = "strict"` on an adapter without SPIR-V passthrough.
    #[error(
        "GPU: float mode `strict` needs SPIR-V passthrough shaders on Vulkan, which {adapter} \
         ({backend:?}) does not offer; use --set run.gpu_float=relaxed (not bit-identical to the \
         CPU engine)"
    )]
    NoStrictFloat {
        adapter: String,
        backend: wgpu::Backend,
    },
    #[error("GPU: cannot open {adapter}: {error}")]
    Device {
        adapter: String,
        error: wgpu::RequestDeviceError,
    },
    /// Errors the device reported outside any call (wgpu's uncaptured errors), in order.
    #[error("GPU: {}", .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    Reported(Vec<wgpu::Error>),
    #[error("GPU: pipeline creation failed: {0}")]
    Pipeline(wgpu::Error),
    #[error(transparent)]
    Shader(#[from] shader::ShaderError),
    #[error("GPU: kernel {kernel} declares {declared} bindings but is given {given} buffers")]
    Bindings {
        kernel: Kernel,
        declared: usize,
        given: usize,
    },
    #[error("GPU: device lost while waiting: {0}")]
    Poll(wgpu::PollError),
    #[error("GPU: buffer map never completed")]
    MapLost,
    #[error("GPU: cannot map results: {0}")]
    Map(wgpu::BufferAsyncError),
    #[error("GPU: cannot read results: {0}")]
    Read(wgpu::MapRangeError),
    /// A buffer larger than the adapter allows; `cultures` share it (a GPU batch).
    #[error(
        "{} needs a {what} of {needed} bytes, more than this adapter's limit of {limit} \
         bytes{}",
        if *cultures > 1 { format!("a GPU batch of {cultures} cultures") } else { "the culture".into() },
        if *cultures > 1 { ": use a smaller gpu_batch" } else { "" }
    )]
    TooLarge {
        what: String,
        needed: u64,
        limit: u64,
        cultures: usize,
    },
    #[error("the saved state belongs to another network")]
    ForeignState,
    #[error(
        "the saved state is at step {state_step}, but this GPU batch of {cultures} cultures is at \
         step {step}"
    )]
    StateStep {
        state_step: u64,
        cultures: usize,
        step: u64,
    },
    #[error("stimulation for {steps} steps × {pads} pads needs {} values, got {got}", steps * pads)]
    StimulusLength {
        steps: usize,
        pads: usize,
        got: usize,
    },
    #[error(
        "a batch of {cultures} cultures needs {cultures} stimulus arrays and outputs, got {stims} \
         and {outs}"
    )]
    BatchInputs {
        cultures: usize,
        stims: usize,
        outs: usize,
    },
    #[error("a batch of {steps} steps is larger than the {max} this engine was built for")]
    BatchTooLong { steps: usize, max: usize },
    #[error("a GPU batch needs a culture")]
    EmptyBatch,
    /// The GPU's STDP arrival queue is full (a culture too large for the device's largest
    /// binding, in a step with more arrivals than it holds).
    #[error(
        "GPU: more STDP arrivals in one step than the arrival queue's {capacity} per step (the \
         device's largest binding bounds it); run this culture with --engine cpu"
    )]
    LearnQueueFull { capacity: u32 },
    #[error(
        "a GPU batch of {cultures} cultures has {neurons} neurons; the engines address at most \
         {MAX_NEURONS}"
    )]
    BatchNeurons { cultures: usize, neurons: usize },
    #[error("{cultures} cultures are more than one GPU batch can hold")]
    BatchCultures { cultures: usize },
    #[error("culture {index} of a GPU batch of {of}")]
    NoSuchCulture { index: usize, of: usize },
    /// A session's place in a GPU batch shared by sessions (a sweep's `gpu_batch`).
    #[error(transparent)]
    Lane(#[from] gpu::lanes::LaneError),
}

/// An engine: a network uploaded once, stepped in batches.
pub trait Engine: Send {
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
    /// Accumulated seconds per kernel, where the engine was opened with timing and can measure
    /// them.
    fn kernel_seconds(&self) -> Option<KernelTimes> {
        None
    }
}

/// `stim` must hold `steps × pads` amplitudes.
pub(crate) fn check_stim(stim: &[f32], steps: usize, pads: usize) -> Result<(), EngineError> {
    if stim.len() < steps * pads {
        return Err(EngineError::StimulusLength {
            steps,
            pads,
            got: stim.len(),
        });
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
    /// Time each kernel (CPU clock around each kernel function; GPU timestamps between
    /// dispatches, where the adapter has them); read with [`Engine::kernel_seconds`].
    pub timing: bool,
}

impl EngineOptions {
    pub fn from_scene(scene: &crate::scene::Scene) -> Self {
        Self {
            choice: scene.run.engine,
            gpu_float: scene.run.gpu_float,
            batch_steps: scene.run.batch_steps as usize,
            raster_capacity: scene.run.raster_capacity,
            timing: false,
        }
    }

    /// These options on exactly this engine (`cpu` or `gpu`, never `auto`'s fallback): a GPU
    /// that fails to open is then an error.
    pub fn on(mut self, kind: EngineKind) -> Self {
        self.choice = match kind {
            EngineKind::Cpu => crate::scene::EngineChoice::Cpu,
            EngineKind::Gpu => crate::scene::EngineChoice::Gpu,
        };
        self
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
        let e = cpu::CpuEngine::with_timing(net, raster, opts.timing);
        let line = format!("engine: cpu ({}), {why}", e.adapter());
        (Box::new(e), line)
    };
    let gpu = |net: Network| {
        gpu::GpuEngine::with_timing(net, opts.gpu_float, opts.batch_steps, raster, opts.timing)
    };
    match opts.choice {
        EngineChoice::Cpu => Ok(cpu(net, "as asked".into())),
        EngineChoice::Gpu => {
            let e = gpu(net)?;
            let line = format!("engine: gpu on {}, as asked", e.adapter());
            Ok((Box::new(e), line))
        }
        EngineChoice::Auto => match gpu::hardware_adapter() {
            None => Ok(cpu(
                net,
                "because wgpu sees no hardware GPU adapter (use --engine gpu for a software one)"
                    .into(),
            )),
            Some(a) => match gpu(net.clone()) {
                Ok(e) => {
                    let line =
                        format!("engine: gpu on {}, the hardware adapter found", e.adapter());
                    Ok((Box::new(e), line))
                }
                Err(err) => Ok(cpu(
                    net,
                    format!("because the GPU {} failed to open: {err}", a.name),
                )),
            },
        },
    }
}
