//! K cultures in one set of buffers (GeNN's "batching"): the GPU engine always runs a batch, and
//! a single culture is a batch of one.
//!
//! **Packing.** Culture c owns neurons `neuron_base[c]..neuron_base[c + 1]` and pads
//! `pad_base[c]..pad_base[c + 1]` of the batch, in culture order. Its synapses, stimulation and
//! readout entries are its own with neuron and pad indices moved by those bases, so no synapse
//! crosses cultures. Every state section and ring plane spans the whole batch; the ring has the
//! largest culture's slot count (integer sums in more slots than a culture needs change
//! nothing: each delay still lands `delay` steps ahead, and a saved state is mapped back to the
//! culture's own slots, see [`ring_to_culture`]). The decay table is the cultures' tables one
//! after another, each culture's slots moved accordingly. The culture index sits in the bits of
//! each neuron's `kind` above bit 0; `integrate` reads that culture's [`CultureParams`]: its own
//! noise key (drawn for the neuron's index *within* the culture), model and plasticity
//! constants, per-step gains, counters and raster. So each culture of a batch computes exactly
//! what it computes alone.
//!
//! **Counters.** Culture c's block starts at `c · (COUNTER_STEPS + max_batch)` (raster entries,
//! faults, spikes per step: the one-culture layout); after every block, one counter per batch
//! step holds the length of that step's spike list (all cultures), which `deliver` reads.

use std::borrow::Cow;

use crate::engine::decay::DECAY_SLOT_LEN;
use crate::engine::{
    COUNTER_STEPS, CultureParams, EngineError, KIND_CULTURE_SHIFT, MAX_NEURONS, Network,
    NeuronParams, ReadoutEntry, STATE_SECTIONS, SimParams, StimEntry,
};

/// The upload of a batch of cultures (borrowed from the one network when there is one).
pub(super) struct Packed<'a> {
    /// Batch-wide sizes (neurons, pads, stimulation entries: totals; the ring's slots; each
    /// culture's raster capacity); its model fields are culture 0's and unused by the shaders.
    pub sim: SimParams,
    pub cultures: Vec<CultureParams>,
    pub neurons: Cow<'a, [NeuronParams]>,
    pub state: Vec<f32>,
    pub row_ptr: Cow<'a, [u32]>,
    pub row_split: Cow<'a, [u32]>,
    pub syn: Cow<'a, [u32]>,
    pub weights: Cow<'a, [i32]>,
    pub stim_entries: Cow<'a, [StimEntry]>,
    pub readout_ptr: Cow<'a, [u32]>,
    pub readout_entries: Cow<'a, [ReadoutEntry]>,
    pub decay_table: Cow<'a, [f32]>,
}

/// Where each culture sits in the batch.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Placement {
    /// First neuron of each culture, and the total last (K + 1 entries).
    pub neuron_base: Vec<usize>,
    /// First pad of each culture, and the total last.
    pub pad_base: Vec<usize>,
    pub ring_slots: u32,
    /// Counters per culture block (`COUNTER_STEPS + max_batch`).
    pub counter_stride: usize,
    pub max_batch: usize,
}

impl Placement {
    pub fn new(nets: &[Network], max_batch: usize) -> Placement {
        let mut neuron_base = vec![0];
        let mut pad_base = vec![0];
        for net in nets {
            neuron_base.push(neuron_base.last().unwrap_or(&0) + net.neurons());
            pad_base.push(pad_base.last().unwrap_or(&0) + net.pads());
        }
        Placement {
            neuron_base,
            pad_base,
            ring_slots: nets.iter().map(|n| n.ring_slots).max().unwrap_or(1),
            counter_stride: COUNTER_STEPS + max_batch,
            max_batch,
        }
    }

    pub fn cultures(&self) -> usize {
        self.neuron_base.len() - 1
    }

    pub fn neurons(&self) -> usize {
        *self.neuron_base.last().unwrap_or(&0)
    }

    pub fn pads(&self) -> usize {
        *self.pad_base.last().unwrap_or(&0)
    }

    /// Culture c's neurons.
    pub fn neuron_range(&self, c: usize) -> std::ops::Range<usize> {
        self.neuron_base[c]..self.neuron_base[c + 1]
    }

    /// Culture c's pads.
    pub fn pad_range(&self, c: usize) -> std::ops::Range<usize> {
        self.pad_base[c]..self.pad_base[c + 1]
    }

    /// First counter of culture c's block.
    pub fn counter_base(&self, c: usize) -> usize {
        c * self.counter_stride
    }

    /// The counter of batch step s's spike list.
    pub fn list_counter(&self, s: usize) -> usize {
        self.cultures() * self.counter_stride + s
    }

    /// Every counter.
    pub fn counters(&self) -> usize {
        self.cultures() * self.counter_stride + self.max_batch
    }

    /// Ring entries of the batch.
    pub fn ring_len(&self) -> usize {
        (2 * self.ring_slots as usize + 1) * self.neurons()
    }
}

/// Pack `nets` as [`Placement`] places them; `raster_capacity` entries per culture.
pub(super) fn pack<'a>(
    nets: &'a [Network],
    place: &Placement,
    raster_capacity: u32,
) -> Result<Packed<'a>, EngineError> {
    let k = nets.len();
    if k == 0 {
        return Err(EngineError::EmptyBatch);
    }
    let n = place.neurons();
    if n > MAX_NEURONS {
        return Err(EngineError::BatchNeurons {
            cultures: k,
            neurons: n,
        });
    }
    if (k as u64) << KIND_CULTURE_SHIFT > u32::MAX as u64 {
        return Err(EngineError::BatchCultures { cultures: k });
    }
    let mut cultures = Vec::with_capacity(k);
    let mut slot_base = 0u32;
    for (c, net) in nets.iter().enumerate() {
        let mut params = net.sim_params(raster_capacity);
        for s in params.stp_rec.iter_mut().chain(params.stp_fac.iter_mut()) {
            *s += slot_base;
        }
        slot_base += (net.dynamics.table.values().len() / DECAY_SLOT_LEN as usize) as u32;
        cultures.push(CultureParams {
            neuron_base: place.neuron_base[c] as u32,
            counter_base: place.counter_base(c) as u32,
            raster_base: (c as u64 * raster_capacity as u64) as u32,
            gains_base: (c * place.max_batch) as u32,
            params,
        });
    }
    let mut sim = nets[0].sim_params(raster_capacity);
    sim.n_neurons = n as u32;
    sim.n_pads = place.pads() as u32;
    sim.ring_slots = place.ring_slots;
    sim.n_stim_entries = nets.iter().map(|x| x.stim_entries.len()).sum::<usize>() as u32;
    let mut state = Vec::with_capacity(STATE_SECTIONS * n);
    let initial: Vec<Vec<f32>> = nets.iter().map(Network::initial_state).collect();
    for s in 0..STATE_SECTIONS {
        for (net, init) in nets.iter().zip(&initial) {
            let m = net.neurons();
            state.extend_from_slice(&init[s * m..(s + 1) * m]);
        }
    }
    if k == 1 {
        let net = &nets[0];
        return Ok(Packed {
            sim,
            cultures,
            neurons: Cow::Borrowed(&net.neurons),
            state,
            row_ptr: Cow::Borrowed(&net.row_ptr),
            row_split: Cow::Borrowed(&net.row_split),
            syn: Cow::Borrowed(&net.syn),
            weights: Cow::Borrowed(&net.weights),
            stim_entries: Cow::Borrowed(&net.stim_entries),
            readout_ptr: Cow::Borrowed(&net.readout_ptr),
            readout_entries: Cow::Borrowed(&net.readout_entries),
            decay_table: Cow::Borrowed(net.dynamics.table.values()),
        });
    }
    let mut p = Packed {
        sim,
        cultures,
        neurons: Cow::Owned(Vec::with_capacity(n)),
        state,
        row_ptr: Cow::Owned(vec![0]),
        row_split: Cow::Owned(Vec::with_capacity(n)),
        syn: Cow::Owned(Vec::new()),
        weights: Cow::Owned(Vec::new()),
        stim_entries: Cow::Owned(Vec::new()),
        readout_ptr: Cow::Owned(vec![0]),
        readout_entries: Cow::Owned(Vec::new()),
        decay_table: Cow::Owned(Vec::new()),
    };
    for (c, net) in nets.iter().enumerate() {
        let nb = place.neuron_base[c] as u32;
        let pb = place.pad_base[c] as u32;
        let sb = p.syn.len() as u32;
        let rb = p.readout_entries.len() as u32;
        let culture = (c as u32) << KIND_CULTURE_SHIFT;
        p.neurons
            .to_mut()
            .extend(net.neurons.iter().map(|x| NeuronParams {
                kind: (x.kind & 1) | culture,
                ..*x
            }));
        p.row_ptr
            .to_mut()
            .extend(net.row_ptr[1..].iter().map(|&r| r + sb));
        p.row_split
            .to_mut()
            .extend(net.row_split.iter().map(|&r| r + sb));
        // target | delay << 24: the target moves, the delay stays.
        p.syn.to_mut().extend(net.syn.iter().map(|&td| td + nb));
        p.weights.to_mut().extend_from_slice(&net.weights);
        p.stim_entries
            .to_mut()
            .extend(net.stim_entries.iter().map(|e| StimEntry {
                neuron: e.neuron + nb,
                pad: e.pad + pb,
                ..*e
            }));
        p.readout_ptr
            .to_mut()
            .extend(net.readout_ptr[1..].iter().map(|&r| r + rb));
        p.readout_entries
            .to_mut()
            .extend(net.readout_entries.iter().map(|e| ReadoutEntry {
                neuron: e.neuron + nb,
                ..*e
            }));
        p.decay_table
            .to_mut()
            .extend_from_slice(net.dynamics.table.values());
    }
    Ok(p)
}

/// Culture c's part of the batch's packed state sections.
pub(super) fn state_of(place: &Placement, c: usize, batch: &[f32]) -> Vec<f32> {
    let n = place.neurons();
    let r = place.neuron_range(c);
    let mut out = Vec::with_capacity(STATE_SECTIONS * r.len());
    for s in 0..STATE_SECTIONS {
        out.extend_from_slice(&batch[s * n + r.start..s * n + r.end]);
    }
    out
}

/// Culture c's ring (its own `slots`, as its single run lays it out) from the batch's, at `step`
/// (the next step): the slot a culture reads `d` steps from now is `(step + d) % slots` in its
/// own ring and `(step + d) % ring_slots` in the batch's.
pub(super) fn ring_to_culture(
    place: &Placement,
    c: usize,
    slots: u32,
    step: u64,
    batch: &[i32],
) -> Vec<i32> {
    let n = place.neurons();
    let r = place.neuron_range(c);
    let m = r.len();
    let (own, all) = (slots as u64, place.ring_slots as u64);
    let mut out = vec![0i32; (2 * slots as usize + 1) * m];
    for plane in 0..2 {
        for d in 0..own {
            let from = plane * all as usize * n + ((step + d) % all) as usize * n + r.start;
            let to = plane * own as usize * m + ((step + d) % own) as usize * m;
            out[to..to + m].copy_from_slice(&batch[from..from + m]);
        }
    }
    let direct = 2 * all as usize * n + r.start;
    let to = 2 * own as usize * m;
    out[to..to + m].copy_from_slice(&batch[direct..direct + m]);
    out
}

/// The inverse of [`ring_to_culture`]: write culture c's own ring into the batch's (`batch`,
/// slots the culture does not use left at 0).
pub(super) fn ring_from_culture(
    place: &Placement,
    c: usize,
    slots: u32,
    step: u64,
    ring: &[i32],
    batch: &mut [i32],
) {
    let n = place.neurons();
    let r = place.neuron_range(c);
    let m = r.len();
    let (own, all) = (slots as u64, place.ring_slots as u64);
    for plane in 0..2 {
        for slot in 0..all as usize {
            let at = plane * all as usize * n + slot * n + r.start;
            batch[at..at + m].fill(0);
        }
        for d in 0..own {
            let to = plane * all as usize * n + ((step + d) % all) as usize * n + r.start;
            let from = plane * own as usize * m + ((step + d) % own) as usize * m;
            batch[to..to + m].copy_from_slice(&ring[from..from + m]);
        }
    }
    let direct = 2 * all as usize * n + r.start;
    let from = 2 * own as usize * m;
    batch[direct..direct + m].copy_from_slice(&ring[from..from + m]);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn place(sizes: &[usize], slots: u32) -> Placement {
        let mut neuron_base = vec![0];
        for s in sizes {
            neuron_base.push(neuron_base.last().unwrap() + s);
        }
        Placement {
            pad_base: vec![0; sizes.len() + 1],
            neuron_base,
            ring_slots: slots,
            counter_stride: COUNTER_STEPS + 4,
            max_batch: 4,
        }
    }

    #[test]
    fn a_culture_ring_round_trips_through_a_larger_batch_ring() {
        // Culture 1 (3 neurons, 4 slots) in a batch of 2 + 3 neurons with 8 slots, at step 13.
        let p = place(&[2, 3], 8);
        let own: Vec<i32> = (1..=(2 * 4 + 1) * 3).collect();
        let mut batch = vec![-7; p.ring_len()];
        ring_from_culture(&p, 1, 4, 13, &own, &mut batch);
        assert_eq!(ring_to_culture(&p, 1, 4, 13, &batch), own);
        // Culture 0's neurons were not touched.
        assert!(batch.chunks(5).all(|row| row[..2] == [-7, -7]));
        // The entry read at step 13 (own slot 13 % 4 = 1, excitatory plane, neuron 0 of the
        // culture) sits in batch slot 13 % 8 = 5.
        assert_eq!(batch[5 * 5 + 2], own[3]);
    }

    #[test]
    fn counters_follow_the_one_culture_layout_per_block() {
        let p = place(&[2, 3, 4], 8);
        assert_eq!(p.counter_base(0), 0);
        assert_eq!(p.counter_base(2), 2 * (COUNTER_STEPS + 4));
        assert_eq!(p.list_counter(0), 3 * (COUNTER_STEPS + 4));
        assert_eq!(p.counters(), 3 * (COUNTER_STEPS + 4) + 4);
        assert_eq!(p.neuron_range(2), 5..9);
    }
}
