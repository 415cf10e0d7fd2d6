//! [`GpuEngine`]: one culture on the GPU, a [`GpuBatch`] of one behind the [`Engine`] trait.

use super::GpuBatch;
use crate::engine::{BatchOutput, Engine, EngineError, EngineKind, KernelTimes, Network, SimState};
use crate::scene::GpuFloat;

/// The GPU engine: one culture (a [`GpuBatch`] of one).
pub struct GpuEngine {
    batch: GpuBatch,
    outs: Vec<BatchOutput>,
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
    /// dispatches, every step's kernels are timed on the GPU (`Engine::kernel_seconds`).
    pub fn with_timing(
        net: Network,
        float_mode: GpuFloat,
        max_batch: usize,
        raster_capacity: u32,
        timing: bool,
    ) -> Result<GpuEngine, EngineError> {
        let batch = GpuBatch::new(vec![net], float_mode, max_batch, raster_capacity, timing)?;
        Ok(GpuEngine {
            batch,
            outs: vec![BatchOutput::default()],
        })
    }

    pub fn float_mode(&self) -> GpuFloat {
        self.batch.float_mode()
    }
}

impl Engine for GpuEngine {
    fn kind(&self) -> EngineKind {
        EngineKind::Gpu
    }

    fn adapter(&self) -> String {
        self.batch.adapter().to_string()
    }

    fn network(&self) -> &Network {
        &self.batch.networks()[0]
    }

    fn step(&self) -> u64 {
        self.batch.step()
    }

    fn step_batch(
        &mut self,
        stim: &[f32],
        steps: usize,
        out: &mut BatchOutput,
    ) -> Result<(), EngineError> {
        std::mem::swap(&mut self.outs[0], out);
        let r = self.batch.step_cultures(&[stim], steps, &mut self.outs);
        std::mem::swap(&mut self.outs[0], out);
        r
    }

    fn kernel_seconds(&self) -> Option<KernelTimes> {
        self.batch.kernel_seconds()
    }

    fn save_state(&mut self) -> Result<SimState, EngineError> {
        self.batch.save_state(0)
    }

    fn restore_state(&mut self, state: &SimState) -> Result<(), EngineError> {
        self.batch.restore_state(0, state)
    }
}
