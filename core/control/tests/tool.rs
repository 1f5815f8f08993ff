//! The tool teleoperation layer with the RCM controller in the loop: the
//! image-frame mapping for several camera poses, the incremental clutch,
//! the bounds, and tip tracking under the RCM for a scripted hand path.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_precision_loss,
    reason = "tests: a panic is a failed test"
)]

use std::path::PathBuf;

use trocar_control::rcm::{RcmConfig, RcmController, rcm_error};
use trocar_control::tool::{Hand, ToolMapping, ToolTeleop};
use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_kinematics::SerialChain;

const Q0: [f64; 7] = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];

/// The instrument arm: the LWA3 with a 0.3 m shaft (geometrically the
/// endoscope of thesis Table 3.2), its trocar where the shaft tip starts.
fn arm() -> SerialChain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots/schunk-lwa3-endoscope.toml");
    trocar_kinematics::load_robot(&p, None, None).unwrap()
}

fn cameras() -> Vec<UnitDualQuaternion> {
    let poses = [
        ([0.0, 0.0, 1.0], 0.0, [0.3, 0.0, 0.5]),
        ([0.0, 0.0, 1.0], 2.4, [0.1, 0.4, 0.6]),
        ([1.0, 0.0, 0.0], 2.8, [-0.2, 0.1, 0.9]),
        ([0.3, -0.7, 0.2], 1.1, [0.0, -0.3, 0.7]),
        ([-0.5, 0.5, 0.7], -2.0, [0.4, 0.4, 0.4]),
    ];
    poses
        .iter()
        .map(|(axis, angle, t)| {
            UnitDualQuaternion::from_rotation_translation(
                Quaternion::from_axis_angle(*axis, *angle),
                *t,
            )
        })
        .collect()
}

fn in_camera(camera: &UnitDualQuaternion, d: [f64; 3]) -> [f64; 3] {
    camera.rotation().conjugate().rotate(d)
}

fn hand(p: [f64; 3], clutch: bool) -> Hand {
    Hand {
        position: p,
        roll: 0.0,
        grip: 0.5,
        clutch,
    }
}

/// Runs the RCM controller until the arm settles on the teleop's command.
fn settle(
    ctrl: &mut RcmController,
    q: &mut Vec<f64>,
    u: &trocar_control::rcm::CameraCommand,
    p_rcm: [f64; 3],
    worst_rcm: &mut f64,
) {
    let mut next = vec![0.0; q.len()];
    for _ in 0..400 {
        ctrl.step(q, u, &mut next).unwrap();
        q.clone_from(&next);
        let x = ctrl.chain().fkm(q).unwrap();
        *worst_rcm = worst_rcm.max(rcm_error(&x, p_rcm));
    }
}

/// A hand motion to the right (device +y) moves the real instrument tip to
/// the right in the image (+x of the camera frame), and up (device +z) moves
/// it up (−y), for five camera poses; the other components stay ~0.
#[test]
fn hand_right_is_tip_right_in_the_image_for_any_camera_pose() {
    let chain = arm();
    let x_rcm = chain.fkm(&Q0).unwrap();
    let p_rcm = x_rcm.translation();
    let mapping = ToolMapping {
        scale: 0.5,
        ..ToolMapping::default()
    };
    let mut worst_rcm: f64 = 0.0;
    let mut worst_off: f64 = 0.0;
    for camera in cameras() {
        let mut teleop = ToolTeleop::new(mapping, x_rcm, 0.08).unwrap();
        let mut ctrl = RcmController::new(
            chain.clone(),
            &Q0,
            RcmConfig {
                gain: 0.3,
                ..RcmConfig::default()
            },
        )
        .unwrap();
        let mut q = Q0.to_vec();
        let u = teleop.step(&hand([0.0; 3], true), &camera).unwrap();
        settle(&mut ctrl, &mut q, &u, p_rcm, &mut worst_rcm);
        let tip0 = chain.fkm(&q).unwrap().translation();
        for (dev, want) in [
            ([0.0, 0.02, 0.0], [0.01, 0.0, 0.0]),
            ([0.0, 0.02, 0.02], [0.01, -0.01, 0.0]),
        ] {
            let u = teleop.step(&hand(dev, true), &camera).unwrap();
            settle(&mut ctrl, &mut q, &u, p_rcm, &mut worst_rcm);
            let tip = chain.fkm(&q).unwrap().translation();
            let d = in_camera(
                &camera,
                [tip[0] - tip0[0], tip[1] - tip0[1], tip[2] - tip0[2]],
            );
            for k in 0..3 {
                worst_off = worst_off.max((d[k] - want[k]).abs());
            }
            assert!(d[0] > 0.009, "right in the image: {d:?}");
        }
    }
    println!(
        "tool_image_mapping camera_poses=5 max_deviation_m={worst_off:.2e} max_rcm_error_m={worst_rcm:.2e}"
    );
    assert!(worst_off < 1e-4, "{worst_off}");
    assert!(worst_rcm < 5e-4, "{worst_rcm}");
}

/// Releasing the clutch, moving the hand away and pressing it again leaves
/// the tip target where it was (no jump); the next motion is relative.
#[test]
fn re_engaging_the_clutch_does_not_jump() {
    let chain = arm();
    let x_rcm = chain.fkm(&Q0).unwrap();
    let camera = cameras()[1];
    let mut t = ToolTeleop::new(ToolMapping::default(), x_rcm, 0.08).unwrap();
    t.step(&hand([0.0; 3], true), &camera).unwrap();
    t.step(&hand([0.01, 0.03, -0.01], true), &camera).unwrap();
    let held = t.tip_target();
    t.step(&hand([0.01, 0.03, -0.01], false), &camera).unwrap();
    t.step(&hand([0.09, -0.08, 0.07], false), &camera).unwrap();
    assert_eq!(t.tip_target(), held, "released: the target stays");
    t.step(&hand([0.09, -0.08, 0.07], true), &camera).unwrap();
    let jump = {
        let p = t.tip_target();
        ((p[0] - held[0]).powi(2) + (p[1] - held[1]).powi(2) + (p[2] - held[2]).powi(2)).sqrt()
    };
    t.step(&hand([0.09, -0.06, 0.07], true), &camera).unwrap();
    let after = t.tip_target();
    let moved = in_camera(
        &camera,
        [after[0] - held[0], after[1] - held[1], after[2] - held[2]],
    );
    println!(
        "tool_clutch jump_at_reengage_m={jump:e} then_right_m={:.4}",
        moved[0]
    );
    assert!(jump <= 1e-12);
    assert!((moved[0] - 0.3 * 0.02).abs() < 1e-12, "{moved:?}");
}

/// Hand motions far past the workspace keep the tip target inside the
/// depth and tilt bounds of its trocar; a NaN sample is refused and
/// changes nothing.
#[test]
fn targets_stay_within_the_trocar_bounds_and_nan_is_refused() {
    let chain = arm();
    let x_rcm = chain.fkm(&Q0).unwrap();
    let camera = cameras()[3];
    let m = ToolMapping::default();
    let mut t = ToolTeleop::new(m, x_rcm, 0.05).unwrap();
    t.step(&hand([0.0; 3], true), &camera).unwrap();
    let mut worst_tilt: f64 = 0.0;
    let (mut dmin, mut dmax) = (f64::INFINITY, 0.0f64);
    for k in 0..200 {
        let a = k as f64 * 0.37;
        let r = 5.0 * (k as f64 / 200.0);
        t.step(
            &hand([r * a.cos(), r * a.sin(), r * (0.5 * a).sin()], true),
            &camera,
        )
        .unwrap();
        let local = x_rcm.conjugate().transform_point(t.tip_target());
        let d = (local[0].powi(2) + local[1].powi(2) + local[2].powi(2)).sqrt();
        dmin = dmin.min(d);
        dmax = dmax.max(d);
        worst_tilt = worst_tilt.max((local[2] / d).acos());
    }
    println!(
        "tool_bounds depth_m=[{dmin:.4}, {dmax:.4}] max_tilt_rad={worst_tilt:.4} (bounds [{}, {}], {})",
        m.min_depth, m.max_depth, m.max_tilt
    );
    assert!(dmin >= m.min_depth - 1e-12 && dmax <= m.max_depth + 1e-12);
    assert!(worst_tilt <= m.max_tilt + 1e-9);
    let before = t.tip_target();
    assert!(t.step(&hand([f64::NAN, 0.0, 0.0], true), &camera).is_err());
    assert_eq!(t.tip_target(), before);
}

/// A scripted hand path (a 2 cm circle in the image plane, then in and out)
/// tracked by the arm through its trocar: the RCM error and the tip error
/// (actual vs commanded tip) are reported.
#[test]
fn tool_tip_tracks_a_scripted_path_under_the_rcm() {
    let chain = arm();
    let x_rcm = chain.fkm(&Q0).unwrap();
    let p_rcm = x_rcm.translation();
    let camera = cameras()[2];
    let mut t = ToolTeleop::new(
        ToolMapping {
            scale: 1.0,
            ..ToolMapping::default()
        },
        x_rcm,
        0.12,
    )
    .unwrap();
    let period = 0.001;
    let mut ctrl = RcmController::new(
        chain.clone(),
        &Q0,
        RcmConfig {
            gain: 50.0,
            period,
            interpolation_threshold: 0.05,
            ..RcmConfig::default()
        },
    )
    .unwrap();
    let mut q = Q0.to_vec();
    let mut next = vec![0.0; 7];
    let (mut rcm_max, mut tip_max, mut tip_sum, mut n) = (0.0f64, 0.0f64, 0.0, 0.0);
    // Insert first (2 s), then a 1 cm circle in the image plane in 8 s
    // while pushing 1 cm deeper.
    for k in 0..10_000 {
        let s = k as f64 * period;
        let p = if s < 2.0 {
            [0.0; 3]
        } else {
            let a = (s - 2.0) * std::f64::consts::TAU / 8.0;
            [
                -0.01 * ((s - 2.0) / 8.0),
                0.01 * a.sin(),
                0.01 * (a.cos() - 1.0),
            ]
        };
        let u = t.step(&hand(p, true), &camera).unwrap();
        ctrl.step(&q, &u, &mut next).unwrap();
        q.clone_from(&next);
        let x = chain.fkm(&q).unwrap();
        rcm_max = rcm_max.max(rcm_error(&x, p_rcm));
        if s > 2.5 {
            let tip = x.translation();
            let want = t.tip_target();
            let e = ((tip[0] - want[0]).powi(2)
                + (tip[1] - want[1]).powi(2)
                + (tip[2] - want[2]).powi(2))
            .sqrt();
            tip_max = tip_max.max(e);
            tip_sum += e * e;
            n += 1.0;
        }
    }
    let tip_rms = (tip_sum / n).sqrt();
    println!(
        "tool_tracking path=circle_1cm_8s+1cm_deeper depth_m=0.12 rate_hz=1000 gain=50 rcm_error_max_m={rcm_max:.2e} tip_error_max_m={tip_max:.2e} tip_error_rms_m={tip_rms:.2e}"
    );
    assert!(rcm_max < 1e-3, "{rcm_max}");
    assert!(tip_max < 2e-3, "{tip_max}");
}
