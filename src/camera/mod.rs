//! Camera sources and perception (in progress).

/// One camera frame: an RGB image and the (simulated) time it was taken.
#[derive(Debug, Clone)]
pub struct Frame {
    pub t_s: f64,
    pub image: image::RgbImage,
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
