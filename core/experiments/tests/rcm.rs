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

/// The §3.4 helix with evasion and the §3.5 target task give the same
/// results with the closed-form gradient as with Eq. 2.32's forward
/// differences (which differ from it by the truncation of order δ s'').
#[test]
fn evasion_gives_the_same_results_with_either_gradient() {
    use trocar_control::{Evasion, Gradient, Measure};
    let lwa3 = robot("schunk-lwa3-endoscope.toml");
    let helix = Helix::default();
    let with = |gradient| HelixSettings {
        evasion: Some(Evasion {
            measure: Measure::InverseKappa,
            gradient,
            desired: 1.0,
            gain: 0.01,
        }),
        ..HelixSettings::default()
    };
    let a = helix_run(&lwa3, &LWA3_START, &helix, &with(Gradient::Analytic)).unwrap();
    let n = helix_run(&lwa3, &LWA3_START, &helix, &with(Gradient::Numeric)).unwrap();
    println!(
        "helix_evasion analytic: iterations={} max_tip_mm={:.6} max_rcm_mm={:.6} min_sigma={:.6}; numeric: iterations={} max_tip_mm={:.6} max_rcm_mm={:.6} min_sigma={:.6}",
        a.iterations,
        a.max_tip_error_mm,
        a.max_rcm_error_mm,
        a.min_sigma_min,
        n.iterations,
        n.max_tip_error_mm,
        n.max_rcm_error_mm,
        n.min_sigma_min
    );
    assert_eq!(a.fault, n.fault);
    assert_eq!(a.iterations, n.iterations);
    assert!((a.max_tip_error_mm - n.max_tip_error_mm).abs() < 1e-3 * n.max_tip_error_mm.max(1.0));
    assert!((a.max_rcm_error_mm - n.max_rcm_error_mm).abs() < 1e-3 * n.max_rcm_error_mm.max(0.01));
    assert!((a.min_sigma_min - n.min_sigma_min).abs() < 1e-3 * n.min_sigma_min);
    let analytic = target_task::run(&lwa3, &target_task::START, &Setup::default()).unwrap();
    let numeric = target_task::run(
        &lwa3,
        &target_task::START,
        &Setup {
            numeric_gradient: true,
            ..Setup::default()
        },
    )
    .unwrap();
    println!(
        "target_task analytic: completion_s={:?} rms_rcm_mm={:.6} max_tip_mm={:.6}; numeric: completion_s={:?} rms_rcm_mm={:.6} max_tip_mm={:.6}",
        analytic.completion_time_s,
        analytic.rms_rcm_error_mm,
        analytic.max_tip_error_mm,
        numeric.completion_time_s,
        numeric.rms_rcm_error_mm,
        numeric.max_tip_error_mm
    );
    assert!(analytic.completed && numeric.completed);
    let (ta, tn) = (
        analytic.completion_time_s.unwrap(),
        numeric.completion_time_s.unwrap(),
    );
    assert!((ta - tn).abs() <= 0.01 * tn, "{ta} vs {tn}");
    assert!(
        (analytic.rms_rcm_error_mm - numeric.rms_rcm_error_mm).abs()
            < 0.05 * numeric.rms_rcm_error_mm.max(1e-3)
    );
}
