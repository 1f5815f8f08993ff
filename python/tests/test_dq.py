"""trocar.DQ against DQ Robotics' DQ (PyPI dqrobotics) on random inputs."""
import numpy as np
import pytest

import dqrobotics as dqr
import trocar

TOL = 1e-12
N = 200


def pair(v):
    return trocar.DQ(v), dqr.DQ(v)


def same(a, b, tol=TOL):
    """A trocar DQ equals a dqrobotics DQ, component by component."""
    np.testing.assert_allclose(trocar.vec8(a), dqr.vec8(b), rtol=0, atol=tol)


def random_pose(rng):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    phi = rng.uniform(-np.pi, np.pi)
    t = rng.uniform(-1, 1, size=3)
    r = [np.cos(phi / 2), *(np.sin(phi / 2) * axis)]
    rt, rd = pair(r)
    tt, td = pair([0, *t])
    return rt * (1 + 0.5 * trocar.E_ * rt.conj() * tt * rt), rd * (
        1 + 0.5 * dqr.E_ * dqr.conj(rd) * td * rd
    )


def test_arithmetic_and_parts_match_dq_robotics(rng):
    for _ in range(N):
        (a, ad), (b, bd) = pair(rng.normal(size=8)), pair(rng.normal(size=8))
        s = float(rng.normal())
        same(a + b, ad + bd)
        same(a - b, ad - bd)
        same(a * b, ad * bd)
        same(s * a, s * ad)
        same(a * s, ad * s)
        same(a + s, ad + s)
        same(s + a, s + ad)
        same(a - s, ad - s)
        # A number minus a DQ: dqrobotics' reflected subtraction gives
        # h − s (operands swapped); trocar's is s − h, as written.
        same(s - a, dqr.DQ([s]) - ad)
        same(-a, -ad)
        for f in ["conj", "norm", "inv", "P", "D", "Re", "Im"]:
            same(getattr(trocar, f)(a), getattr(dqr, f)(ad), tol=1e-10 if f == "inv" else TOL)
        for f in ["vec8", "vec6", "vec4", "vec3", "hamiplus8", "haminus8", "hamiplus4", "haminus4"]:
            np.testing.assert_allclose(
                getattr(trocar, f)(a), getattr(dqr, f)(ad), rtol=0, atol=TOL, err_msg=f
            )
    np.testing.assert_array_equal(trocar.C8(), dqr.C8())


def test_pose_operations_match_dq_robotics(rng):
    for _ in range(N):
        x, xd = random_pose(rng)
        assert trocar.is_unit(x) and dqr.is_unit(xd)
        same(x, xd)
        for f in ["translation", "rotation", "log", "normalize", "rotation_axis"]:
            same(getattr(trocar, f)(x), getattr(dqr, f)(xd))
        assert abs(trocar.rotation_angle(x) - dqr.rotation_angle(xd)) < TOL
        same(trocar.exp(trocar.log(x)), dqr.exp(dqr.log(xd)))
        e = float(rng.uniform(-2, 2))
        same(trocar.pow(x, e), dqr.pow(xd, e))


def test_the_constructors_take_dq_robotics_sizes(rng):
    for n in [1, 3, 4, 6, 8]:
        v = rng.normal(size=n)
        same(trocar.DQ(v), dqr.DQ(v))
        same(trocar.DQ(list(v)), dqr.DQ(v))
    for name in ["i_", "j_", "k_", "E_"]:
        same(getattr(trocar, name), getattr(dqr, name))


def test_bad_input_raises_and_changes_nothing():
    with pytest.raises(trocar.TrocarError, match="8, 6, 4, 3 or 1 numbers, not 5"):
        trocar.DQ([1, 2, 3, 4, 5])
    with pytest.raises(trocar.TrocarError, match="NaN or infinite"):
        trocar.DQ([1, 0, 0, float("nan")])
    x = trocar.DQ([1, 2, 3, 4, 5, 6, 7, 8])
    for f in ["log", "translation", "rotation", "rotation_angle"]:
        with pytest.raises(trocar.TrocarError, match="unit dual quaternion"):
            getattr(trocar, f)(x)
    with pytest.raises(trocar.TrocarError, match="pure dual quaternions"):
        trocar.exp(x)
    with pytest.raises(trocar.TrocarError, match="no inverse"):
        trocar.inv(trocar.DQ([0, 0, 0, 0, 1, 0, 0, 0]))
    with pytest.raises(trocar.TrocarError):
        x / 0
    with pytest.raises(TypeError):
        x * "a"
    # x is unchanged (the class is immutable) and still usable.
    np.testing.assert_array_equal(trocar.vec8(x), np.arange(1, 9))
    assert isinstance(trocar.TrocarError("m"), ValueError)


def test_the_pose_constructors_are_dq_robotics_formulas(rng):
    for _ in range(N):
        axis = rng.normal(size=3)
        phi = float(rng.uniform(-np.pi, np.pi))
        t = rng.uniform(-1, 1, size=3)
        n = axis / np.linalg.norm(axis)
        rd = np.cos(phi / 2) + np.sin(phi / 2) * (n[0] * dqr.i_ + n[1] * dqr.j_ + n[2] * dqr.k_)
        td = dqr.DQ(t)
        r = trocar.DQ.from_axis_angle(axis, phi)
        same(r, rd)
        same(trocar.DQ.from_translation(t), 1 + 0.5 * dqr.E_ * td)
        x = trocar.DQ.from_rotation_translation(r, t)
        same(x, rd + 0.5 * dqr.E_ * td * rd)
        np.testing.assert_allclose(trocar.vec3(trocar.translation(x)), t, atol=TOL)
    with pytest.raises(trocar.TrocarError, match="non-zero axis"):
        trocar.DQ.from_axis_angle([0, 0, 0], 1.0)
    with pytest.raises(trocar.TrocarError, match="NaN"):
        trocar.DQ.from_translation([0, float("inf"), 0])
