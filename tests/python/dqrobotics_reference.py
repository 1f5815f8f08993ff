"""FKM, intermediate frames and pose Jacobians from DQ Robotics.

Reads {"robot": NAME, "configurations": [[q...], ...]} on stdin, prints
{"results": [{"pose": [8], "frames": [[8] * n], "jacobian": [[n] * 8]}, ...]}.
The robots are built here from DQ Robotics' own definitions (KUKA LWR4,
Franka Panda) or from the thesis' tables (LWA3), independently of trocar's
robot files, so the test checks those files too.
"""
import json
import sys
from math import pi

import numpy as np
from dqrobotics import DQ, E_, k_
from dqrobotics.robot_modeling import DQ_SerialManipulatorDH
from dqrobotics.robots import FrankaEmikaPandaRobot, KukaLw4Robot


def lwa3(endoscope):
    # Thesis Table 3.1: theta, d, a, alpha, joint type (0 = revolute).
    dh = np.array(
        [
            [0.0] * 7,
            [0.3, 0.0, 0.328, 0.0, 0.2765, 0.0, 0.1793],
            [0.0] * 7,
            [-pi / 2, pi / 2, -pi / 2, pi / 2, -pi / 2, pi / 2, 0.0],
            [0.0] * 7,
        ]
    )
    robot = DQ_SerialManipulatorDH(dh)
    if endoscope:
        # Table 3.2: theta = pi/2, d = 0.2 as a fixed last frame.
        rz = np.cos(pi / 4) + k_ * np.sin(pi / 4)
        robot.set_effector(rz * (1 + 0.5 * E_ * k_ * 0.2))
    return robot


ROBOTS = {
    "schunk-lwa3": lambda: lwa3(False),
    "schunk-lwa3-endoscope": lambda: lwa3(True),
    "kuka-lwr4": KukaLw4Robot.kinematics,
    "franka-panda": FrankaEmikaPandaRobot.kinematics,
}


def main():
    request = json.load(sys.stdin)
    robot = ROBOTS[request["robot"]]()
    results = []
    for q in request["configurations"]:
        q = np.array(q, dtype=float)
        n = len(q)
        results.append(
            {
                "pose": list(robot.fkm(q).vec8()),
                # fkm(q, i): base frame and joints 0..=i, no effector.
                "frames": [list(robot.fkm(q, i).vec8()) for i in range(n)],
                "jacobian": robot.pose_jacobian(q).tolist(),
            }
        )
    json.dump({"results": results}, sys.stdout)


if __name__ == "__main__":
    main()
