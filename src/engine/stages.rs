//! The four stages of a step, named once: each [`Stage`] has one row in [`STAGES`] giving its
//! name (`shaders/<name>.wgsl`, the CPU twin `cpu::<name>`), its WGSL source and its bind group
//! layout. The GPU pipelines, the shader checks (`shader.rs`, `tests/integration/shaders.rs`) and
//! the stage timers ([`StageTimes`]) all read this table, so a stage cannot be misspelt in one
//! place and silently get another's (or an empty) layout.

/// One stage, in the order a step runs them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stage {
    /// Stimulation into this step's ring slot (`shaders/inject.wgsl`).
    Inject = 0,
    /// One neuron update, spike compaction and raster (`shaders/integrate.wgsl`).
    Integrate = 1,
    /// This step's spikes through the synapses into the ring (`shaders/deliver.wgsl`).
    Deliver = 2,
    /// Pad voltages (`shaders/readout.wgsl`).
    Readout = 3,
}

/// How a stage binds a buffer (group 0, binding = index in [`StageDef::bindings`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Binding {
    Uniform,
    /// Uniform with a dynamic offset (the per-step parameters).
    UniformDynamic,
    StorageRead,
    StorageReadWrite,
}

/// A stage's row of the table.
#[derive(Debug)]
pub struct StageDef {
    pub stage: Stage,
    /// `shaders/<name>.wgsl` and the CPU function `cpu::<name>`.
    pub name: &'static str,
    /// The stage's WGSL, without the prelude and `common.wgsl`.
    pub source: &'static str,
    /// Its bind group layout, binding 0 upwards; the shader tests hold the WGSL to it.
    pub bindings: &'static [Binding],
}

use Binding::{StorageRead as RO, StorageReadWrite as RW, Uniform as UNI, UniformDynamic as DYN};

/// Every stage, indexed by `Stage as usize`.
pub const STAGES: [StageDef; 4] = [
    StageDef {
        stage: Stage::Inject,
        name: "inject",
        source: include_str!("../../shaders/inject.wgsl"),
        // sim, stp, stim_amp, stim_entries, ring
        bindings: &[UNI, DYN, RO, RO, RW],
    },
    StageDef {
        stage: Stage::Integrate,
        name: "integrate",
        source: include_str!("../../shaders/integrate.wgsl"),
        // sim, stp, neurons, state, ring, counters, spikes, raster, last_spike, decay_table,
        // cultures, gains
        bindings: &[UNI, DYN, RO, RW, RW, RW, RW, RW, RW, RO, RO, RO],
    },
    StageDef {
        stage: Stage::Deliver,
        name: "deliver",
        source: include_str!("../../shaders/deliver.wgsl"),
        // sim, stp, counters, spikes, row_ptr, row_split, syn, weights, state, ring
        bindings: &[UNI, DYN, RO, RO, RO, RO, RO, RO, RO, RW],
    },
    StageDef {
        stage: Stage::Readout,
        name: "readout",
        source: include_str!("../../shaders/readout.wgsl"),
        // sim, stp, state, readout_ptr, readout_entries, pad_out
        bindings: &[UNI, DYN, RO, RO, RO, RW],
    },
];

impl Stage {
    /// The four stages in the order a step runs them.
    pub const ALL: [Stage; 4] = [
        Stage::Inject,
        Stage::Integrate,
        Stage::Deliver,
        Stage::Readout,
    ];

    /// This stage's row of [`STAGES`].
    pub fn def(self) -> &'static StageDef {
        &STAGES[self as usize]
    }

    pub fn name(self) -> &'static str {
        self.def().name
    }

    pub fn source(self) -> &'static str {
        self.def().source
    }

    pub fn bindings(self) -> &'static [Binding] {
        self.def().bindings
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A stage name that is not in the table.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("no stage `{0}`: the stages are inject, integrate, deliver and readout")]
pub struct UnknownStage(pub String);

impl std::str::FromStr for Stage {
    type Err = UnknownStage;
    fn from_str(s: &str) -> Result<Stage, UnknownStage> {
        STAGES
            .iter()
            .find(|d| d.name == s)
            .map(|d| d.stage)
            .ok_or_else(|| UnknownStage(s.to_string()))
    }
}

/// Accumulated seconds per stage: the CPU clock around each stage function, or GPU timestamps
/// between dispatches.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    pub inject: f64,
    pub integrate: f64,
    pub deliver: f64,
    pub readout: f64,
}

impl StageTimes {
    /// The seconds of one stage, to add to.
    pub fn get_mut(&mut self, stage: Stage) -> &mut f64 {
        match stage {
            Stage::Inject => &mut self.inject,
            Stage::Integrate => &mut self.integrate,
            Stage::Deliver => &mut self.deliver,
            Stage::Readout => &mut self.readout,
        }
    }

    pub fn get(&self, stage: Stage) -> f64 {
        match stage {
            Stage::Inject => self.inject,
            Stage::Integrate => self.integrate,
            Stage::Deliver => self.deliver,
            Stage::Readout => self.readout,
        }
    }

    /// Each stage's time since `earlier`, divided by `per` (e.g. simulated seconds).
    pub fn since(&self, earlier: &StageTimes, per: f64) -> StageTimes {
        let mut out = StageTimes::default();
        for s in Stage::ALL {
            *out.get_mut(s) = (self.get(s) - earlier.get(s)) / per;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_is_in_stage_order_and_names_parse_back() {
        for (k, d) in STAGES.iter().enumerate() {
            assert_eq!(d.stage as usize, k);
            assert_eq!(d.name.parse::<Stage>(), Ok(d.stage));
        }
        assert!("intergrate".parse::<Stage>().is_err());
    }
}
