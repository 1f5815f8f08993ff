//! Camera frames as Foxglove shows them: each Image message becomes a
//! `foxglove.CompressedImage` (JPEG) or `foxglove.RawImage` (rgb8) on its
//! key's topic, and a `foxglove.CameraCalibration` on `<key>/calibration`
//! (the pinhole intrinsics, no distortion), so that Foxglove's Image panel
//! shows it and its 3D panel draws the camera's frustum in the room.

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;
use serde_json::json;
use trocar_plugin_api::msg::{Image, ImageEncoding, Message};
use trocar_scene::schemas;

/// A frame converted: (schema name, schema, image JSON, calibration JSON).
pub type Converted = (&'static str, &'static str, String, String);

/// The Foxglove messages of an encoded Image, or `None` if it does not
/// decode; `epoch_ns` is added to its time (the run's start on the wall
/// clock).
#[must_use]
pub fn convert(bytes: &[u8], epoch_ns: u64) -> Option<Converted> {
    let m = Image::decode(bytes).ok()?;
    let t = m.time_ns.saturating_add(epoch_ns);
    let stamp = json!({"sec": t / 1_000_000_000, "nsec": t % 1_000_000_000});
    let data = BASE64.encode(&m.data);
    let (schema, schema_json, image) = match m.encoding {
        ImageEncoding::Jpeg => (
            "foxglove.CompressedImage",
            schemas::COMPRESSED_IMAGE,
            json!({"timestamp": stamp, "frame_id": m.frame, "data": data, "format": "jpeg"}),
        ),
        ImageEncoding::Rgb8 => (
            "foxglove.RawImage",
            schemas::RAW_IMAGE,
            json!({"timestamp": stamp, "frame_id": m.frame, "width": m.width, "height": m.height,
                "encoding": "rgb8", "step": m.width * 3, "data": data}),
        ),
    };
    let (fx, fy, cx, cy) = (m.fx, m.fy, m.cx, m.cy);
    let calibration = json!({
        "timestamp": stamp,
        "frame_id": m.frame,
        "width": m.width,
        "height": m.height,
        "distortion_model": "plumb_bob",
        "D": [0.0, 0.0, 0.0, 0.0, 0.0],
        "K": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "P": [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    });
    Some((
        schema,
        schema_json,
        image.to_string(),
        calibration.to_string(),
    ))
}
