//! A culture's state saved from and restored into a [`GpuBatch`]: the state sections, last
//! spikes and ring (mapped between the batch's layout and the culture's own), and where it
//! learns, the learned state of [`super::learn`].

use super::learn::LearnBuffers;
use super::{GpuBatch, Plastic, cast_vec, pack};
use crate::engine::{EngineError, STATE_SECTIONS, SimState};

impl GpuBatch {
    /// Culture c's state, as its own single run would save it.
    pub fn save_state(&mut self, c: usize) -> Result<SimState, EngineError> {
        let net = self.culture(c)?;
        let slots = net.ring_slots;
        let n = self.place.neurons() as u64;
        let ring_len = self.place.ring_len() as u64 * 4;
        let parts = self.read_back(&[
            (&self.buffers.state, 0, STATE_SECTIONS as u64 * n * 4),
            (&self.buffers.last_spike, 0, n * 4),
            (&self.buffers.ring, 0, ring_len),
        ])?;
        let r = self.place.neuron_range(c);
        let state = pack::state_of(&self.place, c, &cast_vec::<f32>(&parts[0]));
        let last: Vec<u32> = cast_vec(&parts[1]);
        let ring = pack::ring_to_culture(&self.place, c, slots, self.step, &cast_vec(&parts[2]));
        let mut saved = SimState::from_packed(self.step, &state, last[r].to_vec(), ring);
        if let (Some(l), Some(_)) = (&self.buffers.learn, &net.learning) {
            let parts = self.learn_parts(l, 6)?;
            saved.plastic = Some(l.plastic(c, &parts, slots, self.step)?);
        }
        Ok(saved)
    }

    /// The first `count` parts of [`LearnBuffers::reads`], one learn buffer per read-back
    /// (the staging buffer holds the largest).
    fn learn_parts(&self, l: &LearnBuffers, count: usize) -> Result<Vec<Vec<u8>>, EngineError> {
        l.reads(&self.buffers.weights)
            .into_iter()
            .take(count)
            .map(|(buf, len)| Ok(self.read_back(&[(buf, 0, len)])?.remove(0)))
            .collect()
    }

    /// Put culture c in `state`. In a batch of several cultures the state must be at the
    /// batch's step (they all step together); a batch of one takes the state's step.
    pub fn restore_state(&mut self, c: usize, state: &SimState) -> Result<(), EngineError> {
        let net = self.culture(c)?;
        let packed = state.packed_for(net)?;
        if self.cultures() > 1 && state.step != self.step {
            return Err(EngineError::StateStep {
                state_step: state.step,
                cultures: self.cultures(),
                step: self.step,
            });
        }
        let slots = net.ring_slots;
        // A state with STDP goes back into an engine with STDP of the same network only; a
        // state without it starts this engine's learning afresh from the grown weights (as on
        // the CPU). Checked before anything is written.
        let plastic = match (&self.buffers.learn, &state.plastic, &net.learning) {
            (_, None, None) => None,
            (Some(l), Some(p), Some(_)) => Some((l, std::borrow::Cow::Borrowed(p))),
            (Some(l), None, Some(learning)) => Some((
                l,
                std::borrow::Cow::Owned(Plastic::new(learning, &net.weights, net.neurons(), slots)),
            )),
            _ => return Err(EngineError::ForeignState),
        };
        // The batch's queue with this culture's entries replaced, before anything is written.
        let merged = match &plastic {
            Some((l, p)) => {
                let lists = l.queue_of(&self.learn_parts(l, 2)?)?;
                Some(l.merged(c, p, slots, state.step, lists)?)
            }
            None => None,
        };
        let (place, queue) = (&self.place, &self.ctx.queue);
        let n = place.neurons();
        let r = place.neuron_range(c);
        for s in 0..STATE_SECTIONS {
            let m = r.len();
            let at = ((s * n + r.start) * 4) as u64;
            queue.write_buffer(
                &self.buffers.state,
                at,
                bytemuck::cast_slice(&packed[s * m..(s + 1) * m]),
            );
        }
        queue.write_buffer(
            &self.buffers.last_spike,
            (r.start * 4) as u64,
            bytemuck::cast_slice(&state.last_spike),
        );
        let ring = if self.cultures() == 1 && slots == place.ring_slots {
            state.ring.clone()
        } else {
            let mut batch: Vec<i32> = cast_vec(
                &self.read_back(&[(&self.buffers.ring, 0, place.ring_len() as u64 * 4)])?[0],
            );
            pack::ring_from_culture(place, c, slots, state.step, &state.ring, &mut batch);
            batch
        };
        queue.write_buffer(&self.buffers.ring, 0, bytemuck::cast_slice(&ring));
        if let (Some((l, p)), Some(lists)) = (&plastic, &merged) {
            l.write(queue, &self.buffers.weights, c, p, lists);
        }
        self.step = state.step;
        Ok(())
    }
}
