//! Files and streams in and out: LVM text files ([`lvm`]), MCAP recordings ([`record`]), the
//! Foxglove live view ([`live`]), atomic writes ([`files`]) and plots ([`plot`]).

pub mod files;
pub mod live;
pub mod lvm;
pub mod plot;
pub mod record;
