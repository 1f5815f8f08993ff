//! Thesis §3.3–§3.5 as trocar reruns them: facts about their outcome.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::PathBuf;

use trocar_experiments::rcm::{
    Helix, HelixSettings, LWA3_START, PANDA_START, SECTION_3_3_N, helix_run, interpolation,
};
use trocar_experiments::target_task::{self, Setup};
use trocar_kinematics::load_robot;

fn robot(name: &str) -> trocar_kinematics::SerialChain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots")
        .join(name);
    load_robot(&p, None, None).unwrap()
}

#[test]
fn section_3_3_rows_are_complete_and_ordered() {
    let out = interpolation(
        &robot("schunk-lwa3-endoscope.toml"),
        &LWA3_START,
        &SECTION_3_3_N,
        100_000,
    )
    .unwrap();
    assert_eq!(out.rows.len(), 6);
    for w in out.rows.windows(2) {
        assert!(w[1].max_rcm_error_mm < w[0].max_rcm_error_mm);
        assert!(w[1].iterations > w[0].iterations);
        assert!(
            w[1].max_error < w[0].max_error,
            "smaller steps, smaller tracked error"
        );
    }
    for r in &out.rows {
        assert!(r.converged && r.final_error < 1e-3);
        // One new reference per path pose.
        assert_eq!(r.trace.new_reference.len(), r.n + 1, "N = {}", r.n);
    }
}

#[test]
fn helix_on_two_geometries() {
    let helix = Helix::default();
    let panda = helix_run(
        &robot("franka-panda-endoscope.toml"),
        &PANDA_START,
        &helix,
        &HelixSettings::default(),
    )
    .unwrap();
    assert!(panda.fault.is_none(), "{:?}", panda.fault);
    assert_eq!(panda.iterations, helix.len());
    assert!(
        panda.max_rcm_error_mm < 0.01 && panda.max_tip_error_mm < 1.0,
        "{panda:?}"
    );
    // From the §3.3 start the LWA3 meets a near-singular configuration on
    // this helix; without evasion the controller halts instead of moving on.
    let lwa3 = helix_run(
        &robot("schunk-lwa3-endoscope.toml"),
        &LWA3_START,
        &helix,
        &HelixSettings::default(),
    )
    .unwrap();
    assert!(
        lwa3.fault
            .as_deref()
            .is_some_and(|f| f.contains("singularity")),
        "{:?}",
        lwa3.fault
    );
    assert!(lwa3.iterations < helix.len());
    assert!(
        lwa3.max_rcm_error_mm < 0.5,
        "it stopped before the RCM suffered: {}",
        lwa3.max_rcm_error_mm
    );
}

#[test]
fn scripted_target_task() {
    let arm = robot("schunk-lwa3-endoscope.toml");
    let out = target_task::run(&arm, &target_task::START, &Setup::default()).unwrap();
    assert!(out.completed, "{:?}", out.fault);
    assert_eq!(out.target_times_s.len(), 4);
    assert!(out.target_times_s.windows(2).all(|w| w[1] > w[0]));
    assert!(
        out.min_obstacle_distance_mm > 0.0,
        "the detour avoids the obstacle"
    );
    assert!(out.max_rcm_error_mm < 0.1);
    // Same seed, same run: the tremor is deterministic.
    let again = target_task::run(&arm, &target_task::START, &Setup::default()).unwrap();
    assert_eq!(again.completion_time_s, out.completion_time_s);
    assert_eq!(
        again.max_tip_error_mm.to_bits(),
        out.max_tip_error_mm.to_bits()
    );
    // From the §3.3 start the elbow runs straight and the controller halts.
    let stuck = target_task::run(&arm, &LWA3_START, &Setup::default()).unwrap();
    assert!(
        !stuck.completed
            && stuck
                .fault
                .as_deref()
                .is_some_and(|f| f.contains("singularity"))
    );
}
