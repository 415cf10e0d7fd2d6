//! Camera sources: what the gripper camera sees, and which pads it stimulates.
//!
//! A [`Frame`] is an RGB image with the simulated time it was taken (s). Sources implement
//! [`Camera`]: the synthetic camera ([`SimCamera`] in `sim.rs`, the headless default) renders the
//! red target and distractors of other colours as seen from the arm's current pose, so the view
//! changes as the arm turns; [`DirCamera`] (`dir.rs`) plays a folder of image files; a V4L2
//! webcam (`v4l.rs`) sits behind the `v4l` cargo feature. [`Perception`] (`perception.rs`)
//! converts each frame to HSV ([`rgb_to_hsv`], the one place colour conversion happens),
//! thresholds for red (the hue range may wrap through 0°) and decides from the red fraction of
//! each image half whether the left pads, the right pads, both or neither are stimulated until
//! the next frame. Angles are in degrees.

use std::path::{Path, PathBuf};

use image::RgbImage;

mod dir;
mod perception;
mod sim;
mod v4l;

pub use dir::DirCamera;
pub use perception::{Perceived, Perception, rgb_to_hsv};
pub use sim::{SimCamera, wrap_deg};

use crate::drivers::arm::ArmState;
use crate::scene::{Camera as CameraScene, CameraSource};

/// One camera frame: an RGB image and the (simulated) time it was taken.
#[derive(Debug, Clone)]
pub struct Frame {
    pub t_s: f64,
    pub image: RgbImage,
}

/// Why a camera could not be opened or could not give a frame. The inner errors are part of
/// the message (as in the culture file's errors), not a `source()`, so `{:#}` prints each once.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error("camera folder {}: {error}", path.display())]
    Dir { path: PathBuf, error: DirError },
    #[error("camera image {}: {error}", path.display())]
    Image { path: PathBuf, error: ImageError },
    #[error("--camera {0}: use sim, dir:PATH or v4l:DEVICE")]
    Spec(String),
    #[error("v4l camera {device}: {error}")]
    V4l { device: String, error: V4lError },
}

/// What is wrong with an image folder.
#[derive(Debug, thiserror::Error)]
pub enum DirError {
    #[error(transparent)]
    Read(#[from] std::io::Error),
    #[error("no .png, .jpg or .jpeg files in it")]
    NoImages,
}

/// What is wrong with one image of a folder.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error(transparent)]
    Decode(#[from] image::ImageError),
    #[error("empty image")]
    Empty,
}

/// What is wrong with a V4L2 device.
#[derive(Debug, thiserror::Error)]
pub enum V4lError {
    #[error(transparent)]
    Io(#[from] std::io::Error),
    #[error("the device offers {fourcc} instead of RGB24")]
    NotRgb24 { fourcc: String },
    #[error("short frame: {got} of {need} bytes")]
    ShortFrame { got: usize, need: usize },
    #[error(
        "this culturesim was built without the `v4l` feature (cargo build --release --features \
         v4l)"
    )]
    NotBuilt,
}

/// A source of frames. `capture` is called at the camera's rate with the arm's current state.
pub trait Camera {
    fn capture(&mut self, t_s: f64, arm: &ArmState) -> Result<Frame, CameraError>;
    /// One line saying what this camera is.
    fn describe(&self) -> String;
}

/// Which camera to open: the scene's `camera.source`/`camera.path`, or `--camera SPEC`
/// (`sim`, `dir:PATH`, `v4l:DEVICE`).
pub fn open(scene: &CameraScene, spec: Option<&str>) -> Result<Box<dyn Camera>, CameraError> {
    let (source, path) = match spec {
        None => (scene.source, scene.path.clone()),
        Some("sim") => (CameraSource::Sim, None),
        Some(s) => match s.split_once(':') {
            Some(("dir", p)) if !p.is_empty() => (CameraSource::Dir, Some(p.to_string())),
            Some(("v4l", d)) if !d.is_empty() => (CameraSource::V4l, Some(d.to_string())),
            _ => return Err(CameraError::Spec(s.to_string())),
        },
    };
    match source {
        CameraSource::Sim => Ok(Box::new(SimCamera::new(scene))),
        CameraSource::Dir => {
            let p = path.ok_or_else(|| CameraError::Spec("dir".into()))?;
            Ok(Box::new(DirCamera::open(Path::new(&p))?))
        }
        CameraSource::V4l => {
            let d = path.ok_or_else(|| CameraError::Spec("v4l".into()))?;
            self::v4l::open(&d, scene)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Perception as PerceptionScene;
    use image::Rgb;

    fn frame(w: u32, h: u32, red_cols: std::ops::Range<u32>) -> RgbImage {
        RgbImage::from_fn(w, h, |x, _| {
            if red_cols.contains(&x) {
                Rgb([230, 20, 20])
            } else {
                Rgb([20, 200, 40])
            }
        })
    }

    #[test]
    fn camera_specs_and_folders() {
        let scene = CameraScene::default();
        assert!(matches!(
            open(&scene, Some("usb")),
            Err(CameraError::Spec(_))
        ));
        assert!(matches!(
            open(&scene, Some("dir:")),
            Err(CameraError::Spec(_))
        ));
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(
            DirCamera::open(dir.path()),
            Err(CameraError::Dir { .. })
        ));
        frame(8, 4, 0..2).save(dir.path().join("a.png")).unwrap();
        frame(8, 4, 6..8).save(dir.path().join("b.png")).unwrap();
        std::fs::write(dir.path().join("c.png"), b"not a png").unwrap();
        let mut cam = DirCamera::open(dir.path()).unwrap();
        let arm = crate::drivers::arm::SimArm::new(&crate::scene::Arm::default());
        use crate::drivers::arm::Arm;
        let p = Perception::new(&PerceptionScene::default());
        let a = cam.capture(0.0, &arm.state()).unwrap();
        assert!(p.perceive(&a.image).left);
        let b = cam.capture(0.1, &arm.state()).unwrap();
        assert!(p.perceive(&b.image).right);
        let e = cam.capture(0.2, &arm.state()).unwrap_err().to_string();
        assert!(e.contains("c.png"), "{e}");
        // Then it starts over.
        assert!(
            p.perceive(&cam.capture(0.3, &arm.state()).unwrap().image)
                .left
        );
        if !cfg!(feature = "v4l") {
            let e = open(&scene, Some("v4l:/dev/video0"))
                .err()
                .unwrap()
                .to_string();
            assert!(e.contains("--features v4l"), "{e}");
        }
    }
}
