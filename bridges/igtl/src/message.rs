//! The message types trocar exchanges: TRANSFORM, POSITION, STATUS,
//! STRING and IMAGE (content layouts of the OpenIGTLink specification,
//! big-endian); any other type is kept as its raw content.

use crate::header::{Body, CRC64, HEADER_SIZE, Header};
use crate::{Error, Result};

/// A message's content.
#[derive(Debug, Clone, PartialEq)]
pub enum Content {
    /// TRANSFORM: a 4×4 homogeneous transform (the last row implied),
    /// row-major here; millimetres by OpenIGTLink convention.
    Transform([[f32; 4]; 3]),
    /// POSITION: a position (mm) and a unit quaternion `(x, y, z, w)`.
    Position {
        /// X, Y, Z.
        position: [f32; 3],
        /// OX, OY, OZ, W.
        quaternion: [f32; 4],
    },
    /// STATUS.
    Status {
        /// 1 OK, 0 invalid, 2 unknown error… (the specification's codes).
        code: u16,
        /// Device-specific subcode.
        subcode: i64,
        /// An error name (at most 20 bytes).
        error_name: String,
        /// The message.
        message: String,
    },
    /// STRING: text with its MIBenum encoding (3 US-ASCII, 106 UTF-8).
    Text {
        /// The encoding.
        encoding: u16,
        /// The text.
        text: String,
    },
    /// IMAGE: one 2D/3D image.
    Image(Image),
    /// Another type, its content as received.
    Other(Vec<u8>),
}

/// An IMAGE message's content (header version 1 of the image format).
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Components per pixel (1 grey, 3 RGB).
    pub components: u8,
    /// Scalar type: 2 int8, 3 uint8, 4 int16, 5 uint16, 6 int32, 7 uint32,
    /// 10 float32, 11 float64.
    pub scalar_type: u8,
    /// 1 big-endian, 2 little-endian pixel data.
    pub endian: u8,
    /// 1 RAS, 2 LPS.
    pub coordinates: u8,
    /// Size in pixels (i, j, k).
    pub size: [u16; 3],
    /// The image-to-world matrix as the specification orders it: the i, j,
    /// k axes scaled by the pixel spacing, then the image's **centre** (not
    /// its first pixel) in world coordinates (tx ty tz sx sy sz nx ny nz px
    /// py pz), millimetres.
    pub matrix: [f32; 12],
    /// The pixels (the whole volume: no sub-volume).
    pub data: Vec<u8>,
}

impl Image {
    /// Bytes per scalar of `scalar_type`.
    #[must_use]
    pub fn scalar_size(scalar_type: u8) -> Option<usize> {
        match scalar_type {
            2 | 3 => Some(1),
            4 | 5 => Some(2),
            6 | 7 | 10 => Some(4),
            11 => Some(8),
            _ => None,
        }
    }
}

/// One OpenIGTLink message.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// The device name (at most 20 bytes).
    pub device: String,
    /// Timestamp, seconds since the Unix epoch.
    pub timestamp: f64,
    /// 1, or 2 for the extended header and metadata (protocol v2/v3).
    pub version: u16,
    /// The extended header's message id (version 2).
    pub message_id: u32,
    /// Metadata `(key, encoding, value)` (version 2).
    pub metadata: Vec<(String, u16, Vec<u8>)>,
    /// The content.
    pub content: Content,
    /// The type name for [`Content::Other`] (else derived).
    pub other_type: String,
}

fn f32s(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4)
        .map(|c| f32::from_be_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn put_f32s(out: &mut Vec<u8>, v: &[f32]) {
    for x in v {
        out.extend_from_slice(&x.to_be_bytes());
    }
}

fn cstr(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

/// pyigtl's POSITION item (name, group, RGBA, XYZ, quaternion, diameter,
/// owner): 152 bytes; accepted on input, its first item taken.
const PYIGTL_POSITION_ITEM: usize = 152;

impl Content {
    /// The type name on the wire.
    #[must_use]
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Transform(_) => "TRANSFORM",
            Self::Position { .. } => "POSITION",
            Self::Status { .. } => "STATUS",
            Self::Text { .. } => "STRING",
            Self::Image(_) => "IMAGE",
            Self::Other(_) => "",
        }
    }

    /// The content bytes.
    ///
    /// # Errors
    /// A field too long for the format, or an image whose data does not
    /// match its size.
    pub fn encode(&self) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        match self {
            Self::Transform(m) => {
                // Column-major upper 3×4: R11 R21 R31 R12 … TX TY TZ.
                let columns: Vec<f32> = (0..4).flat_map(|c| [m[0][c], m[1][c], m[2][c]]).collect();
                put_f32s(&mut out, &columns);
            }
            Self::Position {
                position,
                quaternion,
            } => {
                put_f32s(&mut out, position);
                put_f32s(&mut out, quaternion);
            }
            Self::Status {
                code,
                subcode,
                error_name,
                message,
            } => {
                out.extend_from_slice(&code.to_be_bytes());
                out.extend_from_slice(&subcode.to_be_bytes());
                let name = error_name.as_bytes();
                if name.len() > 20 {
                    return Err(Error::Invalid(format!(
                        "STATUS error name \"{error_name}\" is over 20 bytes"
                    )));
                }
                let mut field = [0u8; 20];
                field[..name.len()].copy_from_slice(name);
                out.extend_from_slice(&field);
                out.extend_from_slice(message.as_bytes());
                out.push(0);
            }
            Self::Text { encoding, text } => {
                let len = u16::try_from(text.len()).map_err(|_| {
                    Error::Invalid(format!(
                        "STRING of {} bytes: the format allows at most 65535",
                        text.len()
                    ))
                })?;
                out.extend_from_slice(&encoding.to_be_bytes());
                out.extend_from_slice(&len.to_be_bytes());
                out.extend_from_slice(text.as_bytes());
            }
            Self::Image(im) => {
                let need = image_bytes(im)?;
                if im.data.len() != need {
                    return Err(Error::Invalid(format!(
                        "IMAGE data of {} bytes for {}×{}×{} pixels of {} components: needs {need}",
                        im.data.len(),
                        im.size[0],
                        im.size[1],
                        im.size[2],
                        im.components
                    )));
                }
                out.extend_from_slice(&1u16.to_be_bytes());
                out.extend_from_slice(&[im.components, im.scalar_type, im.endian, im.coordinates]);
                for s in im.size {
                    out.extend_from_slice(&s.to_be_bytes());
                }
                put_f32s(&mut out, &im.matrix);
                for _ in 0..3 {
                    out.extend_from_slice(&0u16.to_be_bytes());
                }
                for s in im.size {
                    out.extend_from_slice(&s.to_be_bytes());
                }
                out.extend_from_slice(&im.data);
            }
            Self::Other(b) => out.extend_from_slice(b),
        }
        Ok(out)
    }

    /// Parses the content of a message of type `type_name`.
    ///
    /// # Errors
    /// [`Error::Refused`]: a content of the wrong size or with bad fields.
    pub fn decode(type_name: &str, b: &[u8]) -> Result<Self> {
        let bad = |what: String| Error::Refused(format!("{type_name}: {what}"));
        Ok(match type_name {
            "TRANSFORM" => {
                if b.len() != 48 {
                    return Err(bad(format!(
                        "{} bytes of content; a transform is 48",
                        b.len()
                    )));
                }
                let v = f32s(b);
                let mut m = [[0f32; 4]; 3];
                for c in 0..4 {
                    for r in 0..3 {
                        m[r][c] = v[3 * c + r];
                    }
                }
                Self::Transform(m)
            }
            "POSITION" => {
                let (p, q) = match b.len() {
                    12 => (f32s(b), vec![0.0, 0.0, 0.0, 1.0]),
                    24 => {
                        let v = f32s(b);
                        let w = (1.0 - v[3] * v[3] - v[4] * v[4] - v[5] * v[5])
                            .max(0.0)
                            .sqrt();
                        (v[..3].to_vec(), vec![v[3], v[4], v[5], w])
                    }
                    28 => {
                        let v = f32s(b);
                        (v[..3].to_vec(), v[3..7].to_vec())
                    }
                    n if n >= PYIGTL_POSITION_ITEM && n % PYIGTL_POSITION_ITEM == 0 => {
                        let v = f32s(&b[100..128]);
                        (v[..3].to_vec(), v[3..7].to_vec())
                    }
                    n => {
                        return Err(bad(format!(
                            "{n} bytes of content; a position is 12, 24 or 28 (or pyigtl's items of 152)"
                        )));
                    }
                };
                Self::Position {
                    position: [p[0], p[1], p[2]],
                    quaternion: [q[0], q[1], q[2], q[3]],
                }
            }
            "STATUS" => {
                if b.len() < 31 {
                    return Err(bad(format!("{} bytes; a status is at least 31", b.len())));
                }
                let mut sub = [0u8; 8];
                sub.copy_from_slice(&b[2..10]);
                Self::Status {
                    code: u16::from_be_bytes([b[0], b[1]]),
                    subcode: i64::from_be_bytes(sub),
                    error_name: cstr(&b[10..30]),
                    message: cstr(&b[30..]),
                }
            }
            "STRING" => {
                if b.len() < 4 {
                    return Err(bad(format!(
                        "{} bytes; a string needs 4 before its text",
                        b.len()
                    )));
                }
                let len = usize::from(u16::from_be_bytes([b[2], b[3]]));
                if 4 + len > b.len() {
                    return Err(bad(format!(
                        "a text of {len} bytes in {} bytes",
                        b.len() - 4
                    )));
                }
                Self::Text {
                    encoding: u16::from_be_bytes([b[0], b[1]]),
                    text: String::from_utf8_lossy(&b[4..4 + len]).into_owned(),
                }
            }
            "IMAGE" => {
                if b.len() < 72 {
                    return Err(bad(format!("{} bytes; an image header is 72", b.len())));
                }
                let u16_at = |i: usize| u16::from_be_bytes([b[i], b[i + 1]]);
                let size = [u16_at(6), u16_at(8), u16_at(10)];
                let matrix: Vec<f32> = f32s(&b[12..60]);
                let sub = [u16_at(66), u16_at(68), u16_at(70)];
                let im = Image {
                    components: b[2],
                    scalar_type: b[3],
                    endian: b[4],
                    coordinates: b[5],
                    size,
                    matrix: matrix.try_into().unwrap_or([0.0; 12]),
                    data: b[72..].to_vec(),
                };
                let need = image_bytes(&Image {
                    size: sub,
                    ..im.clone()
                })?;
                if im.data.len() != need {
                    return Err(bad(format!(
                        "{} bytes of pixels for a sub-volume of {:?}: needs {need}",
                        im.data.len(),
                        sub
                    )));
                }
                im_size_ok(&im, sub).map_err(bad)?;
                Self::Image(im)
            }
            _ => Self::Other(b.to_vec()),
        })
    }
}

fn im_size_ok(im: &Image, sub: [u16; 3]) -> std::result::Result<(), String> {
    if sub != im.size {
        return Err(format!(
            "a sub-volume {sub:?} of {:?}: trocar takes whole images",
            im.size
        ));
    }
    Ok(())
}

fn image_bytes(im: &Image) -> Result<usize> {
    let scalar = Image::scalar_size(im.scalar_type).ok_or_else(|| {
        Error::Refused(format!(
            "IMAGE: scalar type {} is not one of the specification's",
            im.scalar_type
        ))
    })?;
    Ok(usize::from(im.size[0])
        * usize::from(im.size[1])
        * usize::from(im.size[2])
        * usize::from(im.components)
        * scalar)
}

impl Message {
    /// A version-1 message of `content` from `device` at `timestamp`.
    #[must_use]
    pub fn new(device: &str, timestamp: f64, content: Content) -> Self {
        Self {
            device: device.to_string(),
            timestamp,
            version: 1,
            message_id: 0,
            metadata: Vec::new(),
            content,
            other_type: String::new(),
        }
    }

    /// The type name on the wire.
    #[must_use]
    pub fn type_name(&self) -> &str {
        match &self.content {
            Content::Other(_) => &self.other_type,
            c => c.type_name(),
        }
    }

    /// The whole message: header and body, the CRC computed.
    ///
    /// # Errors
    /// A name or field too long for its place.
    pub fn encode(&self) -> Result<Vec<u8>> {
        let body = Body {
            message_id: self.message_id,
            content: self.content.encode()?,
            metadata: self.metadata.clone(),
        }
        .join(self.version)?;
        let header = Header {
            version: self.version,
            type_name: self.type_name().to_string(),
            device: self.device.clone(),
            timestamp: Header::timestamp_of(self.timestamp),
            body_size: body.len() as u64,
            crc: CRC64.checksum(&body),
        };
        let mut out = Vec::with_capacity(HEADER_SIZE + body.len());
        out.extend_from_slice(&header.encode()?);
        out.extend_from_slice(&body);
        Ok(out)
    }

    /// A message from its header and body: the CRC checked, the body
    /// split and the content parsed.
    ///
    /// # Errors
    /// [`Error::Refused`]: a CRC that does not match, a body of the wrong
    /// size, a malformed content.
    pub fn decode(header: &Header, body: &[u8]) -> Result<Self> {
        if body.len() as u64 != header.body_size {
            return Err(Error::Refused(format!(
                "{} from \"{}\": a body of {} bytes, the header says {}",
                header.type_name,
                header.device,
                body.len(),
                header.body_size
            )));
        }
        let crc = CRC64.checksum(body);
        if crc != header.crc {
            return Err(Error::Refused(format!(
                "{} from \"{}\": CRC-64 {crc:016x} does not match the header's {:016x} (the body was corrupted)",
                header.type_name, header.device, header.crc
            )));
        }
        let parts = Body::split(header.version, body)?;
        Ok(Self {
            device: header.device.clone(),
            timestamp: header.seconds(),
            version: header.version,
            message_id: parts.message_id,
            metadata: parts.metadata,
            content: Content::decode(&header.type_name, &parts.content)?,
            other_type: header.type_name.clone(),
        })
    }
}
