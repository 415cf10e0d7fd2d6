//! culturesim: a simulator of cultured neuronal networks on multi-electrode arrays (MEAs), for
//! closed-loop experiments (Shultz et al. 2014).
//!
//! The modules follow the data flow: [`scene`] (the experiment, from TOML) → [`culture`]
//! (plating, growth, electrodes, the culture file) → [`engine`] (the GPU and CPU engines) →
//! [`backend`] (spike detection, activation, decoder) → [`drivers`] (the simulated arm, the
//! Manus ARM over CAN). [`run`] runs a scene's schedule headless; [`closed_loop`] runs the
//! loop with a [`camera`]; [`record`] and [`live`] carry its messages to MCAP and Foxglove.
//! [`cli`] is the command line.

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
