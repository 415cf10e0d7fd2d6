//! Manus ARM transparent-mode frames as pure data: identifiers, encode and decode of every
//! frame, status and message codes, scaling to SI units (mm, deg, mm/s, deg/s) and the speed
//! maxima. No I/O and no clock: everything here is a function of its arguments. The layouts are
//! documented in the parent module (from the public driver code it names).
//!
//! Input frames never panic a decoder: a frame with an unknown identifier, the wrong length, an
//! extended identifier or the remote flag is a [`DecodeError`], which the driver counts and
//! ignores.
//!
//! Submodules by concern: `frame` (the CAN frame itself), `status` (0x350's status and
//! message codes), `scaling` (units, maxima, limits and SI conversions); this file has the
//! identifiers, the control boxes, the decoded frames and the codec.

mod frame;
mod scaling;
mod status;

pub use frame::{Frame, FrameError};
pub use scaling::*;
pub use status::*;

/// Highest 11-bit standard identifier.
pub const MAX_STANDARD_ID: u32 = 0x7FF;

/// Status + axes 1-3 (arm to PC), DLC 8.
pub const ID_STATUS: u32 = 0x350;
/// Axes 4-6 + gripper (arm to PC), DLC 8.
pub const ID_AXES: u32 = 0x360;
/// Reply slot (arm to PC): the PC answers each one with exactly one frame.
pub const ID_SLOT: u32 = 0x37F;
/// Control-box base (PC to arm): the reply's ID is `ID_BOX_BASE + box number`.
pub const ID_BOX_BASE: u32 = 0x370;

/// Why a set of [`Ids`] cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IdsError {
    #[error("CAN id {name} = {id:#x} is not an 11-bit identifier")]
    NotStandard { name: &'static str, id: u32 },
    #[error("box_base {0:#x} + 6 exceeds 0x7FF")]
    BoxBaseTooHigh(u32),
    #[error("the status, axes and slot ids must differ")]
    Duplicate,
    #[error("control box id {0:#x} collides with an arm frame")]
    Collides(u32),
}

/// The identifiers, configurable because no unit other than MANUS/ARM has been captured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ids {
    pub status: u32,
    pub axes: u32,
    pub slot: u32,
    pub box_base: u32,
}

impl Default for Ids {
    /// 0x350, 0x360, 0x37F and 0x370 + box [C+].
    fn default() -> Self {
        Ids {
            status: ID_STATUS,
            axes: ID_AXES,
            slot: ID_SLOT,
            box_base: ID_BOX_BASE,
        }
    }
}

impl Ids {
    /// Every identifier must be a standard 11-bit one and the boxes must not collide with the
    /// arm's frames.
    pub fn validate(&self) -> Result<(), IdsError> {
        for (name, id) in [
            ("status", self.status),
            ("axes", self.axes),
            ("slot", self.slot),
            ("box_base", self.box_base),
        ] {
            if id > MAX_STANDARD_ID {
                return Err(IdsError::NotStandard { name, id });
            }
        }
        if self.box_base + 6 > MAX_STANDARD_ID {
            return Err(IdsError::BoxBaseTooHigh(self.box_base));
        }
        let arm = [self.status, self.axes, self.slot];
        if arm[0] == arm[1] || arm[1] == arm[2] || arm[0] == arm[2] {
            return Err(IdsError::Duplicate);
        }
        for b in ControlBox::ALL {
            if arm.contains(&self.box_id(b)) {
                return Err(IdsError::Collides(self.box_id(b)));
            }
        }
        Ok(())
    }

    /// The reply identifier that selects `b`.
    pub fn box_id(&self, b: ControlBox) -> u32 {
        self.box_base + u32::from(b.number())
    }
}

/// The control boxes (modes) a reply can select.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControlBox {
    /// Box 0: still / "do not move".
    NoMotion,
    /// Box 1: cartesian velocities.
    Cartesian,
    /// Box 4: joint velocities.
    Joint,
    /// Box 5: fold out (hold-to-run).
    FoldOut,
    /// Box 6: fold in (hold-to-run).
    FoldIn,
}

impl ControlBox {
    pub const ALL: [ControlBox; 5] = [
        ControlBox::NoMotion,
        ControlBox::Cartesian,
        ControlBox::Joint,
        ControlBox::FoldOut,
        ControlBox::FoldIn,
    ];

    pub fn number(self) -> u8 {
        match self {
            ControlBox::NoMotion => 0,
            ControlBox::Cartesian => 1,
            ControlBox::Joint => 4,
            ControlBox::FoldOut => 5,
            ControlBox::FoldIn => 6,
        }
    }

    pub fn from_number(n: u8) -> Option<ControlBox> {
        ControlBox::ALL.into_iter().find(|b| b.number() == n)
    }

    pub fn name(self) -> &'static str {
        match self {
            ControlBox::NoMotion => "no motion",
            ControlBox::Cartesian => "cartesian",
            ControlBox::Joint => "joint",
            ControlBox::FoldOut => "folding out",
            ControlBox::FoldIn => "folding in",
        }
    }
}

/// Decoded 0x350: status and axes 1-3 (X/Y/Z or J1-J3) as raw int16.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StatusFrame {
    pub status: Status,
    pub axes: [i16; 3],
}

/// Decoded 0x360: axes 4-6 (yaw/pitch/roll or J4-J6) as raw int16 and the gripper count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AxesFrame {
    pub axes: [i16; 3],
    pub gripper: u16,
}

/// A frame from the arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmFrame {
    Status(StatusFrame),
    Axes(AxesFrame),
    /// 0x37F: answer now. Its payload is unused by every source and ignored.
    Slot,
}

/// Velocity bytes of 0x371 (cartesian: lift, X, Y, Z, yaw, pitch, roll, gripper) and 0x374
/// (joint: lift, J1-J6, gripper), int8 two's complement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Velocities {
    /// -1 up, 0 stop, +1 down.
    pub lift: i8,
    pub axes: [i8; 6],
    /// Positive opens.
    pub gripper: i8,
}

impl Velocities {
    pub const ZERO: Velocities = Velocities {
        lift: 0,
        axes: [0; 6],
        gripper: 0,
    };

    pub fn is_zero(&self) -> bool {
        *self == Velocities::ZERO
    }

    /// Saturated (never wrapped) to the protocol maxima of `mode`.
    pub fn clamped(&self, mode: MotionBox) -> Velocities {
        let mut v = *self;
        v.lift = v.lift.clamp(-MAX_UNITS_LIFT, MAX_UNITS_LIFT);
        for (i, a) in v.axes.iter_mut().enumerate() {
            let m = max_units(mode, i);
            *a = (*a).clamp(-m, m);
        }
        v.gripper = v.gripper.clamp(-MAX_UNITS_GRIPPER, MAX_UNITS_GRIPPER);
        v
    }

    /// Every byte within the protocol maxima of `mode`.
    pub fn within_maxima(&self, mode: MotionBox) -> bool {
        self.clamped(mode) == *self
    }

    fn to_bytes(self) -> [u8; 8] {
        let a = self.axes;
        [
            self.lift as u8,
            a[0] as u8,
            a[1] as u8,
            a[2] as u8,
            a[3] as u8,
            a[4] as u8,
            a[5] as u8,
            self.gripper as u8,
        ]
    }

    fn from_bytes(b: &[u8; 8]) -> Velocities {
        Velocities {
            lift: b[0] as i8,
            axes: [
                b[1] as i8, b[2] as i8, b[3] as i8, b[4] as i8, b[5] as i8, b[6] as i8,
            ],
            gripper: b[7] as i8,
        }
    }
}

/// The two motion boxes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MotionBox {
    Cartesian,
    Joint,
}

impl MotionBox {
    pub fn control_box(self) -> ControlBox {
        match self {
            MotionBox::Cartesian => ControlBox::Cartesian,
            MotionBox::Joint => ControlBox::Joint,
        }
    }
    /// Axis names as the CLI spells them.
    pub fn axis_names(self) -> [&'static str; 6] {
        match self {
            MotionBox::Cartesian => ["x", "y", "z", "yaw", "pitch", "roll"],
            MotionBox::Joint => ["j1", "j2", "j3", "j4", "j5", "j6"],
        }
    }
    /// Is axis `i` (0-5) linear (mm) rather than angular (deg)?
    pub fn is_linear(self, i: usize) -> bool {
        self == MotionBox::Cartesian && i < 3
    }
}

/// A frame from the PC (the reply in a 0x37F slot).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcFrame {
    NoMotion,
    Cartesian(Velocities),
    Joint(Velocities),
    FoldOut,
    FoldIn,
}

impl PcFrame {
    pub fn control_box(&self) -> ControlBox {
        match self {
            PcFrame::NoMotion => ControlBox::NoMotion,
            PcFrame::Cartesian(_) => ControlBox::Cartesian,
            PcFrame::Joint(_) => ControlBox::Joint,
            PcFrame::FoldOut => ControlBox::FoldOut,
            PcFrame::FoldIn => ControlBox::FoldIn,
        }
    }
    /// A motion frame with velocities in `mode`.
    pub fn motion(mode: MotionBox, v: Velocities) -> PcFrame {
        match mode {
            MotionBox::Cartesian => PcFrame::Cartesian(v),
            MotionBox::Joint => PcFrame::Joint(v),
        }
    }
    /// The velocities of a motion frame.
    pub fn velocities(&self) -> Option<(MotionBox, Velocities)> {
        match self {
            PcFrame::Cartesian(v) => Some((MotionBox::Cartesian, *v)),
            PcFrame::Joint(v) => Some((MotionBox::Joint, *v)),
            _ => None,
        }
    }
}

/// Why a frame was not decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("unknown CAN id {0:#05x}")]
    UnknownId(u32),
    #[error("CAN id {id:#05x}: DLC {len}, expected {expected}")]
    Length {
        id: u32,
        len: usize,
        expected: usize,
    },
    #[error("CAN id {id:#x}: {what} frame, the protocol uses standard data frames only")]
    Kind { id: u32, what: &'static str },
}

fn check_plain(f: &Frame) -> Result<(), DecodeError> {
    if f.is_extended() {
        return Err(DecodeError::Kind {
            id: f.id(),
            what: "extended-id",
        });
    }
    if f.is_remote() {
        return Err(DecodeError::Kind {
            id: f.id(),
            what: "remote",
        });
    }
    debug_assert!(f.is_plain());
    Ok(())
}

fn eight_bytes(f: &Frame) -> Result<[u8; 8], DecodeError> {
    <[u8; 8]>::try_from(f.data()).map_err(|_| DecodeError::Length {
        id: f.id(),
        len: f.len(),
        expected: 8,
    })
}

fn be16(hi: u8, lo: u8) -> i16 {
    i16::from_be_bytes([hi, lo])
}

/// Decode a frame from the arm (0x350, 0x360, 0x37F with `ids`' values).
pub fn decode_arm(f: &Frame, ids: &Ids) -> Result<ArmFrame, DecodeError> {
    check_plain(f)?;
    let id = f.id();
    if id == ids.slot {
        // DLC and payload unknown [?]: any data frame on the slot id is a slot.
        return Ok(ArmFrame::Slot);
    }
    if id == ids.status {
        let b = eight_bytes(f)?;
        return Ok(ArmFrame::Status(StatusFrame {
            status: Status::from_bytes(b[0], b[1]),
            axes: [be16(b[2], b[3]), be16(b[4], b[5]), be16(b[6], b[7])],
        }));
    }
    if id == ids.axes {
        let b = eight_bytes(f)?;
        return Ok(ArmFrame::Axes(AxesFrame {
            axes: [be16(b[0], b[1]), be16(b[2], b[3]), be16(b[4], b[5])],
            gripper: u16::from_be_bytes([b[6], b[7]]),
        }));
    }
    Err(DecodeError::UnknownId(id))
}

/// Encode a frame from the arm (the emulator's side).
pub fn encode_arm(frame: &ArmFrame, ids: &Ids, slot_dlc: usize) -> Frame {
    match frame {
        ArmFrame::Status(s) => {
            let [a, b] = s.axes[0].to_be_bytes();
            let [c, d] = s.axes[1].to_be_bytes();
            let [e, g] = s.axes[2].to_be_bytes();
            Frame::eight(
                ids.status,
                [s.status.byte0(), s.status.message, a, b, c, d, e, g],
            )
        }
        ArmFrame::Axes(x) => {
            let [a, b] = x.axes[0].to_be_bytes();
            let [c, d] = x.axes[1].to_be_bytes();
            let [e, g] = x.axes[2].to_be_bytes();
            let [h, i] = x.gripper.to_be_bytes();
            Frame::eight(ids.axes, [a, b, c, d, e, g, h, i])
        }
        ArmFrame::Slot => Frame::zeros(ids.slot, slot_dlc),
    }
}

/// Decode a frame from the PC (0x370, 0x371, 0x374, 0x375, 0x376 with `ids.box_base`).
pub fn decode_pc(f: &Frame, ids: &Ids) -> Result<PcFrame, DecodeError> {
    check_plain(f)?;
    let id = f.id();
    let b = id
        .checked_sub(ids.box_base)
        .and_then(|n| u8::try_from(n).ok())
        .and_then(ControlBox::from_number)
        .ok_or(DecodeError::UnknownId(id))?;
    let expect_empty = || {
        if f.is_empty() {
            Ok(())
        } else {
            Err(DecodeError::Length {
                id,
                len: f.len(),
                expected: 0,
            })
        }
    };
    Ok(match b {
        ControlBox::NoMotion => expect_empty().map(|_| PcFrame::NoMotion)?,
        ControlBox::FoldOut => expect_empty().map(|_| PcFrame::FoldOut)?,
        ControlBox::FoldIn => expect_empty().map(|_| PcFrame::FoldIn)?,
        ControlBox::Cartesian => PcFrame::Cartesian(Velocities::from_bytes(&eight_bytes(f)?)),
        ControlBox::Joint => PcFrame::Joint(Velocities::from_bytes(&eight_bytes(f)?)),
    })
}

/// Encode a reply. Motion velocities are saturated to the protocol maxima on the way out, so no
/// caller can put an out-of-range byte on the bus.
pub fn encode_pc(frame: &PcFrame, ids: &Ids) -> Frame {
    let id = ids.box_id(frame.control_box());
    match frame {
        PcFrame::Cartesian(v) => Frame::eight(id, v.clamped(MotionBox::Cartesian).to_bytes()),
        PcFrame::Joint(v) => Frame::eight(id, v.clamped(MotionBox::Joint).to_bytes()),
        PcFrame::NoMotion | PcFrame::FoldOut | PcFrame::FoldIn => Frame::empty(id),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ids() -> Ids {
        Ids::default()
    }

    #[test]
    fn status_frame_0x350_decodes_a_hand_built_frame_and_re_encodes_it() {
        // Joint box (4), warning class, message 4 (base at max rotation); J1 = -900 (0xFC7C),
        // J2 = 0x1234, J3 = -1.
        let f = Frame::new(0x350, &[0x44, 0x04, 0xFC, 0x7C, 0x12, 0x34, 0xFF, 0xFF]).unwrap();
        let d = decode_arm(&f, &ids()).unwrap();
        let ArmFrame::Status(s) = d else {
            panic!("not a status: {d:?}")
        };
        assert_eq!(s.status.class, StatusClass::Warning);
        assert_eq!(s.status.message, 4);
        assert_eq!(s.status.active(), Some(ControlBox::Joint));
        assert_eq!(s.status.code(), 0x44);
        assert_eq!(s.axes, [-900, 0x1234, -1]);
        assert_eq!(encode_arm(&d, &ids(), 0), f);
        assert!(
            s.status.describe().contains("maximum rotation"),
            "{}",
            s.status.describe()
        );
    }

    #[test]
    fn axes_frame_0x360_decodes_gripper_as_u16() {
        let f = Frame::new(0x360, &[0x07, 0x08, 0xF8, 0x30, 0x00, 0x00, 0xD2, 0xF0]).unwrap();
        let d = decode_arm(&f, &ids()).unwrap();
        assert_eq!(
            d,
            ArmFrame::Axes(AxesFrame {
                axes: [1800, -2000, 0],
                gripper: 54000,
            })
        );
        assert_eq!(encode_arm(&d, &ids(), 0), f);
    }

    #[test]
    fn slot_0x37f_accepts_any_payload_and_encodes_its_dlc() {
        for data in [&[][..], &[1, 2, 3][..], &[0; 8][..]] {
            let f = Frame::new(0x37F, data).unwrap();
            assert_eq!(decode_arm(&f, &ids()), Ok(ArmFrame::Slot));
        }
        assert_eq!(encode_arm(&ArmFrame::Slot, &ids(), 0).len(), 0);
        assert_eq!(encode_arm(&ArmFrame::Slot, &ids(), 8).data(), &[0; 8]);
    }

    #[test]
    fn malformed_and_unknown_arm_frames_are_errors() {
        let short = Frame::new(0x350, &[0x00, 0x00, 0x01]).unwrap();
        assert_eq!(
            decode_arm(&short, &ids()),
            Err(DecodeError::Length {
                id: 0x350,
                len: 3,
                expected: 8
            })
        );
        let none = Frame::new(0x360, &[]).unwrap();
        assert!(matches!(
            decode_arm(&none, &ids()),
            Err(DecodeError::Length { .. })
        ));
        let unknown = Frame::new(0x0D4, &[1]).unwrap();
        assert_eq!(
            decode_arm(&unknown, &ids()),
            Err(DecodeError::UnknownId(0x0D4))
        );
        let ext = Frame::with_flags(0x350, true, false, &[0; 8], 8).unwrap();
        assert!(matches!(
            decode_arm(&ext, &ids()),
            Err(DecodeError::Kind { .. })
        ));
        let rtr = Frame::with_flags(0x37F, false, true, &[], 0).unwrap();
        assert!(matches!(
            decode_arm(&rtr, &ids()),
            Err(DecodeError::Kind { .. })
        ));
        // Our own replies are not arm frames.
        let reply = encode_pc(&PcFrame::NoMotion, &ids());
        assert_eq!(
            decode_arm(&reply, &ids()),
            Err(DecodeError::UnknownId(0x370))
        );
    }

    #[test]
    fn empty_replies_0x370_0x375_0x376_have_dlc_0() {
        for (frame, id) in [
            (PcFrame::NoMotion, 0x370),
            (PcFrame::FoldOut, 0x375),
            (PcFrame::FoldIn, 0x376),
        ] {
            let f = encode_pc(&frame, &ids());
            assert_eq!((f.id(), f.len()), (id, 0), "{frame:?}");
            assert_eq!(decode_pc(&f, &ids()), Ok(frame));
            let padded = Frame::new(id, &[0]).unwrap();
            assert!(matches!(
                decode_pc(&padded, &ids()),
                Err(DecodeError::Length { .. })
            ));
        }
    }

    #[test]
    fn cartesian_0x371_byte_order_is_lift_xyz_ypr_gripper() {
        let v = Velocities {
            lift: -1,
            axes: [127, -127, 3, 10, -10, 1],
            gripper: -15,
        };
        let f = encode_pc(&PcFrame::Cartesian(v), &ids());
        assert_eq!(f.id(), 0x371);
        assert_eq!(f.data(), &[0xFF, 0x7F, 0x81, 0x03, 0x0A, 0xF6, 0x01, 0xF1]);
        assert_eq!(decode_pc(&f, &ids()), Ok(PcFrame::Cartesian(v)));
    }

    #[test]
    fn joint_0x374_is_lift_j1_to_j6_gripper() {
        let hand = Frame::new(0x374, &[0x00, 0xFE, 0x02, 0, 0, 0, 0x03, 0x0A]).unwrap();
        let v = Velocities {
            lift: 0,
            axes: [-2, 2, 0, 0, 0, 3],
            gripper: 10,
        };
        assert_eq!(decode_pc(&hand, &ids()), Ok(PcFrame::Joint(v)));
        assert_eq!(encode_pc(&PcFrame::Joint(v), &ids()), hand);
        let short = Frame::new(0x374, &[0; 7]).unwrap();
        assert!(matches!(
            decode_pc(&short, &ids()),
            Err(DecodeError::Length { .. })
        ));
        // 0x372 (box 2, SET_ZERO) and 0x373 are not boxes we know.
        for id in [0x372, 0x373, 0x377, 0x36F] {
            let f = Frame::new(id, &[]).unwrap();
            assert_eq!(decode_pc(&f, &ids()), Err(DecodeError::UnknownId(id)));
        }
    }

    #[test]
    fn encoding_saturates_out_of_range_velocities() {
        let wild = Velocities {
            lift: -100,
            axes: [-128, 127, 127, 127, -128, 50],
            gripper: 127,
        };
        let f = encode_pc(&PcFrame::Cartesian(wild), &ids());
        let PcFrame::Cartesian(v) = decode_pc(&f, &ids()).unwrap() else {
            panic!()
        };
        assert_eq!(v.lift, -1);
        assert_eq!(v.axes, [-127, 127, 127, 10, -10, 10]);
        assert_eq!(v.gripper, 15);
        let f = encode_pc(&PcFrame::Joint(wild), &ids());
        let PcFrame::Joint(v) = decode_pc(&f, &ids()).unwrap() else {
            panic!()
        };
        assert_eq!(v.axes, [-10, 10, 10, 10, -10, 10]);
        assert!(v.within_maxima(MotionBox::Joint));
        assert!(!wild.within_maxima(MotionBox::Cartesian));
    }

    #[test]
    fn ids_validate() {
        assert!(Ids::default().validate().is_ok());
        let bad = Ids {
            slot: 0x800,
            ..Ids::default()
        };
        assert!(bad.validate().is_err());
        // Box 1 would be 0x350.
        let clash = Ids {
            box_base: 0x34F,
            ..Ids::default()
        };
        assert!(
            clash
                .validate()
                .unwrap_err()
                .to_string()
                .contains("collides")
        );
        assert!(Frame::new(0x800, &[]).is_err());
        assert!(Frame::new(0x1, &[0; 9]).is_err());
    }
}
