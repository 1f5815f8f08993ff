//! The endoscope's camera: where it is on the shaft, what it sees through
//! its optics, and its pinhole model.
//!
//! The camera frame is the optical frame of ROS and Foxglove: x right, y
//! down, z forward. On the shaft it sits at the tip, `camera = effector ·
//! t_z(tip) · r_z(π) · r_x(−optics)`: the effector's y is the camera's up
//! (thesis §3.2.1), so the image's down is −y and, looking along z, the
//! image's right is −x; a 30° optics tilts the view towards the image's
//! bottom.

use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_kinematics::Tool;

/// A pinhole camera's image size and intrinsics, px.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Focal length along x.
    pub fx: f64,
    /// Focal length along y.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
}

impl Intrinsics {
    /// Square pixels, the principal point at the centre, horizontal field
    /// of view `fov` (rad).
    #[must_use]
    pub fn from_fov(width: u32, height: u32, fov: f64) -> Self {
        let fx = f64::from(width) / 2.0 / (fov / 2.0).tan();
        Self {
            width,
            height,
            fx,
            fy: fx,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
        }
    }

    /// Where a point in camera coordinates lands in the image (column, row
    /// in px from the top-left corner of the image; pixel `(u, v)` covers
    /// `[u, u + 1) × [v, v + 1)`), or `None` behind the camera.
    #[must_use]
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        (p[2] > 1e-9).then(|| {
            [
                self.fx * p[0] / p[2] + self.cx,
                self.fy * p[1] / p[2] + self.cy,
            ]
        })
    }

    /// The ray through the centre of pixel `(u, v)`, in camera coordinates
    /// (not normalised: z = 1).
    #[must_use]
    pub fn ray(&self, u: u32, v: u32) -> [f64; 3] {
        [
            (f64::from(u) + 0.5 - self.cx) / self.fx,
            (f64::from(v) + 0.5 - self.cy) / self.fy,
            1.0,
        ]
    }
}

/// The camera's pose on the shaft, relative to the effector frame.
#[must_use]
pub fn camera_on_shaft(tool: &Tool) -> UnitDualQuaternion {
    UnitDualQuaternion::from_translation([0.0, 0.0, tool.tip])
        * UnitDualQuaternion::from_rotation(Quaternion::from_axis_angle(
            [0.0, 0.0, 1.0],
            std::f64::consts::PI,
        ))
        * UnitDualQuaternion::from_rotation(Quaternion::from_axis_angle(
            [1.0, 0.0, 0.0],
            -tool.optics,
        ))
}

/// The centre of the image of a sphere (centre `c` in camera coordinates,
/// radius `r`), px: its silhouette is an ellipse whose centre is not the
/// projection of `c` off the axis (perspective). `None` when the camera is
/// inside or the sphere is behind it.
#[must_use]
pub fn sphere_image_center(k: &Intrinsics, c: [f64; 3], r: f64) -> Option<[f64; 2]> {
    let d = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    if d <= r || c[2] <= 0.0 {
        return None;
    }
    // In the plane of the optical axis and c: the two tangent rays make
    // angles θ ± β with the axis; the ellipse's centre lies half-way
    // between their image points, on the radial line through c's image.
    let rho = c[0].hypot(c[1]);
    let theta = rho.atan2(c[2]);
    let beta = (r / d).asin();
    if theta + beta >= std::f64::consts::FRAC_PI_2 {
        return None;
    }
    let mid = ((theta + beta).tan() + (theta - beta).tan()) / 2.0;
    let (ux, uy) = if rho > 0.0 {
        (c[0] / rho, c[1] / rho)
    } else {
        (0.0, 0.0)
    };
    Some([k.cx + k.fx * mid * ux, k.cy + k.fy * mid * uy])
}
