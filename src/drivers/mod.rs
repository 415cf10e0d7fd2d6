//! Drivers: what consumes the decoder's commands. [`arm`] is the `Arm` interface and the
//! simulated 6-DOF arm (the headless default); [`manus`] drives a Manus ARM over CAN (and its
//! emulator on an in-memory bus).

pub mod arm;
pub mod manus;

use std::path::PathBuf;

use crate::scene::{ArmDriver, Scene};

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

/// Why the closed loop's arm did not open.
#[derive(Debug, thiserror::Error)]
pub enum OpenArmError {
    #[error("--can and --can-log need --arm manus or manus-sim")]
    CanWithoutManus,
    #[error(transparent)]
    Manus(#[from] manus::ManusError),
}

/// Open the arm a closed loop drives.
pub fn open_arm(
    choice: ArmDriver,
    scene: &Scene,
    opts: &ArmOptions,
) -> Result<Box<dyn arm::Arm>, OpenArmError> {
    match choice {
        ArmDriver::Sim => {
            if opts.can.is_some() || opts.can_log.is_some() {
                return Err(OpenArmError::CanWithoutManus);
            }
            Ok(Box::new(arm::SimArm::new(&scene.arm)))
        }
        ArmDriver::ManusSim | ArmDriver::Manus => Ok(manus::open(choice, scene, opts)?),
    }
}
