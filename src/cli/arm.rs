//! `culturesim arm`: bring-up commands for a Manus ARM on a CAN bus (`--can IFACE`) or on the
//! emulator (`--emulate`, in simulated time unless `--realtime`): `status`, `fold-out`,
//! `fold-in`, `jog AXIS SPEED SECONDS`. They run the same driver as the closed loop, with the
//! same safety rules (one reply per slot, clamped speeds, soft limits, dead-man, zeros then
//! 0x370 at the end). `--can-log FILE` writes every frame in candump's log format.
//!
//! Exit codes: 0 done · 1 it ran but the arm reported a fault (error status, lost link) or the
//! fold did not finish · 2 bad arguments, a missing interface, no arm on the bus.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{ArgGroup, Args, Subcommand};

use super::args::SceneArgs;
use crate::drivers::manus::protocol::{self, MotionBox};
use crate::drivers::manus::{
    self, BringUp, EmulatedStatus, Event, ManusBus, ManusConfig, ManusDriver, Report,
};

/// Arguments of `culturesim arm`.
#[derive(Debug, Args)]
#[command(group(ArgGroup::new("bus").required(true).args(["can", "emulate"])))]
pub struct ArmArgs {
    /// SocketCAN interface, e.g. can0 (at 250 kbit/s: ip link set can0 type can bitrate 250000).
    #[arg(long, value_name = "IFACE")]
    pub can: Option<String>,
    /// Run against the Manus emulator on an in-memory bus instead of a CAN interface.
    #[arg(long)]
    pub emulate: bool,
    /// With --emulate: pace the emulator by the wall clock (default: simulated time).
    #[arg(long, requires = "emulate")]
    pub realtime: bool,
    /// With --emulate: the emulated arm starts folded.
    #[arg(long, requires = "emulate")]
    pub folded: bool,
    /// With --emulate: the emulated arm shows status CODE (e.g. 0xC4) from SECONDS on
    /// (CODE or CODE@SECONDS).
    #[arg(long, requires = "emulate", value_name = "CODE[@SECONDS]")]
    pub emulate_status: Option<String>,
    /// With --emulate: the emulated arm sends nothing.
    #[arg(long, requires = "emulate")]
    pub silent: bool,
    /// Log every CAN frame sent and received to FILE in candump's log format.
    #[arg(long, global = true, value_name = "FILE")]
    pub can_log: Option<PathBuf>,
    /// Scene whose [arm] section sets the yaw speed and limits (default: built-in defaults).
    #[arg(long, global = true, value_name = "SCENE")]
    pub scene: Option<PathBuf>,
    /// How long to wait for the arm (first 0x37F, ready status), s.
    #[arg(long, global = true, value_name = "SECONDS", default_value_t = 2.0)]
    pub timeout: f64,
    #[command(flatten)]
    pub scene_args: SceneArgs,
    #[command(subcommand)]
    pub action: ArmAction,
}

/// What `culturesim arm` does.
#[derive(Debug, Clone, Subcommand)]
pub enum ArmAction {
    /// Print the decoded status, positions and bus counters (replies 0x370: no motion).
    Status,
    /// Unfold the arm: hold 0x375 until it reports 0x81 (keep the arm clear of obstacles).
    FoldOut,
    /// Fold the arm: hold 0x376 until it reports 0x80 (bring it near TU's pre-fold pose first:
    /// J1..J6 = -59, 61, -55, -155, 104, -115.5 deg).
    FoldIn,
    /// Move one axis at SPEED for SECONDS, then stop.
    Jog {
        /// j1..j6 (joint box, deg/s) or x, y, z (mm/s), yaw, pitch, roll (deg/s) (cartesian box).
        axis: String,
        /// Signed speed, deg/s or mm/s; clamped to the protocol maxima and the ceilings.
        #[arg(allow_negative_numbers = true)]
        speed: f64,
        /// Duration, s (0 to 60).
        seconds: f64,
    },
}

/// `jog`'s axis: the box and the index.
fn parse_axis(name: &str) -> Result<(MotionBox, usize)> {
    for mode in [MotionBox::Joint, MotionBox::Cartesian] {
        if let Some(i) = mode.axis_names().iter().position(|n| *n == name) {
            return Ok((mode, i));
        }
    }
    bail!("jog AXIS {name:?}: use j1..j6, x, y, z, yaw, pitch or roll")
}

/// `0xC4` or `0xC4@1.5`.
fn parse_status(text: &str) -> Result<(u8, f64)> {
    let (code, at) = match text.split_once('@') {
        Some((c, a)) => (c, Some(a)),
        None => (text, None),
    };
    let code = code.trim();
    let parsed = match code.strip_prefix("0x").or_else(|| code.strip_prefix("0X")) {
        Some(hex) => u8::from_str_radix(hex, 16),
        None => code.parse::<u8>(),
    };
    let code = parsed.map_err(|_| {
        anyhow::anyhow!("--emulate-status {text:?}: CODE is a byte such as 0xC4 or 196")
    })?;
    let at = match at {
        None => 0.0,
        Some(a) => match a.trim().parse::<f64>() {
            Ok(s) if s.is_finite() && s >= 0.0 => s,
            _ => bail!("--emulate-status {text:?}: SECONDS must be a non-negative number"),
        },
    };
    Ok((code, at))
}

/// The driver and how far its events have been read.
struct Session {
    driver: ManusDriver,
    seen_events: usize,
}

impl Session {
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

/// Run `culturesim arm`.
pub fn main(args: &ArmArgs) -> Result<ExitCode> {
    if !(args.timeout.is_finite() && args.timeout > 0.0 && args.timeout <= 600.0) {
        bail!(
            "--timeout {}: must be within (0, 600] seconds",
            args.timeout
        );
    }
    let jog = match &args.action {
        ArmAction::Jog {
            axis,
            speed,
            seconds,
        } => {
            let (mode, i) = parse_axis(axis)?;
            if !speed.is_finite() {
                bail!("jog SPEED {speed}: must be a finite number");
            }
            if !(seconds.is_finite() && *seconds >= 0.0 && *seconds <= 60.0) {
                bail!("jog SECONDS {seconds}: must be within [0, 60]");
            }
            Some((mode, i, *speed, *seconds))
        }
        _ => None,
    };
    let emulate_status = args
        .emulate_status
        .as_deref()
        .map(parse_status)
        .transpose()?
        .map(|(code, at_s)| EmulatedStatus { code, at_s });
    let _outputs = crate::io::claim::Claims::new()
        .file("--can-log", args.can_log.as_deref())
        .input("the scene (--scene)", args.scene.as_deref())
        .acquire()?;
    let loaded = super::load(args.scene.as_deref(), &args.scene_args)?;
    let mut cfg = ManusConfig::from_scene(&loaded.scene.arm);
    if let Some((mode, ..)) = jog {
        cfg.mode = mode;
    }
    let bus = if args.emulate {
        ManusBus::Emulated {
            realtime: args.realtime,
        }
    } else {
        ManusBus::SocketCan {
            iface: args.can.as_deref().context("--can IFACE or --emulate")?,
        }
    };
    let bring_up = BringUp {
        start_folded: args.folded,
        emulate_status,
        silent: args.silent,
        timeout_s: Some(args.timeout),
    };
    let driver = manus::open_driver(cfg, bus, args.can_log.as_deref(), &bring_up)?;
    let mut s = Session {
        driver,
        seen_events: 0,
    };
    // What the driver runs with (the timeout and the jog's box applied).
    let cfg = s.driver.config();
    // Bring-up never moves until asked: 0x370 in every slot while connecting.
    s.driver.park();
    s.driver.connect()?;
    let code = match &args.action {
        ArmAction::Status => status(&mut s, args.timeout),
        ArmAction::FoldOut => fold(&mut s, false, &cfg),
        ArmAction::FoldIn => fold(&mut s, true, &cfg),
        ArmAction::Jog { axis, .. } => {
            let (mode, i, speed, seconds) = jog.context("jog arguments")?;
            jog_axis(&mut s, axis, mode, i, speed, seconds, &cfg)
        }
    };
    s.driver.shutdown();
    let r = s.driver.report();
    let faulted = r.fault.is_some();
    super::stdout(&format!(
        "bus: {} frames in, {} slots, {} replies, {} unknown, {} malformed\n",
        r.counters.frames_in,
        r.counters.slots,
        r.counters.replies,
        r.counters.unknown,
        r.counters.malformed
    ))?;
    let code = code?;
    Ok(if faulted || code != 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// Wait until the arm is ready (up to `timeout`), then print what it reports.
fn status(s: &mut Session, timeout: f64) -> Result<u8> {
    let t0 = s.driver.now_s();
    while !s.driver.report().ready && s.driver.now_s() - t0 < timeout {
        s.step(f64::INFINITY);
    }
    // One more full cycle, so that the positions belong to the status shown.
    s.step(f64::INFINITY);
    super::stdout(&describe(&s.driver.report()))?;
    Ok(0)
}

/// The report as text.
fn describe(r: &Report) -> String {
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

/// Hold the fold box until the arm reports it done; 1 when it did not finish.
fn fold(s: &mut Session, fold_in: bool, cfg: &ManusConfig) -> Result<u8> {
    let ready_by = s.driver.now_s() + cfg.connect_timeout_s;
    while !s.driver.report().ready && s.driver.now_s() < ready_by {
        s.step(f64::INFINITY);
    }
    s.driver.fold(fold_in);
    let end = s.driver.now_s() + cfg.fold_timeout_s + 1.0;
    let what = if fold_in { "fold-in" } else { "fold-out" };
    while s.driver.now_s() < end {
        s.step(f64::INFINITY);
        for e in s.new_events() {
            match e {
                Event::FoldDone(_) => {
                    super::stdout(&format!("{what}: done after {:.2} s\n", s.driver.now_s()))?;
                    return Ok(0);
                }
                Event::FoldAborted(why) => {
                    super::stdout(&format!("{what}: abandoned: {why}\n"))?;
                    return Ok(1);
                }
                Event::Fault(f) => {
                    super::stdout(&format!("{what}: stopped: {f}\n"))?;
                    return Ok(1);
                }
                _ => {}
            }
        }
    }
    super::stdout(&format!("{what}: not finished\n"))?;
    Ok(1)
}

/// Move one axis for `seconds`, refreshing the command every cycle, then stop.
fn jog_axis(
    s: &mut Session,
    name: &str,
    mode: MotionBox,
    i: usize,
    speed: f64,
    seconds: f64,
    cfg: &ManusConfig,
) -> Result<u8> {
    let unit = cfg.unit(mode, i);
    let units = protocol::speed_units(speed * cfg.axis_signs[i], unit, cfg.ceiling(mode, i));
    let actual = protocol::units_speed(units, unit) * cfg.axis_signs[i];
    let si = if mode.is_linear(i) { "mm/s" } else { "deg/s" };
    if (actual - speed).abs() > 1e-9 {
        super::note(&format!(
            "jog {name}: {speed} {si} becomes {actual} {si} ({units} units of {unit} {si}; \
             ceiling {} units, protocol maximum {})",
            cfg.ceiling(mode, i),
            protocol::max_units(mode, i)
        ));
    }
    // Into the axis's box with zero speeds first (the arm confirms it in 0x350).
    s.driver.jog(mode, i, 0.0);
    let want = mode.control_box();
    let ready_by = s.driver.now_s() + cfg.connect_timeout_s;
    while s.driver.now_s() < ready_by {
        let r = s.driver.report();
        if r.fault.is_some() || (r.ready && r.status.and_then(|st| st.active()) == Some(want)) {
            break;
        }
        s.driver.jog(mode, i, 0.0);
        s.step(f64::INFINITY);
    }
    let r = s.driver.report();
    if let Some(f) = r.fault {
        super::stdout(&format!("jog {name}: not started: {f}\n"))?;
        return Ok(1);
    }
    if r.status.and_then(|st| st.active()) != Some(want) {
        bail!(
            "jog {name}: the arm did not enter the {} box within {} s (status {}; folded? run \
             fold-out first)",
            want.name(),
            cfg.connect_timeout_s,
            r.status.map_or("none".into(), |st| st.describe())
        );
    }
    let pos = |r: &Report| match mode {
        MotionBox::Joint => r.joints_deg.map(|p| p[i]),
        MotionBox::Cartesian => r.cartesian.map(|p| p.axes()[i]),
    };
    let from = pos(&r);
    let t0 = s.driver.now_s();
    let mut at_limit = false;
    while s.driver.now_s() - t0 < seconds {
        s.driver.jog(mode, i, speed);
        let left = seconds - (s.driver.now_s() - t0);
        s.step(left);
        let r = s.driver.report();
        at_limit |= r.at_limit;
        if r.fault.is_some() {
            break;
        }
    }
    let stopped = s.driver.stop_and_wait();
    let r = s.driver.report();
    let unit_pos = if mode.is_linear(i) { "mm" } else { "deg" };
    let fmt = |p: Option<f64>| p.map_or("?".to_string(), |v| format!("{v:.1}"));
    super::stdout(&format!(
        "jog {name} at {actual} {si} for {seconds} s: {} -> {} {unit_pos}{}{}\n",
        fmt(from),
        fmt(pos(&r)),
        if at_limit { " (held at a limit)" } else { "" },
        if stopped { "" } else { " (stop not confirmed)" }
    ))?;
    if let Some(f) = &r.fault {
        super::stdout(&format!("jog {name}: stopped: {f}\n"))?;
        return Ok(1);
    }
    Ok(if stopped { 0 } else { 1 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_and_status_codes_parse() {
        assert_eq!(parse_axis("j1").unwrap(), (MotionBox::Joint, 0));
        assert_eq!(parse_axis("roll").unwrap(), (MotionBox::Cartesian, 5));
        assert!(parse_axis("j7").is_err());
        assert_eq!(parse_status("0xC4").unwrap(), (0xC4, 0.0));
        assert_eq!(parse_status("65@1.5").unwrap(), (65, 1.5));
        assert!(parse_status("0x1FF").is_err());
        assert!(parse_status("0xC4@-1").is_err());
    }
}
