//! The GPU engine on wgpu: device, pipelines, buffers and bind groups are created once
//! (`context`, `buffers`, `pipelines`); a batch of steps is recorded into one command buffer
//! (a dispatch per kernel per step, in the order of [`KERNELS`](crate::engine::kernels::KERNELS),
//! per-step parameters by dynamic uniform offset), submitted once, and read back once (pad
//! voltages, spike counts, raster) — never a round trip per step. Shaders: `shaders/*.wgsl`.
//!
//! **Batches of cultures.** [`GpuBatch`] steps K cultures side by side in one set of buffers,
//! one dispatch per kernel per step for all of them and one read-back per batch of steps; each
//! culture's pad voltages, spikes and state are bit for bit those of its own single run (layout
//! in `pack`). [`GpuEngine`] is a batch of one behind the [`Engine`](crate::engine::Engine)
//! trait; [`lanes`] shares a batch among K sessions, one `Engine` each.
//!
//! Limits: the device is requested with the adapter's own limits; a culture whose buffers exceed
//! `max_storage_buffer_binding_size` or `max_buffer_size` is a clear error naming the buffer.

mod buffers;
mod context;
mod learn;
mod one;
mod pack;
mod pipelines;
mod state;

pub mod lanes;

pub use context::{AdapterReport, hardware_adapter, list_adapters};
pub use one::GpuEngine;

use bytemuck::Pod;

use buffers::{Buffers, INLINE_RASTER, STAMPS, Sizes};
use context::Context;
use learn::{LearnBuffers, LearnSizes};
use pack::Placement;
use pipelines::Pipelines;

use super::cpu::Plastic;
use super::{
    BatchOutput, COUNTER_FAULTS, COUNTER_RASTER, COUNTER_STEPS, EngineError, Kernel, KernelTimes,
    Network, STEP_PARAMS_STRIDE, StepParams, WORKGROUP,
};
use crate::scene::GpuFloat;

/// Bytes `integrate` moves per neuron on an unstimulated step where the neuron does not spike,
/// counted from `shaders/integrate.wgsl`: its two ring slots read and cleared (16), its
/// `NeuronParams` (32), v, u, the adaptation and NMDA-like currents read (16), and v, u, the
/// recorded v and the two currents written (20); the culture's parameters and gains are shared
/// by every neuron of the culture and stay in cache. `bench` turns it into the kernel's memory
/// bandwidth (`integrate_gbytes_per_s`), the number to hold against the card's roofline.
pub const INTEGRATE_BYTES_PER_NEURON_STEP: u64 = 84;

/// Most invocations of `deliver` per step: they stride over the spike list, so more would only
/// idle.
const DELIVER_INVOCATIONS: u32 = WORKGROUP * 4096;

/// K cultures stepped together (module doc).
pub struct GpuBatch {
    nets: Vec<Network>,
    place: Placement,
    raster_capacity: u32,
    ctx: Context,
    adapter_name: String,
    float_mode: GpuFloat,
    pipelines: Pipelines,
    buffers: Buffers,
    max_workgroups: u32,
    timestamp_period_ns: f64,
    kernel_seconds: KernelTimes,
    step: u64,
}

impl GpuBatch {
    /// Upload `nets` (at least one) to the preferred adapter. `max_batch` is the most steps per
    /// batch; `raster_capacity` bounds the spikes kept per batch, per culture. With `timing`, and
    /// where the adapter has timestamps between dispatches, every step's kernels are timed on the
    /// GPU (for the whole batch of cultures).
    pub fn new(
        nets: Vec<Network>,
        float_mode: GpuFloat,
        max_batch: usize,
        raster_capacity: u32,
        timing: bool,
    ) -> Result<GpuBatch, EngineError> {
        let k = nets.len();
        if k == 0 {
            return Err(EngineError::EmptyBatch);
        }
        let max_batch = max_batch.max(1);
        let place = Placement::new(&nets, max_batch);
        let ctx = Context::open(float_mode, timing, max_batch)?;
        let mut sizes = Sizes::new(&place, raster_capacity, ctx.timing);
        let limit = ctx
            .limits
            .max_storage_buffer_binding_size
            .min(ctx.limits.max_buffer_size);
        let learns = nets.iter().any(|n| n.learning.is_some());
        sizes.learn = learns.then(|| LearnSizes::new(&nets, place.ring_slots, limit));
        let synapses = nets.iter().map(|n| n.syn.len() as u64).sum();
        sizes
            .check(&place, synapses, &ctx.limits)
            .map_err(|e| match e {
                EngineError::TooLarge {
                    what,
                    needed,
                    limit,
                    ..
                } => EngineError::TooLarge {
                    what,
                    needed,
                    limit,
                    cultures: k,
                },
                e => e,
            })?;
        let packed = pack::pack(&nets, &place, raster_capacity)?;
        let mut buffers = Buffers::create(&ctx.device, &packed, &place, &sizes);
        drop(packed);
        if let Some(ls) = sizes.learn.clone() {
            let lb = LearnBuffers::create(&ctx.device, &nets, ls);
            // Nothing learned yet: each learning culture's traces from scratch, no arrivals.
            for (c, net) in nets.iter().enumerate() {
                if let Some(l) = &net.learning {
                    let fresh = Plastic::new(l, &net.weights, net.neurons(), net.ring_slots);
                    lb.write(&ctx.queue, &buffers.weights, c, &fresh, &lb.empty());
                }
            }
            buffers.learn = Some(lb);
        }
        let pipelines = Pipelines::create(&ctx.device, float_mode, &buffers)?;
        let info = &ctx.info;
        let adapter_name = format!(
            "{} ({:?}, {}, float {})",
            info.name,
            info.backend,
            info.driver,
            match float_mode {
                GpuFloat::Strict => "strict",
                GpuFloat::Relaxed => "relaxed",
            }
        );
        Ok(GpuBatch {
            adapter_name,
            max_workgroups: ctx.limits.max_compute_workgroups_per_dimension,
            timestamp_period_ns: ctx.queue.get_timestamp_period() as f64,
            nets,
            place,
            raster_capacity,
            ctx,
            float_mode,
            pipelines,
            buffers,
            kernel_seconds: KernelTimes::default(),
            step: 0,
        })
    }

    pub fn float_mode(&self) -> GpuFloat {
        self.float_mode
    }

    /// The adapter's name, backend, driver and float mode.
    pub fn adapter(&self) -> &str {
        &self.adapter_name
    }

    /// The cultures, in batch order.
    pub fn networks(&self) -> &[Network] {
        &self.nets
    }

    pub fn cultures(&self) -> usize {
        self.nets.len()
    }

    /// Most steps per call of [`GpuBatch::step_cultures`].
    pub fn max_batch(&self) -> usize {
        self.place.max_batch
    }

    /// Global step of the next step (every culture's).
    pub fn step(&self) -> u64 {
        self.step
    }

    /// Accumulated GPU seconds per kernel (all cultures together), when timing.
    pub fn kernel_seconds(&self) -> Option<KernelTimes> {
        self.buffers.queries.as_ref().map(|_| self.kernel_seconds)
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

    /// Invocations of a kernel per step: one per stimulation entry, neuron, spike-list stride
    /// slot, or pad (of the whole batch); the arrivals stride over the queue's list as widely
    /// as deliver over the spike list.
    fn invocations(&self, kernel: Kernel) -> u32 {
        let n = self.place.neurons() as u32;
        match kernel {
            Kernel::Inject => self.nets.iter().map(|x| x.stim_entries.len() as u32).sum(),
            Kernel::Integrate | Kernel::LearnScale => n,
            Kernel::Deliver | Kernel::LearnArrivals | Kernel::LearnSpikes | Kernel::LearnQueue => {
                n.min(DELIVER_INVOCATIONS)
            }
            Kernel::Readout => self.place.pads() as u32,
        }
    }
    /// Record copies of `(buffer, source offset, length)` ranges into the staging buffer, one
    /// after another (each rounded up to 4 bytes); returns the bytes used and each range's
    /// `(offset, length)` there, for [`GpuBatch::map_staging`].
    fn copy_to_staging(
        &self,
        enc: &mut wgpu::CommandEncoder,
        copies: &[(&wgpu::Buffer, u64, u64)],
    ) -> (u64, Vec<(u64, u64)>) {
        let mut offset = 0u64;
        let mut ranges = Vec::with_capacity(copies.len());
        for &(buf, src, len) in copies {
            let len4 = len.next_multiple_of(4);
            if len4 > 0 {
                enc.copy_buffer_to_buffer(buf, src, &self.buffers.staging, offset, len4);
            }
            ranges.push((offset, len));
            offset += len4;
        }
        (offset, ranges)
    }

    /// Copy `(buffer, source offset, length)` ranges into the staging buffer, submit, map, and
    /// return the bytes.
    fn read_back(&self, copies: &[(&wgpu::Buffer, u64, u64)]) -> Result<Vec<Vec<u8>>, EngineError> {
        let mut enc = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("read"),
            });
        let (total, ranges) = self.copy_to_staging(&mut enc, copies);
        self.ctx.queue.submit([enc.finish()]);
        self.map_staging(total, &ranges)
    }

    fn map_staging(&self, total: u64, ranges: &[(u64, u64)]) -> Result<Vec<Vec<u8>>, EngineError> {
        if total == 0 {
            return Ok(ranges.iter().map(|_| Vec::new()).collect());
        }
        let staging = &self.buffers.staging;
        let slice = staging.slice(0..total);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.ctx
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map_err(EngineError::Poll)?;
        rx.recv()
            .map_err(|_| EngineError::MapLost)?
            .map_err(EngineError::Map)?;
        let out = {
            let view = slice.get_mapped_range().map_err(EngineError::Read)?;
            ranges
                .iter()
                .map(|&(o, l)| view[o as usize..(o + l) as usize].to_vec())
                .collect()
        };
        staging.unmap();
        Ok(out)
    }

    /// Record a batch's dispatches: per step (`params`, the blocks uploaded for it), every kernel
    /// of the table in order (inject only on a stimulated step), with a timestamp before the
    /// first and after each when timing.
    fn record_steps(&self, enc: &mut wgpu::CommandEncoder, params: &[StepParams]) {
        let grids = Kernel::ALL.map(|kernel| self.grid(self.invocations(kernel)));
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("steps"),
            timestamp_writes: None,
        });
        let qs = self.buffers.queries.as_ref().map(|q| &q.0);
        let stamp = |pass: &mut wgpu::ComputePass, s: usize, k: u32| {
            if let Some(q) = qs {
                pass.write_timestamp(q, s as u32 * STAMPS + k);
            }
        };
        for (s, p) in params.iter().enumerate() {
            let offset = [(s as u64 * STEP_PARAMS_STRIDE) as u32];
            let stimulated = p.stimulated != 0;
            stamp(&mut pass, s, 0);
            let scales = self
                .nets
                .iter()
                .any(|n| n.learning.as_ref().is_some_and(|l| l.scales_at(p.step)));
            for kernel in Kernel::ALL {
                let skip = match kernel {
                    Kernel::Inject => !(stimulated && self.invocations(Kernel::Inject) > 0),
                    Kernel::LearnScale => !scales,
                    _ => false,
                };
                if !skip && let Some(p) = self.pipelines.get(kernel) {
                    let (x, y) = grids[kernel as usize];
                    pass.set_pipeline(&p.pipeline);
                    pass.set_bind_group(0, &p.bind_group, &offset);
                    pass.dispatch_workgroups(x, y, 1);
                }
                stamp(&mut pass, s, kernel as u32 + 1);
            }
        }
    }

    /// Run `steps` steps of every culture: `stims[c]` holds culture c's pad amplitudes
    /// (`steps × its pads`); `outs[c]` gets culture c's batch.
    pub fn step_cultures(
        &mut self,
        stims: &[&[f32]],
        steps: usize,
        outs: &mut [BatchOutput],
    ) -> Result<(), EngineError> {
        let k = self.cultures();
        if stims.len() != k || outs.len() != k {
            return Err(EngineError::BatchInputs {
                cultures: k,
                stims: stims.len(),
                outs: outs.len(),
            });
        }
        if steps > self.place.max_batch {
            return Err(EngineError::BatchTooLong {
                steps,
                max: self.place.max_batch,
            });
        }
        for (net, stim) in self.nets.iter().zip(stims) {
            super::check_stim(stim, steps, net.pads())?;
        }
        let place = &self.place;
        let pads = place.pads();
        let mb = place.max_batch;
        // The batch's stimulation, per-step blocks and every culture's gains.
        let mut amps = vec![0f32; steps * pads];
        let mut gains = vec![[0f32; 4]; k * mb];
        let mut params = Vec::with_capacity(steps);
        for s in 0..steps {
            let step = self.step + s as u64;
            let mut stimulated = false;
            // The block's own gains are culture 0's (the shaders read every culture's).
            let mut block = None;
            for (c, (net, stim)) in self.nets.iter().zip(stims).enumerate() {
                let r = place.pad_range(c);
                let own = &stim[s * r.len()..(s + 1) * r.len()];
                amps[s * pads + r.start..s * pads + r.end].copy_from_slice(own);
                let p = net.step_params(step, s, own);
                stimulated |= p.stimulated != 0;
                gains[c * mb + s] = [p.g_ampa, p.g_nmda, p.g_gaba, p.g_na];
                block.get_or_insert(p);
            }
            if let Some(mut p) = block {
                p.stimulated = stimulated as u32;
                p.list_counter = place.list_counter(s) as u32;
                params.push(p);
            }
        }
        let (b, queue) = (&self.buffers, &self.ctx.queue);
        let mut blocks = vec![0u8; STEP_PARAMS_STRIDE as usize * steps];
        for (s, p) in params.iter().enumerate() {
            let at = s * STEP_PARAMS_STRIDE as usize;
            blocks[at..at + std::mem::size_of::<StepParams>()]
                .copy_from_slice(bytemuck::bytes_of(p));
        }
        if steps > 0 {
            queue.write_buffer(&b.step_params, 0, &blocks);
            queue.write_buffer(&b.stim_amp, 0, bytemuck::cast_slice(&amps));
            queue.write_buffer(&b.gains, 0, bytemuck::cast_slice(&gains));
        }
        let mut enc = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("batch"),
            });
        enc.clear_buffer(&b.counters, 0, None);
        self.record_steps(&mut enc, &params);
        // One read-back per batch: counters, pad voltages, and the first entries of each
        // culture's raster; a larger raster (a burst, or a very large culture) takes a second
        // copy of exactly the entries recorded.
        let counters_len = (place.counters() * 4) as u64;
        let pads_len = (steps * pads * 4) as u64;
        let cap = self.raster_capacity as u64;
        let inline = cap.min((INLINE_RASTER as u64 / k as u64).max(1024));
        let stamps_len = if let Some((qs, resolve)) = &b.queries {
            let count = steps as u32 * STAMPS;
            enc.resolve_query_set(qs, 0..count, resolve, 0);
            count as u64 * 8
        } else {
            0
        };
        let mut copies: Vec<(&wgpu::Buffer, u64, u64)> =
            vec![(&b.counters, 0, counters_len), (&b.pad_out, 0, pads_len)];
        for c in 0..k {
            copies.push((&b.raster, c as u64 * cap * 8, inline * 8));
        }
        let resolve = b.queries.as_ref().map(|q| &q.1).unwrap_or(&b.counters);
        copies.push((resolve, 0, stamps_len));
        // Where the culture learns, the arrival queue's overflow count.
        if let Some(l) = &b.learn {
            copies.push((&l.queue_count, l.sizes.slots as u64 * 4, 4));
        }
        let (total, ranges) = self.copy_to_staging(&mut enc, &copies);
        queue.submit([enc.finish()]);
        let parts = self.map_staging(total, &ranges)?;
        self.ctx.take_errors()?;
        if let Some(l) = &self.buffers.learn {
            let overflow: Vec<u32> = cast_vec(&parts[3 + k]);
            if overflow.first().is_some_and(|&o| o > 0) {
                return Err(EngineError::LearnQueueFull {
                    capacity: l.sizes.cap,
                });
            }
        }
        let counters: Vec<u32> = cast_vec(&parts[0]);
        let readout: Vec<i32> = cast_vec(&parts[1]);
        // Rasters larger than what came back inline: one more read-back for all of them.
        let recorded: Vec<usize> = (0..k)
            .map(|c| counters[place.counter_base(c) + COUNTER_RASTER] as usize)
            .collect();
        let entries: Vec<u64> = recorded.iter().map(|&r| (r as u64).min(cap)).collect();
        let more: Vec<(&wgpu::Buffer, u64, u64)> = (0..k)
            .filter(|&c| entries[c] > inline)
            .map(|c| {
                (
                    &self.buffers.raster,
                    (c as u64 * cap + inline) * 8,
                    (entries[c] - inline) * 8,
                )
            })
            .collect();
        let mut extra = if more.is_empty() {
            Vec::new()
        } else {
            self.read_back(&more)?
        }
        .into_iter();
        for (c, out) in outs.iter_mut().enumerate() {
            let r = place.pad_range(c);
            let base = place.counter_base(c);
            out.first_step = self.step;
            out.steps = steps;
            out.pads = r.len();
            out.readout.clear();
            for s in 0..steps {
                out.readout
                    .extend_from_slice(&readout[s * pads + r.start..s * pads + r.end]);
            }
            let mut raster: Vec<u32> = cast_vec(&parts[2 + c]);
            if entries[c] > inline
                && let Some(rest) = extra.next()
            {
                raster.extend(cast_vec::<u32>(&rest));
            }
            let kept = entries[c] as usize;
            out.spikes = super::sorted_spikes(&raster, kept);
            out.raster_dropped = (recorded[c] - kept) as u64;
            out.faults = counters[base + COUNTER_FAULTS] as u64;
            out.spike_counts =
                counters[base + COUNTER_STEPS..base + COUNTER_STEPS + steps].to_vec();
        }
        if stamps_len > 0 {
            let t: Vec<u64> = cast_vec(&parts[2 + k]);
            let ns = self.timestamp_period_ns * 1e-9;
            for s in 0..steps {
                let b = s * STAMPS as usize;
                for (j, kernel) in Kernel::ALL.into_iter().enumerate() {
                    *self.kernel_seconds.get_mut(kernel) +=
                        t[b + j + 1].saturating_sub(t[b + j]) as f64 * ns;
                }
            }
        }
        self.step += steps as u64;
        Ok(())
    }

    fn culture(&self, c: usize) -> Result<&Network, EngineError> {
        self.nets.get(c).ok_or(EngineError::NoSuchCulture {
            index: c,
            of: self.nets.len(),
        })
    }
}

fn cast_vec<T: Pod>(bytes: &[u8]) -> Vec<T> {
    bytemuck::pod_collect_to_vec(bytes)
}
