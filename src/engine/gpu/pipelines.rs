//! The GPU engine's compute pipelines and bind groups, one per kernel of [`KERNELS`], created once:
//! each kernel's bind group layout comes from its row of the table, its buffers in its shader's
//! binding order, and its module in the float mode asked for (`strict`: naga's SPIR-V with
//! `NoContraction` on every float operation, loaded through passthrough; `relaxed`: the WGSL).

use std::borrow::Cow;

use super::buffers::Buffers;
use crate::engine::kernels::{Binding, KERNELS, Kernel};
use crate::engine::{EngineError, StepParams, WORKGROUP, shader};
use crate::scene::GpuFloat;

/// One kernel, ready to dispatch.
pub(super) struct KernelPipeline {
    pub pipeline: wgpu::ComputePipeline,
    pub bind_group: wgpu::BindGroup,
}

/// The kernels' pipelines, indexed by `Kernel as usize` (the learn kernels' only where the
/// culture learns).
pub(super) struct Pipelines(Vec<Option<KernelPipeline>>);

impl Pipelines {
    /// Every kernel's pipeline and bind group; a validation error of any is returned.
    pub fn create(
        device: &wgpu::Device,
        float_mode: GpuFloat,
        buffers: &Buffers,
    ) -> Result<Pipelines, EngineError> {
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let kernels = KERNELS
            .iter()
            .map(|d| match kernel_buffers(d.kernel, buffers) {
                Some(bound) => make(device, float_mode, d.kernel, buffers, bound).map(Some),
                None => Ok(None),
            })
            .collect::<Result<Vec<_>, _>>();
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(EngineError::Pipeline(e));
        }
        Ok(Pipelines(kernels?))
    }

    /// A kernel's pipeline; `None` for a learn kernel where the culture does not learn.
    pub fn get(&self, kernel: Kernel) -> Option<&KernelPipeline> {
        self.0[kernel as usize].as_ref()
    }
}

/// The buffers a kernel binds from binding 2 on (0 is `sim`, 1 the per-step block), in its
/// shader's declaration order; `None` for a learn kernel where the culture does not learn.
fn kernel_buffers(kernel: Kernel, b: &Buffers) -> Option<Vec<&wgpu::Buffer>> {
    if kernel.learns() {
        let l = b.learn.as_ref()?;
        return Some(match kernel {
            Kernel::LearnArrivals => vec![
                &l.params,
                &b.neurons,
                &b.syn,
                &l.queue_count,
                &l.queue,
                &l.post,
                &b.weights,
                &l.pre,
            ],
            Kernel::LearnSpikes => vec![
                &l.params,
                &b.neurons,
                &b.counters,
                &b.spikes,
                &l.in_ptr,
                &l.in_syn,
                &l.pre,
                &b.weights,
                &l.post,
                &l.rate,
                &l.queue_count,
            ],
            Kernel::LearnQueue => vec![
                &l.params,
                &b.counters,
                &b.spikes,
                &b.neurons,
                &b.row_ptr,
                &b.syn,
                &l.queue_count,
                &l.queue,
            ],
            _ => vec![
                &l.params, &b.neurons, &l.in_ptr, &l.in_syn, &b.weights, &l.rate,
            ],
        });
    }
    Some(match kernel {
        Kernel::Inject => vec![&b.stim_amp, &b.stim_entries, &b.ring],
        Kernel::Integrate => vec![
            &b.neurons,
            &b.state,
            &b.ring,
            &b.counters,
            &b.spikes,
            &b.raster,
            &b.last_spike,
            &b.decay_table,
            &b.cultures,
            &b.gains,
        ],
        Kernel::Deliver => vec![
            &b.counters,
            &b.spikes,
            &b.row_ptr,
            &b.row_split,
            &b.syn,
            &b.weights,
            &b.state,
            &b.ring,
        ],
        _ => vec![&b.state, &b.readout_ptr, &b.readout_entries, &b.pad_out],
    })
}

fn layout_entry(binding: u32, b: Binding) -> wgpu::BindGroupLayoutEntry {
    let (ty, has_dynamic_offset) = match b {
        Binding::Uniform => (wgpu::BufferBindingType::Uniform, false),
        Binding::UniformDynamic => (wgpu::BufferBindingType::Uniform, true),
        Binding::StorageRead => (wgpu::BufferBindingType::Storage { read_only: true }, false),
        Binding::StorageReadWrite => (wgpu::BufferBindingType::Storage { read_only: false }, false),
    };
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset,
            min_binding_size: None,
        },
        count: None,
    }
}

fn module(
    device: &wgpu::Device,
    float_mode: GpuFloat,
    kernel: Kernel,
) -> Result<wgpu::ShaderModule, EngineError> {
    Ok(match float_mode {
        GpuFloat::Strict => {
            let (words, _) = shader::strict_spirv(kernel)?;
            // SAFETY: the SPIR-V is naga's translation of WGSL that naga validated; the only
            // change is NoContraction decorations, which restrict the driver and change no
            // interface. The bind group layout matches its bindings (checked by the shader
            // tests against the same table).
            unsafe {
                device.create_shader_module_passthrough(wgpu::ShaderModuleDescriptorPassthrough {
                    label: Some(kernel.name()),
                    entry_points: Cow::Owned(vec![wgpu::PassthroughShaderEntryPoint {
                        name: Cow::Borrowed("main"),
                        workgroup_size: (WORKGROUP, 1, 1),
                    }]),
                    spirv: Some(Cow::Owned(words)),
                    ..Default::default()
                })
            }
        }
        GpuFloat::Relaxed => device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(kernel.name()),
            source: wgpu::ShaderSource::Wgsl(shader::wgsl(kernel)),
        }),
    })
}

fn make(
    device: &wgpu::Device,
    float_mode: GpuFloat,
    kernel: Kernel,
    buffers: &Buffers,
    bound: Vec<&wgpu::Buffer>,
) -> Result<KernelPipeline, EngineError> {
    let name = kernel.name();
    let bindings = kernel.bindings();
    if bound.len() + 2 != bindings.len() {
        return Err(EngineError::Bindings {
            kernel,
            declared: bindings.len(),
            given: bound.len() + 2,
        });
    }
    let layout: Vec<_> = bindings
        .iter()
        .enumerate()
        .map(|(k, &b)| layout_entry(k as u32, b))
        .collect();
    let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(name),
        entries: &layout,
    });
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(name),
        bind_group_layouts: &[Some(&bgl)],
        immediate_size: 0,
    });
    let module = module(device, float_mode, kernel)?;
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(name),
        layout: Some(&pl),
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    // The per-step block is bound one `StepParams` wide, moved by the dynamic offset.
    let step_binding = wgpu::BindingResource::Buffer(wgpu::BufferBinding {
        buffer: &buffers.step_params,
        offset: 0,
        size: wgpu::BufferSize::new(std::mem::size_of::<StepParams>() as u64),
    });
    let mut entries = vec![
        wgpu::BindGroupEntry {
            binding: 0,
            resource: buffers.sim.as_entire_binding(),
        },
        wgpu::BindGroupEntry {
            binding: 1,
            resource: step_binding,
        },
    ];
    for (k, b) in bound.iter().enumerate() {
        entries.push(wgpu::BindGroupEntry {
            binding: 2 + k as u32,
            resource: b.as_entire_binding(),
        });
    }
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(name),
        layout: &bgl,
        entries: &entries,
    });
    Ok(KernelPipeline {
        pipeline,
        bind_group,
    })
}
