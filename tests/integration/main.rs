//! The one integration-test binary, with modules by concern: `architecture` (no import cycle
//! between files or folders of `src/`), `cli` (the binary's commands and
//! exit codes), `docs` (the book's scene-key reference against the loader), `scenes` (loading, overrides, validation), `culture` (plating and growth
//! statistics against what the model promises), `formats` (the culture file, LVM), `fuzz`
//! (property-based: every parser of untrusted input), `regression` (the golden hash of a seeded
//! scene), `engines`, `models`, `parity` and `shaders` (the two engines and their shaders),
//! `sessions` (whole summaries between engines), `backend`, `closed_loop`, `live`, `lsl`, `manus`
//! (the chain after the dish states), `bursts` (burst analysis and evoked responses in every
//! summary, the burst figures, `/bursts`), `outputs` (the spike file and the cell table),
//! `dynamics` (stages, the slow mechanisms' keys, drugs), `learning` (long-term plasticity), `training` (the `[training]` protocols and the experiments' findings), `sweeps` (local and Slurm),
//! `batching` (GPU batches of cultures), `simulation` (the library's `Simulation`: chunks,
//! the caller's stimulation, drugs while running, checkpoints), `hardening` (bad input with real processes: two
//! writers of one output, spellings of one file, endless inputs, concurrent sweeps).

mod architecture;
mod backend;
mod batching;
mod bursts;
mod cli;
mod closed_loop;
mod common;
mod culture;
mod docs;
mod dynamics;
mod engines;
mod extracellular;
mod formats;
mod fuzz;
mod hardening;
mod learning;
mod live;
mod lsl;
mod manus;
mod models;
mod outputs;
mod parity;
mod regression;
mod scenes;
mod sessions;
mod shaders;
mod simulation;
mod sweeps;
mod training;
