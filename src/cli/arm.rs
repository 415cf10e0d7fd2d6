//! `culturesim arm`: bring-up commands for a Manus ARM on a CAN bus (`--can IFACE`) or on the
//! emulator (`--emulate`, in simulated time unless `--realtime`): `status`, `fold-out`,
//! `fold-in`, `jog AXIS SPEED SECONDS`. This file parses and checks the arguments, opens the
//! driver and prints; what each task does is [`crate::commands::arm`]. `--can-log FILE` writes
//! every frame in candump's log format.
//!
//! Exit codes: 0 done · 1 it ran but the arm reported a fault (error status, lost link) or the
//! fold did not finish · 2 bad arguments, a missing interface, no arm on the bus.

use std::process::ExitCode;

use anyhow::{Context, Result, bail};

use super::args::{ArmAction, ArmArgs};
use crate::commands::arm::{ArmTask, run_task};
use crate::drivers::manus::protocol::MotionBox;
use crate::drivers::manus::{self, BringUp, EmulatedStatus, ManusBus, ManusConfig};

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

/// The task `action` asks for, its arguments checked.
fn task(action: &ArmAction) -> Result<ArmTask> {
    Ok(match action {
        ArmAction::Status => ArmTask::Status,
        ArmAction::FoldOut => ArmTask::FoldOut,
        ArmAction::FoldIn => ArmTask::FoldIn,
        ArmAction::Jog {
            axis,
            speed,
            seconds,
        } => {
            let (mode, index) = parse_axis(axis)?;
            if !speed.is_finite() {
                bail!("jog SPEED {speed}: must be a finite number");
            }
            if !(seconds.is_finite() && *seconds >= 0.0 && *seconds <= 60.0) {
                bail!("jog SECONDS {seconds}: must be within [0, 60]");
            }
            ArmTask::Jog {
                name: axis.clone(),
                mode,
                index,
                speed: *speed,
                seconds: *seconds,
            }
        }
    })
}

/// Run `culturesim arm`.
pub fn main(args: &ArmArgs) -> Result<ExitCode> {
    if !(args.timeout.is_finite() && args.timeout > 0.0 && args.timeout <= 600.0) {
        bail!(
            "--timeout {}: must be within (0, 600] seconds",
            args.timeout
        );
    }
    let task = task(&args.action)?;
    let emulate_status = args
        .emulate_status
        .as_deref()
        .map(parse_status)
        .transpose()?
        .map(|(code, at_s)| EmulatedStatus { code, at_s });
    let _outputs = crate::files::claim::Claims::new()
        .file("--can-log", args.can_log.as_deref())
        .input("the scene (--scene)", args.scene.as_deref())
        .acquire()?;
    let loaded = super::load(args.scene.as_deref(), &args.scene_args)?;
    let mut cfg = ManusConfig::from_scene(&loaded.scene.arm);
    if let ArmTask::Jog { mode, .. } = &task {
        cfg.mode = *mode;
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
    let mut printed = Ok(());
    let mut out = |text: &str| {
        if printed.is_ok() {
            printed = super::stdout(text);
        }
    };
    let outcome = run_task(driver, &task, args.timeout, &mut out, &mut |l| {
        super::note(l)
    })?;
    out(&format!("{}\n", outcome.bus));
    printed?;
    let ok = outcome.ok?;
    Ok(if outcome.faulted || !ok {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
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
