//! §3.3's open points as variants (`--switch`, `--reading`): each pinned
//! by its measured results (regression), the defaults unchanged.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::PathBuf;

use trocar_control::rcm::ReferenceSwitch;
use trocar_experiments::rcm::{
    LWA3_START, Reading, SECTION_3_3_N, interpolation, interpolation_variant,
};

fn lwa3() -> trocar_kinematics::SerialChain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots/schunk-lwa3-endoscope.toml");
    trocar_kinematics::load_robot(&p, None, None).unwrap()
}

/// Iterations for N = 0, 5, 10, 20, 50, 100 and the largest RCM error at
/// N = 0 (mm), as measured when the variants were added.
const PINNED: [(ReferenceSwitch, Reading, [usize; 6], f64); 6] = [
    (
        ReferenceSwitch::Same,
        Reading::Printed,
        [17, 72, 110, 168, 306, 404],
        4.4931,
    ),
    (
        ReferenceSwitch::Same,
        Reading::Swapped,
        [17, 72, 110, 168, 306, 404],
        4.3292,
    ),
    (
        ReferenceSwitch::Same,
        Reading::BothY,
        [17, 72, 110, 180, 306, 479],
        7.6216,
    ),
    (
        ReferenceSwitch::Next,
        Reading::Printed,
        [17, 77, 120, 188, 356, 504],
        4.4931,
    ),
    (
        ReferenceSwitch::Next,
        Reading::Swapped,
        [17, 77, 120, 188, 356, 504],
        4.3292,
    ),
    (
        ReferenceSwitch::Next,
        Reading::BothY,
        [17, 77, 120, 189, 356, 504],
        7.6216,
    ),
];

#[test]
fn every_variant_gives_its_pinned_results_and_the_default_is_todays() {
    let chain = lwa3();
    let default = interpolation(&chain, &LWA3_START, &SECTION_3_3_N, 200_000).unwrap();
    assert_eq!((default.switch, default.reading), ("same", "printed"));
    for (switch, reading, iterations, rcm0) in PINNED {
        let out = interpolation_variant(
            &chain,
            &LWA3_START,
            &SECTION_3_3_N,
            200_000,
            switch,
            reading,
        )
        .unwrap();
        let got: Vec<usize> = out.rows.iter().map(|r| r.iterations).collect();
        println!(
            "switch={} reading={}: iterations {got:?}, max RCM at N = 0 {:.4} mm, at N = 100 {:.4} mm",
            out.switch, out.reading, out.rows[0].max_rcm_error_mm, out.rows[5].max_rcm_error_mm
        );
        assert_eq!(got, iterations, "{} {}", out.switch, out.reading);
        assert!(
            (out.rows[0].max_rcm_error_mm - rcm0).abs() < 1e-4,
            "{out:?}"
        );
        assert!(out.rows.iter().all(|r| r.converged), "{out:?}");
        if (switch, reading) == (ReferenceSwitch::Same, Reading::Printed) {
            // The variant code path with the defaults is today's run.
            for (a, b) in out.rows.iter().zip(&default.rows) {
                assert_eq!(
                    (a.iterations, a.max_error, a.max_rcm_error_mm, a.final_error),
                    (b.iterations, b.max_error, b.max_rcm_error_mm, b.final_error)
                );
            }
        }
    }
}

/// Switching in the next iteration costs one iteration per intermediate
/// pose reached: N more in all for the printed reading.
#[test]
fn switching_in_the_next_iteration_costs_one_iteration_per_pose() {
    let chain = lwa3();
    let run = |s| {
        interpolation_variant(
            &chain,
            &LWA3_START,
            &SECTION_3_3_N,
            200_000,
            s,
            Reading::Printed,
        )
        .unwrap()
    };
    let (same, next) = (run(ReferenceSwitch::Same), run(ReferenceSwitch::Next));
    for (a, b) in same.rows.iter().zip(&next.rows) {
        assert_eq!(b.iterations, a.iterations + a.n, "N = {}", a.n);
        // The same number of references is sent either way.
        assert_eq!(a.trace.new_reference.len(), b.trace.new_reference.len());
    }
}
