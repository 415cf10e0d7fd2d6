//! The Manus ARM (Exact Dynamics MANUS / ARM) over CAN in "transparent mode", and its emulator.
//! The vendor's *Transparent Mode Manual* is not public: every fact below comes from public driver
//! code — Exact Dynamics' own 1993 example program (*MANUS II PC CAN PROGRAM*, A.H.A. Blom),
//! T. Ueshiba's `TUCan++` (AIST), the UMass Lowell ROS driver `uml-robotics/manus_arm` (the
//! one Shultz et al. 2014 drove) and the `control-codez` controller — and what they leave
//! uncertain is configurable here ([`ManusConfig`], [`EmulatorConfig`]).
//!
//! # Bus
//! 250 kbit/s (set on the interface by the user: `ip link set can0 type can bitrate 250000`),
//! 11-bit identifiers, data frames only. **The arm is the bus master**: it repeats 0x350, 0x360,
//! 0x37F; the PC answers every 0x37F with exactly one frame, whose identifier selects the
//! control box (mode). The arm keeps its last velocities until told otherwise.
//!
//! | ID | dir | DLC | content |
//! |---|---|---|---|
//! | 0x350 | arm→PC | 8 | b0: class (bits 7-6: 00 ok, 01 warning, 10 message, 11 error) + active box (bits 3-0); b1: message code; b2-7: axis 1-3 int16 BE |
//! | 0x360 | arm→PC | 8 | b0-5: axis 4-6 int16 BE; b6-7: gripper u16 BE (raw counts, 28100..54000) |
//! | 0x37F | arm→PC | any | reply slot (payload ignored) |
//! | 0x370 | PC→arm | 0 | box 0: no motion |
//! | 0x371 | PC→arm | 8 | box 1 cartesian: [lift, vX, vY, vZ, vYaw, vPitch, vRoll, vGrip] int8 |
//! | 0x374 | PC→arm | 8 | box 4 joint: [lift, vJ1..vJ6, vGrip] int8 |
//! | 0x375 | PC→arm | 0 | box 5: fold out (hold-to-run, until message 0x81) |
//! | 0x376 | PC→arm | 0 | box 6: fold in (hold-to-run, until message 0x80) |
//!
//! Axes are X/Y/Z, yaw/pitch/roll in cartesian box 1 and J1-J6 in joint box 4, in the frame
//! of the box shown in 0x350 b0 (positions are trusted only then). Units: X/Y/Z 0.022 mm,
//! angles 0.1 deg; velocity units 1.1 mm/s (XYZ, max 127), 5 deg/s (YPR, max 10), joints max 10
//! (unit unknown, 5 deg/s assumed), gripper max 15, lift -1/0/+1. Status codes (TU's
//! `(b0 & 0xC0) | b1`): 0x40 gripper stuck, 0x41 wrong area, 0x42 folded/stretched, 0x43
//! blocked DOF, 0x44 base at maximum rotation; 0x80 folded, 0x81 unfolded, 0x82 gripper
//! ready, 0x83 absolute measuring ready; 0xC1 I/O processor, 0xC4 absolute encoder, 0xCF move
//! without input. Never sent: 0x372 (box 2), echoes of 0x350/0x360, out-of-slot frames.
//!
//! # Safety behaviour ([`driver`])
//! Every 0x37F gets exactly one reply. A motion ends with explicit all-zero frames
//! (`stop_frames` of them) before 0x370. Speeds saturate to the protocol maxima and to the
//! configured ceilings, and are zeroed before a soft position limit. A dead-man timer zeroes
//! motion when no command came for `deadman_s`. A warning blocks the command in force until a
//! different one arrives; an error status stops the arm and latches a fault until
//! [`driver::ManusDriver::rearm`]. No 0x37F for `link_timeout_s` is a lost link: the driver
//! reports it and refuses motion until the slots return *and* it is re-armed. `stop()` and drop
//! send zeros, then 0x370. Unknown or malformed frames are counted and ignored.
//!
//! # Time
//! With `--arm manus-sim` and no real-time pacing, the emulator and the driver run in simulated
//! time in one thread: `command(cmd, period_s)` runs `period_s` of bus cycles synchronously and
//! deterministically. In real time (a real arm, or the emulator paced by the wall clock) a
//! thread services the bus and `command` only sets the command and returns the latest state.
//!
//! Submodules: [`protocol`] (pure frames, status codes and scaling), [`candump`] (the log
//! format), [`transport`] (the trait, SocketCAN, the memory bus), [`emulator`], [`driver`]
//! (the state machine and its runtimes), [`error`]. [`open_driver`] is the one way a driver is
//! built, by the closed loop ([`open`]) and by `culturesim arm`.

pub mod candump;
pub mod driver;
pub mod emulator;
pub mod error;
pub mod protocol;
pub mod transport;

pub use driver::{Event, Fault, LinkState, ManusDriver, Report};
pub use emulator::{Emulator, EmulatorConfig};
pub use error::{ConfigError, ConnectError, ManusError, RearmError};
pub use protocol::{CartesianPose, MotionBox};

use crate::scene::ArmCommand;
use std::path::Path;

use super::ArmOptions;
use crate::scene::ArmDriver;
use crate::scene::{Arm as ArmScene, Scene};

/// One decoder command's motion: velocity axis `axis` (0-5: X..roll or J1..J6 of the mode) at
/// `speed` (deg/s or mm/s, signed, in the program's frame: see [`ManusConfig::axis_signs`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisMove {
    pub axis: usize,
    pub speed: f64,
}

/// The driver's configuration. [`ManusConfig::from_scene`] takes what the scene's `[arm]`
/// section has; every other field has the default documented on it.
#[derive(Debug, Clone, PartialEq)]
pub struct ManusConfig {
    /// CAN identifiers (0x350, 0x360, 0x37F, 0x370 + box).
    pub ids: protocol::Ids,
    /// Nominal bus cycle, s: the emulator's period and the driver's estimate until it has
    /// measured one. 0.060 (the reference's guess \[G\]; measure it on the arm).
    pub cycle_s: f64,
    /// Dead-man timeout, s: motion is zeroed when no command came for this long. 0.5 (more
    /// than two 0.2 s decoder periods).
    pub deadman_s: f64,
    /// Lost-link timeout, s: no 0x37F for this long is a fault. 0.5.
    pub link_timeout_s: f64,
    /// How long `open` waits for the first 0x37F (and settles), s. 2.0.
    pub connect_timeout_s: f64,
    /// Longest fold out/in before it is abandoned, s. 30.
    pub fold_timeout_s: f64,
    /// All-zero motion frames sent before 0x370 when motion ends. 3.
    pub stop_frames: u32,
    /// Control box the decoder commands use. Joint (J1 is the base yaw).
    pub mode: MotionBox,
    /// Joint speed of one velocity unit, deg/s. 5.0 (unknown [?]: assumed equal to YPR).
    pub joint_deg_s_per_unit: f64,
    /// Speed ceilings in protocol units, below the protocol maxima: joints 4 (20 deg/s at the
    /// assumed unit), X/Y/Z 90 (~100 mm/s, UML's top preset), yaw/pitch/roll 5 (25 deg/s).
    pub max_joint_units: i8,
    pub max_xyz_units: i8,
    pub max_ypr_units: i8,
    /// What "left", "right", "up" and "down" do (anything else holds still). Defaults: left and
    /// right turn J1 at -/+ the scene's `yaw_speed_deg_per_s`; up and down move J2 at +/- it.
    pub left: AxisMove,
    pub right: AxisMove,
    pub up: AxisMove,
    pub down: AxisMove,
    /// Longest motion one command causes, s; `None`: until the next command (or the dead-man).
    pub motion_s: Option<f64>,
    /// Per axis of the mode: the arm's value times the sign is the program's (right and up
    /// positive). All +1 (the direction of the arm's axes is undocumented [?]; jog each axis
    /// slowly to set these).
    pub axis_signs: [f64; 6],
    /// Soft joint limits in the program's frame, deg: J1 from the scene's yaw_min_deg /
    /// yaw_max_deg (-90, 90), the others TU's (+/-180, J5 0..126.6).
    pub joint_limits_deg: [(f64, f64); 6],
    /// Soft cartesian limits: X/Y/Z +/-720 mm, yaw/roll +/-180, pitch +/-80 deg (CC).
    pub cart_limits: [(f64, f64); 6],
    /// Wrap angles into [-180, 180) when decoding (CC does; raw values may run 0..3600). true.
    pub wrap_angles: bool,
}

impl ManusConfig {
    /// Defaults with the scene's yaw speed and yaw limits.
    pub fn from_scene(arm: &ArmScene) -> ManusConfig {
        let speed = arm.yaw_speed_deg_per_s;
        ManusConfig {
            ids: protocol::Ids::default(),
            cycle_s: arm.manus.cycle_s,
            deadman_s: arm.manus.deadman_s,
            link_timeout_s: arm.manus.link_timeout_s,
            connect_timeout_s: arm.manus.connect_timeout_s,
            fold_timeout_s: 30.0,
            stop_frames: 3,
            mode: match arm.manus.mode {
                crate::scene::ManusMode::Joint => MotionBox::Joint,
                crate::scene::ManusMode::Cartesian => MotionBox::Cartesian,
            },
            joint_deg_s_per_unit: arm.manus.joint_deg_s_per_unit,
            max_joint_units: arm.manus.max_joint_units,
            max_xyz_units: 90,
            max_ypr_units: 5,
            left: AxisMove {
                axis: 0,
                speed: -speed,
            },
            right: AxisMove { axis: 0, speed },
            up: AxisMove { axis: 1, speed },
            down: AxisMove {
                axis: 1,
                speed: -speed,
            },
            motion_s: None,
            axis_signs: arm.manus.axis_signs,
            joint_limits_deg: {
                let mut l = protocol::JOINT_LIMITS_DEG;
                l[0] = (arm.yaw_min_deg, arm.yaw_max_deg);
                l
            },
            // Soft pitch limit ±80° (CC), inside the arm's ±90°.
            cart_limits: {
                let mut l = protocol::CART_LIMITS;
                l[4] = (-80.0, 80.0);
                l
            },
            wrap_angles: true,
        }
    }

    /// Velocity unit of axis `i` in `mode`, mm/s or deg/s.
    pub fn unit(&self, mode: MotionBox, i: usize) -> f64 {
        match mode {
            MotionBox::Joint => self.joint_deg_s_per_unit,
            MotionBox::Cartesian if i < 3 => protocol::XYZ_MM_S_PER_UNIT,
            MotionBox::Cartesian => protocol::YPR_DEG_S_PER_UNIT,
        }
    }

    /// Speed ceiling of axis `i` in `mode`, protocol units (configured, within the maxima).
    pub fn ceiling(&self, mode: MotionBox, i: usize) -> i8 {
        let configured = match mode {
            MotionBox::Joint => self.max_joint_units,
            MotionBox::Cartesian if i < 3 => self.max_xyz_units,
            MotionBox::Cartesian => self.max_ypr_units,
        };
        configured.clamp(0, protocol::max_units(mode, i))
    }

    /// Every value in range, and no configured command speed that rounds to zero units.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.ids.validate()?;
        let pos = |key: &'static str, value: f64, lo: f64, hi: f64| {
            if value.is_finite() && value >= lo && value <= hi {
                Ok(())
            } else {
                Err(ConfigError::OutOfRange { key, value, lo, hi })
            }
        };
        pos("cycle_s", self.cycle_s, 0.001, 1.0)?;
        pos("deadman_s", self.deadman_s, 0.01, 60.0)?;
        pos(
            "link_timeout_s",
            self.link_timeout_s,
            2.0 * self.cycle_s,
            60.0,
        )?;
        pos("connect_timeout_s", self.connect_timeout_s, 0.01, 600.0)?;
        pos("fold_timeout_s", self.fold_timeout_s, 0.1, 600.0)?;
        pos(
            "joint_deg_s_per_unit",
            self.joint_deg_s_per_unit,
            1e-3,
            100.0,
        )?;
        if let Some(m) = self.motion_s {
            pos("motion_s", m, 0.001, 3600.0)?;
        }
        if self.stop_frames == 0 || self.stop_frames > 100 {
            return Err(ConfigError::StopFrames(self.stop_frames));
        }
        for (key, units) in [
            ("max_joint_units", self.max_joint_units),
            ("max_xyz_units", self.max_xyz_units),
            ("max_ypr_units", self.max_ypr_units),
        ] {
            if units < 1 {
                return Err(ConfigError::Ceiling { key, units });
            }
        }
        if let Some(s) = self
            .axis_signs
            .into_iter()
            .find(|s| *s != 1.0 && *s != -1.0)
        {
            return Err(ConfigError::AxisSign(s));
        }
        for (what, lims) in [
            ("joint", self.joint_limits_deg),
            ("cartesian", self.cart_limits),
        ] {
            for (i, &(lo, hi)) in lims.iter().enumerate() {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(ConfigError::Limit {
                        what,
                        axis: i + 1,
                        lo,
                        hi,
                    });
                }
            }
        }
        for (command, m) in [
            ("left", self.left),
            ("right", self.right),
            ("up", self.up),
            ("down", self.down),
        ] {
            if m.axis > 5 {
                return Err(ConfigError::CommandAxis {
                    command,
                    axis: m.axis,
                });
            }
            if !m.speed.is_finite() {
                return Err(ConfigError::CommandSpeed {
                    command,
                    speed: m.speed,
                });
            }
            let unit = self.unit(self.mode, m.axis);
            if m.speed != 0.0 && protocol::speed_units(m.speed, unit, 127) == 0 {
                return Err(ConfigError::BelowHalfUnit {
                    command,
                    speed: m.speed,
                    unit,
                    si: if self.mode.is_linear(m.axis) {
                        "mm"
                    } else {
                        "deg"
                    },
                });
            }
        }
        Ok(())
    }

    /// The motion of a decoder command ("left", "right", "up", "down"; others hold).
    pub fn command_move(&self, command: Option<ArmCommand>) -> Option<AxisMove> {
        match command {
            Some(ArmCommand::Left) => Some(self.left),
            Some(ArmCommand::Right) => Some(self.right),
            Some(ArmCommand::Up) => Some(self.up),
            Some(ArmCommand::Down) => Some(self.down),
            Some(ArmCommand::Hold) | None => None,
        }
    }
}

impl EmulatorConfig {
    /// An emulator that runs at the driver's nominal cycle with its joint unit.
    pub fn matching(cfg: &ManusConfig) -> EmulatorConfig {
        EmulatorConfig {
            ids: cfg.ids,
            cycle_s: cfg.cycle_s,
            joint_deg_s_per_unit: cfg.joint_deg_s_per_unit,
            ..EmulatorConfig::default()
        }
    }
}

/// The bus a Manus driver runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ManusBus<'a> {
    /// The emulator on an in-memory bus: in simulated time (deterministic, one thread), or
    /// paced by the wall clock when `realtime`.
    Emulated { realtime: bool },
    /// A SocketCAN interface (250 kbit/s, set by the user), in wall time.
    SocketCan { iface: &'a str },
}

impl<'a> ManusBus<'a> {
    /// The bus of the closed loop's `--arm` choice and options (`manus-sim`: the emulator,
    /// `manus`: `--can IFACE`).
    pub fn from_options(
        choice: ArmDriver,
        opts: &'a ArmOptions,
    ) -> Result<ManusBus<'a>, ManusError> {
        match (choice, opts.can.as_deref()) {
            (ArmDriver::ManusSim, Some(iface)) => Err(ManusError::CanWithEmulator {
                iface: iface.to_string(),
            }),
            (ArmDriver::ManusSim, None) => Ok(ManusBus::Emulated {
                realtime: opts.realtime,
            }),
            (ArmDriver::Manus, Some(iface)) => Ok(ManusBus::SocketCan { iface }),
            (ArmDriver::Manus, None) => Err(ManusError::NeedsCan),
            (ArmDriver::Sim, _) => Err(ManusError::NotManus),
        }
    }
}

/// A status the emulated arm shows from `at_s` (its own clock, s) on: `--emulate-status`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmulatedStatus {
    /// TU's combined code, e.g. 0xC4 (absolute encoder error).
    pub code: u8,
    pub at_s: f64,
}

/// The bring-up extras of `culturesim arm`; the default (none) is what the closed loop uses.
/// The emulator's extras are refused on a real bus.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BringUp {
    /// The emulated arm starts folded.
    pub start_folded: bool,
    /// The emulated arm raises this status (errors halt it).
    pub emulate_status: Option<EmulatedStatus>,
    /// The emulated arm sends nothing (a dead bus).
    pub silent: bool,
    /// Replaces `connect_timeout_s`, s.
    pub timeout_s: Option<f64>,
}

/// Build a Manus driver: the one way the closed loop ([`open`]) and `culturesim arm` both
/// use. `cfg` is validated (after `bring_up.timeout_s` replaces its connect timeout); the
/// emulator, when `bus` is one, runs at `cfg`'s nominal cycle and joint unit
/// ([`EmulatorConfig::matching`]). `log`: a candump log of every frame. The driver is not yet
/// connected: call [`ManusDriver::settle`] or [`ManusDriver::connect`].
pub fn open_driver(
    mut cfg: ManusConfig,
    bus: ManusBus<'_>,
    log: Option<&Path>,
    bring_up: &BringUp,
) -> Result<ManusDriver, ManusError> {
    if let Some(t) = bring_up.timeout_s {
        cfg.connect_timeout_s = t;
    }
    cfg.validate()?;
    match bus {
        ManusBus::Emulated { realtime } => {
            let emu = EmulatorConfig {
                start_folded: bring_up.start_folded,
                ..EmulatorConfig::matching(&cfg)
            };
            let mut driver = if realtime {
                ManusDriver::emulated_realtime(cfg, emu, log)?
            } else {
                ManusDriver::emulated(cfg, emu, log)?
            };
            let (silent, status) = (bring_up.silent, bring_up.emulate_status);
            driver.with_emulator(|e| {
                e.set_silent(silent);
                if let Some(s) = status {
                    e.raise_at(s.code, s.at_s);
                }
            });
            Ok(driver)
        }
        ManusBus::SocketCan { iface } => {
            let emulator_only = [
                (bring_up.start_folded, "--folded"),
                (bring_up.emulate_status.is_some(), "--emulate-status"),
                (bring_up.silent, "--silent"),
            ];
            if let Some((_, flag)) = emulator_only.iter().find(|(set, _)| *set) {
                return Err(ManusError::EmulatorOnly(flag));
            }
            ManusDriver::socketcan(cfg, iface, log)
        }
    }
}

/// Open the Manus driver for `choice` (`ManusSim`: the emulator on an in-memory bus, in
/// simulated time unless `opts.realtime`; `Manus`: SocketCAN interface `opts.can`, real time),
/// settled in the configured box.
pub fn open(
    choice: ArmDriver,
    scene: &Scene,
    opts: &ArmOptions,
) -> Result<Box<dyn super::arm::Arm>, ManusError> {
    let cfg = ManusConfig::from_scene(&scene.arm);
    cfg.validate()?;
    let bus = ManusBus::from_options(choice, opts)?;
    let mut driver = open_driver(cfg, bus, opts.can_log.as_deref(), &BringUp::default())?;
    driver.settle()?;
    Ok(Box::new(driver))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_from_the_built_in_defaults_validates_and_maps_commands() {
        let cfg = ManusConfig::from_scene(&ArmScene::default());
        cfg.validate().unwrap();
        assert_eq!(
            cfg.command_move(Some(ArmCommand::Left)),
            Some(AxisMove {
                axis: 0,
                speed: -10.0
            })
        );
        assert_eq!(
            cfg.command_move(Some(ArmCommand::Right)),
            Some(AxisMove {
                axis: 0,
                speed: 10.0
            })
        );
        assert_eq!(cfg.command_move(Some(ArmCommand::Hold)), None);
        assert_eq!(cfg.command_move(None), None);
        assert_eq!(cfg.joint_limits_deg[0], (-90.0, 90.0));
        assert_eq!(cfg.ceiling(MotionBox::Cartesian, 0), 90);
        assert_eq!(cfg.ceiling(MotionBox::Cartesian, 3), 5);
    }

    #[test]
    fn bad_configs_are_refused_with_the_key_named() {
        let base = ManusConfig::from_scene(&ArmScene::default());
        let mut c = base.clone();
        c.left.speed = -1.0; // 0.2 units
        assert!(c.validate().unwrap_err().to_string().contains("left"));
        let mut c = base.clone();
        c.link_timeout_s = 0.05;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("link_timeout_s")
        );
        let mut c = base.clone();
        c.axis_signs[2] = 0.5;
        assert!(c.validate().unwrap_err().to_string().contains("axis_signs"));
        let mut c = base.clone();
        c.joint_limits_deg[0] = (10.0, -10.0);
        assert!(c.validate().unwrap_err().to_string().contains("axis 1"));
        let mut c = base;
        c.ceiling(MotionBox::Joint, 0);
        c.max_joint_units = 0;
        assert!(c.validate().is_err());
        let mut big = ManusConfig::from_scene(&ArmScene::default());
        big.max_ypr_units = 100;
        assert_eq!(
            big.ceiling(MotionBox::Cartesian, 4),
            protocol::MAX_UNITS_YPR
        );
    }
}
