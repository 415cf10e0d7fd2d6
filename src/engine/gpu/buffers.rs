//! The GPU engine's buffers, created once per engine: the network (read-only), the simulation
//! state and delay ring, the per-batch outputs (counters, raster, pad voltages), the per-step
//! uniforms, the kernel-time queries and the one staging buffer every read-back goes through.
//! [`Sizes`] computes every buffer's size once, and checks them against the device's limits
//! (a culture too large is an error naming the buffer, not a wgpu panic).

use std::borrow::Cow;

use wgpu::util::DeviceExt;

use super::learn::{LearnBuffers, LearnSizes};
use super::pack::{Packed, Placement};
use crate::engine::{EngineError, STATE_SECTIONS, STEP_PARAMS_STRIDE};

/// Timestamps per step when timing: before the first kernel, and after each.
pub(super) const STAMPS: u32 = crate::engine::Kernel::ALL.len() as u32 + 1;

/// Raster entries read back with every batch (more take a second copy).
pub(super) const INLINE_RASTER: u32 = 1 << 16;

/// Storage buffer usage.
const STORAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_DST)
    .union(wgpu::BufferUsages::COPY_SRC);

/// Byte sizes of the buffers that depend on the culture and the batch.
#[derive(Debug, Clone)]
pub(super) struct Sizes {
    pub ring: u64,
    pub state: u64,
    pub counters: u64,
    pub pad_out: u64,
    pub raster: u64,
    /// The resolved timestamps of a full batch (0 when not timing).
    pub stamps: u64,
    /// Where the culture learns: its learn buffers' shape.
    pub learn: Option<LearnSizes>,
}

impl Sizes {
    pub fn new(place: &Placement, raster_capacity: u32, timing: bool) -> Sizes {
        let n = place.neurons() as u64;
        let batch = place.max_batch as u64;
        Sizes {
            ring: place.ring_len() as u64 * 4,
            state: STATE_SECTIONS as u64 * n * 4,
            counters: place.counters() as u64 * 4,
            pad_out: batch * place.pads() as u64 * 4,
            raster: 2 * raster_capacity as u64 * place.cultures() as u64 * 4,
            stamps: if timing { batch * STAMPS as u64 * 8 } else { 0 },
            learn: None,
        }
    }

    /// The staging buffer holds the largest read-back: a batch's outputs (counters, pad
    /// voltages, raster, timestamps) or a saved state (the state sections, last spikes and the
    /// ring); their sum is enough for either. Where the culture learns, a batch also reads the
    /// arrival queue's overflow count, and a saved state reads the learn buffers one by one.
    pub fn staging(&self) -> u64 {
        let sum = self.stamps
            + self.counters
            + self.pad_out
            + self.raster
            + self.state
            + self.ring
            + self.state / STATE_SECTIONS as u64
            + self.learn.as_ref().map_or(0, |_| 4);
        sum.max(self.learn.as_ref().map_or(0, |l| l.largest()))
    }

    /// Every buffer against the device's largest binding and buffer (`synapses`: the batch's).
    pub fn check(
        &self,
        place: &Placement,
        synapses: u64,
        limits: &wgpu::Limits,
    ) -> Result<(), EngineError> {
        let limit = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        let n = place.neurons() as u64;
        for (what, bytes) in [
            ("delay ring", self.ring),
            ("synapse list", synapses * 4),
            ("weight list", synapses * 4),
            ("neuron state", self.state),
            ("neuron parameters", n * 32),
            ("raster", self.raster),
            ("read-back buffer", self.staging()),
        ] {
            if bytes > limit {
                return Err(EngineError::TooLarge {
                    what: what.into(),
                    needed: bytes,
                    limit,
                    cultures: 1,
                });
            }
        }
        if let Some(l) = &self.learn {
            l.check(limit)?;
        }
        Ok(())
    }
}

/// Every buffer of the engine; the kernels bind them in their shaders' binding order (see
/// `pipelines`).
pub(super) struct Buffers {
    pub sim: wgpu::Buffer,
    /// One `StepParams` per batch step, `STEP_PARAMS_STRIDE` apart.
    pub step_params: wgpu::Buffer,
    pub neurons: wgpu::Buffer,
    /// The state sections (`n` each, see `engine::S_V` …).
    pub state: wgpu::Buffer,
    pub ring: wgpu::Buffer,
    /// Step of each neuron's last spike.
    pub last_spike: wgpu::Buffer,
    /// The shared decay table (every culture's, one after another).
    pub decay_table: wgpu::Buffer,
    /// One `CultureParams` per culture.
    pub cultures: wgpu::Buffer,
    /// Each culture's gains per batch step (`vec4`: AMPA, NMDA, GABA_A, sodium).
    pub gains: wgpu::Buffer,
    pub counters: wgpu::Buffer,
    pub spikes: wgpu::Buffer,
    pub raster: wgpu::Buffer,
    pub row_ptr: wgpu::Buffer,
    pub row_split: wgpu::Buffer,
    pub syn: wgpu::Buffer,
    pub weights: wgpu::Buffer,
    pub stim_amp: wgpu::Buffer,
    pub stim_entries: wgpu::Buffer,
    pub readout_ptr: wgpu::Buffer,
    pub readout_entries: wgpu::Buffer,
    pub pad_out: wgpu::Buffer,
    pub staging: wgpu::Buffer,
    /// Query set and resolve buffer when timing kernels.
    pub queries: Option<(wgpu::QuerySet, wgpu::Buffer)>,
    /// The learn kernels' buffers, where the culture learns.
    pub learn: Option<LearnBuffers>,
}

impl Buffers {
    /// Create and fill every buffer for the packed batch.
    pub fn create(
        device: &wgpu::Device,
        packed: &Packed,
        place: &Placement,
        sizes: &Sizes,
    ) -> Buffers {
        let max_batch = place.max_batch;
        let n = place.neurons() as u64;
        // Empty arrays still need a binding: pad them to one element.
        let init = |label: &str, bytes: &[u8], usage: wgpu::BufferUsages| {
            let data: Cow<[u8]> = if bytes.is_empty() {
                Cow::Owned(vec![0u8; 16])
            } else {
                Cow::Borrowed(bytes)
            };
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: &data,
                usage,
            })
        };
        let zeroed = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16).next_multiple_of(4),
                usage,
                mapped_at_creation: false,
            })
        };
        let uniform = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
        let queries = (sizes.stamps > 0).then(|| {
            (
                device.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("kernel times"),
                    ty: wgpu::QueryType::Timestamp,
                    count: max_batch as u32 * STAMPS,
                }),
                zeroed(
                    "kernel times",
                    sizes.stamps,
                    wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                ),
            )
        });
        Buffers {
            sim: init("sim", bytemuck::bytes_of(&packed.sim), uniform),
            step_params: zeroed(
                "step params",
                STEP_PARAMS_STRIDE * max_batch as u64,
                uniform,
            ),
            neurons: init("neurons", bytemuck::cast_slice(&packed.neurons), STORAGE),
            state: init("state", bytemuck::cast_slice(&packed.state), STORAGE),
            ring: zeroed("ring", sizes.ring, STORAGE),
            last_spike: zeroed("last_spike", n * 4, STORAGE),
            decay_table: init(
                "decay_table",
                bytemuck::cast_slice(&packed.decay_table),
                STORAGE,
            ),
            cultures: init("cultures", bytemuck::cast_slice(&packed.cultures), STORAGE),
            gains: zeroed(
                "gains",
                place.cultures() as u64 * max_batch as u64 * 16,
                STORAGE,
            ),
            counters: zeroed("counters", sizes.counters, STORAGE),
            spikes: zeroed("spikes", n * 4, STORAGE),
            raster: zeroed("raster", sizes.raster, STORAGE),
            row_ptr: init("row_ptr", bytemuck::cast_slice(&packed.row_ptr), STORAGE),
            row_split: init(
                "row_split",
                bytemuck::cast_slice(&packed.row_split),
                STORAGE,
            ),
            syn: init("syn", bytemuck::cast_slice(&packed.syn), STORAGE),
            weights: init("weights", bytemuck::cast_slice(&packed.weights), STORAGE),
            stim_amp: zeroed("stim_amp", sizes.pad_out, STORAGE),
            stim_entries: init(
                "stim_entries",
                bytemuck::cast_slice(&packed.stim_entries),
                STORAGE,
            ),
            readout_ptr: init(
                "readout_ptr",
                bytemuck::cast_slice(&packed.readout_ptr),
                STORAGE,
            ),
            readout_entries: init(
                "readout_entries",
                bytemuck::cast_slice(&packed.readout_entries),
                STORAGE,
            ),
            pad_out: zeroed("pad_out", sizes.pad_out, STORAGE),
            staging: zeroed(
                "staging",
                sizes.staging(),
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            ),
            queries,
            learn: None,
        }
    }
}
