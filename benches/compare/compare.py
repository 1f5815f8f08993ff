"""Times DQ Robotics and Pinocchio on the same operations as `trocar bench`,
in the same run, and prints the ratios.

    python3 benches/compare/compare.py [--json OUT.json] [--quick]

Needs: `pip install --pre -r tests/requirements.txt` and a built trocar
(`cargo build --release --workspace`). Run from the repository root.
"""
import argparse
from importlib import metadata
import json
import subprocess
import sys
import time
from math import pi

import numpy as np
import pinocchio as pin
from dqrobotics import DQ, E_, i_, j_, k_, haminus8, C8, vec8, translation, cross
from dqrobotics.robot_control import ControlObjective, DQ_ClassicQPController
from dqrobotics.robot_modeling import DQ_Kinematics, DQ_SerialManipulatorDH
from dqrobotics.solvers import DQ_QuadprogSolver
from dqrobotics.utils import DQ_Geometry


def timeit(f, n, repeats):
    """Median and p99 of the per-call time over `repeats` batches of `n` calls, ns."""
    for _ in range(min(n, 200)):
        f()
    per = []
    for _ in range(repeats):
        t = time.perf_counter_ns()
        for _ in range(n):
            f()
        per.append((time.perf_counter_ns() - t) / n)
    per.sort()
    return {"median_ns": per[len(per) // 2], "p99_ns": per[min(len(per) - 1, int(round(0.99 * (len(per) - 1))))], "samples": n * repeats}


def lwa3():
    dh = np.array(
        [
            [0.0] * 7,
            [0.3, 0.0, 0.328, 0.0, 0.2765, 0.0, 0.1793],
            [0.0] * 7,
            [-pi / 2, pi / 2, -pi / 2, pi / 2, -pi / 2, pi / 2, 0.0],
            [0.0] * 7,
        ]
    )
    return DQ_SerialManipulatorDH(dh)


def lwa3_limits(path):
    """Position and velocity limits of a trocar robot file (the LWA3's are
    written as "±170deg" and a number)."""
    import tomllib

    def angle(v):
        if isinstance(v, str) and v.endswith("deg"):
            return float(v[:-3]) * pi / 180.0
        return float(v)

    with open(path, "rb") as f:
        joints = tomllib.load(f)["joints"]
    return (np.array([angle(j["lower"]) for j in joints]), np.array([angle(j["upper"]) for j in joints]),
            np.array([float(j["velocity"]) for j in joints]))


def dq_qp_controller(robot, check):
    """DQ Robotics' classic QP controller on trocar's QP step (`trocar bench
    --json`'s `qp`): the same objective (pose Jacobian, error x − x_d, gain,
    damping), the same joint limits, and the RCM VFI built from DQ Robotics'
    own line and distance Jacobians."""
    # The controller keeps a bare pointer to the solver: hold the Python
    # object (its overrides) alive as long as the controller is used.
    solver = DQ_QuadprogSolver()
    ctrl = DQ_ClassicQPController(robot, solver)
    ctrl.set_gain(check["gain"])
    ctrl.set_damping(check["damping"])
    ctrl.set_control_objective(ControlObjective.Pose)
    lower, upper, vmax = lwa3_limits(check["robot"])
    p = DQ(check["rcm_point"])
    xd = np.array(check["target"])
    T, r, eta_d = check["period"], check["rcm_radius"], check["vfi_gain"]
    n = len(lower)

    def step(q):
        x = robot.fkm(q)
        J = robot.pose_jacobian(q)
        # The shaft: the line through the effector along its z axis.
        rot = x.P()
        l = rot * k_ * rot.conj()
        shaft = l + E_ * cross(translation(x), l)
        Jl = DQ_Kinematics.line_jacobian(J, x, k_)
        D = DQ_Geometry.point_to_line_squared_distance(p, shaft)
        Jd = DQ_Kinematics.line_to_point_distance_jacobian(Jl, shaft, p)
        up = np.maximum(np.minimum(vmax, (upper - q) / T), 0.0)
        down = np.maximum(np.minimum(vmax, (q - lower) / T), 0.0)
        A = np.vstack([np.eye(n), -np.eye(n), Jd.reshape(1, n)])
        b = np.concatenate([up, down, [eta_d * (0.81 * r * r - D)]])
        ctrl.set_inequality_constraint(A, b)
        return ctrl.compute_setpoint_control_signal(q, xd)

    step.solver = solver
    return step


def through_python(robot, q, model, data, frame, qp, n, repeats):
    """`fkm` + `pose_jacobian` of a 7-DOF robot, each library through its
    Python interface in this process: trocar's package (`pip install
    ./python`), DQ Robotics, Pinocchio. None when trocar's package is not
    installed."""
    try:
        import trocar
    except ImportError:
        return None
    ours = trocar.Robot.load("workspaces/robots/schunk-lwa3.toml")

    def trocar_separate():
        ours.fkm(q)
        ours.pose_jacobian(q)

    def dq():
        robot.fkm(q)
        robot.pose_jacobian(q)

    def pinocchio():
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        pin.computeFrameJacobian(model, data, qp, frame, pin.LOCAL_WORLD_ALIGNED)

    # The same numbers from both DQ libraries, or the timing means nothing.
    assert np.allclose(ours.pose_jacobian(q), robot.pose_jacobian(q), rtol=0, atol=1e-12)
    return {
        "trocar fkm + pose_jacobian, LWA3 (DH)": timeit(trocar_separate, n, repeats),
        "trocar fkm_and_pose_jacobian, LWA3 (DH)": timeit(lambda: ours.fkm_and_pose_jacobian(q), n, repeats),
        "dqrobotics fkm + pose_jacobian, LWA3 (DH)": timeit(dq, n, repeats),
        "pinocchio FK + frame Jacobian, Panda (URDF)": timeit(pinocchio, n, repeats),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--json")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    n, repeats = (2000, 20) if args.quick else (10000, 50)

    robot = lwa3()
    q = np.array([0.3, -0.5, 0.7, -1.2, 0.4, 1.1, -0.6])

    def dq_fkm_jacobian():
        robot.fkm(q)
        robot.pose_jacobian(q)

    xd = robot.fkm(np.array([0.2, 0.7, 0.0, 0.8, 0.0, 1.4, 0.2]))
    q0 = np.array([0.1, 0.75, -0.1, 0.75, 0.1, 1.5, 0.1])

    def dq_pinv_step():
        x = robot.fkm(q0)
        jac = robot.pose_jacobian(q0)
        nmat = haminus8(xd) @ C8() @ jac
        # DQ(1) - …: dqrobotics' `1 - h` computes h − 1 (its reflected
        # subtraction swaps the operands).
        e = vec8(DQ([1]) - x.conj() * xd)
        return q0 + 0.01 * 30.0 * (np.linalg.pinv(nmat) @ e)

    model = pin.buildModelFromUrdf("workspaces/robots/panda/panda.urdf")
    data = model.createData()
    frame = model.getFrameId("panda_hand")
    qp = pin.neutral(model)
    qp[:7] = q

    def pin_fk_jacobian():
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        pin.computeFrameJacobian(model, data, qp, frame, pin.LOCAL_WORLD_ALIGNED)

    cmd = ["target/release/trocar", "bench", "--json", "--zenoh"] + (["--quick"] if args.quick else [])
    ours = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    fig = {f["name"]: f for f in ours["figures"]}
    # The machine's noise: the same figures from a few more (quick) runs,
    # their spread between runs next to each figure in BENCHMARKS.md.
    noise_runs = 1 if args.quick else 3
    spread = {name: [f["median_ns"]] for name, f in fig.items()}
    for _ in range(noise_runs):
        again = json.loads(subprocess.run(["target/release/trocar", "bench", "--json", "--quick"],
                                          check=True, capture_output=True, text=True).stdout)
        for f in again["figures"]:
            spread.setdefault(f["name"], []).append(f["median_ns"])
    noise = {name: {"min_ns": min(v), "max_ns": max(v), "runs": len(v)} for name, v in spread.items()}
    check = ours["qp"]
    qp_step = dq_qp_controller(robot, check)
    q_qp = np.array(check["q"])
    theirs_qdot = np.asarray(qp_step(q_qp)).ravel()
    # The programs' solutions (trocar then shortens its step by its exact
    # one-period check, which DQ Robotics does not have).
    qp_agreement = {
        "trocar_solution": check["solution"],
        "dqrobotics_qdot": theirs_qdot.tolist(),
        "max_abs_diff": float(np.max(np.abs(theirs_qdot - np.array(check["solution"])))),
        "trocar_step_scale": check["step_scale"],
    }
    theirs = {
        "dqrobotics FKM + pose Jacobian, LWA3 (DH)": timeit(dq_fkm_jacobian, n, repeats),
        "dqrobotics + numpy pinv pose step, LWA3": timeit(dq_pinv_step, n // 2, repeats),
        "pinocchio FK + frame Jacobian, Panda (URDF)": timeit(pin_fk_jacobian, n, repeats),
        "dqrobotics DQ_ClassicQPController + DQ_QuadprogSolver step, LWA3 (RCM VFI + joint limits)": timeit(
            lambda: qp_step(q_qp), n // 10, repeats),
    }
    pairs = [
        ("FKM + pose Jacobian (7-DOF DH)", "FKM + pose Jacobian, 7-DOF DH (LWA3)", "dqrobotics FKM + pose Jacobian, LWA3 (DH)", 7.0),
        ("pinv control step", "pinv pose step (FKM + J + N + Moore–Penrose + update)", "dqrobotics + numpy pinv pose step, LWA3", 15.0),
        ("FKM + frame Jacobian (Panda URDF)", "FKM + pose Jacobian, 7-DOF URDF (Panda)", "pinocchio FK + frame Jacobian, Panda (URDF)", None),
        ("QP camera step (RCM VFI + joint limits)", "QP camera step, pose objective (DQ_ClassicQPController's program)",
         "dqrobotics DQ_ClassicQPController + DQ_QuadprogSolver step, LWA3 (RCM VFI + joint limits)", 20.0),
    ]
    python = through_python(robot, q, model, data, frame, qp, n, repeats)
    ratios = []
    for label, a, b, goal in pairs:
        r = theirs[b]["median_ns"] / fig[a]["median_ns"]
        ratios.append({"comparison": label, "trocar_ns": fig[a]["median_ns"], "other": b, "other_ns": theirs[b]["median_ns"], "ratio": r, "goal": goal})
    out = {"machine": ours["machine"], "trocar": ours, "others": theirs, "ratios": ratios, "qp_agreement": qp_agreement,
           "noise": noise, "python": python,
           "versions": {"dqrobotics": metadata.version("dqrobotics"), "pinocchio": pin.__version__, "numpy": np.__version__}}
    print(f"QP step solutions: trocar {np.round(check['solution'], 6).tolist()} vs DQ Robotics {np.round(theirs_qdot, 6).tolist()}: "
          f"max |Δq̇| {qp_agreement['max_abs_diff']:.2e} rad/s (trocar's exact check kept {check['step_scale']:.3f} of its step)")
    for r in ratios:
        goal = f" (goal ≥ {r['goal']:.0f}×)" if r["goal"] else " (stretch anchor)"
        print(f"{r['comparison']:<36} trocar {r['trocar_ns']:9.1f} ns   {r['other']}: {r['other_ns']:9.1f} ns   → {r['ratio']:.1f}× faster{goal}")
    for name, f in (python or {}).items():
        print(f"from Python: {name:<48} {f['median_ns']:9.1f} ns")
    if python is None:
        print("from Python: trocar's package is not installed (pip install ./python); skipped")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    sys.exit(main())
