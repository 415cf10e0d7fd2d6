//! Scene sections of the closed loop: the arm (simulated or Manus), the camera, perception and
//! the loop's timing.

use serde::{Deserialize, Serialize};

#[allow(unused_imports, reason = "the sections name each other's types")]
use super::*;

/// Arm driver (`arm.driver`, `--arm`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ArmDriver {
    /// Simulated 6-DOF arm.
    Sim,
    /// Manus ARM over CAN.
    Manus,
    /// The Manus driver against the Manus emulator on an in-memory bus.
    #[serde(alias = "manus-sim")]
    ManusSim,
}

impl ArmDriver {
    /// The name `--arm` takes and summaries report.
    pub fn name(self) -> &'static str {
        match self {
            ArmDriver::Sim => "sim",
            ArmDriver::ManusSim => "manus-sim",
            ArmDriver::Manus => "manus",
        }
    }
}

/// The arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Arm {
    pub driver: ArmDriver,
    /// Base yaw speed while a left/right command is active, degrees per second.
    pub yaw_speed_deg_per_s: f64,
    /// Base yaw limits, degrees (left negative).
    pub yaw_min_deg: f64,
    pub yaw_max_deg: f64,
    /// The Manus ARM driver (`driver = "manus"` or `"manus_sim"`).
    pub manus: ManusArm,
}

/// Control box the Manus driver moves the arm in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ManusMode {
    /// Joint velocities (J1 is the base yaw).
    Joint,
    /// Cartesian velocities (base yaw estimated from X/Y).
    Cartesian,
}

/// Settings of the Manus ARM driver; the protocol's uncertain parts are here so they can be
/// set from a real arm (see the README's bring-up guide).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ManusArm {
    /// Nominal bus cycle, s (the emulator's period; measured on the arm by the driver).
    pub cycle_s: f64,
    /// Dead-man timeout: motion is zeroed when no command came for this long, s.
    pub deadman_s: f64,
    /// No 0x37F reply slot for this long is a lost link, s.
    pub link_timeout_s: f64,
    /// How long opening the arm waits for it to answer and be ready, s.
    pub connect_timeout_s: f64,
    pub mode: ManusMode,
    /// Joint speed of one protocol velocity unit, deg/s (undocumented; measure it).
    pub joint_deg_s_per_unit: f64,
    /// Joint speed ceiling in protocol units (below the protocol's maximum).
    pub max_joint_units: i8,
    /// Per axis: the arm's direction times this sign is the program's (right and up positive).
    pub axis_signs: [f64; 6],
}

impl Default for ManusArm {
    fn default() -> Self {
        Self {
            cycle_s: 0.060,
            deadman_s: 0.5,
            link_timeout_s: 0.5,
            connect_timeout_s: 2.0,
            mode: ManusMode::Joint,
            joint_deg_s_per_unit: 5.0,
            max_joint_units: 4,
            axis_signs: [1.0; 6],
        }
    }
}

impl Default for Arm {
    fn default() -> Self {
        Self {
            driver: ArmDriver::Sim,
            yaw_speed_deg_per_s: 10.0,
            yaw_min_deg: -90.0,
            yaw_max_deg: 90.0,
            manus: ManusArm::default(),
        }
    }
}

/// Camera source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraSource {
    /// Synthetic camera rendering the targets from the arm's pose.
    Sim,
    /// A folder of image files (PNG or JPEG), in name order, one per frame (`camera.path`).
    Dir,
    /// A V4L2 webcam (`camera.path`, e.g. /dev/video0; needs the `v4l` cargo feature).
    V4l,
}

/// Something the synthetic camera shows besides the red target: a disc of another colour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Distractor {
    /// Azimuth seen from the arm base, degrees (left negative).
    pub azimuth_deg: f64,
    /// Elevation above the camera's axis, degrees.
    #[serde(default)]
    pub elevation_deg: f64,
    /// Angular diameter, degrees.
    #[serde(default = "default_target_size")]
    pub size_deg: f64,
    /// Colour, `[r, g, b]` 0–255.
    pub rgb: [u8; 3],
}

fn default_target_size() -> f64 {
    12.0
}

/// The gripper camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Camera {
    pub source: CameraSource,
    /// Folder (`dir`) or device (`v4l`); unused by `sim`.
    pub path: Option<String>,
    pub width_px: u32,
    pub height_px: u32,
    /// Frames per second (of simulated time).
    pub fps: f64,
    /// Horizontal field of view, degrees.
    pub fov_deg: f64,
    /// Azimuth of the red target seen from the arm base, degrees (left negative).
    pub target_azimuth_deg: f64,
    /// Elevation of the red target above the camera's axis, degrees.
    pub target_elevation_deg: f64,
    /// Angular diameter of the red target, degrees.
    pub target_size_deg: f64,
    /// Colour of the red target, `[r, g, b]`.
    pub target_rgb: [u8; 3],
    /// Background colour, `[r, g, b]`.
    pub background_rgb: [u8; 3],
    /// Discs of other colours in the scene.
    pub distractors: Vec<Distractor>,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            source: CameraSource::Sim,
            path: None,
            width_px: 160,
            height_px: 120,
            fps: 30.0,
            fov_deg: 60.0,
            target_azimuth_deg: 30.0,
            target_elevation_deg: 0.0,
            target_size_deg: default_target_size(),
            target_rgb: [220, 30, 30],
            background_rgb: [90, 110, 100],
            distractors: Vec::new(),
        }
    }
}

/// Perception: which pads a camera frame stimulates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Perception {
    /// Red hues: from `hue_min_deg` to `hue_max_deg`, wrapping through 0° when min > max.
    pub hue_min_deg: f64,
    pub hue_max_deg: f64,
    /// Least saturation (0–1) and value (0–1) of a red pixel.
    pub min_saturation: f64,
    pub min_value: f64,
    /// A half of the image stimulates its pads (`left` / `right`) when at least this fraction
    /// of its pixels is red.
    pub min_fraction: f64,
}

impl Default for Perception {
    fn default() -> Self {
        Self {
            hue_min_deg: 340.0,
            hue_max_deg: 20.0,
            min_saturation: 0.5,
            min_value: 0.3,
            min_fraction: 0.005,
        }
    }
}

/// The closed loop (`culturesim loop`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClosedLoop {
    /// Length of a loop run, s (`--duration` overrides).
    pub duration_s: f64,
    /// Engine steps (ms) per batch: the loop's time grain. Smaller gives less latency and more
    /// per-batch overhead.
    pub batch_ms: u32,
}

impl Default for ClosedLoop {
    fn default() -> Self {
        Self {
            duration_s: 60.0,
            batch_ms: 10,
        }
    }
}

/// Lab Streaming Layer streams (`--lsl`, `--lsl-stim`, `loop --source lsl:NAME`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Lsl {
    /// The published signal's rate, Hz: 0 for the readout's own (25 000 for the extracellular
    /// readout, 1000 for the paper model), or a whole divisor of it (each block of samples
    /// averaged).
    pub signal_rate_hz: f64,
    /// Steps (ms) of signal per pushed chunk: 1 gives the least latency.
    pub chunk_ms: u32,
    /// Seconds an outlet or inlet keeps for a slow peer before dropping the oldest.
    pub buffer_s: u32,
    /// How long to wait for a named stream to appear on the network (`--lsl-stim`,
    /// `--source lsl:NAME`), s.
    pub timeout_s: f64,
    /// `--lsl`: wait up to this long (s) for a consumer of the signal (or, without one, of
    /// the markers) before the first step, so that a recorder started with the run misses
    /// nothing; 0 starts at once.
    pub wait_for_consumer_s: f64,
}

impl Default for Lsl {
    fn default() -> Self {
        Self {
            signal_rate_hz: 0.0,
            chunk_ms: 1,
            buffer_s: 10,
            timeout_s: 10.0,
            wait_for_consumer_s: 0.0,
        }
    }
}
