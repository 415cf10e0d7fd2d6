//! The Manus driver. [`Core`] (in `core`) is the pure state machine: frames and times (µs) in,
//! at most one reply per 0x37F out, no clock and no I/O, so it is tested frame by frame.
//! [`ManusDriver`]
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
//!
//! Files: `core` (the state machine and its frame-by-frame tests), `runtime` (the two ways of
//! putting it on a bus: simulated-time stepping and the real-time bus thread, and the
//! constructors), this file (what the driver reports, and [`ManusDriver`]'s interface).

mod core;
mod runtime;

pub use self::core::Core;
pub use runtime::{EMULATOR_IFACE, Notifier};

use crate::scene::ArmCommand;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use self::runtime::{Inner, lock};
use super::ManusConfig;
use super::emulator::Emulator;
pub use super::error::Fault;
use super::error::{ConnectError, RearmError};
use super::protocol::{CartesianPose, ControlBox, MotionBox, PcFrame, Status};
use crate::drivers::arm::{Arm, ArmState};

/// State of the reply slots.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkState {
    /// No 0x37F seen yet.
    Waiting,
    Up,
    /// No 0x37F for `link_timeout_s`.
    Lost,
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
    pub cartesian: Option<CartesianPose>,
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

/// The Manus driver on a bus.
pub struct ManusDriver {
    inner: Inner,
    notifier: Arc<Mutex<Notifier>>,
    shut: bool,
}

impl ManusDriver {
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

    /// The configuration the driver runs with.
    pub fn config(&self) -> ManusConfig {
        match &self.inner {
            Inner::Stepped(s) => s.core.config().clone(),
            Inner::Threaded(t) => lock(&t.core).config().clone(),
        }
    }

    /// Set the decoder command (see [`Core::set_command`]); does not advance time.
    pub fn set_command(&mut self, command: Option<ArmCommand>) {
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
    pub fn rearm(&mut self) -> Result<(), RearmError> {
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
    pub fn settle(&mut self) -> Result<(), ConnectError> {
        let (timeout, mode) =
            self.with_core(|c, _| (c.config().connect_timeout_s, c.config().mode));
        let want = mode.control_box();
        let ok = self.wait_until(timeout, |r| {
            r.fault.is_some() || (r.ready && r.status.and_then(|s| s.active()) == Some(want))
        });
        let r = self.report();
        if let Some(f) = r.fault {
            return Err(ConnectError::Fault(f));
        }
        if !ok {
            return Err(not_settled(&r, timeout, want));
        }
        Ok(())
    }

    /// Wait only for the first reply slot (bring-up commands that do not need a mode).
    pub fn connect(&mut self) -> Result<(), ConnectError> {
        let timeout = self.with_core(|c, _| c.config().connect_timeout_s);
        if !self.wait_until(timeout, |r| r.link == LinkState::Up && r.status.is_some()) {
            return Err(not_settled(&self.report(), timeout, ControlBox::NoMotion));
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

/// What is missing when the arm did not come up within `timeout_s`.
fn not_settled(r: &Report, timeout_s: f64, want: ControlBox) -> ConnectError {
    match (r.link, r.status) {
        (LinkState::Waiting, _) | (LinkState::Lost, _) => ConnectError::NoSlot { timeout_s },
        (_, None) => ConnectError::NoStatus { timeout_s },
        (_, Some(status)) if !r.ready => ConnectError::NotReady { timeout_s, status },
        (_, Some(status)) => ConnectError::NotInBox {
            timeout_s,
            want,
            status,
        },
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
    fn command(&mut self, command: Option<ArmCommand>, duration_s: f64) -> ArmState {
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
