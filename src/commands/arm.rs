//! `culturesim arm`: bring-up tasks for a Manus ARM — [`ArmTask::Status`], fold out, fold in,
//! and a jog of one axis — on the same driver and with the same safety rules as the closed loop
//! (one reply per slot, clamped speeds, soft limits, dead-man, zeros then 0x370 at the end).
//! The driver is opened by the caller ([`crate::drivers::manus::open_driver`]); this module
//! only decides what to send and when, and reports what happened as lines of text (`out`: what
//! the command prints; `notice`: a remark for stderr). Times in s, speeds in deg/s or mm/s.

use crate::drivers::manus::driver::{Event, ManusDriver, Report};
use crate::drivers::manus::error::ConnectError;
use crate::drivers::manus::protocol::{self, MotionBox};
use crate::drivers::manus::{ManusConfig, ManusError};

/// What `culturesim arm` is asked to do.
#[derive(Debug, Clone, PartialEq)]
pub enum ArmTask {
    /// Wait for the arm to be ready, then describe what it reports.
    Status,
    FoldOut,
    FoldIn,
    /// Move axis `index` of `mode`'s box (named `name`) at `speed` for `seconds`, then stop.
    Jog {
        name: String,
        mode: MotionBox,
        index: usize,
        speed: f64,
        seconds: f64,
    },
}

/// Why a task could not be carried out (as opposed to one the arm refused: see
/// [`ArmOutcome::ok`]).
#[derive(Debug, thiserror::Error)]
pub enum ArmTaskError {
    #[error(transparent)]
    Manus(#[from] ManusError),
    #[error(transparent)]
    Connect(#[from] ConnectError),
    #[error(
        "jog {name}: the arm did not enter the {wanted} box within {timeout_s} s (status \
         {status}; folded? run fold-out first)"
    )]
    NotInBox {
        name: String,
        wanted: &'static str,
        timeout_s: f64,
        status: String,
    },
}

/// How a task ended, once the arm was connected.
#[derive(Debug)]
pub struct ArmOutcome {
    /// The task finished as asked (the fold completed, the jog's stop was confirmed), or why it
    /// could not be carried out.
    pub ok: Result<bool, ArmTaskError>,
    /// The driver latched a fault (an error status, a lost link).
    pub faulted: bool,
    /// The bus counters at the end, as one line.
    pub bus: String,
}

/// The driver and how far its events have been read.
struct Bench {
    driver: ManusDriver,
    seen_events: usize,
}

impl Bench {
    /// Advance one step: a cycle, at most `max_s`.
    fn step(&mut self, max_s: f64) {
        let cycle = self.driver.report().cycle_s.clamp(0.001, 0.1);
        self.driver.advance(cycle.min(max_s).max(1e-6));
    }

    /// Events since the last call.
    fn new_events(&mut self) -> Vec<Event> {
        let all = self.driver.events();
        let new = all.get(self.seen_events..).unwrap_or_default().to_vec();
        self.seen_events = all.len();
        new
    }
}

/// Carry out `task` on an opened `driver` (connect, the task, shut down), waiting at most
/// `timeout_s` for a status: an error when the arm does not connect, else how the task ended.
/// The driver is always shut down, whatever happens.
pub fn run_task(
    driver: ManusDriver,
    task: &ArmTask,
    timeout_s: f64,
    out: &mut dyn FnMut(&str),
    notice: &mut dyn FnMut(&str),
) -> Result<ArmOutcome, ArmTaskError> {
    let mut b = Bench {
        driver,
        seen_events: 0,
    };
    // What the driver runs with (the timeout and the jog's box applied).
    let cfg = b.driver.config();
    // Bring-up never moves until asked: 0x370 in every slot while connecting.
    b.driver.park();
    if let Err(e) = b.driver.connect() {
        b.driver.shutdown();
        return Err(e.into());
    }
    let ok = match task {
        ArmTask::Status => Ok(status(&mut b, timeout_s, out)),
        ArmTask::FoldOut => Ok(fold(&mut b, false, &cfg, out)),
        ArmTask::FoldIn => Ok(fold(&mut b, true, &cfg, out)),
        ArmTask::Jog {
            name,
            mode,
            index,
            speed,
            seconds,
        } => jog(
            &mut b, name, *mode, *index, *speed, *seconds, &cfg, out, notice,
        ),
    };
    b.driver.shutdown();
    let r = b.driver.report();
    let c = &r.counters;
    let bus = format!(
        "bus: {} frames in, {} slots, {} replies, {} unknown, {} malformed",
        c.frames_in, c.slots, c.replies, c.unknown, c.malformed
    );
    Ok(ArmOutcome {
        ok,
        faulted: r.fault.is_some(),
        bus,
    })
}

/// Wait until the arm is ready (up to `timeout`), then describe what it reports.
fn status(b: &mut Bench, timeout: f64, out: &mut dyn FnMut(&str)) -> bool {
    let t0 = b.driver.now_s();
    while !b.driver.report().ready && b.driver.now_s() - t0 < timeout {
        b.step(f64::INFINITY);
    }
    // One more full cycle, so that the positions belong to the status shown.
    b.step(f64::INFINITY);
    out(&describe(&b.driver.report()));
    true
}

/// The report as text.
pub fn describe(r: &Report) -> String {
    let mut t = format!(
        "link: {:?}, cycle {:.1} ms, ready: {}\n",
        r.link,
        r.cycle_s * 1e3,
        r.ready
    );
    match r.status {
        Some(st) => t.push_str(&format!("status: {}\n", st.describe())),
        None => t.push_str("status: none received\n"),
    }
    if let Some(f) = &r.fault {
        t.push_str(&format!("fault: {f}\n"));
    }
    if let Some((b, raw)) = r.raw_axes {
        let mode = if b == 1 {
            MotionBox::Cartesian
        } else {
            MotionBox::Joint
        };
        let names = mode.axis_names();
        let vals: Vec<String> = (0..6)
            .map(|i| {
                let unit = if mode.is_linear(i) { "mm" } else { "deg" };
                format!(
                    "{} {:.1} {unit}",
                    names[i],
                    protocol::position_si(mode, i, raw[i])
                )
            })
            .collect();
        let note = if b == 1 || b == 4 {
            String::new()
        } else {
            format!(" (box {b}: positions are defined only in boxes 1 and 4; read as joints)")
        };
        t.push_str(&format!("positions{note}: {}\n", vals.join(", ")));
        t.push_str(&format!("raw: {raw:?}\n"));
    } else {
        t.push_str("positions: none received\n");
    }
    if let Some(g) = r.gripper_raw {
        t.push_str(&format!("gripper: {g} raw counts\n"));
    }
    t
}

/// Hold the fold box until the arm reports it done; false when it did not finish.
fn fold(b: &mut Bench, fold_in: bool, cfg: &ManusConfig, out: &mut dyn FnMut(&str)) -> bool {
    let ready_by = b.driver.now_s() + cfg.connect_timeout_s;
    while !b.driver.report().ready && b.driver.now_s() < ready_by {
        b.step(f64::INFINITY);
    }
    b.driver.fold(fold_in);
    let end = b.driver.now_s() + cfg.fold_timeout_s + 1.0;
    let what = if fold_in { "fold-in" } else { "fold-out" };
    while b.driver.now_s() < end {
        b.step(f64::INFINITY);
        for e in b.new_events() {
            match e {
                Event::FoldDone(_) => {
                    out(&format!("{what}: done after {:.2} s\n", b.driver.now_s()));
                    return true;
                }
                Event::FoldAborted(why) => {
                    out(&format!("{what}: abandoned: {why}\n"));
                    return false;
                }
                Event::Fault(f) => {
                    out(&format!("{what}: stopped: {f}\n"));
                    return false;
                }
                _ => {}
            }
        }
    }
    out(&format!("{what}: not finished\n"));
    false
}

/// Move one axis for `seconds`, refreshing the command every cycle, then stop; true when the
/// stop was confirmed and no fault latched.
#[allow(
    clippy::too_many_arguments,
    reason = "the jog's axis, speed and time, and the two report channels"
)]
fn jog(
    b: &mut Bench,
    name: &str,
    mode: MotionBox,
    i: usize,
    speed: f64,
    seconds: f64,
    cfg: &ManusConfig,
    out: &mut dyn FnMut(&str),
    notice: &mut dyn FnMut(&str),
) -> Result<bool, ArmTaskError> {
    let unit = cfg.unit(mode, i);
    let units = protocol::speed_units(speed * cfg.axis_signs[i], unit, cfg.ceiling(mode, i));
    let actual = protocol::units_speed(units, unit) * cfg.axis_signs[i];
    let si = if mode.is_linear(i) { "mm/s" } else { "deg/s" };
    if (actual - speed).abs() > 1e-9 {
        notice(&format!(
            "jog {name}: {speed} {si} becomes {actual} {si} ({units} units of {unit} {si}; \
             ceiling {} units, protocol maximum {})",
            cfg.ceiling(mode, i),
            protocol::max_units(mode, i)
        ));
    }
    // Into the axis's box with zero speeds first (the arm confirms it in 0x350).
    b.driver.jog(mode, i, 0.0);
    let want = mode.control_box();
    let ready_by = b.driver.now_s() + cfg.connect_timeout_s;
    while b.driver.now_s() < ready_by {
        let r = b.driver.report();
        if r.fault.is_some() || (r.ready && r.status.and_then(|st| st.active()) == Some(want)) {
            break;
        }
        b.driver.jog(mode, i, 0.0);
        b.step(f64::INFINITY);
    }
    let r = b.driver.report();
    if let Some(f) = r.fault {
        out(&format!("jog {name}: not started: {f}\n"));
        return Ok(false);
    }
    if r.status.and_then(|st| st.active()) != Some(want) {
        return Err(ArmTaskError::NotInBox {
            name: name.to_string(),
            wanted: want.name(),
            timeout_s: cfg.connect_timeout_s,
            status: r.status.map_or("none".into(), |st| st.describe()),
        });
    }
    let pos = |r: &Report| match mode {
        MotionBox::Joint => r.joints_deg.map(|p| p[i]),
        MotionBox::Cartesian => r.cartesian.map(|p| p.axes()[i]),
    };
    let from = pos(&r);
    let t0 = b.driver.now_s();
    let mut at_limit = false;
    while b.driver.now_s() - t0 < seconds {
        b.driver.jog(mode, i, speed);
        let left = seconds - (b.driver.now_s() - t0);
        b.step(left);
        let r = b.driver.report();
        at_limit |= r.at_limit;
        if r.fault.is_some() {
            break;
        }
    }
    let stopped = b.driver.stop_and_wait();
    let r = b.driver.report();
    let unit_pos = if mode.is_linear(i) { "mm" } else { "deg" };
    let fmt = |p: Option<f64>| p.map_or("?".to_string(), |v| format!("{v:.1}"));
    out(&format!(
        "jog {name} at {actual} {si} for {seconds} s: {} -> {} {unit_pos}{}{}\n",
        fmt(from),
        fmt(pos(&r)),
        if at_limit { " (held at a limit)" } else { "" },
        if stopped { "" } else { " (stop not confirmed)" }
    ));
    if let Some(f) = &r.fault {
        out(&format!("jog {name}: stopped: {f}\n"));
        return Ok(false);
    }
    Ok(stopped)
}
