//! A V4L2 webcam as a camera (the `v4l` cargo feature, off by default because its kernel-header
//! bindings need libclang): frames captured as RGB24 at the scene's size in pixels, through four
//! memory-mapped buffers. Without the feature, opening one is an error that says how to build it.

use super::{Camera, CameraError, V4lError};
use crate::scene::Camera as CameraScene;

#[cfg(feature = "v4l")]
pub use device::open;

#[cfg(feature = "v4l")]
mod device {
    use ::v4l::io::traits::CaptureStream;
    use ::v4l::video::Capture;

    use super::{Camera, CameraError, CameraScene, V4lError};
    use crate::camera::Frame;
    use crate::drivers::arm::ArmState;

    pub struct V4lCamera {
        device: String,
        stream: ::v4l::io::mmap::Stream<'static>,
        width: u32,
        height: u32,
    }

    pub fn open(device: &str, scene: &CameraScene) -> Result<Box<dyn Camera>, CameraError> {
        let err = |error: V4lError| CameraError::V4l {
            device: device.to_string(),
            error,
        };
        let dev = ::v4l::Device::with_path(device).map_err(|e| err(e.into()))?;
        let mut fmt = dev.format().map_err(|e| err(e.into()))?;
        fmt.width = scene.width_px;
        fmt.height = scene.height_px;
        fmt.fourcc = ::v4l::FourCC::new(b"RGB3");
        let fmt = dev.set_format(&fmt).map_err(|e| err(e.into()))?;
        if fmt.fourcc != ::v4l::FourCC::new(b"RGB3") {
            return Err(err(V4lError::NotRgb24 {
                fourcc: fmt.fourcc.to_string(),
            }));
        }
        // The stream borrows the device for as long as the camera lives, which is the run.
        let dev: &'static ::v4l::Device = Box::leak(Box::new(dev));
        let stream =
            ::v4l::io::mmap::Stream::with_buffers(dev, ::v4l::buffer::Type::VideoCapture, 4)
                .map_err(|e| err(e.into()))?;
        Ok(Box::new(V4lCamera {
            device: device.to_string(),
            stream,
            width: fmt.width,
            height: fmt.height,
        }))
    }

    impl Camera for V4lCamera {
        fn capture(&mut self, t_s: f64, _arm: &ArmState) -> Result<Frame, CameraError> {
            let err = |device: &str, error: V4lError| CameraError::V4l {
                device: device.to_string(),
                error,
            };
            let (buf, _) = self
                .stream
                .next()
                .map_err(|e| err(&self.device, e.into()))?;
            let need = (self.width * self.height * 3) as usize;
            let image = image::RgbImage::from_raw(
                self.width,
                self.height,
                buf.get(..need).unwrap_or_default().to_vec(),
            )
            .ok_or_else(|| {
                err(
                    &self.device,
                    V4lError::ShortFrame {
                        got: buf.len(),
                        need,
                    },
                )
            })?;
            Ok(Frame { t_s, image })
        }

        fn describe(&self) -> String {
            format!("V4L2 camera {} {}x{}", self.device, self.width, self.height)
        }
    }
}

/// Without the `v4l` feature there is no device to open.
#[cfg(not(feature = "v4l"))]
pub fn open(device: &str, _scene: &CameraScene) -> Result<Box<dyn Camera>, CameraError> {
    Err(CameraError::V4l {
        device: device.to_string(),
        error: V4lError::NotBuilt,
    })
}
