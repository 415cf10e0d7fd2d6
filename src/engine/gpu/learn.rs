//! STDP on the GPU: the learn kernels' buffers (see [`crate::engine::learn`] and
//! `shaders/learn_*.wgsl`), the size of the arrival queue, and the learned state moved between
//! those buffers and a [`Plastic`] (the CPU engine's form, which a saved state carries).
//!
//! **The arrival queue.** Where the CPU keeps one growing list per ring slot, the GPU keeps
//! `slots` lists of `cap` entries each, appended to with atomics by `learn_queue`. No step can
//! have more arrivals than there are plastic synapses (each arrives at most once per step), so
//! `cap` is that count wherever the queue fits the device's largest binding; where it does not,
//! `cap` is what fits, and a list that would overflow is counted (`queue_count[slots]`), read
//! after every batch and returned as [`EngineError::LearnQueueFull`] — never a silent loss.
//!
//! GPU learning runs in a batch of one culture ([`EngineError::LearningInBatch`] otherwise).

use wgpu::util::DeviceExt;

use crate::engine::cpu::Plastic;
use crate::engine::{EngineError, Learning};

/// Storage buffer usage.
const STORAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_DST)
    .union(wgpu::BufferUsages::COPY_SRC);

/// The shape of a culture's learning on the GPU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct LearnSizes {
    pub neurons: u64,
    pub synapses: u64,
    pub plastic: u64,
    /// Lists of the arrival queue (the ring's slots) and entries per list.
    pub slots: u32,
    pub cap: u32,
}

impl LearnSizes {
    /// The sizes for `learning` of a network of `neurons` and `synapses` with `slots` ring
    /// slots, the queue's lists as long as the device's largest binding (`limit` bytes) allows.
    pub fn new(
        learning: &Learning,
        neurons: usize,
        synapses: usize,
        slots: u32,
        limit: u64,
    ) -> Self {
        let plastic = learning.in_syn.len() as u64;
        let fits = (limit / (4 * slots as u64)).min(u32::MAX as u64);
        LearnSizes {
            neurons: neurons as u64,
            synapses: synapses as u64,
            plastic,
            slots,
            cap: plastic.min(fits).max(1) as u32,
        }
    }

    /// Bytes of the queue.
    pub fn queue(&self) -> u64 {
        self.slots as u64 * self.cap as u64 * 4
    }

    /// The largest single learn buffer (what one read-back of the learned state needs).
    pub fn largest(&self) -> u64 {
        [
            self.synapses * 8,
            self.neurons * 8,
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
            ("STDP presynaptic traces", self.synapses * 8),
            ("STDP arrival queue", self.queue()),
            ("STDP synapses by target", self.plastic * 4),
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
        Ok(())
    }
}

/// The learn kernels' buffers.
pub(super) struct LearnBuffers {
    pub sizes: LearnSizes,
    /// `LearnParams` (uniform).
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

impl LearnBuffers {
    /// Every learn buffer (to be filled by [`LearnBuffers::write`]).
    pub fn create(device: &wgpu::Device, learning: &Learning, sizes: LearnSizes) -> LearnBuffers {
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
        let params = learning.params(sizes.slots, sizes.cap);
        LearnBuffers {
            sizes,
            params: init(
                "learn params",
                bytemuck::bytes_of(&params),
                wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            ),
            in_ptr: init(
                "learn in_ptr",
                bytemuck::cast_slice(&learning.in_ptr),
                STORAGE,
            ),
            in_syn: init(
                "learn in_syn",
                bytemuck::cast_slice(&learning.in_syn),
                STORAGE,
            ),
            pre: zeroed("learn pre", sizes.synapses * 8),
            post: zeroed("learn post", sizes.neurons * 8),
            rate: zeroed("learn rate", sizes.neurons * 8),
            queue_count: zeroed("learn queue_count", (sizes.slots as u64 + 1) * 4),
            queue: zeroed("learn queue", sizes.queue()),
        }
    }

    /// Whether `p` is a learned state of this culture that the queue holds.
    pub fn fits(&self, p: &Plastic) -> Result<(), EngineError> {
        let s = &self.sizes;
        if p.arrivals.len() != s.slots as usize
            || p.weights.len() as u64 != s.synapses
            || p.last_post.len() as u64 != s.neurons
        {
            return Err(EngineError::ForeignState);
        }
        if p.arrivals.iter().any(|list| list.len() > s.cap as usize) {
            return Err(EngineError::LearnQueueFull { capacity: s.cap });
        }
        Ok(())
    }

    /// Write `p` (the weights go to `weights`) into the buffers; a list longer than the
    /// queue's is [`EngineError::LearnQueueFull`].
    pub fn write(
        &self,
        queue: &wgpu::Queue,
        weights: &wgpu::Buffer,
        p: &Plastic,
    ) -> Result<(), EngineError> {
        self.fits(p)?;
        let s = &self.sizes;
        let cap = s.cap as usize;
        let mut counts = vec![0u32; s.slots as usize + 1];
        let mut lists = vec![0u32; s.slots as usize * cap];
        for (l, list) in p.arrivals.iter().enumerate() {
            counts[l] = list.len() as u32;
            lists[l * cap..l * cap + list.len()].copy_from_slice(list);
        }
        let put = |buf: &wgpu::Buffer, words: &[u32]| {
            if !words.is_empty() {
                queue.write_buffer(buf, 0, bytemuck::cast_slice(words));
            }
        };
        if !p.weights.is_empty() {
            queue.write_buffer(weights, 0, bytemuck::cast_slice(&p.weights));
        }
        put(&self.pre, &pairs(&p.arrival, &p.pre_trace));
        put(&self.post, &pairs(&p.last_post, &p.post_trace));
        let rate: Vec<u32> = p
            .count
            .iter()
            .zip(&p.rate)
            .flat_map(|(&c, r)| [c, r.to_bits()])
            .collect();
        put(&self.rate, &rate);
        put(&self.queue_count, &counts);
        put(&self.queue, &lists);
        Ok(())
    }

    /// The `(buffer, length)` reads [`LearnBuffers::plastic`] takes, in its order.
    pub fn reads<'a>(&'a self, weights: &'a wgpu::Buffer) -> [(&'a wgpu::Buffer, u64); 6] {
        let s = &self.sizes;
        [
            (weights, s.synapses * 4),
            (&self.pre, s.synapses * 8),
            (&self.post, s.neurons * 8),
            (&self.rate, s.neurons * 8),
            (&self.queue_count, (s.slots as u64 + 1) * 4),
            (&self.queue, s.queue()),
        ]
    }

    /// The learned state from the bytes of [`LearnBuffers::reads`], its lists in canonical
    /// (sorted) order.
    pub fn plastic(&self, parts: &[Vec<u8>]) -> Result<Plastic, EngineError> {
        let words = |i: usize| -> Vec<u32> { bytemuck::pod_collect_to_vec(&parts[i]) };
        let split = |w: Vec<u32>| -> (Vec<u32>, Vec<f32>) {
            w.chunks_exact(2)
                .map(|c| (c[0], f32::from_bits(c[1])))
                .unzip()
        };
        let weights: Vec<i32> = bytemuck::pod_collect_to_vec(&parts[0]);
        let (arrival, pre_trace) = split(words(1));
        let (last_post, post_trace) = split(words(2));
        let (count, rate) = split(words(3));
        let counts = words(4);
        let lists = words(5);
        let (slots, cap) = (self.sizes.slots as usize, self.sizes.cap as usize);
        if counts[slots] > 0 {
            return Err(EngineError::LearnQueueFull {
                capacity: self.sizes.cap,
            });
        }
        let arrivals = (0..slots)
            .map(|l| {
                let mut list = lists[l * cap..l * cap + (counts[l] as usize).min(cap)].to_vec();
                list.sort_unstable();
                list
            })
            .collect();
        Ok(Plastic {
            weights,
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
