//! Drivers: what consumes the decoder's commands. [`arm`] is the `Arm` interface and the
//! simulated 6-DOF arm (the headless default); [`manus`] drives a Manus ARM over CAN (and its
//! emulator on an in-memory bus).

pub mod arm;
pub mod manus;

use std::path::PathBuf;

use crate::scene::Scene;

/// Which arm a closed loop drives (`--arm`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ArmChoice {
    /// The simulated 6-DOF arm (no bus).
    Sim,
    /// The Manus driver against the Manus emulator on an in-memory CAN bus.
    ManusSim,
    /// The Manus driver on a SocketCAN interface.
    Manus,
}

impl std::str::FromStr for ArmChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "sim" => Ok(ArmChoice::Sim),
            "manus-sim" => Ok(ArmChoice::ManusSim),
            "manus" => Ok(ArmChoice::Manus),
            other => Err(format!("--arm {other}: use sim, manus-sim or manus")),
        }
    }
}

/// Options for opening an arm.
#[derive(Debug, Clone, Default)]
pub struct ArmOptions {
    /// SocketCAN interface for `manus` (e.g. can0).
    pub can: Option<String>,
    /// Log every CAN frame sent and received, in candump's log format.
    pub can_log: Option<PathBuf>,
    /// Run in real time (a real arm, or the emulator paced by the wall clock) rather than in
    /// simulated time.
    pub realtime: bool,
}

/// Open the arm a closed loop drives.
pub fn open_arm(
    choice: &ArmChoice,
    scene: &Scene,
    opts: &ArmOptions,
) -> anyhow::Result<Box<dyn arm::Arm>> {
    match choice {
        ArmChoice::Sim => {
            if opts.can.is_some() || opts.can_log.is_some() {
                anyhow::bail!("--can and --can-log need --arm manus or manus-sim");
            }
            Ok(Box::new(arm::SimArm::new(&scene.arm)))
        }
        ArmChoice::ManusSim | ArmChoice::Manus => manus::open(choice, scene, opts),
    }
}
