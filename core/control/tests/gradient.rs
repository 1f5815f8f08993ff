//! The closed-form gradient of every singularity measure against central
//! differences (Richardson-extrapolated) and against the numeric gradient of Eq. 2.32, on
//! random configurations of every shipped robot.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::PathBuf;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use trocar_control::{
    Measure, singularity_gradient, singularity_gradient_analytic, singularity_measure,
};
use trocar_kinematics::{Matrix6xX, SerialChain};

const MEASURES: [Measure; 4] = [
    Measure::Kappa,
    Measure::InverseKappa,
    Measure::SigmaMin,
    Measure::Manipulability,
];

fn shipped_robots() -> Vec<(String, SerialChain)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../workspaces/robots");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 7, "{files:?}");
    files
        .into_iter()
        .map(|p| {
            let name = p.file_stem().unwrap().to_string_lossy().into_owned();
            (name, trocar_kinematics::load_robot(&p, None, None).unwrap())
        })
        .collect()
}

fn random_q(chain: &SerialChain, rng: &mut StdRng) -> Vec<f64> {
    chain
        .joints()
        .iter()
        .map(|j| rng.random_range(j.limits.lower.max(-3.0)..=j.limits.upper.min(3.0)))
        .collect()
}

#[test]
fn the_closed_form_gradient_matches_central_differences_on_every_robot() {
    let mut rng = StdRng::seed_from_u64(27);
    let mut worst_central = 0.0f64;
    let mut worst_ill = 0.0f64;
    let mut worst_numeric = 0.0f64;
    let mut checked = 0;
    let (mut compared, mut ill) = (0usize, 0usize);
    for (name, chain) in shipped_robots() {
        let n = chain.dof();
        let mut w = Matrix6xX::zeros(n);
        let (mut a, mut b, mut g, mut g_num) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for _ in 0..20 {
            let q = random_q(&chain, &mut rng);
            for m in MEASURES {
                let s =
                    singularity_gradient_analytic(&chain, &q, m, &mut g, &mut a, &mut b, &mut w)
                        .unwrap();
                let s0 = singularity_measure(&chain, &q, m, &mut w).unwrap();
                let kappa = singularity_measure(&chain, &q, Measure::Kappa, &mut w).unwrap();
                assert!((s - s0).abs() <= 1e-12 * s0.abs().max(1.0), "{name} {m:?}");
                // Relative to the gradient's size: κ runs to thousands near
                // a singularity, the manipulability to thousandths.
                let scale = g
                    .iter()
                    .fold(0.0f64, |x, v| x.max(v.abs()))
                    .max(s.abs())
                    .max(1e-3);
                for i in 0..n {
                    let mut central = |h: f64| {
                        let mut qp = q.clone();
                        let mut qm = q.clone();
                        qp[i] += h;
                        qm[i] -= h;
                        (singularity_measure(&chain, &qp, m, &mut w).unwrap()
                            - singularity_measure(&chain, &qm, m, &mut w).unwrap())
                            / (2.0 * h)
                    };
                    // Richardson's extrapolation of central differences at
                    // h = 1e-4 and 2e-4 (error of order h⁴): smaller steps
                    // see the eigensolver's rounding in s divided by h.
                    let c1 = (4.0 * central(1e-4) - central(2e-4)) / 3.0;
                    // σ₆ (and the vectors it needs) carries a relative
                    // error of order ε κ²: past κ = 10³ both sides lose
                    // digits as the square of κ.
                    let tol = 1e-8 * (kappa / 1e3).max(1.0).powi(2);
                    let e = (g[i] - c1).abs() / scale;
                    if kappa <= 1e3 {
                        worst_central = worst_central.max(e);
                    } else {
                        ill += 1;
                        worst_ill = worst_ill.max(e / tol * 1e-8);
                    }
                    compared += 1;
                    assert!(
                        e < tol,
                        "{name} {m:?} ∂/∂θ{i} at {q:?}: {} vs {c1} (scale {scale}, tolerance {tol:e})",
                        g[i]
                    );
                }
                singularity_gradient(&chain, &q, m, &mut g_num, &mut a, &mut w).unwrap();
                let e = g
                    .iter()
                    .zip(&g_num)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max)
                    / scale;
                worst_numeric = worst_numeric.max(e);
                // Forward differences at the encoder resolution (1.5 µrad):
                // truncation of order δ·s''.
                assert!(e < 1e-3, "{name} {m:?}: numeric {g_num:?} vs {g:?}");
                checked += 1;
            }
        }
    }
    println!(
        "gradient_check cases={checked} partials={compared} max_rel_diff_richardson={worst_central:e} (at κ > 1e3, {ill} partials, scaled by (κ/1e3)²: {worst_ill:e}) max_rel_diff_numeric_2_32={worst_numeric:e}"
    );
    assert!(
        ill * 5 < compared,
        "{ill} of {compared} partials ill-conditioned"
    );
}

/// At a singularity (the LWA3 with its elbow straight) σ₆ is zero: the
/// closed form has no right vector there and the numeric gradient answers.
#[test]
fn at_a_singularity_the_numeric_gradient_answers() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../workspaces/robots");
    let chain = trocar_kinematics::load_robot(&dir.join("schunk-lwa3.toml"), None, None).unwrap();
    let q = vec![0.0; chain.dof()];
    let n = chain.dof();
    let mut w = Matrix6xX::zeros(n);
    let (mut a, mut b, mut g, mut g_num) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let s = singularity_measure(&chain, &q, Measure::InverseKappa, &mut w).unwrap();
    assert!(s < 1e-9, "a singular configuration: 1/κ = {s}");
    singularity_gradient_analytic(
        &chain,
        &q,
        Measure::InverseKappa,
        &mut g,
        &mut a,
        &mut b,
        &mut w,
    )
    .unwrap();
    singularity_gradient(
        &chain,
        &q,
        Measure::InverseKappa,
        &mut g_num,
        &mut a,
        &mut w,
    )
    .unwrap();
    assert_eq!(g, g_num);
    assert!(g.iter().all(|v| v.is_finite()));
}
