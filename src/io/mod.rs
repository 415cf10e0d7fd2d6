//! Formats and streams out (and in): LVM text files ([`lvm`]), MCAP recordings ([`record`]),
//! Open Ephys binary recordings ([`openephys`]),
//! the Foxglove live view ([`live`]), Lab Streaming Layer streams in and out ([`lsl`]) and every
//! figure ([`plot`]). How files are written and read
//! safely is [`crate::files`], below.

pub mod live;
pub mod lsl;
pub mod lvm;
pub mod nwb;
pub mod openephys;
pub mod plot;
pub mod record;
