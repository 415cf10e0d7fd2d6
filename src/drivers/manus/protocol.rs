//! Manus ARM transparent-mode frames as pure data: identifiers, encode and decode of every
//! frame, status and message codes, scaling to SI units (mm, deg, mm/s, deg/s) and the speed
//! maxima. No I/O and no clock: everything here is a function of its arguments. The layouts are
//! documented in the parent module and in `shared/reference/manus_arm_protocol.md` (§3-§6).
//!
//! Input frames never panic a decoder: a frame with an unknown identifier, the wrong length, an
//! extended identifier or the remote flag is a [`DecodeError`], which the driver counts and
//! ignores.

use std::fmt;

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

/// Hard protocol maxima of the velocity bytes (TU), in protocol units.
pub const MAX_UNITS_XYZ: i8 = 127;
pub const MAX_UNITS_YPR: i8 = 10;
pub const MAX_UNITS_JOINT: i8 = 10;
pub const MAX_UNITS_GRIPPER: i8 = 15;
pub const MAX_UNITS_LIFT: i8 = 1;

/// Position LSBs: X/Y/Z about 0.022 mm, angles 0.1 deg [C+].
pub const XYZ_MM_PER_LSB: f64 = 0.022;
pub const ANGLE_DEG_PER_LSB: f64 = 0.1;
/// Velocity units: one XYZ unit is 0.022 mm per 20 ms servo tick = 1.1 mm/s; one YPR unit is
/// 0.1 deg per tick = 5 deg/s (UML comments, [C]).
pub const XYZ_MM_S_PER_UNIT: f64 = XYZ_MM_PER_LSB / 0.020;
pub const YPR_DEG_S_PER_UNIT: f64 = ANGLE_DEG_PER_LSB / 0.020;
/// The joint velocity unit is not documented anywhere [?]; this guess assumes it matches YPR.
/// Measure it on the arm (command one unit for N cycles) and set `ManusConfig`'s value.
pub const JOINT_DEG_S_PER_UNIT_GUESS: f64 = YPR_DEG_S_PER_UNIT;

/// Joint position limits, deg (TU): J1..J6, J5 0..126.6.
pub const JOINT_LIMITS_DEG: [(f64, f64); 6] = [
    (-180.0, 180.0),
    (-180.0, 180.0),
    (-180.0, 180.0),
    (-180.0, 180.0),
    (0.0, 126.6),
    (-180.0, 180.0),
];

/// Cartesian position limits (TU): X/Y/Z mm, then yaw, pitch, roll deg.
pub const CART_LIMITS: [(f64, f64); 6] = [
    (-720.0, 720.0),
    (-720.0, 720.0),
    (-720.0, 720.0),
    (-180.0, 180.0),
    (-90.0, 90.0),
    (-180.0, 180.0),
];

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
    pub fn validate(&self) -> Result<(), String> {
        for (name, id) in [
            ("status", self.status),
            ("axes", self.axes),
            ("slot", self.slot),
            ("box_base", self.box_base),
        ] {
            if id > MAX_STANDARD_ID {
                return Err(format!(
                    "CAN id {name} = {id:#x} is not an 11-bit identifier"
                ));
            }
        }
        if self.box_base + 6 > MAX_STANDARD_ID {
            return Err(format!("box_base {:#x} + 6 exceeds 0x7FF", self.box_base));
        }
        let arm = [self.status, self.axes, self.slot];
        if arm[0] == arm[1] || arm[1] == arm[2] || arm[0] == arm[2] {
            return Err("the status, axes and slot ids must differ".into());
        }
        for b in ControlBox::ALL {
            if arm.contains(&self.box_id(b)) {
                return Err(format!(
                    "control box id {:#x} collides with an arm frame",
                    self.box_id(b)
                ));
            }
        }
        Ok(())
    }

    /// The reply identifier that selects `b`.
    pub fn box_id(&self, b: ControlBox) -> u32 {
        self.box_base + u32::from(b.number())
    }
}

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

    /// A standard data frame with 8 bytes (identifiers from validated [`Ids`]).
    fn eight(id: u32, data: [u8; 8]) -> Frame {
        Frame {
            id: id & MAX_STANDARD_ID,
            extended: false,
            remote: false,
            len: 8,
            data,
        }
    }

    /// A standard data frame with DLC 0.
    fn empty(id: u32) -> Frame {
        Frame {
            id: id & MAX_STANDARD_ID,
            extended: false,
            remote: false,
            len: 0,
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
    fn is_plain(&self) -> bool {
        !self.extended && !self.remote
    }
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", super::candump::format_frame(self))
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

/// The protocol maximum of velocity axis `i` (0-5) in `mode`.
pub fn max_units(mode: MotionBox, i: usize) -> i8 {
    match mode {
        MotionBox::Cartesian if i < 3 => MAX_UNITS_XYZ,
        MotionBox::Cartesian => MAX_UNITS_YPR,
        MotionBox::Joint => MAX_UNITS_JOINT,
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
        ArmFrame::Slot => {
            let mut f = Frame::empty(ids.slot);
            f.len = slot_dlc.min(8) as u8;
            f
        }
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

// ---- scaling ----

/// Raw position of axis `i` (0-5) in `mode` to mm or deg.
pub fn position_si(mode: MotionBox, i: usize, raw: i16) -> f64 {
    if mode.is_linear(i) {
        f64::from(raw) * XYZ_MM_PER_LSB
    } else {
        f64::from(raw) * ANGLE_DEG_PER_LSB
    }
}

/// mm or deg to the raw position of axis `i`, rounded and saturated to int16 (NaN gives 0).
pub fn position_raw(mode: MotionBox, i: usize, si: f64) -> i16 {
    let lsb = if mode.is_linear(i) {
        XYZ_MM_PER_LSB
    } else {
        ANGLE_DEG_PER_LSB
    };
    saturate_i16(si / lsb)
}

/// An angle in degrees wrapped into [-180, 180) (CC wraps raw 0..3600 into +/-1800).
pub fn wrap_deg(deg: f64) -> f64 {
    if !deg.is_finite() {
        return deg;
    }
    (deg + 180.0).rem_euclid(360.0) - 180.0
}

/// Round and saturate to int16; NaN gives 0.
pub fn saturate_i16(x: f64) -> i16 {
    if x.is_nan() {
        0
    } else {
        x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }
}

/// A speed in SI units (mm/s or deg/s) to protocol units of `unit_si` each, rounded half away
/// from zero and saturated to +/-`max` (never wrapped). NaN and non-positive units give 0.
pub fn speed_units(speed_si: f64, unit_si: f64, max: i8) -> i8 {
    if unit_si.is_nan() || unit_si <= 0.0 || speed_si.is_nan() {
        return 0;
    }
    let m = f64::from(max.max(0));
    (speed_si / unit_si).round().clamp(-m, m) as i8
}

/// Protocol units back to SI.
pub fn units_speed(units: i8, unit_si: f64) -> f64 {
    f64::from(units) * unit_si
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
    fn speeds_scale_round_and_clamp() {
        assert!((XYZ_MM_S_PER_UNIT - 1.1).abs() < 1e-12);
        assert!((YPR_DEG_S_PER_UNIT - 5.0).abs() < 1e-12);
        assert_eq!(speed_units(10.0, 5.0, 10), 2);
        assert_eq!(speed_units(-10.0, 5.0, 10), -2);
        assert_eq!(speed_units(12.5, 5.0, 10), 3); // half away from zero
        assert_eq!(speed_units(1000.0, 5.0, 10), 10);
        assert_eq!(speed_units(-1e9, 1.1, 127), -127);
        assert_eq!(speed_units(f64::NAN, 5.0, 10), 0);
        assert_eq!(speed_units(f64::INFINITY, 5.0, 10), 10);
        assert_eq!(speed_units(3.0, 0.0, 10), 0);
        for u in -127..=127i8 {
            let s = units_speed(u, XYZ_MM_S_PER_UNIT);
            assert_eq!(speed_units(s, XYZ_MM_S_PER_UNIT, 127), u);
        }
    }

    #[test]
    fn positions_scale_and_round_trip() {
        assert!((position_si(MotionBox::Cartesian, 0, 10000) - 220.0).abs() < 1e-9);
        assert!((position_si(MotionBox::Cartesian, 3, -1800) + 180.0).abs() < 1e-9);
        assert!((position_si(MotionBox::Joint, 0, 905) - 90.5).abs() < 1e-9);
        for raw in [i16::MIN, -1800, -1, 0, 1, 1266, i16::MAX] {
            for (mode, i) in [
                (MotionBox::Cartesian, 1),
                (MotionBox::Cartesian, 4),
                (MotionBox::Joint, 0),
            ] {
                assert_eq!(position_raw(mode, i, position_si(mode, i, raw)), raw);
            }
        }
        assert_eq!(position_raw(MotionBox::Joint, 0, 1e9), i16::MAX);
        assert_eq!(position_raw(MotionBox::Joint, 0, f64::NAN), 0);
        assert!((wrap_deg(350.0) + 10.0).abs() < 1e-9);
        assert!((wrap_deg(-190.0) - 170.0).abs() < 1e-9);
        assert_eq!(wrap_deg(45.0), 45.0);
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
        assert!(clash.validate().unwrap_err().contains("collides"));
        assert!(Frame::new(0x800, &[]).is_err());
        assert!(Frame::new(0x1, &[0; 9]).is_err());
    }
}
