//! Camera sources and perception: what the gripper camera sees, and which pads it stimulates.
//!
//! A [`Frame`] is an RGB image with the simulated time it was taken. Sources implement
//! [`Camera`]: the synthetic camera ([`SimCamera`], the headless default) renders the red target
//! and distractors of other colours as seen from the arm's current pose, so the view changes as
//! the arm turns; [`DirCamera`] plays a folder of image files; a V4L2 webcam sits behind the
//! `v4l` cargo feature. [`Perception`] converts each frame to HSV ([`rgb_to_hsv`], the one place
//! colour conversion happens), thresholds for red (the hue range may wrap through 0°) and
//! decides from the red fraction of each image half whether the left pads, the right pads, both
//! or neither are stimulated until the next frame.

use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};
use palette::{FromColor, Hsv, Srgb};

use crate::drivers::arm::ArmState;
use crate::scene::{Camera as CameraScene, CameraSource, Perception as PerceptionScene};

/// One camera frame: an RGB image and the (simulated) time it was taken.
#[derive(Debug, Clone)]
pub struct Frame {
    pub t_s: f64,
    pub image: RgbImage,
}

/// What perception made of a frame: the red-pixel fraction of each image half, and which pad
/// sets to stimulate until the next frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Perceived {
    pub left_fraction: f64,
    pub right_fraction: f64,
    pub left: bool,
    pub right: bool,
}

/// Why a camera could not give a frame.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error("camera folder {path}: {message}")]
    Dir { path: String, message: String },
    #[error("camera image {path}: {message}")]
    Image { path: String, message: String },
    #[error("--camera {0}: use sim, dir:PATH or v4l:DEVICE")]
    Spec(String),
    #[error("v4l camera {device}: {message}")]
    V4l { device: String, message: String },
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
            v4l_camera::open(&d, scene)
        }
    }
}

/// A disc in the synthetic world: direction from the arm base, angular size, colour.
#[derive(Debug, Clone, Copy)]
struct Disc {
    azimuth_deg: f64,
    elevation_deg: f64,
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
            azimuth_deg: scene.target_azimuth_deg,
            elevation_deg: scene.target_elevation_deg,
            radius_deg: scene.target_size_deg / 2.0,
            rgb: scene.target_rgb,
        }];
        discs.extend(scene.distractors.iter().map(|d| Disc {
            azimuth_deg: d.azimuth_deg,
            elevation_deg: d.elevation_deg,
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
        let f = (w as f64 / 2.0) / (self.fov_deg.to_radians() / 2.0).tan();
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
                azimuth_deg: wrap_deg(d.azimuth_deg - camera_azimuth_deg),
                ..*d
            })
            .collect();
        let bg = self.background;
        RgbImage::from_fn(w, h, |x, y| {
            let (a, e) = (az[x as usize], el[y as usize]);
            // The last disc drawn wins where discs overlap (distractors in front of the target).
            let hit = rel.iter().rev().find(|d| {
                let (da, de) = (a - d.azimuth_deg, e - d.elevation_deg);
                da * da + de * de <= d.radius_deg * d.radius_deg
            });
            match hit {
                Some(d) => Rgb(d.rgb),
                None => {
                    // Floor below the horizon, a little darker with depth.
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

/// A folder of PNG or JPEG files played in name order, one file per frame, starting over after
/// the last. Each file is decoded when its frame comes (bounded memory).
pub struct DirCamera {
    dir: PathBuf,
    files: Vec<PathBuf>,
    next: usize,
}

impl DirCamera {
    pub fn open(dir: &Path) -> Result<DirCamera, CameraError> {
        let err = |m: String| CameraError::Dir {
            path: dir.display().to_string(),
            message: m,
        };
        let rd = std::fs::read_dir(dir).map_err(|e| err(e.to_string()))?;
        let mut files: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.is_file()
                    && p.extension().and_then(|x| x.to_str()).is_some_and(|x| {
                        matches!(x.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg")
                    })
            })
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(err("no .png, .jpg or .jpeg files in it".into()));
        }
        Ok(DirCamera {
            dir: dir.to_path_buf(),
            files,
            next: 0,
        })
    }
}

impl Camera for DirCamera {
    fn capture(&mut self, t_s: f64, _arm: &ArmState) -> Result<Frame, CameraError> {
        let path = &self.files[self.next % self.files.len()];
        self.next = (self.next + 1) % self.files.len();
        let err = |message: String| CameraError::Image {
            path: path.display().to_string(),
            message,
        };
        let image = image::ImageReader::open(path)
            .map_err(|e| err(e.to_string()))?
            .with_guessed_format()
            .map_err(|e| err(e.to_string()))?
            .decode()
            .map_err(|e| err(e.to_string()))?
            .into_rgb8();
        if image.width() == 0 || image.height() == 0 {
            return Err(err("empty image".into()));
        }
        Ok(Frame { t_s, image })
    }

    fn describe(&self) -> String {
        format!(
            "image folder {} ({} files)",
            self.dir.display(),
            self.files.len()
        )
    }
}

#[cfg(feature = "v4l")]
mod v4l_camera {
    //! A V4L2 webcam (the `v4l` feature): frames captured as RGB24 at the scene's size.
    use super::{Camera, CameraError, Frame};
    use crate::drivers::arm::ArmState;
    use crate::scene::Camera as CameraScene;
    use v4l::io::traits::CaptureStream;
    use v4l::video::Capture;

    pub struct V4lCamera {
        device: String,
        stream: v4l::io::mmap::Stream<'static>,
        width: u32,
        height: u32,
    }

    pub fn open(device: &str, scene: &CameraScene) -> Result<Box<dyn Camera>, CameraError> {
        let err = |m: String| CameraError::V4l {
            device: device.to_string(),
            message: m,
        };
        let dev = v4l::Device::with_path(device).map_err(|e| err(e.to_string()))?;
        let mut fmt = dev.format().map_err(|e| err(e.to_string()))?;
        fmt.width = scene.width_px;
        fmt.height = scene.height_px;
        fmt.fourcc = v4l::FourCC::new(b"RGB3");
        let fmt = dev.set_format(&fmt).map_err(|e| err(e.to_string()))?;
        if fmt.fourcc != v4l::FourCC::new(b"RGB3") {
            return Err(err(format!(
                "the device offers {} instead of RGB24",
                fmt.fourcc
            )));
        }
        let dev: &'static v4l::Device = Box::leak(Box::new(dev));
        let stream = v4l::io::mmap::Stream::with_buffers(dev, v4l::buffer::Type::VideoCapture, 4)
            .map_err(|e| err(e.to_string()))?;
        Ok(Box::new(V4lCamera {
            device: device.to_string(),
            stream,
            width: fmt.width,
            height: fmt.height,
        }))
    }

    impl Camera for V4lCamera {
        fn capture(&mut self, t_s: f64, _arm: &ArmState) -> Result<Frame, CameraError> {
            let (buf, _) = self.stream.next().map_err(|e| CameraError::V4l {
                device: self.device.clone(),
                message: e.to_string(),
            })?;
            let need = (self.width * self.height * 3) as usize;
            let image = image::RgbImage::from_raw(
                self.width,
                self.height,
                buf.get(..need).unwrap_or_default().to_vec(),
            )
            .ok_or_else(|| CameraError::V4l {
                device: self.device.clone(),
                message: format!("short frame: {} of {need} bytes", buf.len()),
            })?;
            Ok(Frame { t_s, image })
        }

        fn describe(&self) -> String {
            format!("V4L2 camera {} {}x{}", self.device, self.width, self.height)
        }
    }
}

#[cfg(not(feature = "v4l"))]
mod v4l_camera {
    use super::{Camera, CameraError};
    use crate::scene::Camera as CameraScene;

    pub fn open(device: &str, _scene: &CameraScene) -> Result<Box<dyn Camera>, CameraError> {
        Err(CameraError::V4l {
            device: device.to_string(),
            message: "this culturesim was built without the `v4l` feature (cargo build \
                      --release --features v4l)"
                .into(),
        })
    }
}

/// HSV of an 8-bit RGB colour: hue in degrees [0, 360), saturation and value in [0, 1]
/// (the `palette` crate's sRGB → HSV).
pub fn rgb_to_hsv(rgb: [u8; 3]) -> (f64, f64, f64) {
    let c: Srgb<f32> = Srgb::new(rgb[0], rgb[1], rgb[2]).into_format();
    let hsv = Hsv::from_color(c);
    let h = hsv.hue.into_positive_degrees() as f64;
    (
        if h >= 360.0 { 0.0 } else { h },
        hsv.saturation as f64,
        hsv.value as f64,
    )
}

/// Red-target perception, configured by the scene's `[perception]`.
#[derive(Debug, Clone)]
pub struct Perception {
    cfg: PerceptionScene,
}

impl Perception {
    pub fn new(cfg: &PerceptionScene) -> Perception {
        Perception { cfg: cfg.clone() }
    }

    /// Is this colour red by the configured thresholds?
    pub fn is_red(&self, rgb: [u8; 3]) -> bool {
        let (h, s, v) = rgb_to_hsv(rgb);
        let (lo, hi) = (self.cfg.hue_min_deg, self.cfg.hue_max_deg);
        let hue_ok = if lo <= hi {
            (lo..=hi).contains(&h)
        } else {
            h >= lo || h <= hi
        };
        hue_ok && s >= self.cfg.min_saturation && v >= self.cfg.min_value
    }

    /// The red fractions of the left and right image halves (an odd width's middle column
    /// belongs to neither), and the stimulation they decide.
    pub fn perceive(&self, image: &RgbImage) -> Perceived {
        let (w, h) = image.dimensions();
        let half = w / 2;
        let (mut left, mut right) = (0u64, 0u64);
        for (x, _, p) in image.enumerate_pixels() {
            if x < half {
                left += self.is_red(p.0) as u64;
            } else if x >= w - half {
                right += self.is_red(p.0) as u64;
            }
        }
        let n = (half as u64 * h as u64).max(1) as f64;
        let (lf, rf) = (left as f64 / n, right as f64 / n);
        Perceived {
            left_fraction: lf,
            right_fraction: rf,
            left: half > 0 && lf >= self.cfg.min_fraction && lf > 0.0,
            right: half > 0 && rf >= self.cfg.min_fraction && rf > 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: (f64, f64, f64), b: (f64, f64, f64)) -> bool {
        (a.0 - b.0).abs() < 0.1 && (a.1 - b.1).abs() < 1e-3 && (a.2 - b.2).abs() < 1e-3
    }

    #[test]
    fn hsv_of_known_colours() {
        // Hand-computed: h from the max channel, s = (max − min) / max, v = max / 255.
        let cases = [
            ([255, 0, 0], (0.0, 1.0, 1.0)),
            ([0, 255, 0], (120.0, 1.0, 1.0)),
            ([0, 0, 255], (240.0, 1.0, 1.0)),
            ([255, 255, 0], (60.0, 1.0, 1.0)),
            ([0, 255, 255], (180.0, 1.0, 1.0)),
            ([255, 0, 255], (300.0, 1.0, 1.0)),
            ([128, 128, 128], (0.0, 0.0, 128.0 / 255.0)),
            ([0, 0, 0], (0.0, 0.0, 0.0)),
            ([255, 0, 128], (360.0 - 128.0 / 255.0 * 60.0, 1.0, 1.0)),
            ([200, 100, 50], (20.0, 0.75, 200.0 / 255.0)),
        ];
        for (rgb, want) in cases {
            let got = rgb_to_hsv(rgb);
            assert!(close(got, want), "{rgb:?}: {got:?}, want {want:?}");
        }
    }

    #[test]
    fn red_hue_range_wraps_through_zero() {
        let p = Perception::new(&PerceptionScene::default());
        assert!(p.is_red([255, 0, 0]));
        assert!(p.is_red([255, 0, 40])); // hue ≈ 351°
        assert!(p.is_red([255, 40, 0])); // hue ≈ 9°
        assert!(!p.is_red([255, 128, 0])); // orange, 30°
        assert!(!p.is_red([255, 0, 255])); // magenta, 300°
        assert!(!p.is_red([120, 90, 90])); // greyish red: saturation 0.25
        assert!(!p.is_red([40, 0, 0])); // too dark
        let plain = Perception::new(&PerceptionScene {
            hue_min_deg: 100.0,
            hue_max_deg: 140.0,
            ..PerceptionScene::default()
        });
        assert!(plain.is_red([0, 255, 0]) && !plain.is_red([255, 0, 0]));
    }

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
    fn threshold_decides_left_right_both_none() {
        let p = Perception::new(&PerceptionScene {
            min_fraction: 0.1,
            ..PerceptionScene::default()
        });
        let d = p.perceive(&frame(100, 10, 0..20));
        assert_eq!((d.left, d.right), (true, false));
        assert!((d.left_fraction - 0.4).abs() < 1e-12 && d.right_fraction == 0.0);
        let d = p.perceive(&frame(100, 10, 80..100));
        assert_eq!((d.left, d.right), (false, true));
        let d = p.perceive(&frame(100, 10, 40..60));
        assert_eq!((d.left, d.right), (true, true));
        let d = p.perceive(&frame(100, 10, 0..0));
        assert_eq!((d.left, d.right), (false, false));
        // Below the threshold: 4 of 50 columns = 0.08 < 0.1.
        let d = p.perceive(&frame(100, 10, 0..4));
        assert_eq!((d.left, d.right), (false, false));
        // An odd width's middle column counts for neither half.
        let d = p.perceive(&frame(101, 10, 50..51));
        assert_eq!((d.left_fraction, d.right_fraction), (0.0, 0.0));
    }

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
