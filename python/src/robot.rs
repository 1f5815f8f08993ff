//! `trocar.Robot`: a serial robot from a trocar robot file (DH, MDH,
//! URDF-based) or a URDF, with DQ Robotics' `fkm` and Jacobians.

use std::path::PathBuf;

use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike1};
use pyo3::exceptions::PyFileNotFoundError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use trocar_kinematics::{Manipulability, SerialChain};

use crate::dq::Dq;
use crate::{TrocarError, to_array1, to_array2};

/// A serial robot: its joints, limits, base and effector, loaded from a
/// robot file. `Robot.load(path)` or `Robot(path)`.
#[pyclass(name = "Robot", module = "trocar", frozen)]
pub struct Robot {
    pub(crate) chain: SerialChain,
    path: PathBuf,
}

fn refused(e: &trocar_kinematics::Error) -> PyErr {
    TrocarError::new_err(e.to_string())
}

impl Robot {
    /// The joint values of `q`, or why they are not a configuration.
    fn q<'a>(&self, q: &'a PyArrayLike1<'_, f64, AllowTypeChange>) -> PyResult<&'a [f64]> {
        let q = q.as_slice().map_err(|e| {
            TrocarError::new_err(format!("q: not a flat array of joint values: {e}"))
        })?;
        self.chain.check_configuration(q).map_err(|e| refused(&e))?;
        Ok(q)
    }

    /// The pose and the pose Jacobian at `q`, checked.
    fn jacobian(
        &self,
        q: &PyArrayLike1<'_, f64, AllowTypeChange>,
    ) -> PyResult<(trocar_dq::UnitDualQuaternion, trocar_kinematics::Matrix8xX)> {
        let q = self.q(q)?;
        self.chain.pose_jacobian(q).map_err(|e| refused(&e))
    }
}

#[pymethods]
impl Robot {
    /// `Robot(path, base=None, tip=None)`: as [`Robot::load`].
    #[new]
    #[pyo3(signature = (path, base = None, tip = None))]
    fn py_new(path: PathBuf, base: Option<&str>, tip: Option<&str>) -> PyResult<Self> {
        if !path.exists() {
            return Err(PyFileNotFoundError::new_err(format!(
                "no robot file at {} (a trocar robot file, .toml, or a URDF)",
                path.display()
            )));
        }
        let chain = trocar_kinematics::load_robot(&path, base, tip).map_err(|e| refused(&e))?;
        Ok(Self { chain, path })
    }

    /// Loads a robot file: a trocar robot file (`.toml`: DH, MDH or
    /// URDF-based) or a URDF (`.urdf`, `.xml`, with its `base` and `tip`
    /// links when it has several).
    #[staticmethod]
    #[pyo3(signature = (path, base = None, tip = None))]
    fn load(path: PathBuf, base: Option<&str>, tip: Option<&str>) -> PyResult<Self> {
        Self::py_new(path, base, tip)
    }

    /// The robot's name.
    #[getter]
    fn name(&self) -> &str {
        self.chain.name()
    }

    /// The file it was loaded from.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// Its number of joints.
    #[getter]
    fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// The joints' names, base to tip.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.chain.joints().iter().map(|j| j.name.clone()).collect()
    }

    /// The joints' lower position limits (rad or m).
    #[getter]
    fn lower_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, &self.chain.lower_limits().collect::<Vec<_>>())
    }

    /// The joints' upper position limits (rad or m).
    #[getter]
    fn upper_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, &self.chain.upper_limits().collect::<Vec<_>>())
    }

    /// The base frame (a pose).
    fn get_base_frame(&self) -> Dq {
        Dq(self.chain.base().into_inner())
    }

    /// The effector frame after the last joint (a pose).
    fn get_effector(&self) -> Dq {
        Dq(self.chain.effector().into_inner())
    }

    /// The effector pose `x = fkm(q)`, base and effector frames included.
    fn fkm(&self, q: PyArrayLike1<'_, f64, AllowTypeChange>) -> PyResult<Dq> {
        let q = self.q(&q)?;
        let x = self.chain.fkm(q).map_err(|e| refused(&e))?;
        Ok(Dq(x.into_inner()))
    }

    /// The pose Jacobian `J` (8 × dof): `vec8(ẋ) = J q̇`.
    fn pose_jacobian<'py>(
        &self,
        py: Python<'py>,
        q: PyArrayLike1<'_, f64, AllowTypeChange>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (_, j) = self.jacobian(&q)?;
        Ok(to_array2(py, &j))
    }

    /// `fkm(q)` and `pose_jacobian(q)` from one pass along the chain.
    fn fkm_and_pose_jacobian<'py>(
        &self,
        py: Python<'py>,
        q: PyArrayLike1<'_, f64, AllowTypeChange>,
    ) -> PyResult<(Dq, Bound<'py, PyArray2<f64>>)> {
        let (x, j) = self.jacobian(&q)?;
        Ok((Dq(x.into_inner()), to_array2(py, &j)))
    }

    /// The translation Jacobian `J_t` (4 × dof): `vec4(ṫ) = J_t q̇`, as DQ
    /// Robotics' `DQ_Kinematics.translation_jacobian(J, x)`.
    fn translation_jacobian<'py>(
        &self,
        py: Python<'py>,
        q: PyArrayLike1<'_, f64, AllowTypeChange>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (x, j) = self.jacobian(&q)?;
        Ok(to_array2(
            py,
            &trocar_kinematics::translation_jacobian(&j, &x),
        ))
    }

    /// The rotation Jacobian `J_r` (4 × dof, the first four rows of `J`),
    /// as `DQ_Kinematics.rotation_jacobian(J)`.
    fn rotation_jacobian<'py>(
        &self,
        py: Python<'py>,
        q: PyArrayLike1<'_, f64, AllowTypeChange>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (_, j) = self.jacobian(&q)?;
        Ok(to_array2(py, &trocar_kinematics::rotation_jacobian(&j)))
    }

    /// The frame-invariant Jacobian `J_xd` about a desired pose `xd`
    /// (thesis §2.3): the error `x* x_d`'s rate is `J_xd q̇`.
    fn frame_invariant_jacobian<'py>(
        &self,
        py: Python<'py>,
        q: PyArrayLike1<'_, f64, AllowTypeChange>,
        xd: &Dq,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let xd = trocar_dq::UnitDualQuaternion::try_new(xd.0, 1e-10).map_err(|e| {
            TrocarError::new_err(format!("frame_invariant_jacobian: xd is not a pose: {e}"))
        })?;
        let (_, j) = self.jacobian(&q)?;
        Ok(to_array2(
            py,
            &trocar_kinematics::frame_invariant_jacobian(&j, &xd),
        ))
    }

    /// The manipulability measures of `J(q)` (thesis §2.4): a dict with
    /// `singular_values` (largest first), `w_dq`, `kappa`, `inv_kappa`,
    /// `sigma_min`.
    fn manipulability<'py>(
        &self,
        py: Python<'py>,
        q: PyArrayLike1<'_, f64, AllowTypeChange>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (_, j) = self.jacobian(&q)?;
        let m = Manipulability::of(&j);
        let d = PyDict::new(py);
        d.set_item("singular_values", to_array1(py, &m.singular_values))?;
        d.set_item("w_dq", m.w_dq)?;
        d.set_item("kappa", m.kappa)?;
        d.set_item("inv_kappa", m.inv_kappa)?;
        d.set_item("sigma_min", m.sigma_min)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot({:?}, {} joints, from {})",
            self.chain.name(),
            self.chain.dof(),
            self.path.display()
        )
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Robot>()
}
