//! Camera images: the simulated endoscope's frames (and any camera a
//! plugin publishes), self-describing with their pinhole intrinsics.

use crate::{DecodeError, MAX_PAYLOAD, Message, Reader, put_str};

/// How an [`Image`]'s pixels are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum ImageEncoding {
    /// Rows of red, green, blue bytes, top row first, no padding.
    #[default]
    Rgb8 = 0,
    /// A baseline JPEG file.
    Jpeg = 1,
}

impl ImageEncoding {
    /// Its name (`rgb8`, `jpeg`: Foxglove's and ROS's names).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Rgb8 => "rgb8",
            Self::Jpeg => "jpeg",
        }
    }
}

/// The largest width or height, px.
pub const MAX_IMAGE_SIDE: u32 = 8192;

/// One camera frame.
///
/// The pixel at column `u`, row `v` (from the top left, its centre at
/// `u + ½, v + ½`) sees the ray through `((u + ½ − cx) / fx, (v + ½ − cy) /
/// fy, 1)` in the camera frame `frame` (x right, y down, z forward: the
/// optical frame of ROS and Foxglove). An RGB8 image of 640×480 is 900 KiB,
/// under the 1 MiB message limit; larger ones travel as JPEG.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Image {
    /// The time of the pose it was taken from, ns.
    pub time_ns: u64,
    /// The camera frame's id (`<robot>/camera` in the logger's `/tf`).
    pub frame: String,
    /// Pixel storage.
    pub encoding: ImageEncoding,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Focal lengths and principal point, px.
    pub fx: f64,
    /// See `fx`.
    pub fy: f64,
    /// See `fx`.
    pub cx: f64,
    /// See `fx`.
    pub cy: f64,
    /// The pixels (RGB8) or the file (JPEG).
    pub data: Vec<u8>,
}

impl Message for Image {
    const TYPE_ID: u8 = 12;
    const VERSION: u8 = 1;
    fn encode_payload(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        put_str(out, &self.frame);
        out.push(self.encoding as u8);
        out.extend_from_slice(&self.width.to_le_bytes());
        out.extend_from_slice(&self.height.to_le_bytes());
        for v in [self.fx, self.fy, self.cx, self.cy] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        let n = self.data.len().min(MAX_PAYLOAD);
        out.extend_from_slice(&u32::try_from(n).unwrap_or(u32::MAX).to_le_bytes());
        out.extend_from_slice(&self.data[..n]);
    }
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let time_ns = r.u64()?;
        let frame = r.str("frame")?;
        let encoding = match r.u8()? {
            0 => ImageEncoding::Rgb8,
            1 => ImageEncoding::Jpeg,
            e => {
                return Err(DecodeError::InvalidValue {
                    field: "encoding",
                    value: u64::from(e),
                });
            }
        };
        let width = r.u32()?;
        let height = r.u32()?;
        for (field, v) in [("width", width), ("height", height)] {
            if v == 0 || v > MAX_IMAGE_SIDE {
                return Err(DecodeError::InvalidValue {
                    field,
                    value: u64::from(v),
                });
            }
        }
        let fx = r.f64("fx")?;
        let fy = r.f64("fy")?;
        let cx = r.f64("cx")?;
        let cy = r.f64("cy")?;
        if fx <= 0.0 || fy <= 0.0 {
            return Err(DecodeError::InvalidValue {
                field: "fx/fy",
                value: 0,
            });
        }
        let n = r.u32()? as usize;
        let data = r.bytes(n)?.to_vec();
        match encoding {
            ImageEncoding::Rgb8
                if data.len() as u64 != u64::from(width) * u64::from(height) * 3 =>
            {
                return Err(DecodeError::BadLength(format!(
                    "an rgb8 image of {width}×{height} has {} bytes, not {}",
                    u64::from(width) * u64::from(height) * 3,
                    data.len()
                )));
            }
            ImageEncoding::Jpeg if !data.starts_with(&[0xFF, 0xD8]) => {
                return Err(DecodeError::InvalidValue {
                    field: "data (not a JPEG file)",
                    value: 0,
                });
            }
            _ => {}
        }
        Ok(Self {
            time_ns,
            frame,
            encoding,
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            data,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image() -> Image {
        Image {
            time_ns: 33_000_000,
            frame: "camera_arm/camera".into(),
            encoding: ImageEncoding::Rgb8,
            width: 4,
            height: 2,
            fx: 2.8,
            fy: 2.8,
            cx: 2.0,
            cy: 1.0,
            data: (0..24).collect(),
        }
    }

    #[test]
    fn an_image_round_trips() {
        let m = image();
        assert_eq!(Image::decode(&m.encode()).unwrap(), m);
    }

    #[test]
    fn wrong_sizes_and_files_are_refused() {
        let mut m = image();
        m.data.pop();
        assert!(matches!(
            Image::decode(&m.encode()),
            Err(DecodeError::BadLength(_))
        ));
        let mut m = image();
        m.width = 0;
        assert!(Image::decode(&m.encode()).is_err());
        let mut m = image();
        m.encoding = ImageEncoding::Jpeg;
        assert!(Image::decode(&m.encode()).is_err());
        m.data = vec![0xFF, 0xD8, 0xFF, 0xD9];
        assert!(Image::decode(&m.encode()).is_ok());
        let mut m = image();
        m.fx = -1.0;
        assert!(Image::decode(&m.encode()).is_err());
    }
}
