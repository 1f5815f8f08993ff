//! `trocar.DQ`: dual quaternions with DQ Robotics' names — the class, its
//! operators, and the module-level functions (`conj(x)`, `vec8(x)`, …)
//! DQ Robotics users call.

use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike1};
use pyo3::prelude::*;
use trocar_dq::{DualQuaternion, Quaternion, UnitDualQuaternion};

use crate::{TrocarError, to_array1, to_array2};

/// How far from unit a pose may be (`|‖P‖ − 1|` and `|P·D|`), as DQ
/// Robotics' own checks allow for rounding.
const UNIT_TOL: f64 = 1e-10;
/// DQ Robotics' `DQ_threshold`: `==` and `is_pure` compare to it.
const THRESHOLD: f64 = 1e-12;

/// A dual quaternion `P + ε D` (8 numbers, `vec8 = [P; D]`).
///
/// Built as DQ Robotics builds it, from 8, 6 (a pure dual quaternion's
/// imaginary parts), 4 (a quaternion), 3 (a pure quaternion) or 1 number.
#[pyclass(name = "DQ", module = "trocar", frozen, from_py_object)]
#[derive(Clone, Copy, Debug)]
pub struct Dq(pub DualQuaternion);

/// A DQ or a number, the operands of `+`, `-` and `*`.
#[derive(FromPyObject)]
enum Operand {
    Dq(Dq),
    Scalar(f64),
}

impl Operand {
    fn dq(&self) -> DualQuaternion {
        match self {
            Self::Dq(d) => d.0,
            Self::Scalar(s) => DualQuaternion::from(Quaternion::new(*s, 0.0, 0.0, 0.0)),
        }
    }
}

fn not_finite(what: &str) -> PyErr {
    TrocarError::new_err(format!("{what}: NaN or infinite component"))
}

impl Dq {
    /// The pose this DQ is, or why it is not one.
    fn unit(&self, op: &str) -> PyResult<UnitDualQuaternion> {
        UnitDualQuaternion::try_new(self.0, UNIT_TOL).map_err(|e| {
            TrocarError::new_err(format!(
                "{op}(x) needs a unit dual quaternion (a pose): {e}; normalize(x) first"
            ))
        })
    }

    fn from_numbers(v: &[f64]) -> PyResult<Self> {
        if v.iter().any(|x| !x.is_finite()) {
            return Err(not_finite("DQ(...)"));
        }
        let a = match *v {
            [a0, a1, a2, a3, a4, a5, a6, a7] => [a0, a1, a2, a3, a4, a5, a6, a7],
            [a1, a2, a3, a5, a6, a7] => [0.0, a1, a2, a3, 0.0, a5, a6, a7],
            [a0, a1, a2, a3] => [a0, a1, a2, a3, 0.0, 0.0, 0.0, 0.0],
            [a1, a2, a3] => [0.0, a1, a2, a3, 0.0, 0.0, 0.0, 0.0],
            [a0] => [a0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            _ => {
                return Err(TrocarError::new_err(format!(
                    "DQ(...) takes 8, 6, 4, 3 or 1 numbers, not {}",
                    v.len()
                )));
            }
        };
        Ok(Self(DualQuaternion::from_array(a)))
    }
}

#[pymethods]
impl Dq {
    /// `DQ(v)`: from 8, 6, 4, 3 or 1 numbers (a list or a NumPy array).
    #[new]
    #[pyo3(signature = (v = None))]
    fn py_new(v: Option<PyArrayLike1<'_, f64, AllowTypeChange>>) -> PyResult<Self> {
        match v {
            None => Ok(Self(DualQuaternion::ZERO)),
            Some(v) => Self::from_numbers(v.as_slice().map_err(|e| {
                TrocarError::new_err(format!("DQ(...): not a flat array of numbers: {e}"))
            })?),
        }
    }

    /// The pose with rotation `r` (a quaternion DQ, normalised here) and
    /// translation `t` (3 numbers, m): `r + ½ ε t r`.
    #[staticmethod]
    fn from_rotation_translation(r: &Dq, t: [f64; 3]) -> PyResult<Self> {
        if !(r.0.is_finite() && t.iter().all(|v| v.is_finite())) {
            return Err(not_finite("from_rotation_translation(r, t)"));
        }
        if r.0.p.norm() == 0.0 {
            return Err(TrocarError::new_err(
                "from_rotation_translation(r, t): r is zero, not a rotation",
            ));
        }
        Ok(Self(
            UnitDualQuaternion::from_rotation_translation(r.0.p, t).into_inner(),
        ))
    }

    /// The rotation by `angle` (rad) about `axis` (3 numbers, normalised
    /// here), a unit quaternion DQ.
    #[staticmethod]
    fn from_axis_angle(axis: [f64; 3], angle: f64) -> PyResult<Self> {
        let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
        if !(n.is_finite() && n > 0.0 && angle.is_finite()) {
            return Err(TrocarError::new_err(format!(
                "from_axis_angle({axis:?}, {angle}): a finite, non-zero axis and a finite angle"
            )));
        }
        let a = [axis[0] / n, axis[1] / n, axis[2] / n];
        Ok(Self(DualQuaternion::from(Quaternion::from_axis_angle(
            a, angle,
        ))))
    }

    /// The pure translation `1 + ½ ε t` (3 numbers, m).
    #[staticmethod]
    fn from_translation(t: [f64; 3]) -> PyResult<Self> {
        if !t.iter().all(|v| v.is_finite()) {
            return Err(not_finite("from_translation(t)"));
        }
        Ok(Self(UnitDualQuaternion::from_translation(t).into_inner()))
    }

    /// `vec8(x) = [P; D]`, 8 numbers.
    fn vec8<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, &self.0.to_array())
    }

    /// `vec6(x)`: the imaginary parts of P and D, 6 numbers.
    fn vec6<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let [_, a1, a2, a3, _, a5, a6, a7] = self.0.to_array();
        to_array1(py, &[a1, a2, a3, a5, a6, a7])
    }

    /// `vec4(x) = P(x)`'s 4 numbers.
    fn vec4<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, &self.0.p.to_array())
    }

    /// `vec3(x)`: `P(x)`'s imaginary part, 3 numbers.
    fn vec3<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, &self.0.p.vector())
    }

    /// The primary part `P(x)`.
    #[allow(non_snake_case)]
    fn P(&self) -> Self {
        Self(DualQuaternion::from(self.0.primary()))
    }

    /// The dual part `D(x)`.
    #[allow(non_snake_case)]
    fn D(&self) -> Self {
        Self(DualQuaternion::from(self.0.dual()))
    }

    /// The real part `Re(x)`.
    #[allow(non_snake_case)]
    fn Re(&self) -> Self {
        Self(self.0.re())
    }

    /// The imaginary part `Im(x)`.
    #[allow(non_snake_case)]
    fn Im(&self) -> Self {
        Self(self.0.im())
    }

    /// The conjugate `x* = P* + ε D*`.
    fn conj(&self) -> Self {
        Self(self.0.conjugate())
    }

    /// The dual-number norm `‖x‖ = √(x x*)`, as a DQ with real parts only.
    fn norm(&self) -> Self {
        Self(self.0.norm())
    }

    /// The inverse `x⁻¹`; an error when `P(x)` is zero.
    fn inv(&self) -> PyResult<Self> {
        self.0.try_inverse().map(Self).ok_or_else(|| {
            TrocarError::new_err("inv(x): P(x) is zero or not finite: x has no inverse")
        })
    }

    /// `x ‖x‖⁻¹`, the nearest unit dual quaternion; an error when `P(x)` is
    /// zero.
    fn normalize(&self) -> PyResult<Self> {
        self.0
            .try_normalize()
            .map(|u| Self(u.into_inner()))
            .ok_or_else(|| TrocarError::new_err("normalize(x): P(x) is zero or not finite"))
    }

    /// The translation `t = 2 D(x) P(x)*` of a pose, a pure quaternion.
    fn translation(&self) -> PyResult<Self> {
        Ok(Self(DualQuaternion::from(
            self.unit("translation")?.translation_quaternion(),
        )))
    }

    /// The rotation `P(x)` of a pose.
    fn rotation(&self) -> PyResult<Self> {
        Ok(Self(DualQuaternion::from(
            self.unit("rotation")?.rotation(),
        )))
    }

    /// The rotation axis of a pose, a pure quaternion.
    fn rotation_axis(&self) -> PyResult<Self> {
        Ok(Self(DualQuaternion::from(Quaternion::pure(
            self.unit("rotation_axis")?.rotation_axis(),
        ))))
    }

    /// The rotation angle of a pose, rad.
    fn rotation_angle(&self) -> PyResult<f64> {
        Ok(self.unit("rotation_angle")?.rotation_angle())
    }

    /// `log(x) = ½ φ n + ε ½ t` of a pose (a pure dual quaternion).
    fn log(&self) -> PyResult<Self> {
        Ok(Self(self.unit("log")?.log()))
    }

    /// `exp(g)` of a pure dual quaternion (DQ Robotics' definition).
    fn exp(&self) -> PyResult<Self> {
        let re = self.0.re().to_array();
        if re[0].abs() > THRESHOLD || re[4].abs() > THRESHOLD {
            return Err(TrocarError::new_err(format!(
                "exp(g) is defined for pure dual quaternions; Re(g) = {} + ε {}",
                re[0], re[4]
            )));
        }
        Ok(Self(self.0.exp()))
    }

    /// `x^a = exp(a log x)` of a pose.
    fn pow(&self, a: f64) -> PyResult<Self> {
        if !a.is_finite() {
            return Err(not_finite("pow(x, a)"));
        }
        Ok(Self(self.unit("pow")?.pow(a).into_inner()))
    }

    /// `H⁺(x)`: `vec8(x y) = H⁺(x) vec8(y)`, 8×8.
    fn hamiplus8<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_array2(py, &self.0.hamiplus8())
    }

    /// `H⁻(x)`: `vec8(y x) = H⁻(x) vec8(y)`, 8×8.
    fn haminus8<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_array2(py, &self.0.haminus8())
    }

    /// `H⁺(P(x))`, 4×4.
    fn hamiplus4<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_array2(py, &self.0.p.hamiplus4())
    }

    /// `H⁻(P(x))`, 4×4.
    fn haminus4<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_array2(py, &self.0.p.haminus4())
    }

    /// Whether `x` is a pose (unit within 1e-10).
    fn is_unit(&self) -> bool {
        UnitDualQuaternion::try_new(self.0, UNIT_TOL).is_ok()
    }

    /// Whether both real parts are zero (within 1e-12).
    fn is_pure(&self) -> bool {
        let a = self.0.to_array();
        a[0].abs() <= THRESHOLD && a[4].abs() <= THRESHOLD
    }

    fn __add__(&self, o: Operand) -> Self {
        Self(self.0 + o.dq())
    }

    fn __radd__(&self, o: Operand) -> Self {
        Self(o.dq() + self.0)
    }

    fn __sub__(&self, o: Operand) -> Self {
        Self(self.0 - o.dq())
    }

    fn __rsub__(&self, o: Operand) -> Self {
        Self(o.dq() - self.0)
    }

    fn __mul__(&self, o: Operand) -> Self {
        Self(self.0 * o.dq())
    }

    fn __rmul__(&self, o: Operand) -> Self {
        Self(o.dq() * self.0)
    }

    fn __truediv__(&self, s: f64) -> PyResult<Self> {
        if s == 0.0 || !s.is_finite() {
            return Err(TrocarError::new_err(format!(
                "x / {s}: divide by a finite, non-zero number"
            )));
        }
        Ok(Self(self.0 * (1.0 / s)))
    }

    fn __neg__(&self) -> Self {
        Self(-self.0)
    }

    /// Equal within DQ Robotics' 1e-12, component by component.
    fn __eq__(&self, o: Operand) -> bool {
        self.0.approx_eq(&o.dq(), THRESHOLD)
    }

    fn __repr__(&self) -> String {
        format!("DQ({:?})", self.0.to_array())
    }

    fn __str__(&self) -> String {
        self.0.to_string()
    }
}

/// Module-level functions, as `from dqrobotics import *` gives them.
mod functions {
    use super::{Dq, PyArray1, PyArray2, PyResult, Python};
    use crate::to_array2;
    use pyo3::prelude::*;

    macro_rules! unary {
        ($($name:ident -> $out:ty, $doc:literal;)*) => {$(
            #[doc = $doc]
            #[pyfunction]
            pub(super) fn $name(x: &Dq) -> $out {
                x.$name()
            }
        )*};
    }
    unary! {
        conj -> Dq, "The conjugate `x*`.";
        norm -> Dq, "The dual-number norm `‖x‖`.";
        is_unit -> bool, "Whether `x` is a pose.";
        is_pure -> bool, "Whether `Re(x) = 0`.";
    }
    macro_rules! fallible {
        ($($name:ident -> $out:ty, $doc:literal;)*) => {$(
            #[doc = $doc]
            #[pyfunction]
            pub(super) fn $name(x: &Dq) -> PyResult<$out> {
                x.$name()
            }
        )*};
    }
    fallible! {
        inv -> Dq, "The inverse `x⁻¹`.";
        normalize -> Dq, "`x ‖x‖⁻¹`.";
        translation -> Dq, "The translation of a pose, a pure quaternion.";
        rotation -> Dq, "The rotation of a pose.";
        rotation_axis -> Dq, "The rotation axis of a pose.";
        rotation_angle -> f64, "The rotation angle of a pose, rad.";
        log -> Dq, "`log(x)` of a pose.";
        exp -> Dq, "`exp(g)` of a pure dual quaternion.";
    }
    macro_rules! arrays {
        ($($name:ident -> $out:ident, $doc:literal;)*) => {$(
            #[doc = $doc]
            #[pyfunction]
            pub(super) fn $name<'py>(py: Python<'py>, x: &Dq) -> Bound<'py, $out<f64>> {
                x.$name(py)
            }
        )*};
    }
    arrays! {
        vec8 -> PyArray1, "`vec8(x)`.";
        vec6 -> PyArray1, "`vec6(x)`.";
        vec4 -> PyArray1, "`vec4(x)`.";
        vec3 -> PyArray1, "`vec3(x)`.";
        hamiplus8 -> PyArray2, "`H⁺(x)`, 8×8.";
        haminus8 -> PyArray2, "`H⁻(x)`, 8×8.";
        hamiplus4 -> PyArray2, "`H⁺(P(x))`, 4×4.";
        haminus4 -> PyArray2, "`H⁻(P(x))`, 4×4.";
    }

    /// `x^a` of a pose.
    #[pyfunction]
    pub(super) fn pow(x: &Dq, a: f64) -> PyResult<Dq> {
        x.pow(a)
    }

    /// `P(x)`.
    #[pyfunction(name = "P")]
    pub(super) fn primary(x: &Dq) -> Dq {
        x.P()
    }

    /// `D(x)`.
    #[pyfunction(name = "D")]
    pub(super) fn dual(x: &Dq) -> Dq {
        x.D()
    }

    /// `Re(x)`.
    #[pyfunction(name = "Re")]
    pub(super) fn real(x: &Dq) -> Dq {
        x.Re()
    }

    /// `Im(x)`.
    #[pyfunction(name = "Im")]
    pub(super) fn imaginary(x: &Dq) -> Dq {
        x.Im()
    }

    /// `C8 = diag(1, −1, −1, −1, 1, −1, −1, −1)`: `vec8(x*) = C8 vec8(x)`.
    #[pyfunction(name = "C8")]
    pub(super) fn c8(py: Python<'_>) -> Bound<'_, PyArray2<f64>> {
        to_array2(py, &trocar_dq::c8())
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    use functions as f;
    m.add_class::<Dq>()?;
    let unit = |a: [f64; 8]| Dq(DualQuaternion::from_array(a));
    m.add("i_", unit([0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))?;
    m.add("j_", unit([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]))?;
    m.add("k_", unit([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]))?;
    m.add("E_", unit([0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))?;
    m.add_function(wrap_pyfunction!(f::conj, m)?)?;
    m.add_function(wrap_pyfunction!(f::norm, m)?)?;
    m.add_function(wrap_pyfunction!(f::is_unit, m)?)?;
    m.add_function(wrap_pyfunction!(f::is_pure, m)?)?;
    m.add_function(wrap_pyfunction!(f::inv, m)?)?;
    m.add_function(wrap_pyfunction!(f::normalize, m)?)?;
    m.add_function(wrap_pyfunction!(f::translation, m)?)?;
    m.add_function(wrap_pyfunction!(f::rotation, m)?)?;
    m.add_function(wrap_pyfunction!(f::rotation_axis, m)?)?;
    m.add_function(wrap_pyfunction!(f::rotation_angle, m)?)?;
    m.add_function(wrap_pyfunction!(f::log, m)?)?;
    m.add_function(wrap_pyfunction!(f::exp, m)?)?;
    m.add_function(wrap_pyfunction!(f::pow, m)?)?;
    m.add_function(wrap_pyfunction!(f::vec8, m)?)?;
    m.add_function(wrap_pyfunction!(f::vec6, m)?)?;
    m.add_function(wrap_pyfunction!(f::vec4, m)?)?;
    m.add_function(wrap_pyfunction!(f::vec3, m)?)?;
    m.add_function(wrap_pyfunction!(f::hamiplus8, m)?)?;
    m.add_function(wrap_pyfunction!(f::haminus8, m)?)?;
    m.add_function(wrap_pyfunction!(f::hamiplus4, m)?)?;
    m.add_function(wrap_pyfunction!(f::haminus4, m)?)?;
    m.add_function(wrap_pyfunction!(f::primary, m)?)?;
    m.add_function(wrap_pyfunction!(f::dual, m)?)?;
    m.add_function(wrap_pyfunction!(f::real, m)?)?;
    m.add_function(wrap_pyfunction!(f::imaginary, m)?)?;
    m.add_function(wrap_pyfunction!(f::c8, m)?)?;
    Ok(())
}
