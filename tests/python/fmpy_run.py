#!/usr/bin/env python3
"""Simulates an FMU with FMPy the way `trocar fmu simulate` does, for the
cross-check tests: same options, FMPy's own CSV writer.

    fmpy_run.py FMU OUT.csv [--start T] [--stop T] [--step H]
                [--set NAME=VALUE]... [--input CSV] [--tolerance R]
                [--interface cs|me] [--solver adaptive|euler]

`--step` is FMPy's output interval (its communication step for
co-simulation). trocar's `--interface me` is FMPy's
fmi_type="ModelExchange"; `--solver euler` its solver="Euler", `adaptive`
its CVode (the solver trocar's adaptive one is compared with). Start values are converted by the variable's type. If the
FMU fails mid-run, the rows recorded until then are written and the exit
status is 3, with FMPy's message on stderr.
"""
import argparse
import sys

import fmpy
from fmpy.util import read_csv, write_csv


def convert(var, text):
    if var.type in ("Real", "Float64", "Float32"):
        return float(text)
    if var.type == "Boolean":
        return text.strip() in ("true", "True", "1")
    if var.type == "String":
        return text
    return int(text)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("fmu")
    p.add_argument("out")
    p.add_argument("--start", type=float)
    p.add_argument("--stop", type=float)
    p.add_argument("--step", type=float)
    p.add_argument("--set", action="append", default=[])
    p.add_argument("--input")
    p.add_argument("--tolerance", type=float)
    p.add_argument("--interface", choices=["cs", "me"])
    p.add_argument("--solver", choices=["adaptive", "euler"], default="adaptive")
    a = p.parse_args()
    md = fmpy.read_model_description(a.fmu)
    by_name = {v.name: v for v in md.modelVariables}
    start_values = {}
    for s in a.set:
        name, value = s.split("=", 1)
        start_values[name] = convert(by_name[name], value)
    recorder = {}

    def step_finished(time, rec):
        recorder["r"] = rec
        return True

    kwargs = dict(start_values=start_values, step_finished=step_finished)
    if a.start is not None:
        kwargs["start_time"] = a.start
    if a.stop is not None:
        kwargs["stop_time"] = a.stop
    if a.step is not None:
        kwargs["output_interval"] = a.step
    if a.input:
        kwargs["input"] = read_csv(a.input)
    if a.tolerance is not None:
        kwargs["relative_tolerance"] = a.tolerance
    if a.interface:
        kwargs["fmi_type"] = {"cs": "CoSimulation", "me": "ModelExchange"}[a.interface]
    kwargs["solver"] = {"adaptive": "CVode", "euler": "Euler"}[a.solver]
    try:
        result = fmpy.simulate_fmu(a.fmu, **kwargs)
    except Exception as e:  # the FMU failed: keep what was recorded
        rec = recorder.get("r")
        if rec is not None:
            write_csv(a.out, rec.result())
        print(f"fmpy: {e}", file=sys.stderr)
        sys.exit(3)
    write_csv(a.out, result)


if __name__ == "__main__":
    main()
