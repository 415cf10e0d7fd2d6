//! culturesim: a simulator of cultured neuronal networks on multi-electrode arrays (MEAs), for
//! closed-loop experiments (Shultz et al. 2014).
//!
//! The modules follow the data flow: [`scene`] (the experiment, from TOML) → [`culture`]
//! (plating, growth, electrodes, the culture file) → engines → backend → drivers (the later
//! stages are not built yet; see the README's status section). [`cli`] is the command line.

pub mod backend;
pub mod bench;
pub mod camera;
pub mod cli;
pub mod closed_loop;
pub mod culture;
pub mod drivers;
pub mod engine;
pub mod files;
pub mod live;
pub mod lvm;
pub mod plot;
pub mod record;
pub mod run;
pub mod scene;
pub mod stimulus;
