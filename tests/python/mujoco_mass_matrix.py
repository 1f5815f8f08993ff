"""The joint-space mass matrix of trocar's generated MJCF (MuJoCo's
mj_fullM, armature set to zero) against Pinocchio's CRBA on the URDF
itself, the joints off the chain locked at zero (a reduced model).

Input (JSON on stdin): {"model": MJCF path, "urdf": path,
"joints": [names, in the chain's order], "configurations": [[q], ...]}
Output: {"worst": largest |M_mujoco - M_pinocchio|, "largest": largest |M|,
"total_mass": MuJoCo's total mass of the moving bodies}.
"""

import json
import sys

import mujoco
import numpy as np
import pinocchio as pin


def main():
    req = json.load(sys.stdin)
    m = mujoco.MjModel.from_xml_path(req["model"])
    m.dof_armature[:] = 0.0
    d = mujoco.MjData(m)
    names = req["joints"]
    full = pin.buildModelFromUrdf(req["urdf"])
    lock = [full.getJointId(full.names[i]) for i in range(1, full.njoints)
            if full.names[i] not in names]
    reduced = pin.buildReducedModel(full, lock, pin.neutral(full))
    pdata = reduced.createData()
    order = [reduced.getJointId(n) for n in names]
    idx = [reduced.joints[j].idx_v for j in order]
    worst = largest = 0.0
    n = len(names)
    for q in req["configurations"]:
        d.qpos[:] = 0.0
        d.qpos[:n] = q
        mujoco.mj_forward(m, d)
        mm = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, mm)
        pq = pin.neutral(reduced)
        for name, v in zip(names, q):
            pq[reduced.joints[reduced.getJointId(name)].idx_q] = v
        mp = pin.crba(reduced, pdata, pq)
        mp = np.triu(mp) + np.triu(mp, 1).T
        mp = mp[np.ix_(idx, idx)]
        worst = max(worst, float(np.abs(mm[:n, :n] - mp).max()))
        largest = max(largest, float(np.abs(mp).max()))
    moving = [i for i in range(m.nbody) if m.body_weldid[i] != 0]
    json.dump({"worst": worst, "largest": largest,
               "total_mass": float(sum(m.body_mass[i] for i in moving))},
              sys.stdout)


if __name__ == "__main__":
    main()
