//! The Manus driver. [`Core`] is the pure state machine: frames and times (µs) in, at most one
//! reply per 0x37F out, no clock and no I/O, so it is tested frame by frame. [`ManusDriver`]
//! puts it on a bus: stepped in simulated time with the emulator (deterministic, one thread), or
//! serviced by a thread in wall time (a SocketCAN interface, or the emulator paced by the wall
//! clock). It implements the [`Arm`] trait the closed loop drives.
//!
//! Reply rule (in order): not ready (no status yet, or 0x82) → 0x370; zero frames owed after a
//! motion and the next frame is not the same motion box → all-zero motion frame; a latched
//! fault (error status, lost link, not re-armed) or a park request → 0x370; folding → the fold
//! frame; idle → all-zero motion frame in the configured box; a command → its velocities, zeroed
//! when it is older than the dead-man timeout, past its `motion_s`, blocked by a warning, not
//! yet confirmed by the arm's active box, or about to cross a soft limit.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::candump::CandumpWriter;
use super::emulator::{self, Emulator, EmulatorConfig};
use super::protocol::{
    self, ArmFrame, ControlBox, DecodeError, Frame, MotionBox, PcFrame, Status, StatusClass,
    Velocities,
};
use super::transport::{Link, MemoryBus, MemoryEnd, SocketCanTransport, Transport};
use super::{AxisMove, ManusConfig};
use crate::drivers::arm::{Arm, ArmState, JOINTS};

/// State of the reply slots.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkState {
    /// No 0x37F seen yet.
    Waiting,
    Up,
    /// No 0x37F for `link_timeout_s`.
    Lost,
}

/// A latched fault: motion is refused until [`Core::rearm`].
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// The arm reported an error status.
    ArmError(Status),
    /// The reply slots stopped for `after_s`.
    LinkLost { after_s: f64 },
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Fault::ArmError(s) => write!(f, "the arm reported {}", s.describe()),
            Fault::LinkLost { after_s } => {
                write!(f, "link lost: no 0x37F reply slot for {after_s:.3} s")
            }
        }
    }
}

/// Something the driver reports.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    LinkUp,
    LinkBack,
    Ready(Status),
    Fault(Fault),
    Warning(Status),
    DeadmanStop { age_s: f64 },
    FoldDone(ControlBox),
    FoldAborted(String),
    Rearmed,
    BadFrame(String),
    Transport(String),
}

impl std::fmt::Display for Event {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Event::LinkUp => write!(f, "link up: reply slots arriving"),
            Event::LinkBack => write!(
                f,
                "reply slots are back; motion stays refused until the driver is re-armed"
            ),
            Event::Ready(s) => write!(f, "arm ready: {}", s.describe()),
            Event::Fault(x) => write!(f, "FAULT, arm stopped: {x}"),
            Event::Warning(s) => write!(f, "warning, motion held: {}", s.describe()),
            Event::DeadmanStop { age_s } => {
                write!(f, "dead-man stop: no command for {age_s:.3} s")
            }
            Event::FoldDone(b) => write!(f, "{} finished", b.name()),
            Event::FoldAborted(why) => write!(f, "fold abandoned: {why}"),
            Event::Rearmed => write!(f, "re-armed"),
            Event::BadFrame(e) => write!(f, "ignored frame: {e}"),
            Event::Transport(e) => write!(f, "CAN transport: {e}"),
        }
    }
}

/// Counts of what crossed the bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    pub frames_in: u64,
    pub slots: u64,
    pub replies: u64,
    /// Frames with an unknown identifier (0x0D4/0x4D4, other nodes).
    pub unknown: u64,
    /// Known identifiers with the wrong length, extended or remote frames.
    pub malformed: u64,
    /// 0x360 without a preceding 0x350.
    pub orphan_axes: u64,
    pub warnings: u64,
    pub errors: u64,
    pub link_losses: u64,
    pub deadman_stops: u64,
    pub transport_errors: u64,
}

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

/// Everything the driver knows, for display and tests.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub link: LinkState,
    pub ready: bool,
    pub armed: bool,
    pub fault: Option<Fault>,
    pub status: Option<Status>,
    /// Joints in the program's frame, deg (from frames of box 4).
    pub joints_deg: Option<[f64; 6]>,
    /// Cartesian pose in the program's frame, mm and deg (from frames of box 1).
    pub cartesian: Option<[f64; 6]>,
    pub gripper_raw: Option<u16>,
    /// The last 0x350/0x360 pair as sent, whatever the box: (active box, six raw axes).
    pub raw_axes: Option<(u8, [i16; 6])>,
    /// Measured cycle, s (the configured one until measured).
    pub cycle_s: f64,
    pub last_reply: Option<PcFrame>,
    pub at_limit: bool,
    /// Parked: zeros sent, 0x370 in the last slot.
    pub parked: bool,
    pub counters: Counters,
    pub request: String,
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
    pub fn set_command(&mut self, command: Option<&str>, now_us: u64) {
        let label = command.unwrap_or("hold").to_string();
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
    pub fn rearm(&mut self, now_us: u64) -> Result<(), String> {
        if self.link != LinkState::Up {
            return Err(match self.link {
                LinkState::Waiting => "no reply slot (0x37F) seen yet".into(),
                _ => "the link is lost: no reply slots (0x37F)".into(),
            });
        }
        if let Some(s) = self.status
            && s.class == StatusClass::Error
        {
            return Err(format!("the arm still reports {}", s.describe()));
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

    /// The `Arm` view: joints in deg with J1 the base yaw (left negative). With only
    /// cartesian frames, the base yaw is estimated as -atan2(Y, X) (UML's labels: +X forward,
    /// +Y left [?]) and the other joints are 0.
    pub fn arm_state(&self) -> ArmState {
        let mut joints = [0.0; JOINTS];
        let joint = self.positions(MotionBox::Joint);
        let cart = self.positions(MotionBox::Cartesian);
        let prefer_cart = self.cfg.mode == MotionBox::Cartesian && cart.is_some();
        match (joint, cart) {
            (Some(j), _) if !prefer_cart => joints.copy_from_slice(&j),
            (_, Some(c)) => joints[0] = -c[1].atan2(c[0]).to_degrees(),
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
            cartesian: self.positions(MotionBox::Cartesian),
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

/// Where [`ManusDriver`] reports its events (default: `manus: ...` lines on stderr).
pub type Notifier = Box<dyn FnMut(&Event) + Send>;

fn stderr_notifier() -> Notifier {
    Box::new(|e| {
        use std::io::Write;
        let _ = writeln!(std::io::stderr().lock(), "manus: {e}");
    })
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The emulator and the driver in simulated time, one thread.
struct Stepped {
    core: Core,
    emu: Emulator,
    link: Link,
    arm_end: MemoryEnd,
    now_us: u64,
    next_cycle_us: u64,
    cycle_us: u64,
}

impl Stepped {
    fn advance_to(&mut self, end_us: u64) {
        while self.next_cycle_us <= end_us {
            self.now_us = self.next_cycle_us;
            self.next_cycle_us += self.cycle_us;
            let now = self.now_us;
            for f in self.emu.cycle(now) {
                let _ = self.arm_end.send(&f);
            }
            while let Ok(Some(f)) = self.link.recv(Duration::ZERO, || now) {
                if let Some(reply) = self.core.on_frame(&f, now)
                    && let Err(e) = self.link.send(&reply, now)
                {
                    self.core.transport_error(&e.to_string());
                }
            }
            while let Ok(Some(f)) = self.arm_end.recv(Duration::ZERO) {
                self.emu.receive(&f);
            }
            self.core.poll(now);
        }
        self.now_us = self.now_us.max(end_us);
        self.core.poll(self.now_us);
        if let Some(e) = self.link.log_error.take() {
            self.core.transport_error(&e);
        }
    }
}

/// Wall-clock time for the threaded driver: µs since start for the core, Unix µs for the log.
#[derive(Debug, Clone, Copy)]
struct Clock {
    start: Instant,
    unix_start_us: u64,
}

impl Clock {
    fn new() -> Clock {
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64);
        Clock {
            start: Instant::now(),
            unix_start_us: unix,
        }
    }
    fn us(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }
    fn unix_us(&self) -> u64 {
        self.unix_start_us + self.us()
    }
}

struct Threaded {
    core: Arc<Mutex<Core>>,
    quit: Arc<AtomicBool>,
    bus: Option<std::thread::JoinHandle<()>>,
    emu: Option<(Arc<Mutex<Emulator>>, std::thread::JoinHandle<()>)>,
    clock: Clock,
}

enum Inner {
    Stepped(Box<Stepped>),
    Threaded(Threaded),
}

/// The Manus driver on a bus.
pub struct ManusDriver {
    inner: Inner,
    notifier: Arc<Mutex<Notifier>>,
    shut: bool,
}

fn open_log(path: Option<&std::path::Path>, iface: &str) -> anyhow::Result<Option<CandumpWriter>> {
    path.map(|p| {
        CandumpWriter::create(p, iface)
            .map_err(|e| anyhow::anyhow!("--can-log {}: cannot create it: {e}", p.display()))
    })
    .transpose()
}

/// Interface name the emulator's frames carry in candump logs.
pub const EMULATOR_IFACE: &str = "emu0";

impl ManusDriver {
    /// The emulator on a memory bus, in simulated time: deterministic, no threads.
    pub fn emulated(
        cfg: ManusConfig,
        emu: EmulatorConfig,
        log: Option<&std::path::Path>,
    ) -> anyhow::Result<ManusDriver> {
        cfg.validate().map_err(anyhow::Error::msg)?;
        let cycle_us = (emu.cycle_s * 1e6).round().max(1.0) as u64;
        let (driver_end, arm_end) = MemoryBus::pair();
        let link = Link::new(Box::new(driver_end), open_log(log, EMULATOR_IFACE)?);
        Ok(ManusDriver {
            inner: Inner::Stepped(Box::new(Stepped {
                core: Core::new(cfg),
                emu: Emulator::new(emu),
                link,
                arm_end,
                now_us: 0,
                next_cycle_us: 0,
                cycle_us,
            })),
            notifier: Arc::new(Mutex::new(stderr_notifier())),
            shut: false,
        })
    }

    /// The emulator on a memory bus, paced by the wall clock (two threads).
    pub fn emulated_realtime(
        cfg: ManusConfig,
        emu: EmulatorConfig,
        log: Option<&std::path::Path>,
    ) -> anyhow::Result<ManusDriver> {
        cfg.validate().map_err(anyhow::Error::msg)?;
        let (driver_end, arm_end) = MemoryBus::pair();
        let log = open_log(log, EMULATOR_IFACE)?;
        let mut d = ManusDriver::threaded(cfg, Box::new(driver_end), log)?;
        let emu = Arc::new(Mutex::new(Emulator::new(emu)));
        if let Inner::Threaded(t) = &mut d.inner {
            let h = emulator::spawn_realtime(emu.clone(), arm_end, t.quit.clone())?;
            t.emu = Some((emu, h));
        }
        Ok(d)
    }

    /// A SocketCAN interface (250 kbit/s set by the user), in wall time.
    pub fn socketcan(
        cfg: ManusConfig,
        iface: &str,
        log: Option<&std::path::Path>,
    ) -> anyhow::Result<ManusDriver> {
        cfg.validate().map_err(anyhow::Error::msg)?;
        let t = SocketCanTransport::open(iface)?;
        let log = open_log(log, iface)?;
        ManusDriver::threaded(cfg, Box::new(t), log)
    }

    /// Any transport, serviced by a thread in wall time.
    pub fn threaded(
        cfg: ManusConfig,
        transport: Box<dyn Transport>,
        log: Option<CandumpWriter>,
    ) -> anyhow::Result<ManusDriver> {
        let core = Arc::new(Mutex::new(Core::new(cfg)));
        let quit = Arc::new(AtomicBool::new(false));
        let notifier = Arc::new(Mutex::new(stderr_notifier()));
        let clock = Clock::new();
        let mut link = Link::new(transport, log);
        let (c, q, n) = (core.clone(), quit.clone(), notifier.clone());
        let bus = std::thread::Builder::new()
            .name("manus-bus".into())
            .spawn(move || {
                while !q.load(Ordering::Relaxed) {
                    let got = link.recv(Duration::from_millis(2), || clock.unix_us());
                    let now = clock.us();
                    let failed = got.is_err();
                    let events = {
                        let mut core = lock(&c);
                        match got {
                            Ok(Some(f)) => {
                                if let Some(reply) = core.on_frame(&f, now)
                                    && let Err(e) = link.send(&reply, clock.unix_us())
                                {
                                    core.transport_error(&e.to_string());
                                }
                            }
                            Ok(None) => {}
                            Err(e) => core.transport_error(&e.to_string()),
                        }
                        if let Some(e) = link.log_error.take() {
                            core.transport_error(&e);
                        }
                        core.poll(now);
                        core.take_new_events()
                    };
                    if !events.is_empty() {
                        let mut notify = lock(&n);
                        for e in &events {
                            notify(e);
                        }
                    }
                    if failed {
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }
                link.flush();
            })?;
        Ok(ManusDriver {
            inner: Inner::Threaded(Threaded {
                core,
                quit,
                bus: Some(bus),
                emu: None,
                clock,
            }),
            notifier,
            shut: false,
        })
    }

    /// Where events go (replaces the stderr default).
    pub fn set_notifier(&mut self, notifier: Notifier) {
        *lock(&self.notifier) = notifier;
    }

    fn with_core<R>(&mut self, f: impl FnOnce(&mut Core, u64) -> R) -> R {
        match &mut self.inner {
            Inner::Stepped(s) => {
                let now = s.now_us;
                f(&mut s.core, now)
            }
            Inner::Threaded(t) => {
                let now = t.clock.us();
                f(&mut lock(&t.core), now)
            }
        }
    }

    fn notify_stepped(&mut self) {
        if let Inner::Stepped(s) = &mut self.inner {
            let events = s.core.take_new_events();
            let mut n = lock(&self.notifier);
            for e in &events {
                n(e);
            }
        }
    }

    /// Set the decoder command (see [`Core::set_command`]); does not advance time.
    pub fn set_command(&mut self, command: Option<&str>) {
        self.with_core(|c, now| c.set_command(command, now));
    }
    pub fn jog(&mut self, mode: MotionBox, axis: usize, speed: f64) {
        self.with_core(|c, now| c.set_jog(mode, axis, speed, now));
    }
    pub fn fold(&mut self, fold_in: bool) {
        self.with_core(|c, now| c.set_fold(fold_in, now));
    }
    pub fn park(&mut self) {
        self.with_core(|c, now| c.park(now));
    }
    /// Clear a latched fault (lost link or arm error) once the cause is gone.
    pub fn rearm(&mut self) -> Result<(), String> {
        let r = self.with_core(|c, now| c.rearm(now));
        self.notify_stepped();
        r
    }

    /// Let `seconds` pass: bus cycles in simulated time, or a sleep in wall time.
    pub fn advance(&mut self, seconds: f64) {
        let seconds = if seconds.is_finite() {
            seconds.clamp(0.0, 3600.0)
        } else {
            0.0
        };
        match &mut self.inner {
            Inner::Stepped(s) => {
                let end = s.now_us + (seconds * 1e6).round() as u64;
                s.advance_to(end);
            }
            Inner::Threaded(_) => std::thread::sleep(Duration::from_secs_f64(seconds)),
        }
        self.notify_stepped();
    }

    /// Advance one cycle at a time until `pred` holds or `timeout_s` passed; whether it held.
    pub fn wait_until(&mut self, timeout_s: f64, pred: impl Fn(&Report) -> bool) -> bool {
        let step = self.report().cycle_s.clamp(0.001, 0.1);
        let mut waited = 0.0;
        loop {
            if pred(&self.report()) {
                return true;
            }
            if waited >= timeout_s {
                return false;
            }
            self.advance(step);
            waited += step;
        }
    }

    /// Wait (up to `connect_timeout_s`) for the slots, the arm's ready status and the arm in
    /// the configured box; an error naming what is missing otherwise.
    pub fn settle(&mut self) -> anyhow::Result<()> {
        let (timeout, mode) =
            self.with_core(|c, _| (c.config().connect_timeout_s, c.config().mode));
        let want = mode.control_box();
        let ok = self.wait_until(timeout, |r| {
            r.fault.is_some() || (r.ready && r.status.and_then(|s| s.active()) == Some(want))
        });
        let r = self.report();
        if let Some(f) = r.fault {
            anyhow::bail!("Manus arm: {f}");
        }
        if !ok {
            anyhow::bail!("{}", not_settled(&r, timeout, want));
        }
        Ok(())
    }

    /// Wait only for the first reply slot (bring-up commands that do not need a mode).
    pub fn connect(&mut self) -> anyhow::Result<()> {
        let timeout = self.with_core(|c, _| c.config().connect_timeout_s);
        if !self.wait_until(timeout, |r| r.link == LinkState::Up && r.status.is_some()) {
            anyhow::bail!(
                "{}",
                not_settled(&self.report(), timeout, ControlBox::NoMotion)
            );
        }
        Ok(())
    }

    pub fn report(&self) -> Report {
        match &self.inner {
            Inner::Stepped(s) => s.core.report(),
            Inner::Threaded(t) => lock(&t.core).report(),
        }
    }

    /// Every event so far.
    pub fn events(&self) -> Vec<Event> {
        match &self.inner {
            Inner::Stepped(s) => s.core.events().to_vec(),
            Inner::Threaded(t) => lock(&t.core).events().to_vec(),
        }
    }

    /// Simulated time, s (stepped), or seconds since start (threaded).
    pub fn now_s(&self) -> f64 {
        match &self.inner {
            Inner::Stepped(s) => s.now_us as f64 * 1e-6,
            Inner::Threaded(t) => t.clock.us() as f64 * 1e-6,
        }
    }

    /// Run `f` on the emulator, when there is one.
    pub fn with_emulator<R>(&mut self, f: impl FnOnce(&mut Emulator) -> R) -> Option<R> {
        match &mut self.inner {
            Inner::Stepped(s) => Some(f(&mut s.emu)),
            Inner::Threaded(t) => t.emu.as_ref().map(|(e, _)| f(&mut lock(e))),
        }
    }

    /// Park (zeros, then 0x370) and wait for it, up to `stop_frames + 3` cycles (at least
    /// 0.5 s); whether the arm got the stop frames.
    pub fn stop_and_wait(&mut self) -> bool {
        self.park();
        let r = self.report();
        if r.link == LinkState::Waiting {
            // Nothing was ever sent: nothing to stop.
            return true;
        }
        let frames = self.with_core(|c, _| c.config().stop_frames);
        let timeout = (f64::from(frames + 3) * r.cycle_s).max(0.5);
        let ok = r.link == LinkState::Up && self.wait_until(timeout, |r| r.parked);
        if !ok {
            let mut n = lock(&self.notifier);
            n(&Event::Transport(
                "could not confirm the stop: no reply slots to send it in (use the arm's \
                 emergency stop)"
                    .into(),
            ));
        }
        ok
    }

    /// Stop, then end the bus thread (idempotent; drop calls it).
    pub fn shutdown(&mut self) {
        if self.shut {
            return;
        }
        self.shut = true;
        self.stop_and_wait();
        if let Inner::Threaded(t) = &mut self.inner {
            t.quit.store(true, Ordering::Relaxed);
            if let Some(h) = t.bus.take() {
                let _ = h.join();
            }
            if let Some((_, h)) = t.emu.take() {
                let _ = h.join();
            }
        }
        if let Inner::Stepped(s) = &mut self.inner {
            s.link.flush();
        }
    }
}

fn not_settled(r: &Report, timeout: f64, want: ControlBox) -> String {
    match (r.link, r.status) {
        (LinkState::Waiting, _) | (LinkState::Lost, _) => format!(
            "no Manus reply slot (0x37F) within {timeout} s: is the arm powered and is the \
             interface at 250 kbit/s (ip link set IFACE type can bitrate 250000)?"
        ),
        (_, None) => format!("no status frame (0x350) within {timeout} s"),
        (_, Some(s)) if !r.ready => {
            format!(
                "the arm did not get ready within {timeout} s (status {})",
                s.describe()
            )
        }
        (_, Some(s)) => format!(
            "the arm did not enter the {} box within {timeout} s (status {}; if it is folded, run \
             `culturesim arm ... fold-out` first)",
            want.name(),
            s.describe()
        ),
    }
}

impl Drop for ManusDriver {
    fn drop(&mut self) {
        self.shutdown();
    }
}

impl Arm for ManusDriver {
    fn fault(&self) -> Option<String> {
        self.report().fault.map(|f| f.to_string())
    }

    /// Stepped: set the command and run `duration_s` of bus cycles. Threaded: set it and return
    /// the latest state at once (the bus thread does the rest).
    fn command(&mut self, command: Option<&str>, duration_s: f64) -> ArmState {
        self.set_command(command);
        if matches!(self.inner, Inner::Stepped(_)) {
            self.advance(duration_s);
        }
        self.state()
    }

    fn stop(&mut self) {
        self.stop_and_wait();
    }

    fn state(&self) -> ArmState {
        match &self.inner {
            Inner::Stepped(s) => s.core.arm_state(),
            Inner::Threaded(t) => lock(&t.core).arm_state(),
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
        c.set_command(Some("left"), 0);
        assert_eq!(cycle(&mut c, 0, 0x80, 0x02, 0), PcFrame::NoMotion); // 0x82 initialising
        assert_eq!(cycle(&mut c, 60, 0x80, 0x03, 0), joint(0)); // ready, box 0: ask for joint
        assert_eq!(cycle(&mut c, 120, 0x04, 0x00, 0), joint(-2)); // joint box confirmed: 10 deg/s
        assert_eq!(c.arm_state().joints_deg[0], 0.0);
        assert_eq!(cycle(&mut c, 180, 0x04, 0x00, -6), joint(-2));
        assert!((c.arm_state().joints_deg[0] + 0.6).abs() < 1e-9);
        c.set_command(Some("right"), 190_000);
        assert_eq!(cycle(&mut c, 240, 0x04, 0x00, -12), joint(2));
        c.set_command(None, 250_000);
        assert_eq!(cycle(&mut c, 300, 0x04, 0x00, -6), joint(0));
        assert_eq!(c.report().counters.replies, 6);
    }

    #[test]
    fn soft_limit_zeroes_the_axis_before_it_crosses() {
        let mut c = Core::new(cfg());
        c.set_command(Some("left"), 0);
        cycle(&mut c, 0, 0x04, 0x00, -890); // -89.0 deg; -89.6 next: fine
        c.set_command(Some("left"), 50_000);
        assert_eq!(cycle(&mut c, 60, 0x04, 0x00, -896), joint(0));
        assert!(c.arm_state().at_limit);
        c.set_command(Some("right"), 100_000);
        assert_eq!(cycle(&mut c, 120, 0x04, 0x00, -896), joint(2));
        assert!(!c.arm_state().at_limit);
    }

    #[test]
    fn an_error_status_stops_and_latches_until_rearmed() {
        let mut c = Core::new(cfg());
        c.set_command(Some("right"), 0);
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
        assert!(c.rearm(420_000).unwrap_err().contains("still reports"));
        c.set_command(Some("right"), 430_000);
        assert_eq!(cycle(&mut c, 480, 0x04, 0x00, 0), PcFrame::NoMotion);
        c.rearm(490_000).unwrap();
        c.set_command(Some("right"), 500_000);
        assert_eq!(cycle(&mut c, 540, 0x04, 0x00, 0), joint(2));
        assert_eq!(c.report().counters.errors, 1);
    }

    #[test]
    fn a_warning_holds_the_command_until_a_different_one() {
        let mut c = Core::new(cfg());
        c.set_command(Some("left"), 0);
        cycle(&mut c, 0, 0x04, 0x00, 0);
        assert_eq!(cycle(&mut c, 60, 0x44, 0x04, 0), joint(0)); // 0x44 base at max rotation
        assert!(c.arm_state().at_limit);
        c.set_command(Some("left"), 100_000);
        assert_eq!(cycle(&mut c, 120, 0x04, 0x00, 0), joint(0));
        c.set_command(Some("right"), 150_000);
        assert_eq!(cycle(&mut c, 180, 0x04, 0x00, 0), joint(2));
    }

    #[test]
    fn dead_man_zeroes_motion_after_the_timeout() {
        let mut c = Core::new(cfg());
        c.set_command(Some("left"), 0);
        cycle(&mut c, 0, 0x04, 0x00, 0);
        assert_eq!(cycle(&mut c, 480, 0x04, 0x00, 0), joint(-2));
        assert_eq!(cycle(&mut c, 540, 0x04, 0x00, 0), joint(0)); // 0.54 s > 0.5 s
        assert_eq!(c.report().counters.deadman_stops, 1);
        c.set_command(Some("left"), 550_000);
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
        c.set_command(Some("left"), 0);
        cycle(&mut c, 0, 0x04, 0x00, 0);
        assert_eq!(cycle(&mut c, 60, 0x04, 0x00, 0), joint(-2));
        c.poll(600_000);
        assert_eq!(c.report().link, LinkState::Lost);
        assert!(c.rearm(600_000).is_err());
        c.set_command(Some("left"), 610_000);
        // Back: the arm still has -2 latched, so zeros first, then 0x370.
        assert_eq!(cycle(&mut c, 620, 0x04, 0x00, 0), joint(0));
        c.set_command(Some("left"), 630_000);
        for k in 0..5 {
            let r = cycle(&mut c, 680 + k * 60, 0x04, 0x00, 0);
            assert!(r == joint(0) || r == PcFrame::NoMotion, "{r:?}");
        }
        c.rearm(1_000_000).unwrap();
        c.set_command(Some("left"), 1_000_000);
        assert_eq!(cycle(&mut c, 1020, 0x04, 0x00, 0), joint(-2));
    }
}
