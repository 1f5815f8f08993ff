//! A constrained camera controller: the frame-invariant pose task as a
//! quadratic program with the RCM and safety distances as vector-field
//! inequalities (VFIs), solved every cycle with Clarabel.
//!
//! `min ‖N q̇ − η e‖² + λ‖q̇‖²` subject to the joint velocity limits, the
//! joint position limits one period ahead, and for each distance `d` with a
//! safe side, `ḋ̃ ≥ −η_d d̃`, where `d̃ ≥ 0` is the margin to the unsafe
//! side: the margin may shrink, but never faster than exponentially, so it
//! never becomes negative (to first order and solver tolerance). The RCM
//! constraint keeps the squared distance `D` from the trocar point to the
//! shaft below `r²`: `∂D/∂q q̇ ≤ η_d (r² − D)`.
//!
//! The VFIs are a first-order guarantee; the RCM VFI therefore aims at 90 %
//! of the radius, and each step is checked with the exact kinematics one
//! period ahead and shortened (its direction kept) until no margin crosses
//! its bound, so every step sent keeps the RCM within the radius.
//!
//! Clarabel is an interior-point solver in pure Rust, maintained, with
//! quadratic objectives and conic (here: nonnegative-orthant) constraints,
//! and reports infeasibility with a certificate — which this controller
//! turns into a fault that holds the arm.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::distance::{
    MovingLine, MovingSegment, closest_parameters, point_jacobian, point_to_line_squared_distance,
    point_to_plane_distance, point_to_point_squared_distance, segment_to_segment_squared_distance,
};
use trocar_kinematics::{Matrix6xX, Matrix8xX, SerialChain};

use crate::controller::check_target;
use crate::decomposition::{Vector8, assemble, invariant_factor, pose_factor};
use crate::error::{non_negative, positive};
use crate::laws::{invariant_error, nearest_cover};
use crate::rcm::rcm_error;
use crate::{Error, Result};

/// A region the controlled shaft point (the tip) must stay in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TipRegion {
    /// The half-space on the side of `normal` of the plane through `point`.
    HalfSpace {
        /// A point of the plane, base frame.
        point: [f64; 3],
        /// Its unit normal, pointing into the allowed side.
        normal: [f64; 3],
    },
    /// Inside the sphere.
    Sphere {
        /// Centre, base frame.
        center: [f64; 3],
        /// Radius, m.
        radius: f64,
    },
}

/// A segment the shaft must keep clear of (another arm's shaft, taken as
/// fixed during one cycle): the shaft segment from the effector origin to
/// `shaft_length` along z stays at least `min_distance` away.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance {
    /// One end of the other segment, base frame.
    pub a: [f64; 3],
    /// Its other end.
    pub b: [f64; 3],
    /// The smallest distance allowed, m.
    pub min_distance: f64,
    /// How far along the shaft (from the effector origin, into the patient)
    /// this arm's segment reaches, m.
    pub shaft_length: f64,
}

/// What the QP's objective tracks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QpObjective {
    /// The frame-invariant Jacobian `N` and error `vec8(1 − x* x_d)`
    /// (§2.3.2), as trocar's other controllers.
    #[default]
    Invariant,
    /// The pose Jacobian `J` and the error `vec8(x_d − x)`: the program of
    /// DQ Robotics' `DQ_ClassicQPController` with `ControlObjective.Pose`
    /// (`H = JᵀJ + λI`, `f = η Jᵀ vec8(x − x_d)`), for comparing the two.
    Pose,
}

/// Which solver solves the program.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QpSolver {
    /// A dense active-set method for these small programs (the `qp_dense`
    /// module): it returns only a solution it has certified optimal (the
    /// KKT conditions), and hands anything else to Clarabel.
    #[default]
    ActiveSet,
    /// Clarabel's interior-point method every step: the reference.
    Clarabel,
}

/// The QP controller's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct QpConfig {
    /// What the objective tracks.
    pub objective: QpObjective,
    /// Which solver solves it.
    pub solver: QpSolver,
    /// Task gain η (1/s).
    pub gain: f64,
    /// Damping λ of the joint velocities.
    pub damping: f64,
    /// The control period, s.
    pub period: f64,
    /// The RCM radius r, m: the shaft must pass within it of the trocar point.
    pub rcm_radius: f64,
    /// VFI gain η_d (1/s): how fast a margin may shrink.
    pub vfi_gain: f64,
    /// Regions the tip must stay in.
    pub tip_regions: Vec<TipRegion>,
    /// Segments the shaft must keep clear of.
    pub clearances: Vec<Clearance>,
}

impl Default for QpConfig {
    fn default() -> Self {
        Self {
            objective: QpObjective::Invariant,
            solver: QpSolver::ActiveSet,
            gain: 30.0,
            damping: 1e-4,
            period: 0.01,
            rcm_radius: 5e-4,
            vfi_gain: 10.0,
            tip_regions: Vec::new(),
            clearances: Vec::new(),
        }
    }
}

/// What a QP step did.
#[derive(Debug, Clone, PartialEq)]
pub struct QpStep {
    /// `e(k)` toward the target.
    pub error: f64,
    /// RCM error of the pose the step started from, m.
    pub rcm_error: f64,
    /// The joint velocity applied (zero when held).
    pub qdot: Vec<f64>,
    /// The program's solution, before the exact check shortened it.
    pub solution: Vec<f64>,
    /// Clarabel's iterations (0 when the active-set solver answered).
    pub iterations: u32,
    /// The fraction of the QP's step applied after the exact check (1: all).
    pub step_scale: f64,
}

/// The constrained camera controller.
#[derive(Debug)]
pub struct QpController {
    chain: SerialChain,
    config: QpConfig,
    p_rcm: [f64; 3],
    w: Matrix6xX,
    n: Matrix8xX,
    rows: Rows,
}

/// The inequalities `(aᵢ, bᵢ)` of a step, their buffers kept from step to
/// step (no allocation per row once warm).
#[derive(Debug, Default)]
struct Rows {
    rows: Vec<(Vec<f64>, f64)>,
    len: usize,
}

impl Rows {
    /// A new row `a x ≤ b` (`a` from `a`, the coefficients in order).
    fn push(&mut self, a: impl IntoIterator<Item = f64>, b: f64) {
        if self.len == self.rows.len() {
            self.rows.push((Vec::new(), 0.0));
        }
        let row = &mut self.rows[self.len];
        row.0.clear();
        row.0.extend(a);
        row.1 = b;
        self.len += 1;
    }

    fn as_slice(&self) -> &[(Vec<f64>, f64)] {
        &self.rows[..self.len]
    }
}

fn csc_dense(rows: usize, cols: usize, at: impl Fn(usize, usize) -> f64) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(cols + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for c in 0..cols {
        for r in 0..rows {
            let v = at(r, c);
            if v != 0.0 {
                rowval.push(r);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

impl QpController {
    /// A controller for `chain` (effector convention of §3.2.1) inserted at
    /// `q0`: the trocar point is the effector origin at `q0`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a value out of range; a bad `q0`.
    pub fn new(chain: SerialChain, q0: &[f64], config: QpConfig) -> Result<Self> {
        positive("task gain η", config.gain)?;
        non_negative("damping λ", config.damping)?;
        positive("control period T", config.period)?;
        non_negative("RCM radius r", config.rcm_radius)?;
        positive("VFI gain η_d", config.vfi_gain)?;
        for r in &config.tip_regions {
            if let TipRegion::Sphere { radius, .. } = r {
                positive("tip sphere radius", *radius)?;
            }
        }
        chain.check_within_limits(q0)?;
        let p_rcm = chain.fkm(q0)?.translation();
        let n = chain.dof();
        Ok(Self {
            chain,
            config,
            p_rcm,
            w: Matrix6xX::zeros(n),
            n: Matrix8xX::zeros(n),
            rows: Rows::default(),
        })
    }

    /// Takes a registered trocar point (metres, the chain's frame) instead
    /// of the start pose's position, as [`RcmController::with_rcm_point`]
    /// does. Refused when the start pose is more than `max_offset` from it.
    ///
    /// [`RcmController::with_rcm_point`]: crate::rcm::RcmController::with_rcm_point
    ///
    /// # Errors
    /// [`Error::TrocarMismatch`] naming both positions and the distance.
    pub fn with_rcm_point(mut self, point: [f64; 3], max_offset: f64) -> Result<Self> {
        crate::rcm::check_trocar(self.p_rcm, point, max_offset)?;
        self.p_rcm = point;
        Ok(self)
    }

    /// The trocar point.
    #[must_use]
    pub fn rcm_point(&self) -> [f64; 3] {
        self.p_rcm
    }

    /// The chain.
    #[must_use]
    pub fn chain(&self) -> &SerialChain {
        &self.chain
    }

    /// One step toward `target`: `q_next = q + T q̇*` with `q̇*` the QP's
    /// solution.
    ///
    /// # Errors
    /// [`Error::Infeasible`] when the constraints admit no motion (the arm
    /// holds: `q_next = q`), or bad input (also holding).
    pub fn step(
        &mut self,
        q: &[f64],
        target: &UnitDualQuaternion,
        q_next: &mut [f64],
    ) -> Result<QpStep> {
        if q_next.len() == q.len() {
            q_next.copy_from_slice(q);
        }
        self.chain.check_configuration(q)?;
        check_target(target)?;
        if q_next.len() != q.len() {
            return Err(trocar_kinematics::Error::WrongJointCount {
                expected: q.len(),
                got: q_next.len(),
            }
            .into());
        }
        let n = q.len();
        let x = self.chain.twist_jacobian_into(q, &mut self.w)?;
        let xd = nearest_cover(&x, target);
        let c = &self.config;
        let e = match c.objective {
            QpObjective::Invariant => {
                assemble(&invariant_factor(&x, &xd), &self.w, &mut self.n);
                Vector8::from_column_slice(&invariant_error(&x, &xd).to_array())
            }
            QpObjective::Pose => {
                assemble(&pose_factor(&x), &self.w, &mut self.n);
                xd.as_dual_quaternion().vec8() - x.as_dual_quaternion().vec8()
            }
        };
        // Objective ½ q̇ᵀ P q̇ + fᵀ q̇ with P = 2 (NᵀN + λI), f = −2η Nᵀ e.
        let ntn = self.n.tr_mul(&self.n);
        let nte = self.n.tr_mul(&e);
        let f: Vec<f64> = (0..n).map(|i| -2.0 * c.gain * nte[i]).collect();
        // Inequalities A q̇ ≤ b.
        let rows = &mut self.rows;
        rows.len = 0;
        for (i, j) in self.chain.joints().iter().enumerate() {
            let up = j
                .limits
                .velocity
                .min((j.limits.upper - q[i]) / c.period)
                .max(0.0);
            let down = j
                .limits
                .velocity
                .min((q[i] - j.limits.lower) / c.period)
                .max(0.0);
            let unit = |s: f64| (0..n).map(move |k| if k == i { s } else { 0.0 });
            rows.push(unit(1.0), up);
            rows.push(unit(-1.0), down);
        }
        let shaft = MovingLine::shaft(&x, &self.w);
        let (d2, jd) = point_to_line_squared_distance(self.p_rcm, &shaft);
        // The VFI aims inside the bound (90 % of the radius) to leave room
        // for the second-order term the exact check below measures.
        let r2 = c.rcm_radius * c.rcm_radius;
        let r2_vfi = 0.81 * r2;
        rows.push(jd, c.vfi_gain * (r2_vfi - d2));
        let tip = x.translation();
        let jt = point_jacobian(&self.w, tip);
        for region in &c.tip_regions {
            match *region {
                TipRegion::HalfSpace { point, normal } => {
                    let (d, j) = point_to_plane_distance(tip, &jt, point, normal);
                    rows.push(j.iter().map(|v| -v), c.vfi_gain * d);
                }
                TipRegion::Sphere { center, radius } => {
                    let (d, j) = point_to_point_squared_distance(tip, &jt, center);
                    rows.push(j, c.vfi_gain * (radius * radius - d));
                }
            }
        }
        let shaft_segment = |x: &UnitDualQuaternion, len: f64| {
            (x.translation(), x.transform_point([0.0, 0.0, len]))
        };
        for cl in &c.clearances {
            let (sa, sb) = shaft_segment(&x, cl.shaft_length);
            let mine = MovingSegment {
                a: sa,
                b: sb,
                ja: point_jacobian(&self.w, sa),
                jb: point_jacobian(&self.w, sb),
            };
            let zero = nalgebra::Matrix3xX::zeros(0);
            let other = MovingSegment {
                a: cl.a,
                b: cl.b,
                ja: zero.clone(),
                jb: zero,
            };
            let (d, j, _) = segment_to_segment_squared_distance(&mine, &other);
            // D ≥ d_min²: −Ḋ ≤ η_d (D − d_min²), aiming 10 % outside the bound.
            let bound = (1.1 * cl.min_distance).powi(2);
            rows.push(j.iter().map(|v| -v), c.vfi_gain * (d - bound));
        }
        let rows = self.rows.as_slice();
        let dense = match c.solver {
            QpSolver::ActiveSet => {
                let pd = nalgebra::DMatrix::from_fn(n, n, |r, col| {
                    2.0 * (ntn[(r, col)] + if r == col { c.damping } else { 0.0 })
                });
                crate::qp_dense::solve(&pd, &f, rows)
            }
            QpSolver::Clarabel => None,
        };
        let (xsol, iterations) = match dense {
            Some(x) => (x, 0),
            None => {
                let p = csc_dense(n, n, |r, col| {
                    if r <= col {
                        2.0 * (ntn[(r, col)] + if r == col { c.damping } else { 0.0 })
                    } else {
                        0.0
                    }
                });
                let (x, it) = clarabel_solve(&p, &f, rows, n).map_err(|status| {
                    Error::Infeasible {
                        reason: format!(
                            "no joint velocity satisfies the constraints ({status}); RCM distance {:.3} mm with radius {:.3} mm",
                            d2.sqrt() * 1e3,
                            c.rcm_radius * 1e3
                        ),
                    }
                })?;
                (x, it)
            }
        };
        // The VFIs hold to first order; over a finite step the distance has a
        // second-order term. Check the step with the exact kinematics and
        // shorten it (same direction) until no margin gets worse than the
        // bound allows: every step sent keeps the RCM within r.
        let margins = |q: &[f64]| -> Result<Vec<f64>> {
            let x = self.chain.fkm(q)?;
            let mut m = vec![r2 - rcm_error(&x, self.p_rcm).powi(2)];
            let tip = x.translation();
            for cl in &c.clearances {
                let (sa, sb) = shaft_segment(&x, cl.shaft_length);
                let (s, t) = closest_parameters(sa, sb, cl.a, cl.b);
                let p1 = [
                    sa[0] + s * (sb[0] - sa[0]),
                    sa[1] + s * (sb[1] - sa[1]),
                    sa[2] + s * (sb[2] - sa[2]),
                ];
                let p2 = [
                    cl.a[0] + t * (cl.b[0] - cl.a[0]),
                    cl.a[1] + t * (cl.b[1] - cl.a[1]),
                    cl.a[2] + t * (cl.b[2] - cl.a[2]),
                ];
                let d2 =
                    (p1[0] - p2[0]).powi(2) + (p1[1] - p2[1]).powi(2) + (p1[2] - p2[2]).powi(2);
                m.push(d2 - cl.min_distance * cl.min_distance);
            }
            for region in &c.tip_regions {
                m.push(match *region {
                    TipRegion::HalfSpace { point, normal } => {
                        normal[0] * (tip[0] - point[0])
                            + normal[1] * (tip[1] - point[1])
                            + normal[2] * (tip[2] - point[2])
                    }
                    TipRegion::Sphere { center, radius } => {
                        radius * radius
                            - ((tip[0] - center[0]).powi(2)
                                + (tip[1] - center[1]).powi(2)
                                + (tip[2] - center[2]).powi(2))
                    }
                });
            }
            Ok(m)
        };
        let now = margins(q)?;
        let mut scale = 1.0;
        let mut accepted = false;
        // Near a bound the step's curvature dominates until it is short;
        // halving down to 2⁻⁴⁰ finds the first-order regime whenever the QP's
        // direction improves the margin (each check is one FKM).
        for _ in 0..40 {
            for ((next, qi), v) in q_next.iter_mut().zip(q).zip(&xsol) {
                *next = qi + c.period * scale * v;
            }
            let after = margins(q_next)?;
            if after.iter().zip(&now).all(|(a, b)| *a >= b.min(0.0)) {
                accepted = true;
                break;
            }
            scale *= 0.5;
        }
        if !accepted {
            q_next.copy_from_slice(q);
            scale = 0.0;
        }
        Ok(QpStep {
            error: e.norm(),
            rcm_error: rcm_error(&x, self.p_rcm),
            qdot: xsol.iter().map(|v| v * scale).collect(),
            solution: xsol,
            iterations,
            step_scale: scale,
        })
    }
}

/// Solves `min ½ xᵀ P x + fᵀ x  s.t.  aᵢᵀ x ≤ bᵢ` (`rows` = `(aᵢ, bᵢ)`,
/// `P` positive definite) with one solver alone — no fallback: the active
/// set's refusals (not certified) are errors here. For tests and
/// benchmarks; [`QpController`] falls back from the active set to Clarabel.
///
/// # Errors
/// The solver's refusal, as text.
pub fn solve_program(
    p: &nalgebra::DMatrix<f64>,
    f: &[f64],
    rows: &[(Vec<f64>, f64)],
    solver: QpSolver,
) -> std::result::Result<Vec<f64>, String> {
    let n = f.len();
    if p.nrows() != n || p.ncols() != n || rows.iter().any(|(a, _)| a.len() != n) {
        return Err(format!(
            "sizes: P {}×{}, f {n}, rows of {n}",
            p.nrows(),
            p.ncols()
        ));
    }
    match solver {
        QpSolver::ActiveSet => crate::qp_dense::solve(p, f, rows)
            .ok_or_else(|| "the active set did not certify a solution".to_string()),
        QpSolver::Clarabel => {
            let pc = csc_dense(n, n, |r, c| if r <= c { p[(r, c)] } else { 0.0 });
            clarabel_solve(&pc, f, rows, n).map(|(x, _)| x)
        }
    }
}

/// Clarabel on the program `½ xᵀ P x + fᵀ x, A x ≤ b`: the solution and its
/// iterations, or the status (or set-up error) as text.
fn clarabel_solve(
    p: &CscMatrix<f64>,
    f: &[f64],
    rows: &[(Vec<f64>, f64)],
    n: usize,
) -> std::result::Result<(Vec<f64>, u32), String> {
    let a = csc_dense(rows.len(), n, |r, col| rows[r].0[col]);
    let b: Vec<f64> = rows.iter().map(|(_, b)| *b).collect();
    let cones = [SupportedConeT::NonnegativeConeT(rows.len())];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(100)
        .build()
        .map_err(|e| format!("solver settings: {e:?}"))?;
    let mut solver = DefaultSolver::new(p, f, &a, &b, &cones, settings)
        .map_err(|e| format!("the QP could not be set up: {e:?}"))?;
    solver.solve();
    let sol = &solver.solution;
    let ok = matches!(
        sol.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    );
    if !ok || sol.x.iter().any(|v| !v.is_finite()) {
        return Err(format!("{:?}", sol.status));
    }
    Ok((sol.x.clone(), solver.info.iterations))
}
