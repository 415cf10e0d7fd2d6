//! Red-target perception: each frame to HSV ([`rgb_to_hsv`], the one place colour conversion
//! happens), a threshold for red (the hue range may wrap through 0°), and from the red fraction
//! of each image half the decision which pads to stimulate until the next frame. Hue in degrees,
//! saturation, value and fractions in [0, 1].

use image::RgbImage;
use palette::{FromColor, Hsv, Srgb};

use crate::scene::Perception as PerceptionScene;

/// What perception made of a frame: the red-pixel fraction of each image half, and which pad
/// sets to stimulate until the next frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Perceived {
    pub left_fraction: f64,
    pub right_fraction: f64,
    pub left: bool,
    pub right: bool,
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
    use image::Rgb;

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
}
