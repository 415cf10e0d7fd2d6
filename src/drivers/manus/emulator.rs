//! The Manus emulator: the arm's side of the bus, as the public drivers and their comments describe it.
//! Each cycle (`cycle_s`, 60 ms by default) it integrates the velocities of the last reply it
//! accepted over the elapsed time, then emits 0x350 (status, axes 1-3), 0x360 (axes 4-6,
//! gripper) and 0x37F (the reply slot). Like the real arm it latches the last command: a missed
//! reply does not stop it. It acts only on one reply per slot (extra or out-of-slot frames are
//! counted and ignored, a modelling choice: the real arm's behaviour is unknown).
//!
//! Model: joint positions (deg) and the cartesian pose (mm, deg) integrate separately, with no
//! kinematics between them; each axis stops at its limits with a warning (0x44 for the base
//! J1, 0x42 otherwise). Folded, it refuses motion boxes with 0x41 (wrong area). Fold out/in are
//! hold-to-run: `fold_s` of accumulated 0x375/0x376 replies, then 0x81/0x80. At boot it shows
//! 0x82 (gripper initialising) for `boot_cycles`, then 0x83. Tests can raise any status (errors
//! halt it until cleared), inject frames and make it go silent (it keeps moving while silent:
//! the danger the driver's safety rules exist for).
//!
//! Time is whatever the caller passes in (µs), so the same calls give the same frames.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::protocol::{
    self, ArmFrame, AxesFrame, CartesianPose, ControlBox, Frame, Ids, MotionBox, PcFrame, Status,
    StatusClass, StatusFrame, Velocities,
};
use super::transport::{MemoryEnd, Transport};

/// Gripper range in raw counts (TU).
pub const GRIPPER_RAW_MIN: f64 = 28100.0;
pub const GRIPPER_RAW_MAX: f64 = 54000.0;

/// The emulator's configuration; [`Default`] gives the documented guesses.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorConfig {
    pub ids: Ids,
    /// Period of the 0x350/0x360/0x37F cycle, s (60 ms: the reference's best guess \[G\]).
    pub cycle_s: f64,
    /// DLC of 0x37F (unknown [?]; 0).
    pub slot_dlc: usize,
    /// Joint speed of one velocity unit, deg/s (unknown [?]; 5 as for YPR).
    pub joint_deg_s_per_unit: f64,
    /// Gripper speed of one unit, raw counts per second (unknown [?]).
    pub gripper_counts_s_per_unit: f64,
    /// Joint limits, deg, in the arm's own frame (TU: J1-J4, J6 +/-180, J5 0..126.6).
    pub joint_limits_deg: [(f64, f64); 6],
    /// Cartesian limits: X/Y/Z mm (+/-720), yaw/roll +/-180 deg, pitch +/-90 deg (TU).
    pub cart_limits: [(f64, f64); 6],
    /// Seconds of held 0x375/0x376 to finish a fold.
    pub fold_s: f64,
    pub start_folded: bool,
    /// Cycles of 0x82 before 0x83 at boot.
    pub boot_cycles: u32,
    /// Cycles a general message (0x80, 0x81, 0x83) is shown.
    pub message_cycles: u32,
    /// Joint pose after folding out, deg.
    pub unfolded_joints_deg: [f64; 6],
    /// Joint pose when folded, deg (TU's pre-fold pose).
    pub folded_joints_deg: [f64; 6],
    /// Cartesian pose after folding out (mm, deg).
    pub start_cart: [f64; 6],
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        EmulatorConfig {
            ids: Ids::default(),
            cycle_s: 0.060,
            slot_dlc: 0,
            joint_deg_s_per_unit: protocol::JOINT_DEG_S_PER_UNIT_GUESS,
            gripper_counts_s_per_unit: 200.0,
            joint_limits_deg: protocol::JOINT_LIMITS_DEG,
            cart_limits: protocol::CART_LIMITS,
            fold_s: 3.0,
            start_folded: false,
            boot_cycles: 2,
            message_cycles: 3,
            unfolded_joints_deg: [0.0, 0.0, 0.0, 0.0, 60.0, 0.0],
            folded_joints_deg: [-59.0, 61.0, -55.0, -155.0, 104.0, -115.5],
            start_cart: [400.0, 0.0, 300.0, 0.0, 0.0, 0.0],
        }
    }
}

/// What the emulator saw of the driver's replies.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EmulatorStats {
    pub cycles: u64,
    pub slots: u64,
    /// Replies accepted, one per slot at most.
    pub replies: u64,
    /// Slots that got no reply before the next cycle.
    pub missed_slots: u64,
    /// A second reply in one slot.
    pub extra_replies: u64,
    /// Frames sent when no slot was open.
    pub out_of_slot: u64,
    /// Frames it could not decode as replies.
    pub bad_frames: u64,
    /// Replies with a velocity byte beyond the protocol maxima.
    pub out_of_range: u64,
}

/// The emulated arm.
#[derive(Debug, Clone)]
pub struct Emulator {
    cfg: EmulatorConfig,
    last_us: Option<u64>,
    joints: [f64; 6],
    cart: [f64; 6],
    gripper: f64,
    folded: bool,
    fold_progress_s: f64,
    active: ControlBox,
    latched: PcFrame,
    slot_open: bool,
    replied: bool,
    raised: Option<(StatusClass, u8)>,
    /// A code to raise at the first cycle at or after this time (µs).
    raise_at: Option<(u8, u64)>,
    messages: VecDeque<(u8, u32)>,
    warning: Option<u8>,
    silent: bool,
    injected: Vec<Frame>,
    stats: EmulatorStats,
}

impl Emulator {
    pub fn new(cfg: EmulatorConfig) -> Emulator {
        let folded = cfg.start_folded;
        Emulator {
            joints: if folded {
                cfg.folded_joints_deg
            } else {
                cfg.unfolded_joints_deg
            },
            cart: cfg.start_cart,
            gripper: 40000.0,
            folded,
            fold_progress_s: 0.0,
            active: ControlBox::NoMotion,
            latched: PcFrame::NoMotion,
            slot_open: false,
            replied: false,
            raised: None,
            raise_at: None,
            messages: VecDeque::new(),
            warning: None,
            silent: false,
            injected: Vec::new(),
            stats: EmulatorStats::default(),
            last_us: None,
            cfg,
        }
    }

    pub fn config(&self) -> &EmulatorConfig {
        &self.cfg
    }

    /// One bus cycle at time `now_us`: integrate, then the frames to put on the bus (none while
    /// silent). Call it every `cycle_s`.
    pub fn cycle(&mut self, now_us: u64) -> Vec<Frame> {
        let dt = self
            .last_us
            .map_or(0.0, |t| now_us.saturating_sub(t) as f64 * 1e-6);
        self.last_us = Some(now_us);
        if let Some((code, at)) = self.raise_at
            && now_us >= at
        {
            self.raise(code);
            self.raise_at = None;
        }
        if self.slot_open {
            self.stats.missed_slots += 1;
        }
        self.slot_open = false;
        self.stats.cycles += 1;
        self.integrate(dt);
        let status = self.status();
        if self.silent {
            return Vec::new();
        }
        let (lo, hi) = match self.active {
            ControlBox::Cartesian => self.raw_pose(MotionBox::Cartesian),
            _ => self.raw_pose(MotionBox::Joint),
        };
        let ids = self.cfg.ids;
        let mut frames = std::mem::take(&mut self.injected);
        frames.push(protocol::encode_arm(
            &ArmFrame::Status(StatusFrame { status, axes: lo }),
            &ids,
            0,
        ));
        frames.push(protocol::encode_arm(
            &ArmFrame::Axes(AxesFrame {
                axes: hi,
                gripper: self.gripper.round().clamp(0.0, 65535.0) as u16,
            }),
            &ids,
            0,
        ));
        frames.push(protocol::encode_arm(
            &ArmFrame::Slot,
            &ids,
            self.cfg.slot_dlc,
        ));
        self.slot_open = true;
        self.replied = false;
        self.stats.slots += 1;
        frames
    }

    /// A frame from the PC.
    pub fn receive(&mut self, f: &Frame) {
        let pc = match protocol::decode_pc(f, &self.cfg.ids) {
            Ok(pc) => pc,
            Err(_) => {
                self.stats.bad_frames += 1;
                return;
            }
        };
        if !self.slot_open {
            if self.replied {
                self.stats.extra_replies += 1;
            } else {
                self.stats.out_of_slot += 1;
            }
            return;
        }
        if let Some((mode, v)) = pc.velocities()
            && !v.within_maxima(mode)
        {
            self.stats.out_of_range += 1;
        }
        self.latched = pc;
        self.slot_open = false;
        self.replied = true;
        self.stats.replies += 1;
    }

    fn raw_pose(&self, mode: MotionBox) -> ([i16; 3], [i16; 3]) {
        let p = match mode {
            MotionBox::Cartesian => &self.cart,
            MotionBox::Joint => &self.joints,
        };
        let raw: Vec<i16> = (0..6)
            .map(|i| protocol::position_raw(mode, i, p[i]))
            .collect();
        ([raw[0], raw[1], raw[2]], [raw[3], raw[4], raw[5]])
    }

    fn integrate(&mut self, dt: f64) {
        self.warning = None;
        if matches!(self.raised, Some((StatusClass::Error, _))) {
            // An error halts the arm (model); it forgets the latched motion.
            self.active = ControlBox::NoMotion;
            self.latched = PcFrame::NoMotion;
            return;
        }
        match self.latched {
            PcFrame::NoMotion => self.active = ControlBox::NoMotion,
            PcFrame::Cartesian(v) | PcFrame::Joint(v) => {
                let mode = if matches!(self.latched, PcFrame::Cartesian(_)) {
                    MotionBox::Cartesian
                } else {
                    MotionBox::Joint
                };
                if self.folded {
                    self.warning = Some(protocol::WARN_WRONG_AREA);
                    self.active = ControlBox::NoMotion;
                } else {
                    self.active = mode.control_box();
                    self.move_axes(mode, v.clamped(mode), dt);
                }
            }
            PcFrame::FoldOut => self.fold(false, dt),
            PcFrame::FoldIn => self.fold(true, dt),
        }
    }

    fn move_axes(&mut self, mode: MotionBox, v: Velocities, dt: f64) {
        for i in 0..6 {
            let unit = match mode {
                MotionBox::Joint => self.cfg.joint_deg_s_per_unit,
                MotionBox::Cartesian if i < 3 => protocol::XYZ_MM_S_PER_UNIT,
                MotionBox::Cartesian => protocol::YPR_DEG_S_PER_UNIT,
            };
            let rate = f64::from(v.axes[i]) * unit;
            if rate == 0.0 {
                continue;
            }
            let (lo, hi, p) = match mode {
                MotionBox::Joint => {
                    let (lo, hi) = self.cfg.joint_limits_deg[i];
                    (lo, hi, &mut self.joints[i])
                }
                MotionBox::Cartesian => {
                    let (lo, hi) = self.cfg.cart_limits[i];
                    (lo, hi, &mut self.cart[i])
                }
            };
            let target = *p + rate * dt;
            *p = target.clamp(lo, hi);
            if target <= lo || target >= hi {
                self.warning = Some(if mode == MotionBox::Joint && i == 0 {
                    protocol::WARN_BASE_MAX_ROTATION
                } else {
                    protocol::WARN_FOLDED_OR_STRETCHED
                });
            }
        }
        let g = self.gripper + f64::from(v.gripper) * self.cfg.gripper_counts_s_per_unit * dt;
        self.gripper = g.clamp(GRIPPER_RAW_MIN, GRIPPER_RAW_MAX);
    }

    fn fold(&mut self, fold_in: bool, dt: f64) {
        let (done_msg, busy) = if fold_in {
            (protocol::MSG_FOLDED, ControlBox::FoldIn)
        } else {
            (protocol::MSG_UNFOLDED, ControlBox::FoldOut)
        };
        if self.folded == fold_in {
            // Already there: say so (every cycle it is asked).
            self.active = ControlBox::NoMotion;
            self.fold_progress_s = 0.0;
            self.message(done_msg);
            return;
        }
        self.active = busy;
        self.fold_progress_s += dt;
        if self.fold_progress_s >= self.cfg.fold_s {
            self.folded = fold_in;
            self.fold_progress_s = 0.0;
            self.joints = if fold_in {
                self.cfg.folded_joints_deg
            } else {
                self.cfg.unfolded_joints_deg
            };
            self.cart = self.cfg.start_cart;
            self.active = ControlBox::NoMotion;
            self.message(done_msg);
        }
    }

    fn message(&mut self, msg: u8) {
        if !self.messages.iter().any(|(m, _)| *m == msg) {
            self.messages
                .push_back((msg, self.cfg.message_cycles.max(1)));
        }
    }

    fn status(&mut self) -> Status {
        let boot = self.stats.cycles;
        let (class, msg) = if let Some(r) = self.raised {
            r
        } else if let Some(w) = self.warning {
            (StatusClass::Warning, w)
        } else if boot <= u64::from(self.cfg.boot_cycles) {
            (StatusClass::Message, protocol::MSG_GRIPPER_READY)
        } else if boot == u64::from(self.cfg.boot_cycles) + 1 {
            (StatusClass::Message, protocol::MSG_ABSOLUTE_READY)
        } else if let Some((m, left)) = self.messages.front_mut() {
            let m = *m;
            *left -= 1;
            if *left == 0 {
                self.messages.pop_front();
            }
            (StatusClass::Message, m)
        } else {
            (StatusClass::Ok, 0)
        };
        Status::new(class, msg, self.active)
    }

    // ---- test controls ----

    /// Show `code` (TU's combined code, e.g. 0xC4) from the next cycle on, until
    /// [`Emulator::clear_raised`]. An error halts the arm.
    pub fn raise(&mut self, code: u8) {
        self.raised = Some((StatusClass::from_byte(code), code & 0x3F));
    }
    /// [`Emulator::raise`] `code` from the first cycle at or after `at_s` of the emulator's
    /// clock (the CLI's `--emulate-status CODE@SECONDS`).
    pub fn raise_at(&mut self, code: u8, at_s: f64) {
        let at_us = if at_s.is_finite() {
            (at_s.max(0.0) * 1e6).round() as u64
        } else {
            u64::MAX
        };
        self.raise_at = Some((code, at_us));
    }
    pub fn clear_raised(&mut self) {
        self.raised = None;
        self.raise_at = None;
    }
    /// Stop emitting frames (the arm keeps its latched velocities).
    pub fn set_silent(&mut self, silent: bool) {
        self.silent = silent;
    }
    /// Emit `f` at the start of the next cycle.
    pub fn inject(&mut self, f: Frame) {
        self.injected.push(f);
    }

    // ---- state ----

    /// Joint positions, deg, in the arm's own frame.
    pub fn joints_deg(&self) -> [f64; 6] {
        self.joints
    }
    /// Cartesian pose in the arm's own frame.
    pub fn cartesian(&self) -> CartesianPose {
        CartesianPose::from_axes(self.cart)
    }
    /// Time of the last cycle on the emulator's own clock, µs (`None` before the first):
    /// what tests of the real-time runtime measure motion against, not the wall clock.
    pub fn now_us(&self) -> Option<u64> {
        self.last_us
    }
    pub fn folded(&self) -> bool {
        self.folded
    }
    pub fn active_box(&self) -> ControlBox {
        self.active
    }
    pub fn latched(&self) -> PcFrame {
        self.latched
    }
    pub fn stats(&self) -> EmulatorStats {
        self.stats
    }
}

/// Run `emu` on `end` in wall-clock time, one cycle every `cycle_s`, until `quit` is raised.
pub fn spawn_realtime(
    emu: Arc<Mutex<Emulator>>,
    mut end: MemoryEnd,
    quit: Arc<AtomicBool>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("manus-emulator".into())
        .spawn(move || {
            let start = Instant::now();
            let cycle = {
                let e = emu.lock().unwrap_or_else(|p| p.into_inner());
                Duration::from_secs_f64(e.cfg.cycle_s)
            };
            let mut next = start;
            while !quit.load(Ordering::Relaxed) {
                let now = Instant::now();
                if now < next {
                    std::thread::sleep((next - now).min(Duration::from_millis(5)));
                    continue;
                }
                next += cycle;
                let frames = {
                    let mut e = emu.lock().unwrap_or_else(|p| p.into_inner());
                    while let Ok(Some(f)) = end.recv(Duration::ZERO) {
                        e.receive(&f);
                    }
                    e.cycle(now.duration_since(start).as_micros() as u64)
                };
                for f in &frames {
                    let _ = end.send(f);
                }
            }
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ids() -> Ids {
        Ids::default()
    }

    #[test]
    fn a_cycle_is_status_axes_slot_and_boot_messages_come_first() {
        let mut e = Emulator::new(EmulatorConfig::default());
        let mut codes = Vec::new();
        for k in 0..5u64 {
            let frames = e.cycle(k * 60_000);
            let ids_seen: Vec<u32> = frames.iter().map(|f| f.id()).collect();
            assert_eq!(ids_seen, vec![0x350, 0x360, 0x37F]);
            let Ok(ArmFrame::Status(s)) = protocol::decode_arm(&frames[0], &ids()) else {
                panic!()
            };
            codes.push(s.status.code());
        }
        assert_eq!(codes, vec![0x82, 0x82, 0x83, 0x00, 0x00]);
        assert_eq!(e.stats().missed_slots, 4);
    }

    #[test]
    fn joint_velocities_integrate_and_stop_at_the_limit_with_0x44() {
        let mut e = Emulator::new(EmulatorConfig::default());
        let v = Velocities {
            axes: [-10, 0, 0, 0, 0, 0],
            ..Velocities::ZERO
        };
        e.cycle(0);
        e.receive(&protocol::encode_pc(&PcFrame::Joint(v), &ids()));
        let f = e.cycle(1_000_000); // 1 s at 50 deg/s
        assert!((e.joints_deg()[0] + 50.0).abs() < 1e-9);
        assert_eq!(e.active_box(), ControlBox::Joint);
        assert_eq!(protocol::decode_arm(&f[0], &ids()).map(|_| ()), Ok(()));
        // No reply: the velocity persists (latched), up to the limit.
        e.cycle(10_000_000);
        assert_eq!(e.joints_deg()[0], -180.0);
        let Ok(ArmFrame::Status(s)) = protocol::decode_arm(&e.cycle(10_060_000)[0], &ids()) else {
            panic!()
        };
        assert_eq!(s.status.code(), 0x44);
        assert_eq!(s.axes[0], -1800);
    }

    #[test]
    fn folding_is_hold_to_run_and_reports_0x81_then_refuses_when_folded() {
        let cfg = EmulatorConfig {
            start_folded: true,
            ..EmulatorConfig::default()
        };
        let mut e = Emulator::new(cfg);
        let mut t = 0;
        e.cycle(t);
        let joint_zero = protocol::encode_pc(&PcFrame::Joint(Velocities::ZERO), &ids());
        e.receive(&joint_zero);
        t += 60_000;
        let f = e.cycle(t);
        let Ok(ArmFrame::Status(s)) = protocol::decode_arm(&f[0], &ids()) else {
            panic!()
        };
        assert_eq!(s.status.code(), 0x41, "joint mode while folded: wrong area");
        let mut unfolded_at = None;
        for _ in 0..100 {
            e.receive(&protocol::encode_pc(&PcFrame::FoldOut, &ids()));
            t += 60_000;
            let f = e.cycle(t);
            let Ok(ArmFrame::Status(s)) = protocol::decode_arm(&f[0], &ids()) else {
                panic!()
            };
            if s.status.is(StatusClass::Message, protocol::MSG_UNFOLDED) {
                unfolded_at = Some(t);
                break;
            }
            assert_eq!(s.status.active(), Some(ControlBox::FoldOut));
        }
        let t_done = unfolded_at.expect("fold out finishes");
        assert!((3_000_000..=3_300_000).contains(&t_done), "{t_done}");
        assert!(!e.folded());
    }

    #[test]
    fn extra_and_out_of_slot_replies_are_ignored_and_counted() {
        let mut e = Emulator::new(EmulatorConfig::default());
        let right = PcFrame::Joint(Velocities {
            axes: [2, 0, 0, 0, 0, 0],
            ..Velocities::ZERO
        });
        e.receive(&protocol::encode_pc(&right, &ids())); // before any slot
        e.cycle(0);
        e.receive(&protocol::encode_pc(&PcFrame::NoMotion, &ids()));
        e.receive(&protocol::encode_pc(&right, &ids())); // second reply
        e.receive(&Frame::new(0x123, &[1]).unwrap());
        let s = e.stats();
        assert_eq!(
            (s.out_of_slot, s.replies, s.extra_replies, s.bad_frames),
            (1, 1, 1, 1)
        );
        assert_eq!(e.latched(), PcFrame::NoMotion);
    }

    #[test]
    fn a_scheduled_status_shows_from_the_first_cycle_at_its_time() {
        let mut e = Emulator::new(EmulatorConfig::default());
        e.raise_at(0xC4, 0.1);
        let code = |f: &[Frame]| match protocol::decode_arm(&f[0], &ids()) {
            Ok(ArmFrame::Status(s)) => s.status.code(),
            other => panic!("{other:?}"),
        };
        assert_eq!(code(&e.cycle(60_000)), 0x82);
        assert_eq!(code(&e.cycle(120_000)), 0xC4);
        assert_eq!(e.now_us(), Some(120_000));
    }

    #[test]
    fn raised_errors_halt_and_silence_emits_nothing() {
        let mut e = Emulator::new(EmulatorConfig::default());
        e.cycle(0);
        let v = Velocities {
            axes: [4, 0, 0, 0, 0, 0],
            ..Velocities::ZERO
        };
        e.receive(&protocol::encode_pc(&PcFrame::Joint(v), &ids()));
        e.raise(0xC4);
        let f = e.cycle(1_000_000);
        let Ok(ArmFrame::Status(s)) = protocol::decode_arm(&f[0], &ids()) else {
            panic!()
        };
        assert_eq!(s.status.code(), 0xC4);
        assert_eq!(e.joints_deg()[0], 0.0);
        e.clear_raised();
        e.set_silent(true);
        assert!(e.cycle(2_000_000).is_empty());
    }
}
