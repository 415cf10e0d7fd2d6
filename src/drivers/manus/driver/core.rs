//! [`Core`], the Manus driver's pure state machine: frames and times (µs) in, at most one reply
//! per 0x37F out, no clock and no I/O. It keeps the link state, the latched fault, the decoded
//! positions and the counters, and composes each reply by the rule in the parent module's doc.
//! Its tests feed hand-built frames, one cycle at a time.

use super::{Counters, Event, Fault, LinkState, Report};
use crate::drivers::arm::{ArmState, JOINTS};
use crate::drivers::manus::error::RearmError;
use crate::drivers::manus::protocol::{
    self, ArmFrame, CartesianPose, ControlBox, DecodeError, Frame, MotionBox, PcFrame, Status,
    StatusClass, Velocities,
};
use crate::drivers::manus::{AxisMove, ManusConfig};
use crate::scene::ArmCommand;

/// What the driver is asked to do.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Request {
    /// Zero velocities in the configured box.
    Hold,
    /// Velocities (program frame, mm/s or deg/s) in `mode`.
    Move {
        mode: MotionBox,
        speeds: [f64; 6],
    },
    Fold(ControlBox),
    /// Zeros, then 0x370.
    Park,
}

/// Events kept for [`Core::events`] (older ones are dropped, counted in `events_dropped`).
const EVENT_HISTORY: usize = 1000;
/// Bad frames reported one by one before only counting.
const BAD_FRAMES_REPORTED: u64 = 5;

/// The driver's state machine.
#[derive(Debug, Clone)]
pub struct Core {
    cfg: ManusConfig,
    link: LinkState,
    last_slot_us: Option<u64>,
    cycle_est_s: f64,
    fault: Option<Fault>,
    ready: bool,
    status: Option<Status>,
    pending_low: Option<(u8, [i16; 3])>,
    joints_raw: Option<[i16; 6]>,
    cart_raw: Option<[i16; 6]>,
    gripper: Option<u16>,
    raw_axes: Option<(u8, [i16; 6])>,
    request: Request,
    label: String,
    since_us: u64,
    refresh_us: u64,
    blocked: bool,
    deadman_tripped: bool,
    zeros_owed: u32,
    last_motion_box: MotionBox,
    last_reply: Option<PcFrame>,
    at_limit: bool,
    last_warning: Option<u8>,
    counters: Counters,
    events: Vec<Event>,
    events_dropped: usize,
    unread: usize,
}

impl Core {
    pub fn new(cfg: ManusConfig) -> Core {
        Core {
            cycle_est_s: cfg.cycle_s,
            last_motion_box: cfg.mode,
            link: LinkState::Waiting,
            last_slot_us: None,
            fault: None,
            ready: false,
            status: None,
            pending_low: None,
            joints_raw: None,
            cart_raw: None,
            gripper: None,
            raw_axes: None,
            request: Request::Hold,
            label: "hold".into(),
            since_us: 0,
            refresh_us: 0,
            blocked: false,
            deadman_tripped: false,
            zeros_owed: 0,
            last_reply: None,
            at_limit: false,
            last_warning: None,
            counters: Counters::default(),
            events: Vec::new(),
            events_dropped: 0,
            unread: 0,
            cfg,
        }
    }

    pub fn config(&self) -> &ManusConfig {
        &self.cfg
    }

    fn event(&mut self, e: Event) {
        if self.events.len() >= EVENT_HISTORY {
            self.events.remove(0);
            self.events_dropped += 1;
            self.unread = self.unread.saturating_sub(1);
        }
        self.events.push(e);
        self.unread += 1;
    }

    /// Every event kept so far.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// Events since the last call.
    pub fn take_new_events(&mut self) -> Vec<Event> {
        let n = self.unread.min(self.events.len());
        self.unread = 0;
        self.events[self.events.len() - n..].to_vec()
    }

    // ---- commands ----

    /// A decoder command ("left", "right", "up", "down"; anything else, or none, holds).
    pub fn set_command(&mut self, command: Option<ArmCommand>, now_us: u64) {
        let label = command.unwrap_or(ArmCommand::Hold).name().to_string();
        let request = match self.cfg.command_move(command) {
            Some(AxisMove { axis, speed }) => {
                let mut speeds = [0.0; 6];
                speeds[axis] = speed;
                Request::Move {
                    mode: self.cfg.mode,
                    speeds,
                }
            }
            None => Request::Hold,
        };
        self.set_request(request, label, now_us);
    }

    /// Move `axis` (0-5) of `mode` at `speed` (program frame, mm/s or deg/s); refresh it more
    /// often than the dead-man timeout to keep moving.
    pub fn set_jog(&mut self, mode: MotionBox, axis: usize, speed: f64, now_us: u64) {
        let mut speeds = [0.0; 6];
        if let Some(s) = speeds.get_mut(axis) {
            *s = if speed.is_finite() { speed } else { 0.0 };
        }
        self.set_request(
            Request::Move { mode, speeds },
            format!(
                "jog {} {speed}",
                mode.axis_names().get(axis).unwrap_or(&"?")
            ),
            now_us,
        );
    }

    /// Hold 0x375 (out) or 0x376 (in) until the arm reports 0x81 / 0x80.
    pub fn set_fold(&mut self, fold_in: bool, now_us: u64) {
        let b = if fold_in {
            ControlBox::FoldIn
        } else {
            ControlBox::FoldOut
        };
        self.set_request(Request::Fold(b), b.name().to_string(), now_us);
    }

    /// Zeros, then 0x370 in every slot.
    pub fn park(&mut self, now_us: u64) {
        self.set_request(Request::Park, "park".into(), now_us);
    }

    fn set_request(&mut self, request: Request, label: String, now_us: u64) {
        if label != self.label
            || std::mem::discriminant(&request) != std::mem::discriminant(&self.request)
        {
            self.blocked = false;
            self.since_us = now_us;
        }
        self.request = request;
        self.label = label;
        self.refresh_us = now_us;
        self.deadman_tripped = false;
    }

    /// Clear a latched fault: only with the slots arriving and no error status showing.
    pub fn rearm(&mut self, now_us: u64) -> Result<(), RearmError> {
        match self.link {
            LinkState::Up => {}
            LinkState::Waiting => return Err(RearmError::NoSlotYet),
            LinkState::Lost => return Err(RearmError::LinkLost),
        }
        if let Some(s) = self.status
            && s.class == StatusClass::Error
        {
            return Err(RearmError::ArmStillReports(s));
        }
        self.fault = None;
        self.blocked = false;
        self.set_request(Request::Hold, "hold".into(), now_us);
        self.event(Event::Rearmed);
        Ok(())
    }

    // ---- frames ----

    /// One frame from the bus at `now_us`; the reply to send when it is a 0x37F.
    pub fn on_frame(&mut self, f: &Frame, now_us: u64) -> Option<Frame> {
        self.counters.frames_in += 1;
        match protocol::decode_arm(f, &self.cfg.ids) {
            Err(e) => {
                let n = match e {
                    DecodeError::UnknownId(_) => {
                        self.counters.unknown += 1;
                        self.counters.unknown
                    }
                    _ => {
                        self.counters.malformed += 1;
                        self.counters.malformed
                    }
                };
                if n <= BAD_FRAMES_REPORTED {
                    self.event(Event::BadFrame(format!("{e} ({f:?})")));
                }
                None
            }
            Ok(ArmFrame::Status(s)) => {
                self.pending_low = Some((s.status.active_box, s.axes));
                self.on_status(s.status, now_us);
                None
            }
            Ok(ArmFrame::Axes(a)) => {
                self.gripper = Some(a.gripper);
                match self.pending_low.take() {
                    Some((b, lo)) => {
                        let all = [lo[0], lo[1], lo[2], a.axes[0], a.axes[1], a.axes[2]];
                        self.raw_axes = Some((b, all));
                        match ControlBox::from_number(b) {
                            Some(ControlBox::Cartesian) => self.cart_raw = Some(all),
                            Some(ControlBox::Joint) => self.joints_raw = Some(all),
                            // Positions of other boxes are undefined (UML): not used.
                            _ => {}
                        }
                    }
                    None => self.counters.orphan_axes += 1,
                }
                None
            }
            Ok(ArmFrame::Slot) => Some(self.on_slot(now_us)),
        }
    }

    fn on_status(&mut self, s: Status, now_us: u64) {
        self.status = Some(s);
        if !self.ready
            && s.class != StatusClass::Error
            && !s.is(StatusClass::Message, protocol::MSG_GRIPPER_READY)
        {
            self.ready = true;
            self.event(Event::Ready(s));
        }
        match s.class {
            StatusClass::Error => {
                if self.fault != Some(Fault::ArmError(s)) {
                    self.counters.errors += 1;
                    self.fault = Some(Fault::ArmError(s));
                    self.event(Event::Fault(Fault::ArmError(s)));
                }
                self.set_request(Request::Park, "park".into(), now_us);
            }
            StatusClass::Warning => {
                if self.last_warning != Some(s.code()) {
                    self.counters.warnings += 1;
                    self.event(Event::Warning(s));
                }
                match self.request {
                    Request::Move { speeds, .. } if speeds.iter().any(|v| *v != 0.0) => {
                        self.blocked = true;
                    }
                    Request::Fold(_) if s.message == protocol::WARN_WRONG_AREA => {
                        self.event(Event::FoldAborted(s.describe()));
                        self.set_request(Request::Park, "park".into(), now_us);
                    }
                    _ => {}
                }
            }
            StatusClass::Message => {
                if let Request::Fold(b) = self.request {
                    let done = match b {
                        ControlBox::FoldIn => protocol::MSG_FOLDED,
                        _ => protocol::MSG_UNFOLDED,
                    };
                    if s.message == done {
                        self.event(Event::FoldDone(b));
                        self.set_request(Request::Park, "park".into(), now_us);
                    }
                }
            }
            StatusClass::Ok => {}
        }
        self.last_warning = (s.class == StatusClass::Warning).then(|| s.code());
    }

    fn on_slot(&mut self, now_us: u64) -> Frame {
        self.counters.slots += 1;
        if let Some(last) = self.last_slot_us {
            let dt = now_us.saturating_sub(last) as f64 * 1e-6;
            if dt > 0.0 && dt < self.cfg.link_timeout_s {
                self.cycle_est_s = 0.8 * self.cycle_est_s + 0.2 * dt;
            }
        }
        self.poll(now_us);
        self.last_slot_us = Some(now_us);
        match self.link {
            LinkState::Waiting => self.event(Event::LinkUp),
            LinkState::Lost => self.event(Event::LinkBack),
            LinkState::Up => {}
        }
        self.link = LinkState::Up;
        let reply = self.compose(now_us);
        self.last_reply = Some(reply);
        self.counters.replies += 1;
        protocol::encode_pc(&reply, &self.cfg.ids)
    }

    /// Check the timers at `now_us` (call it at least once a cycle, frames or not).
    pub fn poll(&mut self, now_us: u64) {
        if self.link == LinkState::Up
            && let Some(last) = self.last_slot_us
        {
            let silent_s = now_us.saturating_sub(last) as f64 * 1e-6;
            if silent_s > self.cfg.link_timeout_s {
                self.link = LinkState::Lost;
                self.counters.link_losses += 1;
                let f = Fault::LinkLost { after_s: silent_s };
                if !matches!(self.fault, Some(Fault::ArmError(_))) {
                    self.fault = Some(f.clone());
                }
                self.event(Event::Fault(f));
                // Pending commands are dropped.
                self.set_request(Request::Park, "park".into(), now_us);
            }
        }
        if let Request::Fold(b) = self.request {
            let t = now_us.saturating_sub(self.since_us) as f64 * 1e-6;
            if t > self.cfg.fold_timeout_s {
                self.event(Event::FoldAborted(format!(
                    "{} not finished after {:.1} s",
                    b.name(),
                    t
                )));
                self.set_request(Request::Park, "park".into(), now_us);
            }
        }
    }

    /// Record a transport failure (reported at the first and then every 100th).
    pub fn transport_error(&mut self, e: &str) {
        self.counters.transport_errors += 1;
        if self.counters.transport_errors % 100 == 1 {
            self.event(Event::Transport(format!(
                "{e} ({} so far)",
                self.counters.transport_errors
            )));
        }
    }

    fn compose(&mut self, now_us: u64) -> PcFrame {
        self.at_limit = false;
        let desired = self.desired(now_us);
        if self.zeros_owed > 0 {
            let same_box =
                matches!(desired.velocities(), Some((m, _)) if m == self.last_motion_box);
            if !same_box {
                self.zeros_owed -= 1;
                return PcFrame::motion(self.last_motion_box, Velocities::ZERO);
            }
        }
        if let Some((m, v)) = desired.velocities() {
            self.last_motion_box = m;
            if v.is_zero() {
                self.zeros_owed = self.zeros_owed.saturating_sub(1);
            } else {
                self.zeros_owed = self.cfg.stop_frames;
            }
        }
        desired
    }

    fn desired(&mut self, now_us: u64) -> PcFrame {
        if !self.ready || self.fault.is_some() || self.link == LinkState::Lost {
            return PcFrame::NoMotion;
        }
        match self.request {
            Request::Park => PcFrame::NoMotion,
            Request::Fold(b) => {
                if b == ControlBox::FoldIn {
                    PcFrame::FoldIn
                } else {
                    PcFrame::FoldOut
                }
            }
            Request::Hold => PcFrame::motion(self.cfg.mode, Velocities::ZERO),
            Request::Move { mode, speeds } => {
                let zero = PcFrame::motion(mode, Velocities::ZERO);
                let age_s = now_us.saturating_sub(self.refresh_us) as f64 * 1e-6;
                if age_s > self.cfg.deadman_s {
                    if !self.deadman_tripped {
                        self.deadman_tripped = true;
                        self.counters.deadman_stops += 1;
                        self.event(Event::DeadmanStop { age_s });
                    }
                    return zero;
                }
                if let Some(m) = self.cfg.motion_s
                    && now_us.saturating_sub(self.since_us) as f64 * 1e-6 > m
                {
                    return zero;
                }
                if self.blocked {
                    self.at_limit = true;
                    return zero;
                }
                let confirmed = self.status.and_then(|s| s.active()) == Some(mode.control_box());
                if !confirmed {
                    return zero;
                }
                let Some(pos) = self.positions(mode) else {
                    return zero;
                };
                let mut v = Velocities::ZERO;
                for i in 0..6 {
                    if speeds[i] == 0.0 {
                        continue;
                    }
                    let unit = self.cfg.unit(mode, i);
                    let sign = self.cfg.axis_signs[i];
                    let units =
                        protocol::speed_units(speeds[i] * sign, unit, self.cfg.ceiling(mode, i));
                    let rate = protocol::units_speed(units, unit) * sign;
                    let (lo, hi) = match mode {
                        MotionBox::Joint => self.cfg.joint_limits_deg[i],
                        MotionBox::Cartesian => self.cfg.cart_limits[i],
                    };
                    let next = pos[i] + rate * self.cycle_est_s;
                    if (rate > 0.0 && next > hi) || (rate < 0.0 && next < lo) {
                        self.at_limit = true;
                        continue;
                    }
                    v.axes[i] = units;
                }
                PcFrame::motion(mode, v)
            }
        }
    }

    /// Positions of `mode` in the program's frame (signs applied, angles wrapped).
    pub fn positions(&self, mode: MotionBox) -> Option<[f64; 6]> {
        let raw = match mode {
            MotionBox::Joint => self.joints_raw?,
            MotionBox::Cartesian => self.cart_raw?,
        };
        let mut p = [0.0; 6];
        for i in 0..6 {
            let mut v = protocol::position_si(mode, i, raw[i]);
            if self.cfg.wrap_angles && !mode.is_linear(i) {
                v = protocol::wrap_deg(v);
            }
            p[i] = v * self.cfg.axis_signs[i];
        }
        Some(p)
    }

    /// The cartesian pose in the program's frame (from frames of box 1).
    pub fn cartesian(&self) -> Option<CartesianPose> {
        self.positions(MotionBox::Cartesian)
            .map(CartesianPose::from_axes)
    }

    /// The `Arm` view: joints in deg with J1 the base yaw (left negative). With only
    /// cartesian frames, the base yaw is estimated from the position's bearing (see
    /// [`CartesianPose::base_yaw_deg`]) and the other joints are 0.
    pub fn arm_state(&self) -> ArmState {
        let mut joints = [0.0; JOINTS];
        let joint = self.positions(MotionBox::Joint);
        let cart = self.cartesian();
        let prefer_cart = self.cfg.mode == MotionBox::Cartesian && cart.is_some();
        match (joint, cart) {
            (Some(j), _) if !prefer_cart => joints.copy_from_slice(&j),
            (_, Some(c)) => joints[0] = c.base_yaw_deg(),
            _ => {}
        }
        ArmState {
            joints_deg: joints,
            at_limit: self.at_limit,
        }
    }

    pub fn report(&self) -> Report {
        Report {
            link: self.link,
            ready: self.ready,
            armed: self.fault.is_none(),
            fault: self.fault.clone(),
            status: self.status,
            joints_deg: self.positions(MotionBox::Joint),
            cartesian: self.cartesian(),
            gripper_raw: self.gripper,
            raw_axes: self.raw_axes,
            cycle_s: self.cycle_est_s,
            last_reply: self.last_reply,
            at_limit: self.at_limit,
            parked: self.request == Request::Park
                && self.zeros_owed == 0
                && self.last_reply == Some(PcFrame::NoMotion),
            counters: self.counters,
            request: self.label.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    //! Frame-by-frame tests of the core against hand-built frames (no emulator).
    use super::*;
    use crate::scene::Arm as ArmScene;

    fn cfg() -> ManusConfig {
        ManusConfig::from_scene(&ArmScene::default())
    }

    fn status(b0: u8, b1: u8, axes: [i16; 3]) -> Frame {
        let [a, b] = axes[0].to_be_bytes();
        let [c, d] = axes[1].to_be_bytes();
        let [e, f] = axes[2].to_be_bytes();
        Frame::new(0x350, &[b0, b1, a, b, c, d, e, f]).unwrap()
    }
    fn axes() -> Frame {
        Frame::new(0x360, &[0, 0, 0, 0, 0, 0, 0x9C, 0x40]).unwrap()
    }
    fn slot() -> Frame {
        Frame::new(0x37F, &[]).unwrap()
    }

    /// One arm cycle at `t` ms with status byte 0/1 and J1 raw; the reply decoded.
    fn cycle(core: &mut Core, t_ms: u64, b0: u8, b1: u8, j1: i16) -> PcFrame {
        let t = t_ms * 1000;
        assert!(core.on_frame(&status(b0, b1, [j1, 0, 0]), t).is_none());
        assert!(core.on_frame(&axes(), t).is_none());
        let r = core.on_frame(&slot(), t).expect("a reply to every 0x37F");
        protocol::decode_pc(&r, &protocol::Ids::default()).unwrap()
    }

    fn joint(j1: i8) -> PcFrame {
        PcFrame::Joint(Velocities {
            axes: [j1, 0, 0, 0, 0, 0],
            ..Velocities::ZERO
        })
    }

    #[test]
    fn no_motion_until_ready_then_the_mode_with_zeros_then_motion_once_confirmed() {
        let mut c = Core::new(cfg());
        c.set_command(Some(ArmCommand::Left), 0);
        assert_eq!(cycle(&mut c, 0, 0x80, 0x02, 0), PcFrame::NoMotion); // 0x82 initialising
        assert_eq!(cycle(&mut c, 60, 0x80, 0x03, 0), joint(0)); // ready, box 0: ask for joint
        assert_eq!(cycle(&mut c, 120, 0x04, 0x00, 0), joint(-2)); // joint box confirmed: 10 deg/s
        assert_eq!(c.arm_state().joints_deg[0], 0.0);
        assert_eq!(cycle(&mut c, 180, 0x04, 0x00, -6), joint(-2));
        assert!((c.arm_state().joints_deg[0] + 0.6).abs() < 1e-9);
        c.set_command(Some(ArmCommand::Right), 190_000);
        assert_eq!(cycle(&mut c, 240, 0x04, 0x00, -12), joint(2));
        c.set_command(None, 250_000);
        assert_eq!(cycle(&mut c, 300, 0x04, 0x00, -6), joint(0));
        assert_eq!(c.report().counters.replies, 6);
    }

    #[test]
    fn soft_limit_zeroes_the_axis_before_it_crosses() {
        let mut c = Core::new(cfg());
        c.set_command(Some(ArmCommand::Left), 0);
        cycle(&mut c, 0, 0x04, 0x00, -890); // -89.0 deg; -89.6 next: fine
        c.set_command(Some(ArmCommand::Left), 50_000);
        assert_eq!(cycle(&mut c, 60, 0x04, 0x00, -896), joint(0));
        assert!(c.arm_state().at_limit);
        c.set_command(Some(ArmCommand::Right), 100_000);
        assert_eq!(cycle(&mut c, 120, 0x04, 0x00, -896), joint(2));
        assert!(!c.arm_state().at_limit);
    }

    #[test]
    fn an_error_status_stops_and_latches_until_rearmed() {
        let mut c = Core::new(cfg());
        c.set_command(Some(ArmCommand::Right), 0);
        cycle(&mut c, 0, 0x04, 0x00, 0);
        assert_eq!(cycle(&mut c, 60, 0x04, 0x00, 0), joint(2));
        // Error 0xC4 in joint box: zeros (stop_frames = 3), then 0x370.
        let replies: Vec<PcFrame> = (2..7)
            .map(|k| cycle(&mut c, k * 60, 0xC4, 0x04, 0))
            .collect();
        assert_eq!(
            replies,
            vec![
                joint(0),
                joint(0),
                joint(0),
                PcFrame::NoMotion,
                PcFrame::NoMotion
            ]
        );
        assert!(matches!(c.report().fault, Some(Fault::ArmError(_))));
        assert!(
            c.rearm(420_000)
                .unwrap_err()
                .to_string()
                .contains("still reports")
        );
        c.set_command(Some(ArmCommand::Right), 430_000);
        assert_eq!(cycle(&mut c, 480, 0x04, 0x00, 0), PcFrame::NoMotion);
        c.rearm(490_000).unwrap();
        c.set_command(Some(ArmCommand::Right), 500_000);
        assert_eq!(cycle(&mut c, 540, 0x04, 0x00, 0), joint(2));
        assert_eq!(c.report().counters.errors, 1);
    }

    #[test]
    fn a_warning_holds_the_command_until_a_different_one() {
        let mut c = Core::new(cfg());
        c.set_command(Some(ArmCommand::Left), 0);
        cycle(&mut c, 0, 0x04, 0x00, 0);
        assert_eq!(cycle(&mut c, 60, 0x44, 0x04, 0), joint(0)); // 0x44 base at max rotation
        assert!(c.arm_state().at_limit);
        c.set_command(Some(ArmCommand::Left), 100_000);
        assert_eq!(cycle(&mut c, 120, 0x04, 0x00, 0), joint(0));
        c.set_command(Some(ArmCommand::Right), 150_000);
        assert_eq!(cycle(&mut c, 180, 0x04, 0x00, 0), joint(2));
    }

    #[test]
    fn dead_man_zeroes_motion_after_the_timeout() {
        let mut c = Core::new(cfg());
        c.set_command(Some(ArmCommand::Left), 0);
        cycle(&mut c, 0, 0x04, 0x00, 0);
        assert_eq!(cycle(&mut c, 480, 0x04, 0x00, 0), joint(-2));
        assert_eq!(cycle(&mut c, 540, 0x04, 0x00, 0), joint(0)); // 0.54 s > 0.5 s
        assert_eq!(c.report().counters.deadman_stops, 1);
        c.set_command(Some(ArmCommand::Left), 550_000);
        assert_eq!(cycle(&mut c, 600, 0x04, 0x00, 0), joint(-2));
    }

    #[test]
    fn garbage_is_counted_and_ignored() {
        let mut c = Core::new(cfg());
        for f in [
            Frame::new(0x350, &[1, 2, 3]).unwrap(),
            Frame::new(0x360, &[]).unwrap(),
            Frame::new(0x0D4, &[0xFF]).unwrap(),
            Frame::with_flags(0x37F, false, true, &[], 0).unwrap(),
            Frame::with_flags(0x350, true, false, &[0; 8], 8).unwrap(),
            axes(), // no 0x350 before it
        ] {
            assert!(c.on_frame(&f, 0).is_none());
        }
        let r = c.report();
        assert_eq!(
            (
                r.counters.malformed,
                r.counters.unknown,
                r.counters.orphan_axes
            ),
            (4, 1, 1)
        );
        assert_eq!(r.counters.replies, 0);
        assert_eq!(
            cycle(&mut c, 60, 0x00, 0x00, 0),
            PcFrame::Joint(Velocities::ZERO)
        );
    }

    #[test]
    fn a_lost_link_refuses_motion_until_slots_return_and_rearm() {
        let mut c = Core::new(cfg());
        c.set_command(Some(ArmCommand::Left), 0);
        cycle(&mut c, 0, 0x04, 0x00, 0);
        assert_eq!(cycle(&mut c, 60, 0x04, 0x00, 0), joint(-2));
        c.poll(600_000);
        assert_eq!(c.report().link, LinkState::Lost);
        assert!(c.rearm(600_000).is_err());
        c.set_command(Some(ArmCommand::Left), 610_000);
        // Back: the arm still has -2 latched, so zeros first, then 0x370.
        assert_eq!(cycle(&mut c, 620, 0x04, 0x00, 0), joint(0));
        c.set_command(Some(ArmCommand::Left), 630_000);
        for k in 0..5 {
            let r = cycle(&mut c, 680 + k * 60, 0x04, 0x00, 0);
            assert!(r == joint(0) || r == PcFrame::NoMotion, "{r:?}");
        }
        c.rearm(1_000_000).unwrap();
        c.set_command(Some(ArmCommand::Left), 1_000_000);
        assert_eq!(cycle(&mut c, 1020, 0x04, 0x00, 0), joint(-2));
    }
}
