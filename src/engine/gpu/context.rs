//! The GPU engine's adapter and device: the adapters wgpu sees (`culturesim devices`), the one
//! `--engine gpu` picks, and the device opened on it with the features the float mode and the
//! kernel timers need. Errors the device reports later are collected for the next batch to
//! return, never a panic.

use std::sync::{Arc, Mutex};

use super::buffers::STAMPS;
use crate::engine::EngineError;
use crate::scene::GpuFloat;

/// Features for timestamps between dispatches.
pub(super) const TIMESTAMPS: wgpu::Features =
    wgpu::Features::TIMESTAMP_QUERY.union(wgpu::Features::TIMESTAMP_QUERY_INSIDE_PASSES);

/// Most timestamp queries one query set holds here (the per-batch stamps must fit).
const MAX_QUERIES: u32 = 4096;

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
    /// Timestamps between dispatches (per-kernel GPU times in `bench`).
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

/// Is there a hardware (non-CPU) GPU adapter? Used by `--engine auto`.
pub fn hardware_adapter() -> Option<AdapterReport> {
    list_adapters()
        .into_iter()
        .find(|a| a.device_type != "Cpu" && a.device_type != "Other")
}

/// The adapter `--engine gpu` would use: the first hardware GPU, else any adapter (a software
/// one such as llvmpipe included).
fn pick_adapter() -> Result<wgpu::Adapter, EngineError> {
    let inst = instance();
    let mut adapters = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::PRIMARY));
    if adapters.is_empty() {
        return Err(EngineError::NoAdapter);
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

/// An open device and what the engine needs to know about it.
pub(super) struct Context {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    /// Whether the kernels are timed (asked for, and the adapter can).
    pub timing: bool,
    /// Errors the device reported since the last batch.
    pub errors: Arc<Mutex<Vec<wgpu::Error>>>,
}

impl Context {
    /// Open the preferred adapter for `float_mode`, with timestamps if `timing` is asked for,
    /// the adapter has them between dispatches, and a batch of `max_batch` steps fits one query
    /// set. The device gets the adapter's own limits.
    pub fn open(
        float_mode: GpuFloat,
        timing: bool,
        max_batch: usize,
    ) -> Result<Context, EngineError> {
        let adapter = pick_adapter()?;
        let info = adapter.get_info();
        let features = adapter.features();
        if float_mode == GpuFloat::Strict
            && !(features.contains(wgpu::Features::PASSTHROUGH_SHADERS)
                && info.backend == wgpu::Backend::Vulkan)
        {
            return Err(EngineError::NoStrictFloat {
                adapter: info.name.clone(),
                backend: info.backend,
            });
        }
        let mut required_features = wgpu::Features::empty();
        if float_mode == GpuFloat::Strict {
            required_features |= wgpu::Features::PASSTHROUGH_SHADERS;
        }
        let timing =
            timing && features.contains(TIMESTAMPS) && max_batch as u32 * STAMPS <= MAX_QUERIES;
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
        .map_err(|error| EngineError::Device {
            adapter: info.name.clone(),
            error,
        })?;
        // wgpu's default handler panics; collect instead.
        let errors: Arc<Mutex<Vec<wgpu::Error>>> = Arc::default();
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            // A poisoned log is still a log: the errors are what matter.
            let mut v = sink.lock().unwrap_or_else(|p| p.into_inner());
            v.push(e);
        }));
        Ok(Context {
            device,
            queue,
            info,
            limits,
            timing,
            errors,
        })
    }

    /// Errors the device reported since the last call.
    pub fn take_errors(&self) -> Result<(), EngineError> {
        let mut v = self.errors.lock().unwrap_or_else(|p| p.into_inner());
        match v.is_empty() {
            true => Ok(()),
            false => Err(EngineError::Reported(std::mem::take(&mut *v))),
        }
    }
}
