//! Status and message codes of 0x350 bytes 0-1 (from the public drivers the parent module names): the class in bits 7-6 of
//! byte 0, the active control box in bits 3-0, the message code in byte 1, TU's combined code
//! `(byte0 & 0xC0) | byte1` and the sources' names for each code.

use super::ControlBox;

/// Bits 7-6 of 0x350 byte 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StatusClass {
    /// `00`: nothing to report.
    Ok,
    /// `01` (0x40): warning.
    Warning,
    /// `10` (0x80): general message.
    Message,
    /// `11` (0xC0): error.
    Error,
}

impl StatusClass {
    pub fn bits(self) -> u8 {
        match self {
            StatusClass::Ok => 0x00,
            StatusClass::Warning => 0x40,
            StatusClass::Message => 0x80,
            StatusClass::Error => 0xC0,
        }
    }
    pub fn from_byte(b: u8) -> StatusClass {
        match b & 0xC0 {
            0x00 => StatusClass::Ok,
            0x40 => StatusClass::Warning,
            0x80 => StatusClass::Message,
            _ => StatusClass::Error,
        }
    }
}

/// General messages and warnings the driver acts on.
pub const MSG_FOLDED: u8 = 0;
pub const MSG_UNFOLDED: u8 = 1;
pub const MSG_GRIPPER_READY: u8 = 2;
pub const MSG_ABSOLUTE_READY: u8 = 3;
pub const WARN_GRIPPER_STUCK: u8 = 0;
pub const WARN_WRONG_AREA: u8 = 1;
pub const WARN_FOLDED_OR_STRETCHED: u8 = 2;
pub const WARN_BLOCKED_DOF: u8 = 3;
pub const WARN_BASE_MAX_ROTATION: u8 = 4;

/// The status carried by 0x350 bytes 0-1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Status {
    pub class: StatusClass,
    /// Byte 1, whose meaning depends on the class.
    pub message: u8,
    /// Byte 0 bits 3-0: the control box the arm is actually in (0, 1, 4, 5, 6; others unknown).
    pub active_box: u8,
    /// Byte 0 bits 5-4, meaning unknown; kept so that a frame re-encodes unchanged.
    pub reserved: u8,
}

impl Status {
    pub fn new(class: StatusClass, message: u8, active_box: ControlBox) -> Status {
        Status {
            class,
            message,
            active_box: active_box.number(),
            reserved: 0,
        }
    }

    pub fn from_bytes(b0: u8, b1: u8) -> Status {
        Status {
            class: StatusClass::from_byte(b0),
            message: b1,
            active_box: b0 & 0x0F,
            reserved: (b0 >> 4) & 0x03,
        }
    }

    pub fn byte0(&self) -> u8 {
        self.class.bits() | ((self.reserved & 0x03) << 4) | (self.active_box & 0x0F)
    }

    /// TU's single code, `(byte0 & 0xC0) | byte1` (0x44 = base at maximum rotation). A message
    /// byte of 64 or more (never seen) would collide with another class; [`Status::describe`]
    /// uses the class and the byte apart.
    pub fn code(&self) -> u8 {
        self.class.bits() | (self.message & 0x3F)
    }

    pub fn active(&self) -> Option<ControlBox> {
        ControlBox::from_number(self.active_box)
    }

    pub fn is(&self, class: StatusClass, message: u8) -> bool {
        self.class == class && self.message == message
    }

    /// The sources' names for the code.
    pub fn meaning(&self) -> &'static str {
        use StatusClass::*;
        match (self.class, self.message) {
            (Ok, _) => "OK",
            (Warning, 0) => "warning: gripper stuck",
            (Warning, 1) => "warning: wrong area (not allowed to attach)",
            (Warning, 2) => "warning: arm fully folded or stretched",
            (Warning, 3) => "warning: blocked DOF (motor blocked, overload, collision)",
            (Warning, 4) => "warning: maximum rotation of base motor M1",
            (Warning, 5) => "warning: moving without input",
            (Warning, 6) => "warning: main-processor memory buffer full",
            (Warning, _) => "warning: unknown",
            (Message, 0) => "folded",
            (Message, 1) => "unfolded",
            (Message, 2) => "gripper ready (initialising)",
            (Message, 3) => "absolute measuring ready",
            (Message, _) => "message: unknown",
            (Error, 1) => "error: I/O processor (80C552)",
            (Error, 4) => "error: absolute encoder",
            (Error, 15) => "error: move without user input",
            (Error, _) => "error: unknown",
        }
    }

    /// `0xC4 error: absolute encoder (box 0 no motion)`.
    pub fn describe(&self) -> String {
        let active = match self.active() {
            Some(b) => format!("box {} {}", b.number(), b.name()),
            None => format!("box {} unknown", self.active_box),
        };
        format!("{:#04x} {} ({active})", self.code(), self.meaning())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_byte_0_is_class_bits_and_box_nibble() {
        let s = Status::from_bytes(0xC1, 0x0F);
        assert_eq!(s.class, StatusClass::Error);
        assert_eq!(s.active(), Some(ControlBox::Cartesian));
        assert_eq!(s.code(), 0xCF);
        assert_eq!(s.meaning(), "error: move without user input");
        let s = Status::from_bytes(0x81, 0x01);
        assert!(s.is(StatusClass::Message, MSG_UNFOLDED));
        assert_eq!(Status::from_bytes(0x00, 0x00).meaning(), "OK");
        // Unknown box numbers and reserved bits survive a round trip.
        let s = Status::from_bytes(0x3A, 0x00);
        assert_eq!(s.active(), None);
        assert_eq!(s.byte0(), 0x3A);
        assert!(s.describe().contains("box 10 unknown"));
    }
}
