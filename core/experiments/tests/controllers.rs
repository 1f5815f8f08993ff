//! Thesis §2.5 as trocar reruns it: facts about its outcome.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::PathBuf;

use trocar_experiments::controllers::{Options, Target, run, target_pose};
use trocar_kinematics::load_robot;

fn lwa3() -> trocar_kinematics::SerialChain {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../workspaces/robots/schunk-lwa3.toml");
    load_robot(&p, None, None).unwrap()
}

#[test]
fn printed_target_is_out_of_reach() {
    let chain = lwa3();
    // Geometry: from the shoulder (joint 2's axis, 0.3 m up) the arm reaches
    // 0.328 + 0.2765 + 0.1793 m; the printed target is 1.005 m away.
    let t = target_pose(1.305).translation();
    let shoulder_to_target = (t[2] - 0.3).abs();
    assert!(shoulder_to_target > 0.328 + 0.2765 + 0.1793 + 0.2);
    let out = run(&chain, &Options::default()).unwrap();
    assert!(!out.target_reachable);
    assert!(out.controllers.iter().all(|c| !c.converged));
    assert_eq!(out.controllers.len(), 4);
}

#[test]
fn stretched_target_separates_the_controllers() {
    let chain = lwa3();
    let out = run(
        &chain,
        &Options {
            target: Target::Stretched,
            ..Options::default()
        },
    )
    .unwrap();
    assert!(out.target_reachable);
    let by = |n: &str| out.controllers.iter().find(|c| c.name == n).unwrap();
    let (pinv, damped, filtered) = (by("pinv"), by("damped"), by("filtered"));
    // Moore–Penrose asks for hazardous joint speeds from the singular start;
    // both damped inverses stay near the 0.5 rad/s the thesis designed for.
    assert!(pinv.peak_joint_velocity > 1000.0 * damped.peak_joint_velocity);
    assert!(damped.peak_joint_velocity < 0.55 && filtered.peak_joint_velocity < 0.55);
    // Limits hold what the law asks for.
    for c in &out.controllers {
        assert!(c.peak_applied_velocity <= 0.8 * (1.0 + 1e-12), "{}", c.name);
    }
    assert!(pinv.converged && filtered.converged);
    // Plain damping cannot reach a singular pose exactly: its error stalls
    // above the tolerance.
    assert!(!damped.converged && damped.final_error > 1e-2);
}
