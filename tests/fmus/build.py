#!/usr/bin/env python3
"""Builds trocar's test FMUs from the C sources in this directory.

    python3 tests/fmus/build.py OUTDIR

For every model, an FMI 2.0 and an FMI 3.0 FMU, co-simulation (and model
exchange for the models with an `me` entry):
OUTDIR/fmi2/<model>.fmu and OUTDIR/fmi3/<model>.fmu, compiled with the
system C compiler (`cc`, or $CC). Also the deliberately broken FMUs of the
error tests in OUTDIR/bad/. Nothing here is downloaded; the model
descriptions are written from the table below, so each FMU's variables and
its C source agree by construction.
"""
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))

# name, type, causality, variability, initial, start, value reference
R, I, B, S = "Real", "Integer", "Boolean", "String"


def par(name, ty, vr, start, desc=""):
    return (name, ty, "parameter", "fixed", "exact", start, vr, desc)


def inp(name, ty, vr, start, desc="", variability=None):
    return (name, ty, "input", variability or ("continuous" if ty == R else "discrete"), None, start, vr, desc)


def out(name, ty, vr, desc="", variability=None):
    return (name, ty, "output", variability or ("continuous" if ty == R else "discrete"), "calculated", None, vr, desc)


def loc(name, ty, vr, desc=""):
    return (name, ty, "local", "continuous", "calculated", None, vr, desc)


def state(name, vr, desc=""):
    """A continuous state, an output; its start is computed at initialisation."""
    return (name, R, "output", "continuous", "calculated", None, vr, desc)


LAG_VARIABLES = [
    inp("u", R, 0, 1.0, "input"),
    out("x", R, 1, "state"),
    par("T", R, 2, 0.5, "time constant [s]"),
    par("x0", R, 3, 0.0, "initial state"),
]

MODELS = {
    "lag": dict(
        description="first-order lag T x' = u - x (exact discretisation)",
        experiment=(0.0, 2.0, 0.01),
        variables=LAG_VARIABLES,
    ),
    "vanderpol": dict(
        description="Van der Pol oscillator, RK4 with 10 sub-steps",
        experiment=(0.0, 10.0, 0.01),
        variables=[
            out("x0", R, 0),
            out("x1", R, 1),
            par("mu", R, 2, 1.0),
            par("x0_start", R, 3, 2.0),
            par("x1_start", R, 4, 0.0),
        ],
    ),
    "stopper": dict(
        description="ends its run at t_end",
        experiment=(0.0, 1.0, 0.1),
        variables=[out("y", R, 0), par("t_end", R, 1, 0.45)],
    ),
    "failer": dict(
        description="returns Error at t_fail",
        experiment=(0.0, 1.0, 0.05),
        variables=[out("y", R, 0), par("t_fail", R, 1, 0.3)],
    ),
    "feedthrough": dict(
        description="every type as input and output",
        experiment=(0.0, 1.0, 0.1),
        variables=[
            inp("real_in", R, 0, 0.0),
            out("real_out", R, 1),
            par("real_param", R, 2, 1.5),
            inp("int_in", I, 100, 0),
            out("int_out", I, 101),
            par("int_param", I, 102, 7),
            inp("bool_in", B, 200, False),
            out("bool_out", B, 201),
            par("bool_param", B, 202, True),
            inp("string_in", S, 300, ""),
            out("string_out", S, 301),
            par("string_param", S, 302, "param"),
        ],
    ),
    "resource": dict(
        description="reads resources/gain.txt",
        experiment=(0.0, 1.0, 0.1),
        variables=[out("y", R, 0), out("gain", R, 1, variability="discrete")],
        resources={"gain.txt": "2.5\n"},
    ),
    "joint_servo": dict(
        description="7 joints, each a second-order servo toward its commanded position",
        experiment=(0.0, 1.0, 0.001),
        variables=[inp(f"q_cmd_{j + 1}", R, j, 0.0) for j in range(7)]
        + [out(f"q_{j + 1}", R, 7 + j) for j in range(7)]
        + [out(f"qd_{j + 1}", R, 14 + j) for j in range(7)]
        + [par(f"q0_{j + 1}", R, 21 + j, 0.0) for j in range(7)]
        + [par("omega", R, 28, 40.0, "natural frequency [rad/s]"), par("zeta", R, 29, 1.0, "damping ratio"),
           par("fail_at", R, 30, 0.0, "if > 0, doStep returns Error from this time on (fault tests)")],
    ),
    # The lag as published test models often come: no DefaultExperiment at
    # all (FMPy: stop 1 s, an automatic interval), or one without stepSize.
    "lag_no_experiment": dict(
        source="lag",
        description="first-order lag, no DefaultExperiment",
        experiment=None,
        variables=LAG_VARIABLES,
    ),
    # Model exchange (and co-simulation through tests/fmus/exchange.h's
    # Euler): `states` pairs each state's name with its derivative's,
    # `events` names the event indicators' variables (FMI 3.0 lists them).
    "bouncing_ball": dict(
        description="bouncing ball: state events, an integer and a Boolean output",
        experiment=(0.0, 3.0, 0.01),
        variables=[
            state("h", 0, "height [m]"), state("v", 1, "velocity [m/s]"),
            loc("der_h", R, 2), loc("der_v", R, 3),
            par("g", R, 4, 9.81, "gravity [m/s2]"), par("e", R, 5, 0.7, "coefficient of restitution"),
            par("h0", R, 6, 1.0, "initial height [m]"), par("v_min", R, 7, 0.1, "below this the ball rests [m/s]"),
            loc("z", R, 8, "event indicator: the height"),
            out("bounces", I, 100), out("resting", B, 200),
        ],
        me=dict(states=[("h", "der_h"), ("v", "der_v")], events=["z"], completed_step=False),
    ),
    "timer": dict(
        description="time events: the rate flips every period",
        experiment=(0.0, 1.0, 0.01),
        variables=[
            state("x", 0), loc("der_x", R, 1), par("period", R, 2, 0.37, "[s]"),
            out("flips", I, 100), out("rising", B, 200),
        ],
        me=dict(states=[("x", "der_x")], events=[], completed_step=False),
    ),
    "quantizer": dict(
        description="step events: x' = u - x, an integer level kept by completedIntegratorStep",
        experiment=(0.0, 2.0, 0.01),
        variables=[
            state("x", 0), loc("der_x", R, 1), par("q", R, 2, 0.1, "quantum"), par("x0", R, 3, 0.0),
            inp("u", R, 4, 1.0, "the value x follows"), out("level", I, 100),
        ],
        me=dict(states=[("x", "der_x")], events=[], completed_step=True),
    ),
    # Stiff, and no DefaultExperiment (FMPy: stop 1 s).
    "stiff": dict(
        description="stiff: x' = -lambda (x - cos t) - sin t, y' = x - y",
        experiment=None,
        variables=[
            state("x", 0), state("y", 1), loc("der_x", R, 2), loc("der_y", R, 3),
            par("lambda", R, 4, 1000.0, "[1/s]"), par("x0", R, 5, 2.0), par("y0", R, 6, 0.0),
        ],
        me=dict(states=[("x", "der_x"), ("y", "der_y")], events=[], completed_step=False),
    ),
    "lag_no_step": dict(
        source="lag",
        description="first-order lag, a DefaultExperiment without stepSize",
        experiment=(0.0, 3.0, None),
        variables=LAG_VARIABLES,
    ),
}


def fmt(ty, v):
    if ty == B:
        return "true" if v else "false"
    if ty == R:
        return repr(float(v))
    return str(v)


def esc(s):
    return s.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")


def description(name, spec, version, guid):
    variables = spec["variables"]
    me = spec.get("me")
    index = {v[0]: k for k, v in enumerate(variables)}  # 0-based, FMI 2.0 adds 1
    vr_of = {v[0]: v[6] for v in variables}
    derivative = {d: s for s, d in me["states"]} if me else {}
    n_events = len(me["events"]) if me else 0
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    if version == 2:
        lines.append(
            f'<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{guid}" '
            f'description="{esc(spec["description"])}" generationTool="trocar tests/fmus/build.py" '
            f'variableNamingConvention="flat" numberOfEventIndicators="{n_events}">'
        )
        if me:
            not_needed = "false" if me["completed_step"] else "true"
            lines.append(
                f'  <ModelExchange modelIdentifier="{name}" completedIntegratorStepNotNeeded="{not_needed}" '
                f'canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="false" canSerializeFMUstate="false"/>'
            )
        lines.append(
            f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true" '
            f'canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="false" canSerializeFMUstate="false"/>'
        )
    else:
        lines.append(
            f'<fmiModelDescription fmiVersion="3.0" modelName="{name}" instantiationToken="{guid}" '
            f'description="{esc(spec["description"])}" generationTool="trocar tests/fmus/build.py" '
            f'variableNamingConvention="flat">'
        )
        if me:
            needed = "true" if me["completed_step"] else "false"
            lines.append(
                f'  <ModelExchange modelIdentifier="{name}" needsCompletedIntegratorStep="{needed}" '
                f'canGetAndSetFMUState="false" canSerializeFMUState="false"/>'
            )
        lines.append(
            f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true" '
            f'canGetAndSetFMUState="false" canSerializeFMUState="false" providesIntermediateUpdate="false" '
            f'hasEventMode="false"/>'
        )
    # Published FMUs often give no step size, or no DefaultExperiment at all.
    if spec.get("experiment") is not None:
        start, stop, step = spec["experiment"]
        step_attr = "" if step is None else f' stepSize="{step!r}"'
        lines.append(f'  <DefaultExperiment startTime="{start!r}" stopTime="{stop!r}"{step_attr}/>')
    lines.append("  <ModelVariables>")
    if version == 3:
        lines.append('    <Float64 name="time" valueReference="999" causality="independent" variability="continuous"/>')
    for (vname, ty, caus, var, init, st, vr, desc) in variables:
        attrs = f'name="{vname}" valueReference="{vr}" causality="{caus}" variability="{var}"'
        if init:
            attrs += f' initial="{init}"'
        if desc:
            attrs += f' description="{esc(desc)}"'
        if version == 2:
            startattr = f' start="{esc(fmt(ty, st))}"' if st is not None else ""
            if vname in derivative:
                startattr += f' derivative="{index[derivative[vname]] + 1}"'
            lines.append(f"    <ScalarVariable {attrs}><{ty}{startattr}/></ScalarVariable>")
        else:
            t3 = {R: "Float64", I: "Int32", B: "Boolean", S: "String"}[ty]
            if ty == S:
                inner = f'<Start value="{esc(st)}"/>' if st is not None else ""
                lines.append(f"    <String {attrs}>{inner}</String>")
            else:
                startattr = f' start="{esc(fmt(ty, st))}"' if st is not None else ""
                if vname in derivative:
                    startattr += f' derivative="{vr_of[derivative[vname]]}"'
                lines.append(f"    <{t3} {attrs}{startattr}/>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    outs = [(k, v) for k, v in enumerate(variables) if v[2] == "output"]
    ders = [index[d] for _, d in me["states"]] if me else []
    # Outputs, continuous states and derivatives computed at
    # initialisation, in variable order.
    initial = sorted({k for k, _ in outs} | set(ders) | {index[s] for s, _ in (me or {}).get("states", [])})
    if version == 2:
        # 1-based indices into ModelVariables.
        lines.append("    <Outputs>")
        for k, _ in outs:
            lines.append(f'      <Unknown index="{k + 1}"/>')
        lines.append("    </Outputs>")
        if ders:
            lines.append("    <Derivatives>")
            for k in ders:
                lines.append(f'      <Unknown index="{k + 1}"/>')
            lines.append("    </Derivatives>")
        lines.append("    <InitialUnknowns>")
        for k in initial:
            lines.append(f'      <Unknown index="{k + 1}"/>')
        lines.append("    </InitialUnknowns>")
    else:
        for _, v in outs:
            lines.append(f'    <Output valueReference="{v[6]}"/>')
        for k in ders:
            lines.append(f'    <ContinuousStateDerivative valueReference="{variables[k][6]}"/>')
        for k in initial:
            lines.append(f'    <InitialUnknown valueReference="{variables[k][6]}"/>')
        for e in (me or {}).get("events", []):
            lines.append(f'    <EventIndicator valueReference="{vr_of[e]}"/>')
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def platform(version):
    return "linux64" if version == 2 else "x86_64-linux"


def compile_model(name, version, guid, out_so, extra=(), source=None):
    cc = os.environ.get("CC", "cc")
    cmd = [cc, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", f"-DFMI_VERSION={version}",
           f'-DMODEL_GUID="{guid}"', "-I", HERE, os.path.join(HERE, f"{source or name}.c"), "-o", out_so,
           "-lm", *extra]
    subprocess.run(cmd, check=True)


def package(path, md, binary=None, plat=None, ident=None, resources=None):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        if md is not None:
            z.writestr("modelDescription.xml", md)
        if binary is not None:
            z.write(binary, f"binaries/{plat}/{ident}.so")
        for rel, text in (resources or {}).items():
            z.writestr(f"resources/{rel}", text)


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: build.py OUTDIR")
    outdir = os.path.abspath(sys.argv[1])
    tmp = tempfile.mkdtemp(prefix="trocar-fmus-")
    try:
        for name, spec in MODELS.items():
            for version in (2, 3):
                guid = f"{{trocar-test-{name}-fmi{version}}}"
                so = os.path.join(tmp, f"{name}{version}.so")
                compile_model(name, version, guid, so, source=spec.get("source"))
                package(os.path.join(outdir, f"fmi{version}", f"{name}.fmu"),
                        description(name, spec, version, guid), so, platform(version), name,
                        spec.get("resources"))
        bad = os.path.join(outdir, "bad")
        lag = MODELS["lag"]
        guid = "{trocar-test-lag-fmi2}"
        so = os.path.join(tmp, "lag2.so")
        md = description("lag", lag, 2, guid)
        # Not a zip at all.
        os.makedirs(bad, exist_ok=True)
        with open(os.path.join(bad, "not-a-zip.fmu"), "w") as f:
            f.write("this is a text file, not an FMU\n")
        # A zip without modelDescription.xml.
        package(os.path.join(bad, "no-description.fmu"), None, so, "linux64", "lag")
        # A Windows binary only.
        win = os.path.join(tmp, "lag.dll")
        with open(win, "wb") as f:
            f.write(b"MZ" + bytes(510))
        with zipfile.ZipFile(os.path.join(bad, "windows-only.fmu"), "w") as z:
            z.writestr("modelDescription.xml", md)
            z.write(win, "binaries/win64/lag.dll")
        # A "Linux" binary that is not an ELF of this machine.
        package(os.path.join(bad, "wrong-platform.fmu"), md, win, "linux64", "lag")
        # A binary missing most of the interface.
        stub_c = os.path.join(tmp, "stub.c")
        with open(stub_c, "w") as f:
            f.write('const char *fmi2GetVersion(void) { return "2.0"; }\n')
        stub = os.path.join(tmp, "stub.so")
        subprocess.run([os.environ.get("CC", "cc"), "-shared", "-fPIC", stub_c, "-o", stub], check=True)
        package(os.path.join(bad, "missing-symbols.fmu"), md, stub, "linux64", "lag")
        # A description whose guid is not the binary's.
        package(os.path.join(bad, "wrong-guid.fmu"), md.replace(guid, "{someone-else}"), so, "linux64", "lag")
        # Resources missing: the FMU refuses to instantiate.
        rguid = "{trocar-test-resource-fmi2}"
        package(os.path.join(bad, "no-resources.fmu"), description("resource", MODELS["resource"], 2, rguid),
                os.path.join(tmp, "resource2.so"), "linux64", "resource")
        # The joint servo with a description that is not its binary's.
        package(os.path.join(bad, "joint-servo-wrong-guid.fmu"),
                description("joint_servo", MODELS["joint_servo"], 2, "{not-this-binary}"),
                os.path.join(tmp, "joint_servo2.so"), "linux64", "joint_servo")
        print(f"built {2 * len(MODELS)} FMUs and 8 broken ones in {outdir}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
