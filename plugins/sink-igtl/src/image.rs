//! A camera frame as an OpenIGTLink IMAGE, placed in the room where the
//! camera saw it.
//!
//! The frame becomes a one-slice RGB volume (uint8, three components).
//! Its i axis is the camera's x (image right), j its y (image down), k its
//! view direction; the slice lies on a virtual image plane `distance` in
//! front of the camera, scaled so that every pixel covers the part of the
//! plane its ray sees (spacing `distance / fx` by `distance / fy`). Seen
//! from the camera in 3D Slicer, the image then overlays the scene it shows.

use trocar_dq::UnitDualQuaternion;
use trocar_igtl::Image as IgtlImage;
use trocar_plugin_api::msg::{Image, ImageEncoding};

/// The IMAGE content of `im`, seen from `camera` (room frame, m), its
/// plane `distance_m` in front.
///
/// # Errors
/// A frame wider or taller than 65 535 px, pixels that do not decode (a
/// broken JPEG) or do not fill the frame, non-finite intrinsics.
pub fn to_igtl(
    im: &Image,
    camera: &UnitDualQuaternion,
    distance_m: f64,
) -> Result<IgtlImage, String> {
    let (Ok(w), Ok(h)) = (u16::try_from(im.width), u16::try_from(im.height)) else {
        return Err(format!(
            "a {}×{} frame: OpenIGTLink images are at most 65535 px a side",
            im.width, im.height
        ));
    };
    if ![im.fx, im.fy, im.cx, im.cy].iter().all(|v| v.is_finite()) || im.fx <= 0.0 || im.fy <= 0.0 {
        return Err(format!(
            "intrinsics fx {} fy {} cx {} cy {}: need finite values and positive focal lengths",
            im.fx, im.fy, im.cx, im.cy
        ));
    }
    let data = match im.encoding {
        ImageEncoding::Rgb8 => im.data.clone(),
        ImageEncoding::Jpeg => {
            image::load_from_memory_with_format(&im.data, image::ImageFormat::Jpeg)
                .map_err(|e| format!("the JPEG frame does not decode: {e}"))?
                .to_rgb8()
                .into_raw()
        }
    };
    let want = usize::from(w) * usize::from(h) * 3;
    if data.len() != want {
        return Err(format!(
            "{} bytes of pixels for a {w}×{h} RGB frame ({want} expected)",
            data.len()
        ));
    }
    Ok(IgtlImage {
        components: 3,
        scalar_type: 3,
        endian: 1,
        coordinates: 1,
        size: [w, h, 1],
        matrix: placement(im, camera, distance_m),
        data,
    })
}

/// The IMAGE matrix (i, j, k axes scaled by the spacing, then the centre;
/// millimetres).
fn placement(im: &Image, camera: &UnitDualQuaternion, distance_m: f64) -> [f32; 12] {
    let h = camera.to_homogeneous();
    let axis = |c: usize| [h[(0, c)], h[(1, c)], h[(2, c)]];
    let (x, y, z) = (axis(0), axis(1), axis(2));
    let d = distance_m * 1e3;
    let (si, sj) = (d / im.fx, d / im.fy);
    // The centre of the slice: the ray through the middle of the frame
    // (pixel centres at u + ½, so the middle is at w / 2, h / 2).
    let ray = [
        (f64::from(im.width) / 2.0 - im.cx) / im.fx,
        (f64::from(im.height) / 2.0 - im.cy) / im.fy,
    ];
    let centre: [f64; 3] =
        std::array::from_fn(|r| h[(r, 3)] * 1e3 + d * (ray[0] * x[r] + ray[1] * y[r] + z[r]));
    #[allow(
        clippy::cast_possible_truncation,
        reason = "OpenIGTLink carries float32"
    )]
    let f = |v: f64| v as f32;
    [
        f(x[0] * si),
        f(x[1] * si),
        f(x[2] * si),
        f(y[0] * sj),
        f(y[1] * sj),
        f(y[2] * sj),
        f(z[0] * si),
        f(z[1] * si),
        f(z[2] * si),
        f(centre[0]),
        f(centre[1]),
        f(centre[2]),
    ]
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]

    use super::*;

    fn frame(encoding: ImageEncoding, data: Vec<u8>) -> Image {
        Image {
            time_ns: 0,
            frame: "camera".into(),
            encoding,
            width: 4,
            height: 2,
            fx: 100.0,
            fy: 50.0,
            cx: 1.0,
            cy: 1.0,
            data,
        }
    }

    #[test]
    fn rgb8_pixels_go_as_they_are_and_the_plane_follows_the_rays() {
        let data: Vec<u8> = (0..24).collect();
        let cam = UnitDualQuaternion::from_translation([0.1, 0.0, 0.0]);
        let im = to_igtl(&frame(ImageEncoding::Rgb8, data.clone()), &cam, 0.05).unwrap();
        assert_eq!(im.data, data);
        assert_eq!(im.size, [4, 2, 1]);
        // Spacing 50 mm / f: 0.5 mm along x, 1 mm along y.
        assert_eq!(&im.matrix[..6], &[0.5, 0.0, 0.0, 0.0, 1.0, 0.0]);
        // The middle (u = 2, v = 1) sees ((2 − 1)/100, (1 − 1)/50, 1): 0.5 mm
        // right of the axis, 50 mm ahead, from the camera at x = 100 mm.
        assert_eq!(&im.matrix[9..], &[100.5, 0.0, 50.0]);
    }

    #[test]
    fn a_jpeg_is_decoded_and_bad_frames_are_refused() {
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95)
            .encode(&[200u8; 24], 4, 2, image::ColorType::Rgb8)
            .unwrap();
        let cam = UnitDualQuaternion::IDENTITY;
        let im = to_igtl(&frame(ImageEncoding::Jpeg, jpeg.clone()), &cam, 0.05).unwrap();
        assert_eq!(im.data.len(), 24);
        assert!(
            im.data.iter().all(|v| v.abs_diff(200) <= 3),
            "{:?}",
            im.data
        );
        let e = to_igtl(&frame(ImageEncoding::Jpeg, jpeg[..10].to_vec()), &cam, 0.05).unwrap_err();
        assert!(e.contains("does not decode"), "{e}");
        let e = to_igtl(&frame(ImageEncoding::Rgb8, vec![0; 23]), &cam, 0.05).unwrap_err();
        assert!(e.contains("23 bytes"), "{e}");
        let mut f = frame(ImageEncoding::Rgb8, vec![0; 24]);
        f.fx = f64::NAN;
        assert!(to_igtl(&f, &cam, 0.05).unwrap_err().contains("intrinsics"));
    }
}
