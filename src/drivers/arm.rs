//! The `Arm` interface and the simulated arm.
//!
//! The simulated arm has six revolute joints (base yaw, shoulder, elbow, wrist pitch, wrist
//! roll, gripper yaw), each with limits in degrees. A decoder command moves it for one control
//! period: `left` turns the base yaw at `arm.yaw_speed_deg_per_s` towards negative angles,
//! `right` towards positive ones, `up`/`down` move the shoulder, anything else holds still. At a
//! limit the joint stops ("as far left as it can", the paper's arm). The gripper camera looks
//! along the base yaw plus the gripper yaw.

use serde::Serialize;

use crate::scene::{Arm as ArmScene, ArmCommand};

/// Joint count of the simulated arm.
pub const JOINTS: usize = 6;

/// The arm's state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ArmState {
    pub joints_deg: [f64; JOINTS],
    /// Some joint is at one of its limits.
    pub at_limit: bool,
}

impl ArmState {
    /// Azimuth the gripper camera looks along, degrees (left negative).
    pub fn camera_azimuth_deg(&self) -> f64 {
        self.joints_deg[0] + self.joints_deg[5]
    }
}

/// What drives an arm: one command for one control period at a time.
pub trait Arm: Send {
    /// Apply `command` for `duration_s`; returns the state after it.
    fn command(&mut self, command: Option<ArmCommand>, duration_s: f64) -> ArmState;
    /// Stop all motion now.
    fn stop(&mut self);
    fn state(&self) -> ArmState;
    /// A latched fault that keeps the arm from moving (a real arm's error status, a lost
    /// link), in words; `None` when it can move.
    fn fault(&self) -> Option<String> {
        None
    }
    /// The simulated arm, if this is it (its state can be saved and restored).
    fn as_sim(&self) -> Option<&SimArm> {
        None
    }
}

/// The simulated 6-DOF arm.
#[derive(Debug, Clone)]
pub struct SimArm {
    joints: [f64; JOINTS],
    limits: [(f64, f64); JOINTS],
    speed_deg_per_s: f64,
    at_limit: bool,
}

impl SimArm {
    pub fn new(scene: &ArmScene) -> SimArm {
        let mut limits = [
            (-150.0, 150.0),
            (-80.0, 80.0),
            (-120.0, 120.0),
            (-90.0, 90.0),
            (-180.0, 180.0),
            (-90.0, 90.0),
        ];
        limits[0] = (scene.yaw_min_deg, scene.yaw_max_deg);
        SimArm {
            joints: [0.0; JOINTS],
            limits,
            speed_deg_per_s: scene.yaw_speed_deg_per_s,
            at_limit: false,
        }
    }
}

impl Arm for SimArm {
    fn as_sim(&self) -> Option<&SimArm> {
        Some(self)
    }
    fn command(&mut self, command: Option<ArmCommand>, duration_s: f64) -> ArmState {
        let step = self.speed_deg_per_s * duration_s.max(0.0);
        let (joint, delta) = match command {
            Some(ArmCommand::Left) => (0, -step),
            Some(ArmCommand::Right) => (0, step),
            Some(ArmCommand::Up) => (1, step),
            Some(ArmCommand::Down) => (1, -step),
            Some(ArmCommand::Hold) | None => (0, 0.0),
        };
        let (lo, hi) = self.limits[joint];
        let target = self.joints[joint] + delta;
        self.joints[joint] = target.clamp(lo, hi);
        self.at_limit = delta != 0.0 && (target <= lo || target >= hi);
        self.state()
    }

    fn stop(&mut self) {}

    fn state(&self) -> ArmState {
        ArmState {
            joints_deg: self.joints,
            at_limit: self.at_limit,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_move_the_arm_and_it_stops_at_its_limits() {
        let mut arm = SimArm::new(&ArmScene::default());
        let s = arm.command(Some(ArmCommand::Left), 0.2);
        assert_eq!(s.joints_deg[0], -2.0);
        arm.command(Some(ArmCommand::Right), 0.4);
        assert_eq!(arm.state().joints_deg[0], 2.0);
        arm.command(None, 0.2);
        assert_eq!(arm.state().joints_deg[0], 2.0);
        for _ in 0..100 {
            arm.command(Some(ArmCommand::Left), 0.2);
        }
        let s = arm.state();
        assert_eq!(s.joints_deg[0], -90.0);
        assert!(s.at_limit);
        assert_eq!(s.camera_azimuth_deg(), -90.0);
    }
}
