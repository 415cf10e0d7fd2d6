//! What the engines can hold, which scenes and culture files are checked against before an
//! engine sees them: named here, below the scene, the culture and the engine, so that each of
//! them reads the same number without depending on the others.

/// The longest axonal delay the engines hold, ms: the delay field of a synapse is 8 bits
/// (WGSL: `MAX_DELAY_MS`).
pub const MAX_DELAY_MS: u32 = 255;

/// The longest time constant a slot of the shared decay table may hold, ms: longer ones would
/// not have decayed by the table's span (`engine::decay::DECAY_SPAN`).
pub const MAX_TAU_MS: f64 = 20_000.0;

/// Steps of the STDP window: spike pairs this many ms apart or more are not counted (the
/// length of the engines' tables of trace decays; see `engine::learn`).
pub const STDP_WINDOW: usize = 256;
