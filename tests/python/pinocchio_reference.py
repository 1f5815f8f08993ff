"""Frame placement and frame Jacobian of a URDF link from Pinocchio.

Reads {"urdf": PATH, "frame": LINK, "joints": [names], "configurations": [[q...]]}
on stdin; joints not named are held at 0. Prints {"results": [{"rotation":
[[3]*3], "translation": [3], "jacobian": [[n]*6]}]} with the Jacobian in
LOCAL_WORLD_ALIGNED (rows: linear velocity of the frame origin, then angular
velocity, both in the base frame), columns in the order of "joints".
"""
import json
import sys

import numpy as np
import pinocchio as pin


def main():
    request = json.load(sys.stdin)
    model = pin.buildModelFromUrdf(request["urdf"])
    data = model.createData()
    frame = model.getFrameId(request["frame"])
    if frame >= model.nframes:
        raise SystemExit(f"no frame {request['frame']}")
    idx_q, idx_v = [], []
    for name in request["joints"]:
        j = model.getJointId(name)
        if j >= model.njoints:
            raise SystemExit(f"no joint {name}")
        idx_q.append(model.joints[j].idx_q)
        idx_v.append(model.joints[j].idx_v)
    results = []
    for q in request["configurations"]:
        full = pin.neutral(model)
        for i, v in zip(idx_q, q):
            full[i] = v
        pin.forwardKinematics(model, data, full)
        pin.updateFramePlacements(model, data)
        placement = data.oMf[frame]
        jac = pin.computeFrameJacobian(model, data, full, frame, pin.LOCAL_WORLD_ALIGNED)
        results.append(
            {
                "rotation": placement.rotation.tolist(),
                "translation": placement.translation.tolist(),
                "jacobian": jac[:, idx_v].tolist(),
            }
        )
    json.dump({"results": results}, sys.stdout)


if __name__ == "__main__":
    main()
