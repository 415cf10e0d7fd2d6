//! The classic CAN frame as it is on the wire ([`Frame`]): an identifier (11 or 29 bits), the
//! extended and remote flags and 0-8 data bytes. A `Frame` that exists is one a classic bus can
//! carry: the constructors refuse anything else ([`FrameError`]), so the codec and the
//! transports never see an impossible frame.

use std::fmt;

use super::MAX_STANDARD_ID;

/// A classic CAN frame as it is on the wire: identifier, flags, 0-8 data bytes.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    id: u32,
    extended: bool,
    remote: bool,
    len: u8,
    data: [u8; 8],
}

/// A frame that cannot exist on a classic CAN bus.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("CAN id {0:#x} does not fit its format (11 or 29 bits)")]
    Id(u32),
    #[error("{0} data bytes: a classic CAN frame carries at most 8")]
    Length(usize),
}

impl Frame {
    /// A standard data frame; `data` at most 8 bytes, `id` at most 0x7FF.
    pub fn new(id: u32, data: &[u8]) -> Result<Frame, FrameError> {
        Frame::with_flags(id, false, false, data, data.len())
    }

    /// Any classic frame: `len` is the DLC (the payload of a remote frame is empty).
    pub fn with_flags(
        id: u32,
        extended: bool,
        remote: bool,
        data: &[u8],
        len: usize,
    ) -> Result<Frame, FrameError> {
        let max = if extended {
            0x1FFF_FFFF
        } else {
            MAX_STANDARD_ID
        };
        if id > max {
            return Err(FrameError::Id(id));
        }
        if len > 8 || data.len() > 8 {
            return Err(FrameError::Length(len.max(data.len())));
        }
        let mut bytes = [0u8; 8];
        if !remote {
            bytes[..data.len()].copy_from_slice(data);
        }
        Ok(Frame {
            id,
            extended,
            remote,
            len: if remote { len as u8 } else { data.len() as u8 },
            data: bytes,
        })
    }

    /// A standard data frame with 8 bytes (identifiers from validated [`Ids`](super::Ids)).
    pub(super) fn eight(id: u32, data: [u8; 8]) -> Frame {
        Frame {
            id: id & MAX_STANDARD_ID,
            extended: false,
            remote: false,
            len: 8,
            data,
        }
    }

    /// A standard data frame with DLC 0.
    pub(super) fn empty(id: u32) -> Frame {
        Frame::zeros(id, 0)
    }

    /// A standard data frame of `len` zero bytes (at most 8): the slot's unknown DLC.
    pub(super) fn zeros(id: u32, len: usize) -> Frame {
        Frame {
            id: id & MAX_STANDARD_ID,
            extended: false,
            remote: false,
            len: len.min(8) as u8,
            data: [0; 8],
        }
    }

    pub fn id(&self) -> u32 {
        self.id
    }
    pub fn is_extended(&self) -> bool {
        self.extended
    }
    pub fn is_remote(&self) -> bool {
        self.remote
    }
    /// The DLC (0-8).
    pub fn len(&self) -> usize {
        usize::from(self.len)
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// The payload (empty for a remote frame).
    pub fn data(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            &self.data[..usize::from(self.len)]
        }
    }
    /// A standard data frame (the only kind the protocol uses).
    pub(super) fn is_plain(&self) -> bool {
        !self.extended && !self.remote
    }
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", crate::drivers::manus::candump::format_frame(self))
    }
}
