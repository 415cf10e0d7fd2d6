//! Files, below every other layer: writing outputs so that a failure leaves none half-written
//! ([`mod@write`]: temporaries renamed into place, a spool without a name), claiming a command's
//! outputs before it runs ([`claim`]: checked, distinct, one writer each), and reading inputs
//! within stated bounds ([`input`]). Nothing here knows a scene, a culture or a format.

pub mod claim;
pub mod input;
pub mod write;

pub use write::{
    Staged, Target, Unwritable, remove_temporaries, resolve, spool, target, write_atomically,
};
