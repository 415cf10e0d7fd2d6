//! Files and streams in and out: LVM text files ([`lvm`]), MCAP recordings ([`record`]), the
//! Foxglove live view ([`live`]), atomic writes ([`files`]), one writer per output ([`claim`]),
//! bounded reading of inputs ([`input`]) and plots ([`plot`]).

pub mod claim;
pub mod files;
pub mod input;
pub mod live;
pub mod lvm;
pub mod plot;
pub mod record;
