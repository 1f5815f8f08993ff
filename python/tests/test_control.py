"""trocar.RcmCameraController stepped from Python reproduces `trocar
experiment rcm-interpolation --json` (thesis §3.3) exactly, its RCM error
checked with DQ Robotics' LWA3; a halt and bad input change nothing."""
import json
import math
import subprocess

import numpy as np
import pytest

import dqrobotics as dqr
import trocar
from conftest import lwa3_dh
from dqrobotics.robot_modeling import DQ_SerialManipulatorDH

START = np.array([0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0])
U = [0.0872, 0.61, 0.0, 0.05]  # §3.3: 5° about x, 35° about y, 5 cm in
NS = [0, 5, 10, 20]


def lwa3_endoscope_dq_robotics():
    dh = lwa3_dh()
    robot = DQ_SerialManipulatorDH(dh)
    rz = np.cos(math.pi / 4) + dqr.k_ * np.sin(math.pi / 4)
    robot.set_effector(rz * (1 + 0.5 * dqr.E_ * dqr.k_ * 0.2))
    return robot


def shaft_distance(x, p):
    """Distance from p to the z axis of pose x (numpy, DQ Robotics' pose)."""
    t = dqr.vec3(dqr.translation(x))
    z = dqr.vec3(dqr.rotation(x) * dqr.k_ * dqr.conj(dqr.rotation(x)))
    d = p - t
    return np.linalg.norm(d - np.dot(d, z) * z)


def section_3_3(robot, n, reference):
    """The §3.3 loop of core/experiments, written here against the package."""
    ctrl = trocar.RcmCameraController(robot, START, gain=0.3, interpolation_points=n)
    xd = ctrl.reference(U)
    p = trocar.vec3(trocar.translation(ctrl.rcm_pose))
    q = START.copy()
    max_rcm = max_rcm_dq = max_e = max_ef = 0.0
    iterations, converged = 0, False
    for k in range(200_000):
        x = robot.fkm(q)
        ef = trocar.camera_error(x, xd)
        max_rcm = max(max_rcm, trocar.rcm_error(x, p))
        max_rcm_dq = max(max_rcm_dq, shaft_distance(reference.fkm(q), p))
        max_ef = max(max_ef, ef)
        if ef < 1e-3:
            converged, iterations = True, k
            break
        q = ctrl.step(q, U)
        assert ctrl.last["fault"] is None
        max_e = max(max_e, ctrl.last["error"])
        iterations = k + 1
    return {
        "n": n,
        "iterations": iterations,
        "max_error": max_e,
        "max_error_final": max_ef,
        "max_rcm_error_mm": max_rcm * 1e3,
        "final_error": trocar.camera_error(robot.fkm(q), xd),
        "converged": converged,
    }, max_rcm_dq * 1e3


def without_timings(v):
    """The data without wall-clock timings (`time_per_step_us`)."""
    if isinstance(v, dict):
        return {k: without_timings(x) for k, x in v.items() if k != "time_per_step_us"}
    if isinstance(v, list):
        return [without_timings(x) for x in v]
    return v


@pytest.mark.parametrize("name", ["controllers", "rcm-interpolation", "helix", "target-task", "rcm-qp"])
def test_every_experiment_gives_the_clis_json(root, monkeypatch, name):
    monkeypatch.chdir(root)
    cli = json.loads(
        subprocess.run([str(root / "target" / "release" / "trocar"), "experiment", name, "--json"],
                       check=True, capture_output=True, text=True).stdout
    )
    ours = trocar.experiment(name)
    assert ours["experiment"] == name
    assert without_timings(ours) == without_timings(cli)


def test_experiment_options_are_checked(root, monkeypatch):
    monkeypatch.chdir(root)
    with pytest.raises(trocar.TrocarError, match=r'no option "gian" \(its options: \["gain"'):
        trocar.experiment("helix", gian=1.0)
    with pytest.raises(trocar.TrocarError, match="gain = -1"):
        trocar.experiment("target-task", gain=-1.0)
    with pytest.raises(trocar.TrocarError, match='target = "sideways"'):
        trocar.experiment("controllers", target="sideways")
    with pytest.raises(trocar.TrocarError, match="robots_dir"):
        trocar.experiment("rcm-qp", robots_dir=root / "nowhere")
    # §3.3's variants: the switch one iteration later costs one iteration
    # per intermediate pose; a bad word is refused by name.
    later = trocar.experiment("rcm-interpolation", n=[5], switch="next", reading="both-y")
    assert (later["switch"], later["reading"]) == ("next", "both-y")
    assert later["rows"][0]["iterations"] == trocar.experiment(
        "rcm-interpolation", n=[5], reading="both-y")["rows"][0]["iterations"] + 5
    with pytest.raises(trocar.TrocarError, match="both-y"):
        trocar.experiment("rcm-interpolation", reading="sideways")
    # §3.4 from the nearer trocar: the LWA3 completes the helix.
    nearer = trocar.experiment("helix", lwa3_start=[0.0, 0.7, 0.0, 0.85, 0.0, 1.45, 0.0])
    assert nearer["robots"][0]["iterations"] == 4401 and nearer["robots"][0]["fault"] is None
    # Options reach the run: a Robot given is used as the default file
    # would be; with a higher gain the helix's tip follows closer.
    default = trocar.experiment("rcm-interpolation", n=[5])["rows"][0]["iterations"]
    lwa3 = trocar.Robot.load(root / "workspaces" / "robots" / "schunk-lwa3-endoscope.toml")
    assert trocar.experiment("rcm-interpolation", n=[5], robot=lwa3)["rows"][0]["iterations"] == default
    fast = trocar.experiment("helix", gain=0.6)["robots"][0]
    assert fast["max_tip_error_mm"] < trocar.experiment("helix")["robots"][0]["max_tip_error_mm"]


def test_the_section_3_3_loop_in_python_equals_the_experiment_and_the_cli(root, monkeypatch):
    monkeypatch.chdir(root)
    robot = trocar.Robot.load(root / "workspaces" / "robots" / "schunk-lwa3-endoscope.toml")
    reference = lwa3_endoscope_dq_robotics()
    ours = trocar.experiment("rcm-interpolation", n=NS)
    cli = json.loads(
        subprocess.run(
            [str(root / "target" / "release" / "trocar"), "experiment", "rcm-interpolation",
             "--json", "--n", ",".join(map(str, NS))],
            check=True, capture_output=True, text=True, cwd=root,
        ).stdout
    )
    assert ours == cli
    for n, row in zip(NS, cli["rows"]):
        mine, rcm_dq = section_3_3(robot, n, reference)
        print(f"N = {n}: {mine['iterations']} iterations, max RCM {mine['max_rcm_error_mm']:.6f} mm "
              f"(DQ Robotics' fkm: {rcm_dq:.6f} mm)")
        assert mine == row, (mine, row)
        assert abs(rcm_dq - row["max_rcm_error_mm"]) < 1e-9
    # Interpolating keeps the RCM: the more points, the smaller the error.
    rcm = [r["max_rcm_error_mm"] for r in cli["rows"]]
    assert rcm == sorted(rcm, reverse=True) and rcm[-1] < rcm[0] / 10


def test_a_singular_start_halts_and_moves_nothing(root):
    robot = trocar.Robot.load(root / "workspaces" / "robots" / "schunk-lwa3-endoscope.toml")
    q = np.zeros(7)  # the LWA3 stretched up: σ_min(N) = 0
    ctrl = trocar.RcmCameraController(robot, q)
    q1 = ctrl.step(q, U)
    np.testing.assert_array_equal(q1, q)
    assert "near a singularity" in ctrl.fault
    assert "near a singularity" in ctrl.last["fault"]
    ctrl.reset()
    assert ctrl.fault is None


def test_bad_commands_raise_and_change_nothing(root):
    robot = trocar.Robot.load(root / "workspaces" / "robots" / "schunk-lwa3-endoscope.toml")
    ctrl = trocar.RcmCameraController(robot, START)
    q1 = ctrl.step(START, U)
    before = dict(ctrl.last)
    with pytest.raises(trocar.TrocarError, match="4 numbers, not 3"):
        ctrl.step(q1, [0.1, 0.2, 0.3])
    with pytest.raises(trocar.TrocarError, match="NaN or infinite command"):
        ctrl.step(q1, [0.1, float("nan"), 0.0, 0.0])
    with pytest.raises(trocar.TrocarError, match="expected 7 joint values, got 6"):
        ctrl.step(q1[:6], U)
    assert ctrl.last == before
    with pytest.raises(trocar.TrocarError, match="gain K"):
        trocar.RcmCameraController(robot, START, gain=-1.0)
    with pytest.raises(trocar.TrocarError, match="outside its limits"):
        trocar.RcmCameraController(robot, [4.0, 0, 0, 0, 0, 0, 0])
    with pytest.raises(trocar.TrocarError, match="no experiment"):
        trocar.experiment("nope")


def test_the_chapter_2_pose_controllers_match_dq_robotics_and_numpy(root, rng):
    """Subtractive error: DQ Robotics' DQ_PseudoinverseController (pinv,
    and damped with λ² = damping²). Invariant error: K N† vec8(1 − x* x_d)
    with N = H⁻(x_d) C8 J built from DQ Robotics' operators and numpy's
    pinv."""
    from dqrobotics.robot_control import ControlObjective, DQ_PseudoinverseController
    from dqrobotics.robots import KukaLw4Robot

    ref = KukaLw4Robot.kinematics()
    robot = trocar.Robot.load(root / "workspaces" / "robots" / "kuka-lwr4.toml")
    theirs = DQ_PseudoinverseController(ref)
    theirs.set_control_objective(ControlObjective.Pose)
    theirs.set_gain(2.0)
    pinv = trocar.PoseController(robot, gain=2.0, error="subtractive", inverse="pinv")
    damped = trocar.PoseController(robot, gain=2.0, error="subtractive", inverse="damped", damping=0.05**2)
    invariant = trocar.PoseController(robot, gain=2.0, error="invariant", inverse="pinv")
    for _ in range(50):
        q = rng.uniform(-1.5, 1.5, size=7)
        qd = q + rng.uniform(-0.3, 0.3, size=7)
        xd, xdr = robot.fkm(qd), ref.fkm(qd)
        theirs.set_damping(0.0)
        np.testing.assert_allclose(pinv.velocity(q, xd),
                                   theirs.compute_setpoint_control_signal(q, dqr.vec8(xdr)), atol=1e-10)
        theirs.set_damping(0.05)
        np.testing.assert_allclose(damped.velocity(q, xd),
                                   theirs.compute_setpoint_control_signal(q, dqr.vec8(xdr)), atol=1e-10)
        x = ref.fkm(q)
        if dqr.vec4(dqr.P(x)) @ dqr.vec4(dqr.P(xdr)) < 0:
            xdr = -xdr  # the nearest cover of x_d, as trocar's error takes it
        n = dqr.haminus8(xdr) @ dqr.C8() @ ref.pose_jacobian(q)
        # DQ([1]) - …: dqrobotics' `1 - h` computes h − 1 (its reflected
        # subtraction swaps the operands), trocar's computes 1 − h.
        e = dqr.vec8(dqr.DQ([1]) - dqr.conj(x) * xdr)
        np.testing.assert_allclose(invariant.velocity(q, xd), 2.0 * np.linalg.pinv(n) @ e, atol=1e-9)
        assert invariant.last["sigma_min"] > 0
    with pytest.raises(trocar.TrocarError, match="inverse"):
        trocar.PoseController(robot, inverse="magic")
    with pytest.raises(trocar.TrocarError, match="gain K"):
        trocar.PoseController(robot, gain=0.0)
    with pytest.raises(trocar.TrocarError, match="not a pose"):
        pinv.velocity(np.zeros(7), trocar.DQ([1, 2, 3, 4, 5, 6, 7, 8]))


def test_the_qp_camera_controller_keeps_the_rcm_within_its_radius_and_solves_dq_robotics_program(root):
    robot = trocar.Robot.load(root / "workspaces" / "robots" / "schunk-lwa3-endoscope.toml")
    xd = trocar.RcmCameraController(robot, START).reference(U)
    for objective in ["invariant", "pose"]:
        ctrl = trocar.QpCameraController(robot, START, objective=objective)
        p = ctrl.rcm_point
        q, worst = START.copy(), 0.0
        for k in range(2000):
            x = robot.fkm(q)
            worst = max(worst, trocar.rcm_error(x, p))
            if trocar.camera_error(x, xd) < 1e-3:
                break
            q = ctrl.step(q, xd)
            assert ctrl.last["fault"] is None, ctrl.last
        print(f"QP ({objective}): §3.3 in {k} steps of 10 ms, RCM error at most {worst * 1e3:.4f} mm (radius 0.5 mm)")
        assert trocar.camera_error(robot.fkm(q), xd) < 1e-3
        assert worst <= 5e-4 + 1e-9
    # With no constraint active (a 0.5 mm push in), the pose objective's
    # solution is DQ_ClassicQPController's unconstrained optimum:
    # (JᵀJ + λI)⁻¹ η Jᵀ vec8(x_d − x).
    ctrl = trocar.QpCameraController(robot, START, objective="pose")
    near = trocar.RcmCameraController(robot, START).reference([0.0, 0.0, 0.0, 0.0005])
    ctrl.step(START, near)
    j = robot.pose_jacobian(START)
    e = trocar.vec8(near) - trocar.vec8(robot.fkm(START))
    optimum = np.linalg.solve(j.T @ j + 1e-4 * np.eye(7), 30.0 * j.T @ e)
    np.testing.assert_allclose(ctrl.last["solution"], optimum, atol=1e-12)
    with pytest.raises(trocar.TrocarError, match="objective"):
        trocar.QpCameraController(robot, START, objective="best")
    with pytest.raises(trocar.TrocarError, match="not a pose"):
        ctrl.step(START, trocar.DQ([2, 0, 0, 0]))
