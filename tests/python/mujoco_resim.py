"""MuJoCo's own Python bindings (PyPI `mujoco`) against trocar's
driver-mujoco.

Input (JSON on stdin):
  {"models": [path, ...],            # MJCF files to load (exported or a run's)
   "run": dir or null,               # a run directory to re-simulate
   "driver": "camera_arm_driver",    # its driver instance
   "commands": "supervisor.camera_arm_joint_command.csv",
   "substeps": 10, "dof": 7}

Output: each model's joints (name, type, range, limited) and actuators;
and, for the run, the largest difference between the logged joint state
(positions and velocities) and MuJoCo's own re-simulation of the logged
supervised commands: each cycle, the latest command (else the last target,
at first the keyframe's ctrl) as ctrl, `substeps` calls of mj_step.
"""

import csv
import json
import sys

import mujoco
import numpy as np


def describe(path):
    m = mujoco.MjModel.from_xml_path(path)
    joints = []
    for i in range(m.njnt):
        j = m.joint(i)
        joints.append({
            "name": j.name,
            "type": int(m.jnt_type[i]),
            "range": [float(x) for x in m.jnt_range[i]],
            "limited": bool(m.jnt_limited[i]),
        })
    actuators = [m.actuator(i).name for i in range(m.nu)]
    return {"path": path, "nq": m.nq, "nv": m.nv, "nu": m.nu,
            "timestep": m.opt.timestep, "joints": joints,
            "actuators": actuators, "keys": [m.key(i).name for i in range(m.nkey)]}


def rows(path):
    with open(path, newline="") as f:
        r = csv.reader(f)
        next(r)
        return [[float(x) for x in row] for row in r]


def resimulate(run, driver, commands, substeps, dof):
    model = mujoco.MjModel.from_xml_path(f"{run}/{driver}.mjcf.xml")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("initial").id)
    mujoco.mj_forward(model, data)
    states = rows(f"{run}/{driver}.joint_state.csv")
    # time_s, mode, v1..vn; mode 0 is a position command.
    by_time = {}
    for c in rows(f"{run}/{commands}"):
        if int(c[1]) != 0:
            raise SystemExit("only position commands are re-simulated here")
        by_time[c[0]] = c[2:2 + dof]
    target = np.array(data.ctrl)
    worst_q = worst_v = 0.0
    for s in states:
        if s[0] in by_time:
            target = np.array(by_time[s[0]])
        data.ctrl[:] = target
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        q = np.array(s[1:1 + dof])
        v = np.array(s[1 + dof:1 + 2 * dof])
        worst_q = max(worst_q, float(np.abs(data.qpos[:dof] - q).max()))
        worst_v = max(worst_v, float(np.abs(data.qvel[:dof] - v).max()))
    return {"cycles": len(states), "commands": len(by_time),
            "worst_position": worst_q, "worst_velocity": worst_v,
            "mujoco": mujoco.__version__}


def main():
    req = json.load(sys.stdin)
    out = {"models": [describe(p) for p in req.get("models", [])]}
    if req.get("run"):
        out["resim"] = resimulate(req["run"], req["driver"], req["commands"],
                                  req["substeps"], req["dof"])
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
