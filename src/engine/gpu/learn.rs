//! STDP on the GPU: the learn kernels' buffers (see [`crate::engine::learn`] and
//! `shaders/learn_*.wgsl`) for a batch of cultures, the size of the arrival queue, and each
//! culture's learned state moved between those buffers and a [`Plastic`] (the CPU engine's
//! form, which a saved state carries).
//!
//! **Layout.** As every other array of a batch (`pack`): culture c's synapses are
//! `syn_base[c]..syn_base[c + 1]` of the batch's and its neurons `neuron_base[c]..`; the
//! per-synapse traces, the per-neuron traces and rates, and the synapses-by-target lists
//! (`in_ptr`/`in_syn`, moved by those bases) follow it. Each culture has its own
//! `LearnParams` (read at the culture index in its neurons' `kind`); one that does not learn
//! has `enabled = 0` and an empty `in_syn`, and the kernels leave its cells alone.
//!
//! **The arrival queue.** Where the CPU keeps one growing list per ring slot, the GPU keeps
//! `slots` lists (the batch ring's slots) of `cap` entries each, appended to with atomics by
//! `learn_queue`, every culture's synapses together. No step can have more arrivals than there
//! are plastic synapses (each arrives at most once per step), so `cap` is that count wherever
//! the queue fits the device's largest binding; where it does not, `cap` is what fits, and a
//! list that would overflow is counted (`queue_count[slots]`), read after every batch and
//! returned as [`EngineError::LearnQueueFull`] — never a silent loss. The list of an arrival
//! step a is a mod `slots` in the batch and a mod the culture's own ring slots in its single
//! run; a saved state is mapped between the two (as the ring is, `pack::ring_to_culture`).

use std::ops::Range;

use wgpu::util::DeviceExt;

use crate::engine::cpu::Plastic;
use crate::engine::{EngineError, LearnParams, Network};

/// Storage buffer usage.
const STORAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_DST)
    .union(wgpu::BufferUsages::COPY_SRC);

/// The shape of a batch's learning on the GPU.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct LearnSizes {
    pub neuron_base: Vec<usize>,
    pub syn_base: Vec<usize>,
    /// Plastic synapses of the batch.
    pub plastic: u64,
    /// Lists of the arrival queue (the batch ring's slots) and entries per list.
    pub slots: u32,
    pub cap: u32,
}

impl LearnSizes {
    /// The sizes for `nets` (at least one learns) with `slots` batch ring slots, the queue's
    /// lists as long as the device's largest binding (`limit` bytes) allows.
    pub fn new(nets: &[Network], slots: u32, limit: u64) -> Self {
        let mut neuron_base = vec![0];
        let mut syn_base = vec![0];
        for net in nets {
            neuron_base.push(neuron_base.last().unwrap_or(&0) + net.neurons());
            syn_base.push(syn_base.last().unwrap_or(&0) + net.syn.len());
        }
        let plastic: u64 = nets
            .iter()
            .filter_map(|n| n.learning.as_ref())
            .map(|l| l.in_syn.len() as u64)
            .sum();
        let fits = (limit / (4 * slots as u64)).min(u32::MAX as u64);
        LearnSizes {
            neuron_base,
            syn_base,
            plastic,
            slots,
            cap: plastic.min(fits).max(1) as u32,
        }
    }

    fn neurons(&self) -> u64 {
        *self.neuron_base.last().unwrap_or(&0) as u64
    }

    fn synapses(&self) -> u64 {
        *self.syn_base.last().unwrap_or(&0) as u64
    }

    fn syn_range(&self, c: usize) -> Range<usize> {
        self.syn_base[c]..self.syn_base[c + 1]
    }

    fn neuron_range(&self, c: usize) -> Range<usize> {
        self.neuron_base[c]..self.neuron_base[c + 1]
    }

    /// Bytes of the queue.
    pub fn queue(&self) -> u64 {
        self.slots as u64 * self.cap as u64 * 4
    }

    /// The largest single learn buffer (what one read-back of the learned state needs).
    pub fn largest(&self) -> u64 {
        [
            self.synapses() * 8,
            self.neurons() * 8,
            self.queue(),
            (self.slots as u64 + 1) * 4,
        ]
        .into_iter()
        .max()
        .unwrap_or(0)
    }

    /// Each learn buffer against the device's largest binding.
    pub fn check(&self, limit: u64) -> Result<(), EngineError> {
        for (what, bytes) in [
            ("STDP presynaptic traces", self.synapses() * 8),
            ("STDP arrival queue", self.queue()),
            ("STDP synapses by target", self.plastic * 4),
        ] {
            if bytes > limit {
                return Err(EngineError::TooLarge {
                    what: what.into(),
                    needed: bytes,
                    limit,
                    cultures: self.neuron_base.len() - 1,
                });
            }
        }
        Ok(())
    }
}

/// The learn kernels' buffers.
pub(super) struct LearnBuffers {
    pub sizes: LearnSizes,
    /// One `LearnParams` per culture.
    pub params: wgpu::Buffer,
    pub in_ptr: wgpu::Buffer,
    pub in_syn: wgpu::Buffer,
    /// Per synapse: (step of the latest arrival, presynaptic trace bits).
    pub pre: wgpu::Buffer,
    /// Per neuron: (step of the latest spike, postsynaptic trace bits).
    pub post: wgpu::Buffer,
    /// Per neuron: (spikes this scaling period, average rate bits).
    pub rate: wgpu::Buffer,
    /// Entries in each list, then the overflow count.
    pub queue_count: wgpu::Buffer,
    pub queue: wgpu::Buffer,
}

/// `(step, bits)` pairs, as the shaders' `vec2<u32>`.
fn pairs(steps: &[u32], values: &[f32]) -> Vec<u32> {
    steps
        .iter()
        .zip(values)
        .flat_map(|(&s, v)| [s, v.to_bits()])
        .collect()
}

fn split(w: &[u32]) -> (Vec<u32>, Vec<f32>) {
    w.chunks_exact(2)
        .map(|c| (c[0], f32::from_bits(c[1])))
        .unzip()
}

/// The first step ≥ `t` whose list is `list` of `slots`.
fn step_of(list: usize, slots: u32, t: u64) -> u64 {
    let s = slots as u64;
    t + (list as u64 + s - t % s) % s
}

/// The batch's whole arrival queue, as lists.
pub(super) struct Queue(pub Vec<Vec<u32>>);

impl LearnBuffers {
    /// Every learn buffer (each culture's state to be written by [`LearnBuffers::write`]).
    pub fn create(device: &wgpu::Device, nets: &[Network], sizes: LearnSizes) -> LearnBuffers {
        let init = |label: &str, bytes: &[u8], usage: wgpu::BufferUsages| {
            let data = if bytes.is_empty() {
                vec![0u8; 16]
            } else {
                bytes.to_vec()
            };
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: &data,
                usage,
            })
        };
        let zeroed = |label: &str, size: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16).next_multiple_of(4),
                usage: STORAGE,
                mapped_at_creation: false,
            })
        };
        let mut params = Vec::with_capacity(nets.len());
        let mut in_ptr = vec![0u32];
        let mut in_syn = Vec::new();
        for (c, net) in nets.iter().enumerate() {
            let sb = sizes.syn_base[c] as u32;
            let base = in_syn.len() as u32;
            match &net.learning {
                Some(l) => {
                    params.push(l.params(sizes.slots, sizes.cap));
                    in_ptr.extend(l.in_ptr[1..].iter().map(|&p| p + base));
                    in_syn.extend(l.in_syn.iter().map(|&k| k + sb));
                }
                None => {
                    let mut off: LearnParams = bytemuck::Zeroable::zeroed();
                    off.queue_slots = sizes.slots;
                    off.queue_cap = sizes.cap;
                    params.push(off);
                    in_ptr.extend(std::iter::repeat_n(base, net.neurons()));
                }
            }
        }
        LearnBuffers {
            params: init("learn params", bytemuck::cast_slice(&params), STORAGE),
            in_ptr: init("learn in_ptr", bytemuck::cast_slice(&in_ptr), STORAGE),
            in_syn: init("learn in_syn", bytemuck::cast_slice(&in_syn), STORAGE),
            pre: zeroed("learn pre", sizes.synapses() * 8),
            post: zeroed("learn post", sizes.neurons() * 8),
            rate: zeroed("learn rate", sizes.neurons() * 8),
            queue_count: zeroed("learn queue_count", (sizes.slots as u64 + 1) * 4),
            queue: zeroed("learn queue", sizes.queue()),
            sizes,
        }
    }

    /// Whether `p` is a learned state of culture c (of `slots` ring slots of its own).
    pub fn fits(&self, c: usize, p: &Plastic, slots: u32) -> Result<(), EngineError> {
        let s = &self.sizes;
        if p.arrivals.len() != slots as usize
            || p.weights.len() != s.syn_range(c).len()
            || p.last_post.len() != s.neuron_range(c).len()
            || p.arrivals
                .iter()
                .flatten()
                .any(|&k| k as usize >= p.weights.len())
        {
            return Err(EngineError::ForeignState);
        }
        Ok(())
    }

    /// The batch's queue `lists` (as read) with culture c's entries replaced by those of its
    /// learned state `p` (`slots`: its own ring slots; `t`: the step it is at); a state that
    /// is not this culture's, or lists longer than the queue's, are an error.
    pub fn merged(
        &self,
        c: usize,
        p: &Plastic,
        slots: u32,
        t: u64,
        mut lists: Queue,
    ) -> Result<Queue, EngineError> {
        self.fits(c, p, slots)?;
        let s = &self.sizes;
        let syn = s.syn_range(c);
        let sb = syn.start as u32;
        for list in &mut lists.0 {
            list.retain(|&k| !syn.contains(&(k as usize)));
        }
        for (r, own) in p.arrivals.iter().enumerate() {
            let g = (step_of(r, slots, t) % s.slots as u64) as usize;
            lists.0[g].extend(own.iter().map(|&k| k + sb));
        }
        if lists.0.iter().any(|l| l.len() > s.cap as usize) {
            return Err(EngineError::LearnQueueFull { capacity: s.cap });
        }
        Ok(lists)
    }

    /// Write culture c's learned state `p` (its weights go to `weights`) and the batch's
    /// queue `lists` ([`LearnBuffers::merged`]) into the buffers.
    pub fn write(
        &self,
        queue: &wgpu::Queue,
        weights: &wgpu::Buffer,
        c: usize,
        p: &Plastic,
        lists: &Queue,
    ) {
        let s = &self.sizes;
        let sb = s.syn_range(c).start;
        let cap = s.cap as usize;
        let mut counts = vec![0u32; s.slots as usize + 1];
        let mut flat = vec![0u32; s.slots as usize * cap];
        for (g, list) in lists.0.iter().enumerate() {
            counts[g] = list.len() as u32;
            flat[g * cap..g * cap + list.len()].copy_from_slice(list);
        }
        let put = |buf: &wgpu::Buffer, at: usize, words: &[u32]| {
            if !words.is_empty() {
                queue.write_buffer(buf, at as u64 * 4, bytemuck::cast_slice(words));
            }
        };
        let n = s.neuron_range(c).start;
        if !p.weights.is_empty() {
            queue.write_buffer(weights, sb as u64 * 4, bytemuck::cast_slice(&p.weights));
        }
        put(&self.pre, 2 * sb, &pairs(&p.arrival, &p.pre_trace));
        put(&self.post, 2 * n, &pairs(&p.last_post, &p.post_trace));
        let rate: Vec<u32> = p
            .count
            .iter()
            .zip(&p.rate)
            .flat_map(|(&c, r)| [c, r.to_bits()])
            .collect();
        put(&self.rate, 2 * n, &rate);
        put(&self.queue_count, 0, &counts);
        put(&self.queue, 0, &flat);
    }

    /// An empty queue of this batch's shape.
    pub fn empty(&self) -> Queue {
        Queue(vec![Vec::new(); self.sizes.slots as usize])
    }

    /// The `(buffer, length)` reads [`LearnBuffers::plastic`] and [`LearnBuffers::queue_of`]
    /// take, in their order.
    pub fn reads<'a>(&'a self, weights: &'a wgpu::Buffer) -> [(&'a wgpu::Buffer, u64); 6] {
        let s = &self.sizes;
        [
            (&self.queue_count, (s.slots as u64 + 1) * 4),
            (&self.queue, s.queue()),
            (weights, s.synapses() * 4),
            (&self.pre, s.synapses() * 8),
            (&self.post, s.neurons() * 8),
            (&self.rate, s.neurons() * 8),
        ]
    }

    /// The whole queue from the first two parts of [`LearnBuffers::reads`].
    pub fn queue_of(&self, parts: &[Vec<u8>]) -> Result<Queue, EngineError> {
        let counts: Vec<u32> = bytemuck::pod_collect_to_vec(&parts[0]);
        let flat: Vec<u32> = bytemuck::pod_collect_to_vec(&parts[1]);
        let (slots, cap) = (self.sizes.slots as usize, self.sizes.cap as usize);
        if counts[slots] > 0 {
            return Err(EngineError::LearnQueueFull {
                capacity: self.sizes.cap,
            });
        }
        Ok(Queue(
            (0..slots)
                .map(|g| flat[g * cap..g * cap + (counts[g] as usize).min(cap)].to_vec())
                .collect(),
        ))
    }

    /// Culture c's learned state (`slots`: its own ring slots; `t`: the batch's next step)
    /// from the parts of [`LearnBuffers::reads`], its lists in canonical (sorted) order.
    pub fn plastic(
        &self,
        c: usize,
        parts: &[Vec<u8>],
        slots: u32,
        t: u64,
    ) -> Result<Plastic, EngineError> {
        let s = &self.sizes;
        let lists = self.queue_of(parts)?;
        let syn = s.syn_range(c);
        let nr = s.neuron_range(c);
        let words = |i: usize| -> Vec<u32> { bytemuck::pod_collect_to_vec(&parts[i]) };
        let weights: Vec<i32> = bytemuck::pod_collect_to_vec(&parts[2]);
        let (arrival, pre_trace) = split(&words(3)[2 * syn.start..2 * syn.end]);
        let (last_post, post_trace) = split(&words(4)[2 * nr.start..2 * nr.end]);
        let (count, rate) = split(&words(5)[2 * nr.start..2 * nr.end]);
        let mut arrivals = vec![Vec::new(); slots as usize];
        for (g, list) in lists.0.iter().enumerate() {
            let own = (step_of(g, s.slots, t) % slots as u64) as usize;
            arrivals[own].extend(
                list.iter()
                    .filter(|&&k| syn.contains(&(k as usize)))
                    .map(|&k| k - syn.start as u32),
            );
        }
        for list in &mut arrivals {
            list.sort_unstable();
        }
        Ok(Plastic {
            weights: weights[syn].to_vec(),
            arrival,
            pre_trace,
            last_post,
            post_trace,
            arrivals,
            count,
            rate,
        })
    }
}
