//! Scenes: one TOML file describes one experiment (dish, plating, growth, neurons, electrodes,
//! pharmacology, stimulus schedule, backend, control, arm, camera, training, run).
//!
//! The structs here are plain serde data with `deny_unknown_fields`; every field has a default,
//! and [`Scene::default`] is the paper's culture and run (Shultz et al. 2014). Units are in the key
//! names (`_um`, `_ms`, `_s`, `_hz`, `_per_mm2`) or documented on the field. Loading, `--set`
//! overrides and the error locations live in `load` ([`load_scene`]); semantic checks in [`validate`].

mod closed_loop;
mod control;
mod culture;
mod dynamics;
mod load;
pub mod memory;
mod pharmacology;
mod stage;
mod stimulation;
mod training;
pub mod validate;

pub use closed_loop::*;
pub use control::*;
pub use culture::*;
pub use dynamics::*;
pub use load::{LoadedScene, SceneError, load_scene, load_scene_text, parse_scene_text};
pub use pharmacology::*;
pub use stimulation::*;
pub use training::*;
pub use validate::Invalid;

use serde::{Deserialize, Serialize};

/// The default scene: the paper's experiment (Figure 3) on the aggregated culture, the one the
/// README's set-up command runs. Not to be confused with the *built-in defaults*: the paper's
/// own values ([`Scene::default`], the uniform layout), which every key a scene file does not
/// write takes, and which `culturesim scene` prints with no file.
pub const DEFAULT_SCENE_PATH: &str = "scenes/paper_left_right.toml";

/// The default scene's text, as shipped ([`DEFAULT_SCENE_PATH`]), for callers with no clone of
/// the repository beside them (the Python package's `load_scene()`). It names no other file.
pub const DEFAULT_SCENE_TOML: &str = include_str!("../../scenes/paper_left_right.toml");

/// The scene `bench` scales when none is given: the paper's uniformly plated culture, on which
/// every speed figure in the README is measured.
pub const BENCH_SCENE_PATH: &str = "scenes/paper_uniform.toml";

/// One experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    /// Free text shown by `info`.
    pub description: String,
    /// The culture's age (`[culture] stage`), whose parameter set the other tables start from.
    pub culture: CultureTable,
    pub dish: Dish,
    pub plating: Plating,
    pub growth: Growth,
    pub synapses: Synapses,
    pub neurons: Neurons,
    pub plasticity: Plasticity,
    /// Drugs in the bath: from the start and applied during the run.
    pub pharmacology: Pharmacology,
    pub electrodes: Electrodes,
    pub stimulus: Stimulus,
    pub readout: Readout,
    pub backend: Backend,
    pub detector: Detector,
    pub activation: Activation,
    pub control: Control,
    pub arm: Arm,
    pub camera: Camera,
    pub perception: Perception,
    #[serde(rename = "loop")]
    pub closed_loop: ClosedLoop,
    pub lsl: Lsl,
    /// A training protocol run on top of the schedule (absent: none).
    pub training: Option<Training>,
    pub run: Run,
}
/// Engine choice (`run.engine`, `--engine`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum EngineChoice {
    Auto,
    Gpu,
    Cpu,
}

/// How the GPU engine compiles float arithmetic (`run.gpu_float`; see `engine::shader`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum GpuFloat {
    /// SPIR-V with `NoContraction` on every float operation (Vulkan passthrough): bit-identical
    /// to the CPU engine.
    Strict,
    /// The WGSL as the driver compiles it: may fuse multiply-adds; not bit-identical.
    Relaxed,
}

/// The run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Run {
    /// Seed of every random draw (plating, growth, noise); `--seed N` overrides it.
    pub seed: u64,
    /// Length of the run, s; absent = the length of the stimulus schedule.
    pub duration_s: Option<f64>,
    pub engine: EngineChoice,
    /// Steps per engine batch (one GPU submission and read-back per batch).
    pub batch_steps: u32,
    /// GPU float mode.
    pub gpu_float: GpuFloat,
    /// Most spikes kept per batch for the raster (counts stay exact beyond it); 0 = enough for
    /// a mean rate of 20 Hz (at least 65536).
    pub raster_capacity: u32,
}

impl Default for Run {
    fn default() -> Self {
        Self {
            seed: 1,
            duration_s: None,
            engine: EngineChoice::Auto,
            batch_steps: 100,
            gpu_float: GpuFloat::Strict,
            raster_capacity: 0,
        }
    }
}

impl Scene {
    /// This scene with the dish enlarged (same density, same everything else) so that about
    /// `neurons` cells survive plating; used by benchmarks. The electrode array stays centred.
    pub fn scaled_to_neurons(&self, neurons: usize) -> Scene {
        let mut scene = self.clone();
        let per_mm2 = self.plating.density_per_mm2 * self.plating.survival;
        if per_mm2 > 0.0 {
            let area_mm2 = neurons as f64 / per_mm2;
            let size_um = area_mm2.sqrt() * 1000.0;
            // Keep the dish a whole number of sites so the density is unchanged.
            let sites = (size_um / self.dish.site_um).round().max(1.0);
            scene.dish.size_um = sites * self.dish.site_um;
        }
        scene
    }
}
