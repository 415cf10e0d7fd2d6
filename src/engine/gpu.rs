//! The GPU engine on wgpu: device, pipelines, buffers and bind groups are created once; a batch
//! of steps is recorded into one command buffer (four dispatches per step, per-step parameters
//! by dynamic uniform offset), submitted once, and read back once (pad voltages, spike counts,
//! raster) — never a round trip per step.
//!
//! Limits: the device is requested with the adapter's own limits; a culture whose buffers exceed
//! `max_storage_buffer_binding_size` or `max_buffer_size` is a clear error naming the buffer.

use std::borrow::Cow;
use std::sync::{Arc, Mutex};

use bytemuck::Pod;
use wgpu::util::DeviceExt;

use super::shader;
use super::{
    BatchOutput, COUNTER_FAULTS, COUNTER_RASTER, COUNTER_STEPS, Engine, EngineError, EngineKind,
    Network, STEP_PARAMS_STRIDE, SimParams, SimState, StepParams, WORKGROUP,
};
use crate::scene::GpuFloat;

/// One adapter as `culturesim devices` lists it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct AdapterReport {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
    pub shader_int64: bool,
    pub passthrough_shaders: bool,
    /// Timestamps between dispatches (per-stage GPU times in `bench`).
    pub timestamp_query_inside_passes: bool,
    pub max_storage_buffer_binding_size: u64,
    pub max_buffer_size: u64,
    pub max_compute_workgroups_per_dimension: u32,
}

fn report(a: &wgpu::Adapter) -> AdapterReport {
    let info = a.get_info();
    let f = a.features();
    let l = a.limits();
    AdapterReport {
        name: info.name,
        backend: format!("{:?}", info.backend),
        device_type: format!("{:?}", info.device_type),
        driver: info.driver,
        driver_info: info.driver_info,
        shader_int64: f.contains(wgpu::Features::SHADER_INT64),
        passthrough_shaders: f.contains(wgpu::Features::PASSTHROUGH_SHADERS),
        timestamp_query_inside_passes: f.contains(TIMESTAMPS),
        max_storage_buffer_binding_size: l.max_storage_buffer_binding_size,
        max_buffer_size: l.max_buffer_size,
        max_compute_workgroups_per_dimension: l.max_compute_workgroups_per_dimension,
    }
}

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::PRIMARY,
        ..wgpu::InstanceDescriptor::new_without_display_handle_from_env()
    })
}

/// Every adapter wgpu sees (Vulkan, Metal, DX12).
pub fn list_adapters() -> Vec<AdapterReport> {
    let inst = instance();
    pollster::block_on(inst.enumerate_adapters(wgpu::Backends::PRIMARY))
        .iter()
        .map(report)
        .collect()
}

/// The adapter `--engine gpu` would use: the first hardware GPU, else any adapter (a software
/// one such as llvmpipe included).
fn pick_adapter() -> Result<wgpu::Adapter, EngineError> {
    let inst = instance();
    let mut adapters = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::PRIMARY));
    if adapters.is_empty() {
        return Err(EngineError::NoAdapter(
            "wgpu found no Vulkan, Metal or DX12 adapter (on Linux without a GPU, install \
             mesa-vulkan-drivers for the llvmpipe software adapter)"
                .into(),
        ));
    }
    let rank = |a: &wgpu::Adapter| match a.get_info().device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    adapters.sort_by_key(rank);
    Ok(adapters.swap_remove(0))
}

/// Is there a hardware (non-CPU) GPU adapter? Used by `--engine auto`.
pub fn hardware_adapter() -> Option<AdapterReport> {
    list_adapters()
        .into_iter()
        .find(|a| a.device_type != "Cpu" && a.device_type != "Other")
}

struct Stage {
    pipeline: wgpu::ComputePipeline,
    bind_group: wgpu::BindGroup,
}

/// The GPU engine.
pub struct GpuEngine {
    net: Network,
    sim: SimParams,
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter_name: String,
    float_mode: GpuFloat,
    inject: Stage,
    integrate: Stage,
    deliver: Stage,
    readout: Stage,
    step_params: wgpu::Buffer,
    stim_amp: wgpu::Buffer,
    state: wgpu::Buffer,
    ring: wgpu::Buffer,
    counters: wgpu::Buffer,
    raster: wgpu::Buffer,
    pad_out: wgpu::Buffer,
    staging: wgpu::Buffer,
    max_batch: usize,
    max_workgroups: u32,
    errors: Arc<Mutex<Vec<String>>>,
    /// Query set and resolve buffer when timing stages.
    queries: Option<(wgpu::QuerySet, wgpu::Buffer)>,
    timestamp_period_ns: f64,
    stage_seconds: [f64; 4],
    step: u64,
}

/// Features for timestamps between dispatches.
const TIMESTAMPS: wgpu::Features =
    wgpu::Features::TIMESTAMP_QUERY.union(wgpu::Features::TIMESTAMP_QUERY_INSIDE_PASSES);

/// Timestamps per step when timing: before inject, integrate, deliver, readout, and after.
const STAMPS: u32 = 5;

/// Raster entries read back with every batch (more take a second copy).
const INLINE_RASTER: u32 = 1 << 16;

/// Storage buffer usage.
const STORAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_DST)
    .union(wgpu::BufferUsages::COPY_SRC);

fn entry(binding: u32, ty: wgpu::BufferBindingType, dynamic: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: dynamic,
            min_binding_size: None,
        },
        count: None,
    }
}

const RO: wgpu::BufferBindingType = wgpu::BufferBindingType::Storage { read_only: true };
const RW: wgpu::BufferBindingType = wgpu::BufferBindingType::Storage { read_only: false };
const UNI: wgpu::BufferBindingType = wgpu::BufferBindingType::Uniform;

/// How a stage binds a buffer (group 0, binding = index).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Binding {
    Uniform,
    /// Uniform with a dynamic offset (the per-step parameters).
    UniformDynamic,
    StorageRead,
    StorageReadWrite,
}

/// The bind group layout of each stage, binding 0 upwards; the shader tests hold the WGSL
/// declarations to these.
pub fn stage_bindings(stage: &str) -> &'static [Binding] {
    use Binding::*;
    match stage {
        "inject" => &[
            Uniform,
            UniformDynamic,
            StorageRead,
            StorageRead,
            StorageReadWrite,
        ],
        "integrate" => &[
            Uniform,
            UniformDynamic,
            StorageRead,
            StorageReadWrite,
            StorageReadWrite,
            StorageReadWrite,
            StorageReadWrite,
            StorageReadWrite,
        ],
        "deliver" => &[
            Uniform,
            UniformDynamic,
            StorageRead,
            StorageRead,
            StorageRead,
            StorageRead,
            StorageRead,
            StorageReadWrite,
        ],
        "readout" => &[
            Uniform,
            UniformDynamic,
            StorageRead,
            StorageRead,
            StorageRead,
            StorageReadWrite,
        ],
        _ => &[],
    }
}

fn layout_entries(stage: &str) -> Vec<wgpu::BindGroupLayoutEntry> {
    stage_bindings(stage)
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let (ty, dynamic) = match b {
                Binding::Uniform => (UNI, false),
                Binding::UniformDynamic => (UNI, true),
                Binding::StorageRead => (RO, false),
                Binding::StorageReadWrite => (RW, false),
            };
            entry(k as u32, ty, dynamic)
        })
        .collect()
}

impl GpuEngine {
    /// Upload `net` to the preferred adapter. `max_batch` is the most steps per batch;
    /// `raster_capacity` bounds the spikes kept per batch.
    pub fn new(
        net: Network,
        float_mode: GpuFloat,
        max_batch: usize,
        raster_capacity: u32,
    ) -> Result<GpuEngine, EngineError> {
        Self::with_timing(net, float_mode, max_batch, raster_capacity, false)
    }

    /// As [`GpuEngine::new`]; with `timing`, and where the adapter has timestamps between
    /// dispatches, every step's stages are timed on the GPU (`Engine::stage_seconds`).
    pub fn with_timing(
        net: Network,
        float_mode: GpuFloat,
        max_batch: usize,
        raster_capacity: u32,
        timing: bool,
    ) -> Result<GpuEngine, EngineError> {
        let adapter = pick_adapter()?;
        let info = adapter.get_info();
        let features = adapter.features();
        let float_mode = if float_mode == GpuFloat::Strict
            && !(features.contains(wgpu::Features::PASSTHROUGH_SHADERS)
                && info.backend == wgpu::Backend::Vulkan)
        {
            return Err(EngineError::Gpu(format!(
                "float mode `strict` needs SPIR-V passthrough shaders on Vulkan, which {} ({:?}) \
                 does not offer; use --set engine.gpu_float=relaxed (not bit-identical to the \
                 CPU engine)",
                info.name, info.backend
            )));
        } else {
            float_mode
        };
        let mut required_features = wgpu::Features::empty();
        if float_mode == GpuFloat::Strict {
            required_features |= wgpu::Features::PASSTHROUGH_SHADERS;
        }
        let max_batch = max_batch.max(1);
        let timing = timing && features.contains(TIMESTAMPS) && max_batch as u32 * STAMPS <= 4096;
        if timing {
            required_features |= TIMESTAMPS;
        }
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("culturesim"),
            required_features,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| EngineError::Gpu(format!("cannot open {}: {e}", info.name)))?;
        // Errors the device reports later are collected and returned by the next batch, never a
        // panic (wgpu's default handler panics).
        let errors: Arc<Mutex<Vec<String>>> = Arc::default();
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));

        let n = net.neurons();
        let pads = net.pads();
        let sim = net.sim_params(raster_capacity);
        let check = |what: &str, bytes: u64| -> Result<(), EngineError> {
            let limit = limits
                .max_storage_buffer_binding_size
                .min(limits.max_buffer_size);
            if bytes > limit {
                Err(EngineError::TooLarge {
                    what: what.into(),
                    needed: bytes,
                    limit,
                })
            } else {
                Ok(())
            }
        };
        let ring_len = net.ring_slots as u64 * n as u64;
        check("delay ring", ring_len * 4)?;
        check("synapse list", net.syn.len() as u64 * 4)?;
        check("weight list", net.weights.len() as u64 * 4)?;
        check("neuron state", 3 * n as u64 * 4)?;
        check("neuron parameters", n as u64 * 32)?;
        check("raster", 2 * raster_capacity as u64 * 4)?;
        check(
            "read-back buffer",
            ((COUNTER_STEPS + max_batch) + max_batch * pads) as u64 * 4
                + 2 * raster_capacity as u64 * 4
                + 3 * n as u64 * 4
                + ring_len * 4,
        )?;

        // Buffers. Empty arrays still need a binding: pad them to one element.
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
        let sim_buf = init(
            "sim",
            bytemuck::bytes_of(&sim),
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        );
        let step_params = zeroed(
            "step params",
            STEP_PARAMS_STRIDE * max_batch as u64,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        );
        let neurons = init("neurons", bytemuck::cast_slice(&net.neurons), STORAGE);
        let state = init("state", bytemuck::cast_slice(&net.initial_state()), STORAGE);
        let ring = zeroed("ring", ring_len * 4, STORAGE);
        let counters = zeroed("counters", (COUNTER_STEPS + max_batch) as u64 * 4, STORAGE);
        let spikes = zeroed("spikes", n as u64 * 4, STORAGE);
        let raster = zeroed("raster", 2 * raster_capacity as u64 * 4, STORAGE);
        let row_ptr = init("row_ptr", bytemuck::cast_slice(&net.row_ptr), STORAGE);
        let syn = init("syn", bytemuck::cast_slice(&net.syn), STORAGE);
        let weights = init("weights", bytemuck::cast_slice(&net.weights), STORAGE);
        let stim_amp = zeroed("stim_amp", (max_batch * pads) as u64 * 4, STORAGE);
        let stim_entries = init(
            "stim_entries",
            bytemuck::cast_slice(&net.stim_entries),
            STORAGE,
        );
        let readout_ptr = init(
            "readout_ptr",
            bytemuck::cast_slice(&net.readout_ptr),
            STORAGE,
        );
        let readout_entries = init(
            "readout_entries",
            bytemuck::cast_slice(&net.readout_entries),
            STORAGE,
        );
        let pad_out = zeroed("pad_out", (max_batch * pads) as u64 * 4, STORAGE);
        let queries = if timing {
            Some((
                device.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("stage times"),
                    ty: wgpu::QueryType::Timestamp,
                    count: max_batch as u32 * STAMPS,
                }),
                zeroed(
                    "stage times",
                    max_batch as u64 * STAMPS as u64 * 8,
                    wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                ),
            ))
        } else {
            None
        };
        let staging_len = max_batch as u64 * STAMPS as u64 * 8
            + ((COUNTER_STEPS + max_batch) + max_batch * pads) as u64 * 4
            + 2 * raster_capacity as u64 * 4
            + 3 * n as u64 * 4
            + ring_len * 4;
        let staging = zeroed(
            "staging",
            staging_len,
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        );

        let step_binding = wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: &step_params,
            offset: 0,
            size: wgpu::BufferSize::new(std::mem::size_of::<StepParams>() as u64),
        });
        let make = |stage: &str,
                    layout: &[wgpu::BindGroupLayoutEntry],
                    buffers: &[&wgpu::Buffer]|
         -> Result<Stage, EngineError> {
            let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(stage),
                entries: layout,
            });
            let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(stage),
                bind_group_layouts: &[Some(&bgl)],
                immediate_size: 0,
            });
            let module = match float_mode {
                GpuFloat::Strict => {
                    let (words, _) =
                        shader::strict_spirv(stage).map_err(|e| EngineError::Gpu(e.to_string()))?;
                    // SAFETY: the SPIR-V is naga's translation of WGSL that naga validated; the
                    // only change is NoContraction decorations, which restrict the driver and
                    // change no interface. The bind group layout above matches its bindings
                    // (checked by the shader tests).
                    unsafe {
                        device.create_shader_module_passthrough(
                            wgpu::ShaderModuleDescriptorPassthrough {
                                label: Some(stage),
                                entry_points: Cow::Owned(vec![wgpu::PassthroughShaderEntryPoint {
                                    name: Cow::Borrowed("main"),
                                    workgroup_size: (WORKGROUP, 1, 1),
                                }]),
                                spirv: Some(Cow::Owned(words)),
                                ..Default::default()
                            },
                        )
                    }
                }
                GpuFloat::Relaxed => device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(stage),
                    source: wgpu::ShaderSource::Wgsl(
                        shader::wgsl(stage).ok_or_else(|| EngineError::Gpu(stage.into()))?,
                    ),
                }),
            };
            let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(stage),
                layout: Some(&pl),
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            });
            let mut entries = vec![
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: sim_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: step_binding.clone(),
                },
            ];
            for (k, b) in buffers.iter().enumerate() {
                entries.push(wgpu::BindGroupEntry {
                    binding: 2 + k as u32,
                    resource: b.as_entire_binding(),
                });
            }
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(stage),
                layout: &bgl,
                entries: &entries,
            });
            Ok(Stage {
                pipeline,
                bind_group,
            })
        };
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let inject = make(
            "inject",
            &layout_entries("inject"),
            &[&stim_amp, &stim_entries, &ring],
        )?;
        let integrate = make(
            "integrate",
            &layout_entries("integrate"),
            &[&neurons, &state, &ring, &counters, &spikes, &raster],
        )?;
        let deliver = make(
            "deliver",
            &layout_entries("deliver"),
            &[&counters, &spikes, &row_ptr, &syn, &weights, &ring],
        )?;
        let readout = make(
            "readout",
            &layout_entries("readout"),
            &[&state, &readout_ptr, &readout_entries, &pad_out],
        )?;
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(EngineError::Gpu(format!("pipeline creation failed: {e}")));
        }
        Ok(GpuEngine {
            adapter_name: format!(
                "{} ({:?}, {}, float {})",
                info.name,
                info.backend,
                info.driver,
                match float_mode {
                    GpuFloat::Strict => "strict",
                    GpuFloat::Relaxed => "relaxed",
                }
            ),
            max_workgroups: limits.max_compute_workgroups_per_dimension,
            net,
            sim,
            device,
            float_mode,
            inject,
            integrate,
            deliver,
            readout,
            step_params,
            stim_amp,
            state,
            ring,
            counters,
            raster,
            pad_out,
            staging,
            max_batch,
            errors,
            timestamp_period_ns: queue.get_timestamp_period() as f64,
            queue,
            queries,
            stage_seconds: [0.0; 4],
            step: 0,
        })
    }

    /// Errors the device reported since the last call.
    fn take_errors(&self) -> Result<(), EngineError> {
        let mut v = self
            .errors
            .lock()
            .map_err(|_| EngineError::Gpu("error log poisoned".into()))?;
        if v.is_empty() {
            Ok(())
        } else {
            let all = v.join("; ");
            v.clear();
            Err(EngineError::Gpu(all))
        }
    }

    pub fn float_mode(&self) -> GpuFloat {
        self.float_mode
    }

    /// Workgroup grid covering `items` invocations (2-D past the per-dimension limit).
    fn grid(&self, items: u32) -> (u32, u32) {
        let groups = items.div_ceil(WORKGROUP).max(1);
        let max = self.max_workgroups.max(1);
        if groups <= max {
            (groups, 1)
        } else {
            (max, groups.div_ceil(max))
        }
    }

    /// Copy `(buffer, source offset, length)` ranges into the staging buffer, submit, map, and
    /// return the bytes.
    fn read_back(&self, copies: &[(&wgpu::Buffer, u64, u64)]) -> Result<Vec<Vec<u8>>, EngineError> {
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("read"),
            });
        let mut offset = 0u64;
        let mut ranges = Vec::new();
        for &(buf, src, len) in copies {
            let len4 = len.next_multiple_of(4);
            if len4 > 0 {
                enc.copy_buffer_to_buffer(buf, src, &self.staging, offset, len4);
            }
            ranges.push((offset, len));
            offset += len4;
        }
        self.queue.submit([enc.finish()]);
        self.map_staging(offset, &ranges)
    }

    fn map_staging(&self, total: u64, ranges: &[(u64, u64)]) -> Result<Vec<Vec<u8>>, EngineError> {
        if total == 0 {
            return Ok(ranges.iter().map(|_| Vec::new()).collect());
        }
        let slice = self.staging.slice(0..total);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map_err(|e| EngineError::Gpu(format!("device lost while waiting: {e}")))?;
        rx.recv()
            .map_err(|_| EngineError::Gpu("buffer map never completed".into()))?
            .map_err(|e| EngineError::Gpu(format!("cannot map results: {e}")))?;
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| EngineError::Gpu(format!("cannot read results: {e}")))?;
            ranges
                .iter()
                .map(|&(o, l)| view[o as usize..(o + l) as usize].to_vec())
                .collect()
        };
        self.staging.unmap();
        Ok(out)
    }
}

fn cast_vec<T: Pod>(bytes: &[u8]) -> Vec<T> {
    bytemuck::pod_collect_to_vec(bytes)
}

impl Engine for GpuEngine {
    fn kind(&self) -> EngineKind {
        EngineKind::Gpu
    }

    fn adapter(&self) -> String {
        self.adapter_name.clone()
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
        if steps > self.max_batch {
            return Err(EngineError::Invalid(format!(
                "a batch of {steps} steps is larger than the {} this engine was built for",
                self.max_batch
            )));
        }
        super::check_stim(stim, steps, pads)?;
        // Per-step parameters, one aligned block each.
        let mut blocks = vec![0u8; STEP_PARAMS_STRIDE as usize * steps];
        for s in 0..steps {
            let p = StepParams::new((self.step + s as u64) as u32, s as u32);
            let at = s * STEP_PARAMS_STRIDE as usize;
            blocks[at..at + std::mem::size_of::<StepParams>()]
                .copy_from_slice(bytemuck::bytes_of(&p));
        }
        if steps > 0 {
            self.queue.write_buffer(&self.step_params, 0, &blocks);
            self.queue.write_buffer(
                &self.stim_amp,
                0,
                bytemuck::cast_slice(&stim[..steps * pads]),
            );
        }
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("batch"),
            });
        enc.clear_buffer(&self.counters, 0, None);
        let n = self.net.neurons() as u32;
        let entries = self.net.stim_entries.len() as u32;
        let neurons_grid = self.grid(n);
        let inject_grid = self.grid(entries);
        let deliver_grid = self.grid(n.min(WORKGROUP * 4096));
        let readout_grid = self.grid(pads as u32);
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("steps"),
                timestamp_writes: None,
            });
            let qs = self.queries.as_ref().map(|q| &q.0);
            let stamp = |pass: &mut wgpu::ComputePass, s: usize, k: u32| {
                if let Some(q) = qs {
                    pass.write_timestamp(q, s as u32 * STAMPS + k);
                }
            };
            for s in 0..steps {
                let offset = [(s as u64 * STEP_PARAMS_STRIDE) as u32];
                let stimulated = stim[s * pads..(s + 1) * pads].iter().any(|&a| a != 0.0);
                stamp(&mut pass, s, 0);
                if stimulated && entries > 0 {
                    pass.set_pipeline(&self.inject.pipeline);
                    pass.set_bind_group(0, &self.inject.bind_group, &offset);
                    pass.dispatch_workgroups(inject_grid.0, inject_grid.1, 1);
                }
                stamp(&mut pass, s, 1);
                pass.set_pipeline(&self.integrate.pipeline);
                pass.set_bind_group(0, &self.integrate.bind_group, &offset);
                pass.dispatch_workgroups(neurons_grid.0, neurons_grid.1, 1);
                stamp(&mut pass, s, 2);
                pass.set_pipeline(&self.deliver.pipeline);
                pass.set_bind_group(0, &self.deliver.bind_group, &offset);
                pass.dispatch_workgroups(deliver_grid.0, deliver_grid.1, 1);
                stamp(&mut pass, s, 3);
                pass.set_pipeline(&self.readout.pipeline);
                pass.set_bind_group(0, &self.readout.bind_group, &offset);
                pass.dispatch_workgroups(readout_grid.0, readout_grid.1, 1);
                stamp(&mut pass, s, 4);
            }
        }
        // One read-back per batch: counters, pad voltages, raster.
        let counters_len = ((COUNTER_STEPS + steps) * 4) as u64;
        let pads_len = (steps * pads * 4) as u64;
        // The first INLINE_RASTER entries come back with the batch; a larger raster (a burst, or
        // a very large culture) takes a second copy of exactly the entries recorded.
        let inline = self.sim.raster_capacity.min(INLINE_RASTER) as u64;
        let raster_len = 2 * inline * 4;
        let stamps_len = if let Some((qs, resolve)) = &self.queries {
            let count = steps as u32 * STAMPS;
            enc.resolve_query_set(qs, 0..count, resolve, 0);
            count as u64 * 8
        } else {
            0
        };
        let mut offset = 0u64;
        let mut ranges = Vec::new();
        let resolve = self
            .queries
            .as_ref()
            .map(|q| &q.1)
            .unwrap_or(&self.counters);
        for (buf, len) in [
            (&self.counters, counters_len),
            (&self.pad_out, pads_len),
            (&self.raster, raster_len),
            (resolve, stamps_len),
        ] {
            if len > 0 {
                enc.copy_buffer_to_buffer(buf, 0, &self.staging, offset, len);
            }
            ranges.push((offset, len));
            offset += len;
        }
        self.queue.submit([enc.finish()]);
        let parts = self.map_staging(offset, &ranges)?;
        self.take_errors()?;
        let counters: Vec<u32> = cast_vec(&parts[0]);
        out.first_step = self.step;
        out.steps = steps;
        out.pads = pads;
        out.readout = cast_vec(&parts[1]);
        let mut raster: Vec<u32> = cast_vec(&parts[2]);
        let recorded = counters.get(COUNTER_RASTER).copied().unwrap_or(0) as usize;
        let entries = recorded.min(self.sim.raster_capacity as usize);
        if entries as u64 > inline {
            let rest = (entries as u64 - inline) * 8;
            let more = self.read_back(&[(&self.raster, inline * 8, rest)])?;
            raster.extend(cast_vec::<u32>(&more[0]));
        }
        out.spikes = super::sorted_spikes(&raster, entries);
        out.raster_dropped = (recorded - entries) as u64;
        out.faults = counters.get(COUNTER_FAULTS).copied().unwrap_or(0) as u64;
        out.spike_counts = counters[COUNTER_STEPS..COUNTER_STEPS + steps].to_vec();
        if stamps_len > 0 {
            let t: Vec<u64> = cast_vec(&parts[3]);
            let ns = self.timestamp_period_ns * 1e-9;
            for s in 0..steps {
                let b = s * STAMPS as usize;
                for k in 0..4 {
                    self.stage_seconds[k] += t[b + k + 1].saturating_sub(t[b + k]) as f64 * ns;
                }
            }
        }
        self.step += steps as u64;
        Ok(())
    }

    fn stage_seconds(&self) -> Option<[f64; 4]> {
        self.queries.as_ref().map(|_| self.stage_seconds)
    }

    fn save_state(&mut self) -> Result<SimState, EngineError> {
        let n = self.net.neurons() as u64;
        let ring_len = self.net.ring_slots as u64 * n * 4;
        let parts = self.read_back(&[(&self.state, 0, 3 * n * 4), (&self.ring, 0, ring_len)])?;
        Ok(SimState {
            step: self.step,
            state: cast_vec(&parts[0]),
            ring: cast_vec(&parts[1]),
        })
    }

    fn restore_state(&mut self, state: &SimState) -> Result<(), EngineError> {
        let n = self.net.neurons();
        if state.state.len() != 3 * n || state.ring.len() != self.net.ring_slots as usize * n {
            return Err(EngineError::Invalid(
                "the saved state belongs to another network".into(),
            ));
        }
        self.queue
            .write_buffer(&self.state, 0, bytemuck::cast_slice(&state.state));
        self.queue
            .write_buffer(&self.ring, 0, bytemuck::cast_slice(&state.ring));
        self.step = state.step;
        Ok(())
    }
}
