"""trocar.Robot against DQ Robotics' robots: the KUKA LWR4 and the
Franka Panda (DQ Robotics' own definitions) and the thesis' LWA3 (its DH
table, Table 3.1), fkm and pose_jacobian at random configurations."""
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import dqrobotics as dqr
import trocar
from conftest import lwa3_dh
from dqrobotics.robot_modeling import DQ_Kinematics, DQ_SerialManipulatorDH
from dqrobotics.robots import FrankaEmikaPandaRobot, KukaLw4Robot

TOL = 1e-12


def lwa3():
    dh = lwa3_dh()
    return DQ_SerialManipulatorDH(dh)


ROBOTS = [
    ("kuka-lwr4", KukaLw4Robot.kinematics),
    ("franka-panda", FrankaEmikaPandaRobot.kinematics),
    ("schunk-lwa3", lwa3),
]


@pytest.mark.parametrize("name,reference", ROBOTS)
def test_fkm_and_pose_jacobian_match_dq_robotics(root, rng, name, reference):
    robot = trocar.Robot.load(root / "workspaces" / "robots" / f"{name}.toml")
    ref = reference()
    assert robot.dof == 7
    lo, hi = robot.lower_limits, robot.upper_limits
    for _ in range(100):
        q = rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi))
        x, xr = robot.fkm(q), ref.fkm(q)
        np.testing.assert_allclose(trocar.vec8(x), dqr.vec8(xr), rtol=0, atol=TOL)
        j, jr = robot.pose_jacobian(q), ref.pose_jacobian(q)
        assert j.shape == (8, 7)
        np.testing.assert_allclose(j, jr, rtol=0, atol=TOL)
        np.testing.assert_allclose(
            robot.translation_jacobian(q), DQ_Kinematics.translation_jacobian(jr, xr), rtol=0, atol=TOL
        )
        np.testing.assert_allclose(
            robot.rotation_jacobian(q), DQ_Kinematics.rotation_jacobian(jr), rtol=0, atol=TOL
        )
        x2, j2 = robot.fkm_and_pose_jacobian(q)
        assert x2 == x
        np.testing.assert_array_equal(j2, j)


def test_manipulability_is_the_jacobians_singular_values(root, rng):
    robot = trocar.Robot.load(root / "workspaces" / "robots" / "schunk-lwa3.toml")
    q = rng.uniform(-1, 1, size=7)
    m = robot.manipulability(q)
    s = np.linalg.svd(robot.pose_jacobian(q), compute_uv=False)
    np.testing.assert_allclose(m["singular_values"], s, rtol=0, atol=1e-12)
    # The LWA3 straight up is singular.
    assert robot.manipulability(np.zeros(7))["sigma_min"] < 1e-12 < m["sigma_min"]


def test_a_urdf_robot_has_the_urdfs_joints_and_limits(root):
    robot = trocar.Robot(root / "workspaces" / "robots" / "franka-panda-urdf.toml")
    urdf = ET.parse(root / "workspaces" / "robots" / "panda" / "panda.urdf").getroot()
    joints = {
        j.get("name"): j.find("limit")
        for j in urdf.iter("joint")
        if j.get("type") in ("revolute", "prismatic")
    }
    assert robot.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    for name, lo, hi in zip(robot.joint_names, robot.lower_limits, robot.upper_limits):
        assert lo == float(joints[name].get("lower")), name
        assert hi == float(joints[name].get("upper")), name
    assert robot.fkm(np.zeros(7)).is_unit()


def test_bad_input_raises_a_clear_error(root):
    robot = trocar.Robot.load(root / "workspaces" / "robots" / "schunk-lwa3.toml")
    with pytest.raises(trocar.TrocarError, match="expected 7 joint values, got 2"):
        robot.fkm([0.0, 1.0])
    with pytest.raises(trocar.TrocarError, match=r"joint value 6 \(lwa3_joint7\) is NaN"):
        robot.pose_jacobian([0, 0, 0, 0, 0, 0, float("nan")])
    with pytest.raises(TypeError, match="dimensionality mismatch"):
        robot.fkm(np.zeros((7, 1)))
    with pytest.raises(ValueError, match="could not convert string to float: 'seven'"):
        robot.fkm("seven")
    with pytest.raises(FileNotFoundError, match="no robot file at"):
        trocar.Robot.load(root / "no-such-robot.toml")
    bad = root / "target" / "pytest-bad-robot.toml"
    bad.write_text("[robot]\nname = 3\n")
    with pytest.raises(trocar.TrocarError, match="pytest-bad-robot.toml"):
        trocar.Robot.load(bad)
    # The robot is still usable afterwards.
    assert robot.fkm(np.zeros(7)).is_unit()
