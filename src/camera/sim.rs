//! The synthetic camera, the headless default: a pinhole camera on the gripper looking along the
//! arm's camera azimuth, in a world of a background with floor shading and discs (the red target,
//! the distractors) at fixed directions from the arm base. Directions are (azimuth, elevation)
//! pairs in degrees, as a `DVec2`; image sizes in pixels.

use glam::DVec2;
use image::{Rgb, RgbImage};

use super::{Camera, CameraError, Frame};
use crate::drivers::arm::ArmState;
use crate::scene::Camera as CameraScene;

/// A disc in the synthetic world: direction from the arm base, angular size, colour.
#[derive(Debug, Clone, Copy)]
struct Disc {
    /// (azimuth, elevation), degrees.
    direction_deg: DVec2,
    radius_deg: f64,
    rgb: [u8; 3],
}

/// The synthetic camera: a pinhole camera on the gripper looking along the arm's camera
/// azimuth; the world is a background with a floor shading and discs (the red target, the
/// distractors) at fixed directions from the arm base.
pub struct SimCamera {
    width: u32,
    height: u32,
    fov_deg: f64,
    background: [u8; 3],
    discs: Vec<Disc>,
}

impl SimCamera {
    pub fn new(scene: &CameraScene) -> SimCamera {
        let mut discs = vec![Disc {
            direction_deg: DVec2::new(scene.target_azimuth_deg, scene.target_elevation_deg),
            radius_deg: scene.target_size_deg / 2.0,
            rgb: scene.target_rgb,
        }];
        discs.extend(scene.distractors.iter().map(|d| Disc {
            direction_deg: DVec2::new(d.azimuth_deg, d.elevation_deg),
            radius_deg: d.size_deg / 2.0,
            rgb: d.rgb,
        }));
        SimCamera {
            width: scene.width_px,
            height: scene.height_px,
            fov_deg: scene.fov_deg,
            background: scene.background_rgb,
            discs,
        }
    }

    /// Render the view along `camera_azimuth_deg`.
    pub fn render(&self, camera_azimuth_deg: f64) -> RgbImage {
        let (w, h) = (self.width, self.height);
        // Focal length in pixels: the half-width subtends half the field of view.
        let f = (w as f64 / 2.0) / (self.fov_deg.to_radians() / 2.0).tan();
        // A pixel's azimuth depends only on its column and its elevation only on its row, so
        // each is computed once per column and once per row.
        let az: Vec<f64> = (0..w)
            .map(|x| ((x as f64 + 0.5 - w as f64 / 2.0) / f).atan().to_degrees())
            .collect();
        let el: Vec<f64> = (0..h)
            .map(|y| ((h as f64 / 2.0 - y as f64 - 0.5) / f).atan().to_degrees())
            .collect();
        // Discs relative to the camera, azimuth wrapped to (−180, 180].
        let rel: Vec<Disc> = self
            .discs
            .iter()
            .map(|d| Disc {
                direction_deg: DVec2::new(
                    wrap_deg(d.direction_deg.x - camera_azimuth_deg),
                    d.direction_deg.y,
                ),
                ..*d
            })
            .collect();
        let bg = self.background;
        RgbImage::from_fn(w, h, |x, y| {
            let ray = DVec2::new(az[x as usize], el[y as usize]);
            // The last disc drawn wins where discs overlap (distractors in front of the target).
            let hit = rel
                .iter()
                .rev()
                .find(|d| (ray - d.direction_deg).length_squared() <= d.radius_deg * d.radius_deg);
            match hit {
                Some(d) => Rgb(d.rgb),
                None => {
                    // Floor below the horizon, a little darker with depth.
                    let e = ray.y;
                    let k = if e < 0.0 {
                        0.75 + 0.25 * (e / 45.0).max(-1.0)
                    } else {
                        1.0
                    };
                    Rgb(bg.map(|c| (c as f64 * k).round() as u8))
                }
            }
        })
    }
}

impl Camera for SimCamera {
    fn capture(&mut self, t_s: f64, arm: &ArmState) -> Result<Frame, CameraError> {
        Ok(Frame {
            t_s,
            image: self.render(arm.camera_azimuth_deg()),
        })
    }

    fn describe(&self) -> String {
        format!(
            "synthetic camera {}x{}, {}° field of view",
            self.width, self.height, self.fov_deg
        )
    }
}

/// Angle wrapped to (−180, 180].
pub fn wrap_deg(a: f64) -> f64 {
    let r = a.rem_euclid(360.0);
    if r > 180.0 { r - 360.0 } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Perception;
    use crate::scene::Perception as PerceptionScene;

    #[test]
    fn synthetic_view_follows_the_arm() {
        let scene = CameraScene {
            target_azimuth_deg: 20.0,
            ..CameraScene::default()
        };
        let cam = SimCamera::new(&scene);
        let p = Perception::new(&PerceptionScene::default());
        // Facing 0°: the target is right of centre.
        let d = p.perceive(&cam.render(0.0));
        assert!(d.right && !d.left, "{d:?}");
        // Facing the target: it straddles the centre.
        let d = p.perceive(&cam.render(20.0));
        assert!(d.left && d.right, "{d:?}");
        assert!((d.left_fraction - d.right_fraction).abs() < 0.01, "{d:?}");
        // Past it: left of centre. Facing away: nothing.
        let d = p.perceive(&cam.render(40.0));
        assert!(d.left && !d.right, "{d:?}");
        let d = p.perceive(&cam.render(-160.0));
        assert!(!d.left && !d.right, "{d:?}");
    }

    #[test]
    fn distractors_are_not_red_and_hide_what_is_behind_them() {
        let scene = CameraScene {
            target_azimuth_deg: 10.0,
            distractors: vec![
                crate::scene::Distractor {
                    azimuth_deg: -15.0,
                    elevation_deg: 0.0,
                    size_deg: 10.0,
                    rgb: [30, 60, 220],
                },
                crate::scene::Distractor {
                    azimuth_deg: -15.0,
                    elevation_deg: 10.0,
                    size_deg: 8.0,
                    rgb: [240, 140, 20],
                },
            ],
            ..CameraScene::default()
        };
        let img = SimCamera::new(&scene).render(0.0);
        let p = Perception::new(&PerceptionScene::default());
        let d = p.perceive(&img);
        assert!(d.right && !d.left, "{d:?}");
        let blue = img.pixels().filter(|px| px.0 == [30, 60, 220]).count();
        assert!(blue > 50, "{blue}");
    }
}
