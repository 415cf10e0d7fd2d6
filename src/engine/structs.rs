//! The data the host shares with the shaders: `#[repr(C)]` `Pod` structs with the same names and
//! member order as their WGSL twins in `shaders/common.wgsl`, and the constants the generated
//! WGSL prelude (see [`super::shader::prelude`]) writes from these values. 32-bit scalars only,
//! explicit padding, no `vec3`; `tests/integration/shaders.rs` holds sizes and offsets to naga's
//! view of the WGSL. Units: membrane voltages in mV, input current in mV per ms (the Izhikevich
//! convention), fixed-point scales as below.

use bytemuck::{Pod, Zeroable};

/// Threads per workgroup of every kernel (WGSL: `WORKGROUP`).
pub const WORKGROUP: u32 = 64;
/// Fixed-point scale of input current: 1 unit = 2⁻¹⁶ (WGSL: `CURRENT_SCALE`).
pub const CURRENT_SCALE: f32 = 65536.0;
/// Fixed-point scale of pad voltages: 1 unit = 2⁻¹⁰ mV (WGSL: `READOUT_SCALE`).
pub const READOUT_SCALE: f32 = 1024.0;
/// Membrane voltage recorded on a spike's step, mV (the spike's peak; WGSL: `V_PEAK`).
pub const V_PEAK: f32 = 30.0;
/// Counters buffer: \[0\] raster entries (may exceed the raster's capacity), \[1\] faults (a neuron
/// whose state left the finite range and was reset), [2 + s] spikes of batch step s.
pub const COUNTER_RASTER: usize = 0;
pub const COUNTER_FAULTS: usize = 1;
pub const COUNTER_STEPS: usize = 2;
/// Most synaptic targets a packed synapse word can name (24 bits), and most delay (8 bits).
pub const MAX_NEURONS: usize = 1 << 24;
pub use crate::limits::{MAX_DELAY_MS, STDP_WINDOW};

/// Model selector in [`SimParams::model`] (WGSL: `MODEL_LIF`).
pub const MODEL_IZHIKEVICH: u32 = 0;
pub const MODEL_LIF: u32 = 1;

/// Izhikevich constants of v' = K2·v² + K1·v + K0 − u + I (WGSL: `IZH_K2`, `IZH_K1`, `IZH_K0`).
pub const IZH_K2: f32 = 0.04;
pub const IZH_K1: f32 = 5.0;
pub const IZH_K0: f32 = 140.0;
/// A state beyond this magnitude (or NaN) is a fault: the neuron is reset (WGSL: `STATE_LIMIT`).
pub const STATE_LIMIT: f32 = 1e30;
/// The slow currents (NMDA-like, adaptation) decay geometrically between inputs; below the
/// smallest normal f32 they are set to 0 (WGSL: `SLOW_FLOOR`). Subnormal values cost a
/// microcode assist per operation on x86 (the CPU engine ran 10–35 % slower once silent cells'
/// currents reached them, after about 9 s without input at τ = 100 ms) and GPUs may flush them
/// anyway, so both engines flush them explicitly and stay identical on either kind of hardware.
pub const SLOW_FLOOR: f32 = f32::MIN_POSITIVE;

/// `x`, or 0 where |x| is below [`SLOW_FLOOR`] (a subnormal).
#[inline(always)]
pub fn flush_slow(x: f32) -> f32 {
    if x.abs() < SLOW_FLOOR { 0.0 } else { x }
}
/// Vertex of the Izhikevich parabola, −K1/(2·K2) mV: above it the quadratic term is the
/// regenerative (sodium) drive that TTX removes (WGSL: `IZH_VMIN`).
pub const IZH_VMIN: f32 = -62.5;

/// Sections of the `state` binding, `n` f32 each (WGSL: `S_V` …): membrane voltage, recovery
/// variable, the recorded voltage, the adaptation current, the NMDA-like slow current, and the
/// Tsodyks–Markram state of the neuron's synapses onto excitatory (`_E`) and inhibitory (`_I`)
/// targets: resources left after the last release (x) and the utilisation used then (u), and the
/// efficacy of this step's spike (release / U, read by `deliver`).
pub const S_V: u32 = 0;
pub const S_U: u32 = 1;
pub const S_V_OUT: u32 = 2;
pub const S_ADAPT: u32 = 3;
pub const S_NMDA: u32 = 4;
pub const S_X_E: u32 = 5;
pub const S_U_E: u32 = 6;
pub const S_X_I: u32 = 7;
pub const S_U_I: u32 = 8;
pub const S_EFF_E: u32 = 9;
pub const S_EFF_I: u32 = 10;
/// Sections in `state`.
pub const STATE_SECTIONS: usize = 11;

/// Neuron kinds in [`NeuronParams::kind`]; a synapse's Tsodyks–Markram class is
/// `2 · pre kind + target kind` (E→E, E→I, I→E, I→I).
pub const KIND_EXC: u32 = 0;
pub const KIND_INH: u32 = 1;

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
    /// Per-step decay factor of the NMDA-like current (from the decay table).
    pub nmda_decay: f32,
    /// Per-step decay factor of the adaptation current (from the decay table).
    pub adapt_decay: f32,
    /// Tsodyks–Markram per class (E→E, E→I, I→E, I→I): U, 1/U, and the decay-table slots of
    /// τ_rec and τ_facil (slot 0: τ = 0).
    pub stp_u: [f32; 4],
    pub stp_inv_u: [f32; 4],
    pub stp_rec: [u32; 4],
    pub stp_fac: [u32; 4],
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
    /// 1 when a pad is stimulated this step (`inject` runs, `integrate` reads the direct
    /// input), else 0 (in a GPU batch: a pad of any culture).
    pub stimulated: u32,
    /// The counter that holds the length of this step's spike list (what `deliver` reads):
    /// [`COUNTER_STEPS`]` + batch_step` for one culture on the CPU; in a GPU batch a counter of
    /// its own after every culture's block (see [`CultureParams::counter_base`]).
    pub list_counter: u32,
    /// This step's gains (the pharmacology at this step, see [`StepGains`]). The GPU engine
    /// reads every culture's own gains from its `gains` binding instead (these are culture 0's).
    pub g_ampa: f32,
    pub g_nmda: f32,
    pub g_gaba: f32,
    pub g_na: f32,
}

/// The gains of one step's synaptic and sodium currents: the fast excitatory share
/// (1 − nmda_fraction) × the AMPA conductance left; the NMDA input per unit of excitatory input,
/// nmda_fraction × (1 − decay) × the NMDA conductance left; the GABA_A conductance left; the
/// sodium conductance left (1 = no drug).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepGains {
    pub ampa: f32,
    pub nmda: f32,
    pub gaba: f32,
    pub na: f32,
}

/// Distance between per-step blocks (the strictest `min_uniform_buffer_offset_alignment`).
pub const STEP_PARAMS_STRIDE: u64 = 256;

impl StepParams {
    pub fn new(step: u32, batch_step: u32, g: StepGains) -> Self {
        Self {
            step,
            batch_step,
            stimulated: 0,
            list_counter: COUNTER_STEPS as u32 + batch_step,
            g_ampa: g.ampa,
            g_nmda: g.nmda,
            g_gaba: g.gaba,
            g_na: g.na,
        }
    }

    /// This block with the stimulated flag set as given.
    pub fn stimulated(mut self, on: bool) -> Self {
        self.stimulated = on as u32;
        self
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
    /// Adaptation current added at each spike (0 = none).
    pub adapt_step: f32,
    /// Constant input current (a tonic pacemaker's drive; 0 = none).
    pub bias: f32,
    /// Bit 0: [`KIND_EXC`] or [`KIND_INH`] (read as `kind & 1`); the bits above: the culture's
    /// index within a GPU batch ([`KIND_CULTURE_SHIFT`]; 0 outside one).
    pub kind: u32,
}

/// Where [`NeuronParams::kind`] keeps the culture index of a GPU batch.
pub const KIND_CULTURE_SHIFT: u32 = 1;

/// One culture of a GPU batch (the GPU engine steps K cultures in one set of buffers; a single
/// culture is a batch of one). WGSL twin: `Culture`, read by `integrate` at the culture index in
/// the neuron's `kind`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct CultureParams {
    /// Its first neuron in the batch (neuron `i` of the batch is neuron `i − neuron_base` of
    /// the culture: the index its noise is drawn for and its raster names).
    pub neuron_base: u32,
    /// Its block of counters (raster, faults, spikes per step; [`COUNTER_RASTER`] … from here).
    pub counter_base: u32,
    /// Its first raster entry (each culture has `raster_capacity` of its own).
    pub raster_base: u32,
    /// Its gains of batch step 0 in the `gains` binding (one `vec4` per step: AMPA, NMDA,
    /// GABA_A, sodium).
    pub gains_base: u32,
    /// Its own run-wide parameters (decay-table slots moved to its part of the batch's table).
    pub params: SimParams,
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

/// The STDP rules in [`LearnParams::rule`] and pairings in [`LearnParams::pairing`].
pub const RULE_ADDITIVE: u32 = 0;
pub const RULE_MULTIPLICATIVE: u32 = 1;
pub const PAIRING_NEAREST: u32 = 0;
pub const PAIRING_ALL_TO_ALL: u32 = 1;

/// The learn kernels' parameters, one per culture of a GPU batch (see
/// [`crate::engine::learn`]). WGSL twin:
/// `LearnParams` in `shaders/common.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct LearnParams {
    /// 1 where the culture learns; 0 for a culture of a GPU batch that does not (the learn
    /// kernels leave its cells alone).
    pub enabled: u32,
    pub _pad: [u32; 3],
    /// [`RULE_ADDITIVE`] or [`RULE_MULTIPLICATIVE`].
    pub rule: u32,
    /// [`PAIRING_NEAREST`] or [`PAIRING_ALL_TO_ALL`].
    pub pairing: u32,
    /// The bound, fixed point (2⁻¹⁶), and as an f32.
    pub w_max: i32,
    pub w_max_f: f32,
    /// a_plus · w_max and a_minus · w_max, fixed point.
    pub amp_plus: f32,
    pub amp_minus: f32,
    pub inv_w_max: f32,
    /// Lists of the arrival queue (the ring's slots) and entries per list.
    pub queue_slots: u32,
    pub queue_cap: u32,
    /// Homeostatic scaling: its period in steps (0: off), target rate (spikes per step) and
    /// 1 / it, the old average's weight and the new one's (1 − keep), the gain, 1 / period.
    pub scale_period: u32,
    pub target_rate: f32,
    pub inv_target: f32,
    pub keep: f32,
    pub fresh: f32,
    pub gain: f32,
    pub inv_period: f32,
    /// e^(−Δ/τ+) for Δ = 0 … [`STDP_WINDOW`] − 1, then e^(−Δ/τ−) (four per `vec4`).
    pub decay: [[f32; 4]; STDP_WINDOW / 2],
}
