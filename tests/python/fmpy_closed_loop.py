#!/usr/bin/env python3
"""Runs trocar's exported camera-controller FMU in closed loop with FMPy:
the joint positions fed back are the commands of the step before (an
ideal position-controlled arm, as in the thesis' §3.3 runs), with a
constant camera command.

    fmpy_closed_loop.py FMU STEPS U_ALPHA U_BETA U_GAMMA U_Z OUT.csv

OUT.csv: step, then q_1..q_n after each step, then rcm_error and
task_error (17 significant digits).
"""
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def main():
    fmu, steps, out = sys.argv[1], int(sys.argv[2]), sys.argv[7]
    u = [float(x) for x in sys.argv[3:7]]
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    start = {v.name: float(v.start) for v in md.modelVariables if v.name.startswith("q_") and not v.name.startswith("q_cmd")}
    n = len(start)
    period = float(md.defaultExperiment.stepSize)
    unzipdir = extract(fmu)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="camera")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    q = [start[f"q_{i + 1}"] for i in range(n)]
    q_vrs = [vr[f"q_{i + 1}"] for i in range(n)]
    cmd_vrs = [vr[f"q_cmd_{i + 1}"] for i in range(n)]
    slave.setReal([vr["u_alpha"], vr["u_beta"], vr["u_gamma"], vr["u_z"]], u)
    rows = []
    for k in range(steps):
        slave.setReal(q_vrs, q)
        slave.doStep(currentCommunicationPoint=k * period, communicationStepSize=period)
        q = slave.getReal(cmd_vrs)
        rcm, err = slave.getReal([vr["rcm_error"], vr["task_error"]])
        rows.append([k + 1] + list(q) + [rcm, err])
    slave.terminate()
    slave.freeInstance()
    with open(out, "w") as f:
        f.write("step," + ",".join(f"q_{i + 1}" for i in range(n)) + ",rcm_error,task_error\n")
        for r in rows:
            f.write(str(r[0]) + "," + ",".join(f"{x:.17g}" for x in r[1:]) + "\n")


if __name__ == "__main__":
    main()
