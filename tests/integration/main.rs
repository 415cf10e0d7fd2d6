//! The one integration-test binary, with modules by concern: `cli` (the binary's commands and
//! exit codes), `scenes` (loading, overrides, validation), `culture` (plating and growth
//! statistics against what the model promises), `formats` (the culture file), `regression`
//! (golden values of a seeded scene).

mod backend;
mod cli;
mod closed_loop;
mod common;
mod culture;
mod engines;
mod formats;
mod fuzz;
mod live;
mod manus;
mod models;
mod parity;
mod regression;
mod scenes;
mod sessions;
mod shaders;
mod sweeps;
