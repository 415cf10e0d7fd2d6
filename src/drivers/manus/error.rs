//! The Manus driver's typed errors: a configuration value out of range ([`ConfigError`]), a
//! re-arm refused ([`RearmError`]), an arm that did not come up ([`ConnectError`]) and anything
//! that stops a driver from opening ([`ManusError`]). Every message names what is wrong (the
//! key, the interface, the identifier, the status code) in the words the CLI prints; the
//! binary adds context with anyhow at its edge.

use std::io;
use std::path::PathBuf;

use super::protocol::{ControlBox, IdsError, Status};
use super::transport;

/// A latched fault: motion is refused until [`Core::rearm`](super::driver::Core::rearm).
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

/// A [`ManusConfig`](super::ManusConfig) value that cannot be used, with its key named.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error(transparent)]
    Ids(#[from] IdsError),
    #[error("manus {key} = {value}: must be within [{lo}, {hi}]")]
    OutOfRange {
        key: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
    },
    #[error("manus stop_frames = {0}: must be 1 to 100")]
    StopFrames(u32),
    #[error("manus {key} = {units}: must be at least 1")]
    Ceiling { key: &'static str, units: i8 },
    #[error("manus axis_signs: {0} is neither 1 nor -1")]
    AxisSign(f64),
    #[error("manus {what} limit of axis {axis}: [{lo}, {hi}] is not an interval")]
    Limit {
        what: &'static str,
        /// 1-based, as the arm's axes are numbered.
        axis: usize,
        lo: f64,
        hi: f64,
    },
    #[error("manus {command}: axis {axis} (use 0-5)")]
    CommandAxis { command: &'static str, axis: usize },
    #[error("manus {command}: speed {speed} is not finite")]
    CommandSpeed { command: &'static str, speed: f64 },
    #[error(
        "manus {command}: {speed} {si}/s is below half a velocity unit ({unit} {si}/s) and would \
         never move the arm"
    )]
    BelowHalfUnit {
        command: &'static str,
        speed: f64,
        /// One velocity unit of the axis, mm/s or deg/s.
        unit: f64,
        /// "mm" or "deg".
        si: &'static str,
    },
}

/// Why [`ManusDriver::rearm`](super::ManusDriver::rearm) refused to clear a fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RearmError {
    #[error("no reply slot (0x37F) seen yet")]
    NoSlotYet,
    #[error("the link is lost: no reply slots (0x37F)")]
    LinkLost,
    #[error("the arm still reports {}", .0.describe())]
    ArmStillReports(Status),
}

/// The arm did not come up within the connect timeout, or faulted while it did.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConnectError {
    #[error("Manus arm: {0}")]
    Fault(Fault),
    #[error(
        "no Manus reply slot (0x37F) within {timeout_s} s: is the arm powered and is the \
         interface at 250 kbit/s (ip link set IFACE type can bitrate 250000)?"
    )]
    NoSlot { timeout_s: f64 },
    #[error("no status frame (0x350) within {timeout_s} s")]
    NoStatus { timeout_s: f64 },
    #[error("the arm did not get ready within {timeout_s} s (status {})", status.describe())]
    NotReady { timeout_s: f64, status: Status },
    #[error(
        "the arm did not enter the {} box within {timeout_s} s (status {}; if it is folded, run \
         `culturesim arm ... fold-out` first)",
        want.name(),
        status.describe()
    )]
    NotInBox {
        timeout_s: f64,
        want: ControlBox,
        status: Status,
    },
}

/// Why a Manus driver did not open.
#[derive(Debug, thiserror::Error)]
pub enum ManusError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Transport(#[from] transport::OpenError),
    /// The OS error is in the message, so not also a `source()` (`{:#}` would repeat it).
    #[error("--can-log {}: cannot create it: {error}", path.display())]
    Log { path: PathBuf, error: io::Error },
    #[error("cannot start the {thread} thread: {error}")]
    Thread {
        thread: &'static str,
        error: io::Error,
    },
    #[error(transparent)]
    Connect(#[from] ConnectError),
    #[error("--can {iface} drives a real arm: use --arm manus (manus-sim is the emulator)")]
    CanWithEmulator { iface: String },
    #[error("--arm manus needs --can IFACE (e.g. --can can0)")]
    NeedsCan,
    #[error("--arm sim is not a Manus arm")]
    NotManus,
    /// A bring-up option of the emulated arm asked of a real one.
    #[error("{0} applies to the emulated arm only")]
    EmulatorOnly(&'static str),
}
