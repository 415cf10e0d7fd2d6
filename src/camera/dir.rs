//! A folder of PNG or JPEG files as a camera: played in name order, one file per frame,
//! starting over after the last. Each file is decoded when its frame comes, so memory stays
//! bounded whatever the folder's size. Frame times are in s; images keep their own size.

use std::path::{Path, PathBuf};

use super::{Camera, CameraError, DirError, Frame, ImageError};
use crate::drivers::arm::ArmState;

/// A folder of PNG or JPEG files played in name order, one file per frame, starting over after
/// the last. Each file is decoded when its frame comes (bounded memory).
pub struct DirCamera {
    dir: PathBuf,
    files: Vec<PathBuf>,
    next: usize,
}

impl DirCamera {
    pub fn open(dir: &Path) -> Result<DirCamera, CameraError> {
        let err = |error: DirError| CameraError::Dir {
            path: dir.to_path_buf(),
            error,
        };
        let rd = std::fs::read_dir(dir).map_err(|e| err(e.into()))?;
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
            return Err(err(DirError::NoImages));
        }
        Ok(DirCamera {
            dir: dir.to_path_buf(),
            files,
            next: 0,
        })
    }
}

/// Decode one image file as RGB.
fn read_rgb(path: &Path) -> Result<image::RgbImage, ImageError> {
    let image = image::ImageReader::open(path)
        .map_err(image::ImageError::from)?
        .with_guessed_format()
        .map_err(image::ImageError::from)?
        .decode()?
        .into_rgb8();
    if image.width() == 0 || image.height() == 0 {
        return Err(ImageError::Empty);
    }
    Ok(image)
}

impl Camera for DirCamera {
    fn capture(&mut self, t_s: f64, _arm: &ArmState) -> Result<Frame, CameraError> {
        let path = &self.files[self.next % self.files.len()];
        self.next = (self.next + 1) % self.files.len();
        let image = read_rgb(path).map_err(|error| CameraError::Image {
            path: path.clone(),
            error,
        })?;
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
