//! Synthetic registrations: tracker noise 0.1 mm (Gaussian, Box–Muller
//! from a fixed seed), 10 % outliers displaced by 5–20 mm.

use super::*;
use nalgebra::{Rotation3, Unit};

struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1);
        #[allow(clippy::cast_precision_loss, reason = "53 bits")]
        let u = (self.0 >> 11) as f64 / (1u64 << 53) as f64;
        u.max(1e-300)
    }
    fn gauss(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
    fn vec(&mut self, s: f64) -> Vector3<f64> {
        Vector3::new(self.gauss(), self.gauss(), self.gauss()) * s
    }
}

#[test]
fn the_trocar_point_is_found_within_0_3_mm_despite_outliers() {
    let truth = Vector3::new(412.0, -87.5, 1033.0); // mm, tracker frame
    let mut n = Noise(7);
    let mut lines = Vec::new();
    for k in 0..200 {
        // Shafts through the point, tilted up to ±25° about two axes.
        let (a, b) = (
            0.44 * (n.uniform() * 2.0 - 1.0),
            0.44 * (n.uniform() * 2.0 - 1.0),
        );
        let d = Rotation3::from_euler_angles(a, b, 0.0) * Vector3::z();
        // Two marker points along the shaft 40–200 mm from the point,
        // each with tracker noise; the line through them.
        let (s1, s2) = (40.0 + 60.0 * n.uniform(), 140.0 + 60.0 * n.uniform());
        let mut p1 = truth + d * s1 + n.vec(0.1);
        let p2 = truth + d * s2 + n.vec(0.1);
        if k % 10 == 3 {
            p1 += n.vec(1.0).normalize() * (5.0 + 15.0 * n.uniform());
        }
        lines.push((p1, p2 - p1));
    }
    let fit = trocar_point(&lines, 0.5).expect("a fit");
    let err = (fit.point - truth).norm();
    println!(
        "trocar_point error_mm={err:.4} rms_mm={:.4} rejected={} of {} spread_deg={:.1}",
        fit.rms, fit.rejected, fit.samples, fit.spread_deg
    );
    assert!(err < 0.3, "{err} mm");
    assert!(fit.rejected >= 15 && fit.rejected <= 40, "{}", fit.rejected);
}

#[test]
fn parallel_shafts_and_too_few_samples_are_refused_with_what_to_do() {
    let mut n = Noise(3);
    let lines: Vec<Line> = (0..50)
        .map(|_| (n.vec(10.0), Vector3::z() + n.vec(1e-4)))
        .collect();
    let e = trocar_point(&lines, 0.5).expect_err("parallel");
    assert!(e.to_string().contains("too little angular spread"), "{e}");
    let e = trocar_point(&lines[..5], 0.5).expect_err("few");
    assert!(e.to_string().contains("at least 10"), "{e}");
}

#[test]
fn pivot_calibration_finds_the_tip_and_the_divot() {
    let tip = Vector3::new(0.0, 3.0, -160.0); // mm, pointer frame
    let divot = Vector3::new(-50.0, 20.0, 900.0);
    let mut n = Noise(11);
    let poses: Vec<Pose> = (0..120)
        .map(|k| {
            let axis = Unit::new_normalize(Vector3::new(n.gauss(), n.gauss(), 0.3));
            let r = Rotation3::from_axis_angle(&axis, 0.6 * n.uniform()).into_inner();
            let mut t = divot - r * tip + n.vec(0.1);
            if k % 10 == 0 {
                t += Vector3::new(8.0, -6.0, 4.0);
            }
            (r, t)
        })
        .collect();
    let (found_tip, fit) = pivot(&poses, 0.5).expect("a fit");
    let (e_tip, e_div) = ((found_tip - tip).norm(), (fit.point - divot).norm());
    println!(
        "pivot tip_error_mm={e_tip:.4} divot_error_mm={e_div:.4} rms_mm={:.4} rejected={}",
        fit.rms, fit.rejected
    );
    assert!(e_tip < 0.5 && e_div < 0.5, "{e_tip} {e_div}");
}

#[test]
fn the_tracker_to_robot_transform_is_found_within_0_5_mm() {
    let r = Rotation3::from_euler_angles(0.3, -1.1, 2.0).into_inner();
    let t = Vector3::new(-1200.0, 350.0, 80.0);
    let mut n = Noise(5);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for k in 0..60 {
        let robot = Vector3::new(
            300.0 + 400.0 * n.uniform(),
            -300.0 + 600.0 * n.uniform(),
            200.0 + 500.0 * n.uniform(),
        );
        let mut tracked = r.transpose() * (robot - t) + n.vec(0.1);
        if k % 10 == 7 {
            tracked += n.vec(1.0).normalize() * 12.0;
        }
        a.push(tracked);
        b.push(robot);
    }
    let fit = rigid(&a, &b, 0.5).expect("a fit");
    // The error where it matters: at the points, over the workspace.
    let worst = b
        .iter()
        .map(|y| {
            let x = r.transpose() * (y - t);
            (fit.rotation * x + fit.translation - y).norm()
        })
        .fold(0.0, f64::max);
    println!(
        "robot_registration max_error_mm={worst:.4} rms_mm={:.4} rejected={}",
        fit.rms, fit.rejected
    );
    assert!(worst < 0.5, "{worst}");
    assert_eq!(fit.rejected, 6);
    let e = rigid(&a[..4], &b[..4], 0.5).expect_err("few");
    assert!(e.to_string().contains("at least 6"), "{e}");
}
