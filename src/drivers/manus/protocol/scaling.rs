//! Units of the protocol (from the public drivers the parent module names): position LSBs (0.022 mm, 0.1 deg), velocity units
//! (1.1 mm/s, 5 deg/s, the joint unit a guess), the speed maxima of the velocity bytes, the
//! arm's joint and cartesian limits, and the pure conversions between raw values and SI
//! (mm, deg, mm/s, deg/s), rounded and saturated, never wrapped.

use glam::DVec3;

use super::MotionBox;

/// A cartesian pose of the arm (box 1's six axes) in SI: the position as a vector, so that
/// bearings and distances read as geometry, and the orientation angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianPose {
    /// X, Y, Z, mm. The arm's own directions are undocumented [?]; UML's labels are +X
    /// forward, +Y left, +Z up.
    pub position_mm: DVec3,
    /// Yaw, pitch, roll, deg.
    pub orientation_deg: DVec3,
}

impl CartesianPose {
    /// From the six axes in the protocol's order: X, Y, Z (mm), yaw, pitch, roll (deg).
    pub fn from_axes(a: [f64; 6]) -> CartesianPose {
        CartesianPose {
            position_mm: DVec3::new(a[0], a[1], a[2]),
            orientation_deg: DVec3::new(a[3], a[4], a[5]),
        }
    }

    /// The six axes in the protocol's order, for code indexed by axis (jog, soft limits).
    pub fn axes(&self) -> [f64; 6] {
        let (p, o) = (self.position_mm, self.orientation_deg);
        [p.x, p.y, p.z, o.x, o.y, o.z]
    }

    /// The base yaw the position implies, deg, left negative: the bearing of the gripper in
    /// the horizontal plane, -atan2(Y, X) with UML's +Y left.
    pub fn base_yaw_deg(&self) -> f64 {
        -self.position_mm.y.atan2(self.position_mm.x).to_degrees()
    }
}

/// Hard protocol maxima of the velocity bytes (TU), in protocol units.
pub const MAX_UNITS_XYZ: i8 = 127;
pub const MAX_UNITS_YPR: i8 = 10;
pub const MAX_UNITS_JOINT: i8 = 10;
pub const MAX_UNITS_GRIPPER: i8 = 15;
pub const MAX_UNITS_LIFT: i8 = 1;

/// Position LSBs: X/Y/Z about 0.022 mm, angles 0.1 deg [C+].
pub const XYZ_MM_PER_LSB: f64 = 0.022;
pub const ANGLE_DEG_PER_LSB: f64 = 0.1;
/// Velocity units: one XYZ unit is 0.022 mm per 20 ms servo tick = 1.1 mm/s; one YPR unit is
/// 0.1 deg per tick = 5 deg/s (UML comments, \[C\]).
pub const XYZ_MM_S_PER_UNIT: f64 = XYZ_MM_PER_LSB / 0.020;
pub const YPR_DEG_S_PER_UNIT: f64 = ANGLE_DEG_PER_LSB / 0.020;
/// The joint velocity unit is not documented anywhere [?]; this guess assumes it matches YPR.
/// Measure it on the arm (command one unit for N cycles) and set `ManusConfig`'s value.
pub const JOINT_DEG_S_PER_UNIT_GUESS: f64 = YPR_DEG_S_PER_UNIT;

/// Joint position limits, deg (TU): J1..J6, J5 0..126.6.
pub const JOINT_LIMITS_DEG: [(f64, f64); 6] = [
    (-180.0, 180.0),
    (-180.0, 180.0),
    (-180.0, 180.0),
    (-180.0, 180.0),
    (0.0, 126.6),
    (-180.0, 180.0),
];

/// Cartesian position limits (TU): X/Y/Z mm, then yaw, pitch, roll deg.
pub const CART_LIMITS: [(f64, f64); 6] = [
    (-720.0, 720.0),
    (-720.0, 720.0),
    (-720.0, 720.0),
    (-180.0, 180.0),
    (-90.0, 90.0),
    (-180.0, 180.0),
];

/// The protocol maximum of velocity axis `i` (0-5) in `mode`.
pub fn max_units(mode: MotionBox, i: usize) -> i8 {
    match mode {
        MotionBox::Cartesian if i < 3 => MAX_UNITS_XYZ,
        MotionBox::Cartesian => MAX_UNITS_YPR,
        MotionBox::Joint => MAX_UNITS_JOINT,
    }
}

/// Raw position of axis `i` (0-5) in `mode` to mm or deg.
pub fn position_si(mode: MotionBox, i: usize, raw: i16) -> f64 {
    if mode.is_linear(i) {
        f64::from(raw) * XYZ_MM_PER_LSB
    } else {
        f64::from(raw) * ANGLE_DEG_PER_LSB
    }
}

/// mm or deg to the raw position of axis `i`, rounded and saturated to int16 (NaN gives 0).
pub fn position_raw(mode: MotionBox, i: usize, si: f64) -> i16 {
    let lsb = if mode.is_linear(i) {
        XYZ_MM_PER_LSB
    } else {
        ANGLE_DEG_PER_LSB
    };
    saturate_i16(si / lsb)
}

/// An angle in degrees wrapped into [-180, 180) (CC wraps raw 0..3600 into +/-1800).
pub fn wrap_deg(deg: f64) -> f64 {
    if !deg.is_finite() {
        return deg;
    }
    (deg + 180.0).rem_euclid(360.0) - 180.0
}

/// Round and saturate to int16; NaN gives 0.
pub fn saturate_i16(x: f64) -> i16 {
    if x.is_nan() {
        0
    } else {
        x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }
}

/// A speed in SI units (mm/s or deg/s) to protocol units of `unit_si` each, rounded half away
/// from zero and saturated to +/-`max` (never wrapped). NaN and non-positive units give 0.
pub fn speed_units(speed_si: f64, unit_si: f64, max: i8) -> i8 {
    if unit_si.is_nan() || unit_si <= 0.0 || speed_si.is_nan() {
        return 0;
    }
    let m = f64::from(max.max(0));
    (speed_si / unit_si).round().clamp(-m, m) as i8
}

/// Protocol units back to SI.
pub fn units_speed(units: i8, unit_si: f64) -> f64 {
    f64::from(units) * unit_si
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cartesian_pose_keeps_the_axis_order_and_bears_left_negative() {
        let a = [400.0, 400.0, 300.0, 10.0, -20.0, 30.0];
        let p = CartesianPose::from_axes(a);
        assert_eq!(p.axes(), a);
        assert_eq!(p.position_mm.z, 300.0);
        assert!(
            (p.base_yaw_deg() + 45.0).abs() < 1e-12,
            "{}",
            p.base_yaw_deg()
        );
        assert_eq!(
            CartesianPose::from_axes([400.0, 0.0, 0.0, 0.0, 0.0, 0.0]).base_yaw_deg(),
            0.0
        );
    }

    #[test]
    fn speeds_scale_round_and_clamp() {
        assert!((XYZ_MM_S_PER_UNIT - 1.1).abs() < 1e-12);
        assert!((YPR_DEG_S_PER_UNIT - 5.0).abs() < 1e-12);
        assert_eq!(speed_units(10.0, 5.0, 10), 2);
        assert_eq!(speed_units(-10.0, 5.0, 10), -2);
        assert_eq!(speed_units(12.5, 5.0, 10), 3); // half away from zero
        assert_eq!(speed_units(1000.0, 5.0, 10), 10);
        assert_eq!(speed_units(-1e9, 1.1, 127), -127);
        assert_eq!(speed_units(f64::NAN, 5.0, 10), 0);
        assert_eq!(speed_units(f64::INFINITY, 5.0, 10), 10);
        assert_eq!(speed_units(3.0, 0.0, 10), 0);
        for u in -127..=127i8 {
            let s = units_speed(u, XYZ_MM_S_PER_UNIT);
            assert_eq!(speed_units(s, XYZ_MM_S_PER_UNIT, 127), u);
        }
    }

    #[test]
    fn positions_scale_and_round_trip() {
        assert!((position_si(MotionBox::Cartesian, 0, 10000) - 220.0).abs() < 1e-9);
        assert!((position_si(MotionBox::Cartesian, 3, -1800) + 180.0).abs() < 1e-9);
        assert!((position_si(MotionBox::Joint, 0, 905) - 90.5).abs() < 1e-9);
        for raw in [i16::MIN, -1800, -1, 0, 1, 1266, i16::MAX] {
            for (mode, i) in [
                (MotionBox::Cartesian, 1),
                (MotionBox::Cartesian, 4),
                (MotionBox::Joint, 0),
            ] {
                assert_eq!(position_raw(mode, i, position_si(mode, i, raw)), raw);
            }
        }
        assert_eq!(position_raw(MotionBox::Joint, 0, 1e9), i16::MAX);
        assert_eq!(position_raw(MotionBox::Joint, 0, f64::NAN), 0);
        assert!((wrap_deg(350.0) + 10.0).abs() < 1e-9);
        assert!((wrap_deg(-190.0) - 170.0).abs() < 1e-9);
        assert_eq!(wrap_deg(45.0), 45.0);
    }
}
