#!/usr/bin/env python3
"""Runs trocar's exported camera-controller FMU (FMI 2.0 or 3.0) in closed
loop with FMPy: the joint positions fed back are the commands of the step
before (an ideal position-controlled arm, as in the thesis' §3.3 runs),
with a constant camera command.

    fmpy_closed_loop.py FMU STEPS U_ALPHA U_BETA U_GAMMA U_Z OUT.csv

OUT.csv: step, then q_1..q_n after each step, then rcm_error and
task_error (17 significant digits).
"""
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave


def main():
    fmu, steps, out = sys.argv[1], int(sys.argv[2]), sys.argv[7]
    u = [float(x) for x in sys.argv[3:7]]
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    start = {v.name: float(v.start) for v in md.modelVariables
             if v.name.startswith("q_") and not v.name.startswith("q_cmd")}
    n = len(start)
    period = float(md.defaultExperiment.stepSize)
    v3 = md.fmiVersion.startswith("3")
    slave_class = FMU3Slave if v3 else FMU2Slave
    slave = slave_class(guid=md.guid, unzipDirectory=extract(fmu),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="camera")
    slave.instantiate()
    if v3:
        slave.enterInitializationMode(startTime=0.0)
    else:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
    slave.exitInitializationMode()
    set_real = slave.setFloat64 if v3 else slave.setReal
    get_real = slave.getFloat64 if v3 else slave.getReal
    q = [start[f"q_{i + 1}"] for i in range(n)]
    q_vrs = [vr[f"q_{i + 1}"] for i in range(n)]
    cmd_vrs = [vr[f"q_cmd_{i + 1}"] for i in range(n)]
    set_real([vr["u_alpha"], vr["u_beta"], vr["u_gamma"], vr["u_z"]], u)
    rows = []
    for k in range(steps):
        set_real(q_vrs, q)
        slave.doStep(currentCommunicationPoint=k * period, communicationStepSize=period)
        q = list(get_real(cmd_vrs))
        rcm, err = get_real([vr["rcm_error"], vr["task_error"]])
        rows.append([k + 1] + q + [rcm, err])
    slave.terminate()
    slave.freeInstance()
    with open(out, "w") as f:
        f.write("step," + ",".join(f"q_{i + 1}" for i in range(n)) + ",rcm_error,task_error\n")
        for r in rows:
            f.write(str(r[0]) + "," + ",".join(f"{x:.17g}" for x in r[1:]) + "\n")


if __name__ == "__main__":
    main()
