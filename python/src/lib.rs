#![doc = include_str!("../README.md")]

use pyo3::prelude::*;

mod control;
mod dq;
mod experiment;
mod robot;
mod workspace;

pyo3::create_exception!(
    trocar,
    TrocarError,
    pyo3::exceptions::PyValueError,
    "A value trocar refuses: a dual quaternion that is not unit where a pose is needed, a configuration of the wrong length or with NaN, a robot file that does not parse. The message says what and where."
);

/// `vec` as a NumPy array of its numbers.
pub(crate) fn to_array1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, numpy::PyArray1<f64>> {
    numpy::PyArray1::from_slice(py, v)
}

/// An `r × c` nalgebra matrix as a NumPy array (row-major, as NumPy
/// prints it).
pub(crate) fn to_array2<'py, R: nalgebra::Dim, C: nalgebra::Dim, S>(
    py: Python<'py>,
    m: &nalgebra::Matrix<f64, R, C, S>,
) -> Bound<'py, numpy::PyArray2<f64>>
where
    S: nalgebra::RawStorage<f64, R, C>,
{
    let (r, c) = m.shape();
    let a = numpy::ndarray::Array2::from_shape_fn((r, c), |(i, j)| m[(i, j)]);
    numpy::IntoPyArray::into_pyarray(a, py)
}

/// The `trocar` module: dual quaternions ([`dq::Dq`]) and robots
/// ([`robot::Robot`]).
#[pymodule(name = "trocar")]
fn trocar(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("TrocarError", m.py().get_type::<TrocarError>())?;
    dq::register(m)?;
    robot::register(m)?;
    control::register(m)?;
    experiment::register(m)?;
    workspace::register(m)?;
    Ok(())
}
