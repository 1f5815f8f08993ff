//! A dense active-set solver for the QP camera controller's small programs
//! (n ≤ 7 joint velocities, a few tens of inequalities, most inactive).
//!
//! `min ½ xᵀ P x + fᵀ x  s.t.  A x ≤ b`, `P` positive definite, by the dual
//! method of Goldfarb and Idnani (1983): from the unconstrained minimum
//! `x₀ = −P⁻¹ f`, add the most violated constraint by raising its
//! multiplier along the line on which `x` stays optimal for the active set,
//! dropping an active constraint whose multiplier reaches zero first. With
//! `P⁻¹ Aᵀ` computed once, each move is one k×k solve with `M = A_W P⁻¹
//! A_Wᵀ` (k active constraints, LU with full pivoting) — no incremental
//! factorisation, which these sizes do not need.
//!
//! It returns only a solution it has certified: primal feasible, every
//! multiplier ≥ 0, stationary by construction — for a strictly convex
//! program the unique optimum. Anything else (dependent active
//! constraints, an infeasible program, cycling past the iteration cap) is
//! `None`, and the controller asks Clarabel, the reference.

use nalgebra::{DMatrix, DVector};

/// The most equality-constrained solves before giving up (each adds or
/// drops one constraint; a 7-variable program has at most 7 active).
const MAX_ITERATIONS: usize = 100;

/// Solves the program; `rows` are `(a_i, b_i)`. `None`: not certified.
pub(crate) fn solve(p: &DMatrix<f64>, f: &[f64], rows: &[(Vec<f64>, f64)]) -> Option<Vec<f64>> {
    let n = f.len();
    let chol = p.clone().cholesky()?;
    let mut x = DVector::from_column_slice(f);
    chol.solve_mut(&mut x);
    x.neg_mut();
    let m = rows.len();
    // G = P⁻¹ Aᵀ (n × m), and AG = A P⁻¹ Aᵀ (m × m): every product the
    // iterations need (the k×k systems, their right-hand sides, how far
    // a step moves a constraint) is an entry of AG, taken once.
    let mut g = DMatrix::zeros(n, m);
    for (j, (a, _)) in rows.iter().enumerate() {
        g.column_mut(j).copy_from_slice(a);
    }
    chol.solve_mut(&mut g);
    let ag = DMatrix::from_fn(m, m, |i, j| dot(&rows[i].0, g.column(j).as_slice()));
    let norms: Vec<f64> = rows
        .iter()
        .map(|(a, b)| {
            a.iter()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt()
                .max(b.abs())
                .max(1e-300)
        })
        .collect();
    let tol = 1e-10;
    // The scaled violation of each row at x (recomputed exactly after each
    // move of x: m·n products).
    let mut slack = vec![0.0; m];
    let measure = |x: &DVector<f64>, slack: &mut [f64]| {
        for ((s, (a, b)), nrm) in slack.iter_mut().zip(rows).zip(&norms) {
            *s = (dot(a, x.as_slice()) - b) / nrm;
        }
    };
    measure(&x, &mut slack);
    // Goldfarb and Idnani's dual method for `aⱼᵀ x ≤ bⱼ` (KKT: P x + f +
    // Σ λⱼ aⱼ = 0, λ ≥ 0). From the unconstrained minimum, take the most
    // violated constraint p and raise its multiplier t: the active ones
    // move by −t r (r = M⁻¹ A_W P⁻¹ aₚ, M = A_W P⁻¹ A_Wᵀ) and x by −t z
    // (z = P⁻¹ aₚ − P⁻¹ A_Wᵀ r), which keeps x optimal for the active set;
    // stop where p holds (then it joins) or where an active multiplier
    // reaches zero first (then that one leaves, and p goes on). A p whose
    // normal depends on the active ones (z = 0) moves the multipliers only.
    let mut active: Vec<usize> = Vec::with_capacity(n + 1);
    let mut is_active = vec![false; m];
    let mut lambda: Vec<f64> = Vec::with_capacity(n + 1);
    let mut budget = MAX_ITERATIONS;
    loop {
        let worst = (0..m)
            .filter(|j| !is_active[*j] && slack[*j] > tol)
            .max_by(|a, b| slack[*a].total_cmp(&slack[*b]));
        let Some(p_new) = worst else {
            // The certificate, over every row (the active ones too).
            let feasible = slack.iter().all(|v| *v <= 1e-9);
            let dual = lambda.iter().all(|l| *l >= -tol);
            return (feasible && dual).then(|| x.iter().copied().collect());
        };
        let mut t_p = 0.0;
        loop {
            budget = budget.checked_sub(1)?;
            let k = active.len();
            let r = if k == 0 {
                DVector::zeros(0)
            } else {
                let mm = DMatrix::from_fn(k, k, |i, c| ag[(active[i], active[c])]);
                let rhs = DVector::from_fn(k, |i, _| ag[(active[i], p_new)]);
                // M mixes scales (joint bounds next to distance gradients):
                // LU with full pivoting where a Cholesky may round badly.
                mm.full_piv_lu().solve(&rhs)?
            };
            // aₚᵀ z, from AG: aₚᵀ P⁻¹ aₚ − Σ rᵢ aₚᵀ P⁻¹ aᵢ.
            let app = ag[(p_new, p_new)];
            let apz = app
                - active
                    .iter()
                    .zip(r.iter())
                    .map(|(&j, ri)| ri * ag[(p_new, j)])
                    .sum::<f64>();
            let violation = slack[p_new] * norms[p_new];
            let full = (apz > 1e-12 * app).then(|| violation / apz);
            let partial = lambda
                .iter()
                .zip(r.iter())
                .enumerate()
                .filter(|(_, (_, ri))| **ri > 0.0)
                .map(|(i, (l, ri))| (i, l / ri))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let (t, leaves) = match (full, partial) {
                (None, None) => return None, // No direction reduces p: infeasible.
                (Some(f), Some((i, s))) if s < f => (s, Some(i)),
                (Some(f), _) => (f, None),
                (None, Some((i, s))) => (s, Some(i)),
            };
            if !t.is_finite() {
                return None;
            }
            if full.is_some() {
                // x −= t z, z = P⁻¹ aₚ − Σ rᵢ P⁻¹ aᵢ.
                x.axpy(-t, &g.column(p_new), 1.0);
                for (&j, ri) in active.iter().zip(r.iter()) {
                    x.axpy(t * ri, &g.column(j), 1.0);
                }
                measure(&x, &mut slack);
            }
            for (l, ri) in lambda.iter_mut().zip(r.iter()) {
                *l -= t * ri;
            }
            t_p += t;
            match leaves {
                Some(i) => {
                    is_active[active.remove(i)] = false;
                    lambda.remove(i);
                }
                None => {
                    active.push(p_new);
                    is_active[p_new] = true;
                    lambda.push(t_p);
                    break;
                }
            }
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]

    use super::*;

    #[test]
    fn a_box_constrained_program_has_its_clamped_solution() {
        // min ½‖x‖² − (2, −3)·x, |xᵢ| ≤ 1: the clamp of (2, −3).
        let p = DMatrix::identity(2, 2);
        let rows = vec![
            (vec![1.0, 0.0], 1.0),
            (vec![-1.0, 0.0], 1.0),
            (vec![0.0, 1.0], 1.0),
            (vec![0.0, -1.0], 1.0),
        ];
        let x = solve(&p, &[-2.0, 3.0], &rows).unwrap();
        assert!(
            (x[0] - 1.0).abs() < 1e-12 && (x[1] + 1.0).abs() < 1e-12,
            "{x:?}"
        );
        // An infeasible program (x₀ ≤ −1 and x₀ ≥ 1) is not certified.
        let bad = vec![(vec![1.0, 0.0], -1.0), (vec![-1.0, 0.0], -1.0)];
        assert!(solve(&p, &[0.0, 0.0], &bad).is_none());
    }
}
