//! `trocar bench [--json] [--quick]`: trocar's figures measured one way, in
//! one run, with the machine described — for `BENCHMARKS.md` and for
//! comparing with DQ Robotics and Pinocchio (`benches/compare/`).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;
use trocar_control::rcm::{CameraCommand, RcmConfig, RcmController};
use trocar_control::{
    Controller, Evasion, Gradient, Measure, MoorePenrose, NullspaceController, PoseController,
    PoseError,
};
use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_kinematics::{Matrix8xX, load_robot};
use trocar_runtime::{PluginInstance, PluginLibrary, plugin_search_path};

use crate::error::{CliError, CliResult};

/// Arguments of `trocar bench`.
#[derive(Debug, clap::Args)]
pub(crate) struct BenchArgs {
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Fewer samples (seconds instead of tens of seconds).
    #[arg(long)]
    quick: bool,
    /// Also time input → controller → driver across three processes on
    /// Zenoh (loopback), next to raw Zenoh hops between the same processes.
    #[arg(long)]
    zenoh: bool,
    /// Time only the main workspace's cycle, with and without its logger
    /// (for profiling: `perf record -g trocar bench --cycle`).
    #[arg(long)]
    cycle: bool,
}

/// One measured figure.
#[derive(Debug, Serialize)]
pub(crate) struct Figure {
    pub(crate) name: String,
    /// Median time per operation, ns.
    pub(crate) median_ns: f64,
    /// 99th percentile of the per-batch mean, ns (of a few whole runs:
    /// the worst).
    pub(crate) p99_ns: f64,
    /// Operations timed.
    pub(crate) samples: u64,
}

#[derive(Debug, Serialize)]
struct Machine {
    cores: usize,
    cpu: String,
    os: String,
}

#[derive(Debug, Serialize)]
struct Output {
    tool: &'static str,
    version: &'static str,
    machine: Machine,
    figures: Vec<Figure>,
    /// With `--zenoh`: round trips across three processes, µs.
    #[serde(skip_serializing_if = "Option::is_none")]
    zenoh: Option<crate::bench_zenoh::ZenohLatency>,
    /// Simulated cycles per second of the main workspace, and the factor over
    /// real time at 100 Hz.
    main_workspace_cycles_per_s: f64,
    main_workspace_real_time_factor_at_100hz: f64,
    /// Cycles from a camera command to the driver's motion (0: same cycle).
    input_to_driver_cycles: u64,
    /// Wall-clock loops: at 4 kHz a bare sleep-until-deadline loop and the
    /// Omega 7 workspace through the runtime; at 100 Hz the live workspace
    /// with and without the endoscope and the live Foxglove server.
    loops: Vec<crate::bench_loops::LoopFigures>,
    /// One QP camera step's problem and solution, for the comparison with
    /// DQ Robotics (benches/compare/compare.py).
    qp: crate::bench_qp::QpCheck,
}

fn machine() -> Machine {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    Machine {
        cores: std::thread::available_parallelism().map_or(1, usize::from),
        cpu,
        os: std::env::consts::OS.to_string(),
    }
}

/// Times `f` in batches of `batch` calls, `batches` times: the median and the
/// 99th percentile of the per-call mean of each batch.
pub(crate) fn measure(name: &str, batches: usize, batch: u64, mut f: impl FnMut()) -> Figure {
    for _ in 0..batch.min(1000) {
        f();
    }
    let mut per_call: Vec<f64> = (0..batches)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..batch {
                f();
            }
            #[allow(clippy::cast_precision_loss)]
            let ns = t.elapsed().as_nanos() as f64 / batch as f64;
            ns
        })
        .collect();
    per_call.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )]
        let i = ((per_call.len() - 1) as f64 * q).round() as usize;
        per_call[i]
    };
    Figure {
        name: name.to_string(),
        median_ns: pick(0.5),
        p99_ns: pick(0.99),
        samples: batch * batches as u64,
    }
}

fn repo_file(p: &str) -> PathBuf {
    PathBuf::from(p)
}

pub(crate) fn run_bench(a: &BenchArgs) -> CliResult {
    let (batches, scale) = if a.quick { (50, 1) } else { (200, 4) };
    let fail = |e: String| {
        CliError(format!(
            "{e} (run from the repository root after cargo build --release --workspace)"
        ))
    };
    if a.cycle {
        let (cycles, runs) = if a.quick { (1000, 3) } else { (20_000, 5) };
        for f in crate::bench_cycle::cycle_figures(cycles, runs).map_err(fail)? {
            println!(
                "{:<58} {:>9.3} µs median {:>9.3} µs worst of {runs} runs of {cycles} cycles",
                f.name,
                f.median_ns / 1e3,
                f.p99_ns / 1e3
            );
        }
        let [with, without] = crate::bench_cycle::cycle_profile(cycles).map_err(fail)?;
        for (label, p) in [("with the logger", with), ("without", without)] {
            println!("one profiled run {label} (mean per cycle; timing adds ~50 ns a node):");
            for (node, ns) in p {
                println!("    {node:<24} {:>9.3} µs", ns / 1e3);
            }
        }
        return Ok(());
    }
    let lwa3 = load_robot(&repo_file("workspaces/robots/schunk-lwa3.toml"), None, None)
        .map_err(|e| fail(e.to_string()))?;
    let endo = load_robot(
        &repo_file("workspaces/robots/schunk-lwa3-endoscope.toml"),
        None,
        None,
    )
    .map_err(|e| fail(e.to_string()))?;
    let panda = load_robot(
        &repo_file("workspaces/robots/panda/panda.urdf"),
        Some("panda_link0"),
        Some("panda_hand"),
    )
    .map_err(|e| fail(e.to_string()))?;
    let q = [0.3, -0.5, 0.7, -1.2, 0.4, 1.1, -0.6];
    let mut figures = Vec::new();

    let x1 = UnitDualQuaternion::from_rotation_translation(
        Quaternion::from_axis_angle([0.3, -0.2, 0.9], 0.7),
        [0.1, -0.4, 0.25],
    );
    let x2 = UnitDualQuaternion::from_rotation_translation(
        Quaternion::from_axis_angle([-0.5, 0.1, 0.2], -1.3),
        [0.3, 0.2, -0.1],
    );
    figures.push(measure(
        "dual quaternion product",
        batches,
        100_000 * scale,
        || {
            black_box(black_box(x1) * black_box(x2));
        },
    ));
    let mut jac = Matrix8xX::zeros(7);
    figures.push(measure(
        "FKM + pose Jacobian, 7-DOF DH (LWA3)",
        batches,
        20_000 * scale,
        || {
            black_box(lwa3.pose_jacobian_into(black_box(&q), &mut jac).ok());
        },
    ));
    figures.push(measure(
        "FKM + pose Jacobian, 7-DOF URDF (Panda)",
        batches,
        20_000 * scale,
        || {
            black_box(panda.pose_jacobian_into(black_box(&q), &mut jac).ok());
        },
    ));

    let target = lwa3
        .fkm(&[0.2, 0.7, 0.0, 0.8, 0.0, 1.4, 0.2])
        .map_err(|e| fail(e.to_string()))?;
    let q0 = [0.1, 0.75, -0.1, 0.75, 0.1, 1.5, 0.1];
    let mut next = [0.0; 7];
    let mut pinv = PoseController::new(
        lwa3.clone(),
        PoseError::Invariant,
        0.3,
        Box::new(MoorePenrose),
    )
    .map_err(|e| fail(e.to_string()))?;
    figures.push(measure(
        "pinv pose step (FKM + J + N + Moore–Penrose + update)",
        batches,
        5_000 * scale,
        || {
            black_box(pinv.step(black_box(&q0), &target, 0.01, &mut next).ok());
        },
    ));
    // Singularity evasion with ∇(1/κ) in closed form (the default), and with
    // Eq. 2.32's n + 1 decompositions (the reference; the row's old name).
    for (name, gradient, iters) in [
        (
            "nullspace singularity-evasion step (closed-form ∇(1/κ))",
            Gradient::Analytic,
            2_000,
        ),
        (
            "nullspace singularity-evasion step (n+1 κ)",
            Gradient::Numeric,
            500,
        ),
    ] {
        let mut ns = NullspaceController::new(
            lwa3.clone(),
            0.3,
            Box::new(MoorePenrose),
            Box::new(trocar_control::Damped::new(1e-4).map_err(|e| fail(e.to_string()))?),
            Evasion {
                measure: Measure::InverseKappa,
                gradient,
                desired: 1.0,
                gain: 0.1,
            },
        )
        .map_err(|e| fail(e.to_string()))?;
        figures.push(measure(name, batches, iters * scale, || {
            black_box(ns.step(black_box(&q0), &target, 0.01, &mut next).ok());
        }));
    }
    let (qp_figures, qp) = crate::bench_qp::qp_figures(&lwa3, batches, scale).map_err(fail)?;
    figures.extend(qp_figures);
    match crate::bench_mujoco::mujoco_figures(&endo, batches, scale) {
        Ok(f) => figures.extend(f),
        Err(e) => eprintln!("driver-mujoco's figures left out: {e}"),
    }
    let start = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];
    let mut rcm = RcmController::new(endo.clone(), &start, RcmConfig::default())
        .map_err(|e| fail(e.to_string()))?;
    let cmd = CameraCommand {
        u_alpha: 0.0872,
        u_beta: 0.61,
        u_gamma: 0.0,
        u_z: 0.05,
    };
    let mut qr = start;
    let mut k = 0;
    figures.push(measure(
        "RCM step with interpolation (N = 5)",
        batches,
        2_000 * scale,
        || {
            if rcm.step(&qr, &cmd, &mut next).is_ok() {
                qr = next;
            }
            k += 1;
            if k % 300 == 0 {
                qr = start;
                rcm.reset();
            }
        },
    ));

    // The same controller exported as an FMU and stepped through trocar's
    // importer (as driver-fmu or any FMI master would): the FMI overhead
    // is the difference of the two converged figures.
    let fmu_dir = std::env::temp_dir().join(format!("trocar-bench-fmu-{}", std::process::id()));
    std::fs::create_dir_all(&fmu_dir).map_err(|e| fail(e.to_string()))?;
    let fmu_file = fmu_dir.join("camera-rcm.fmu");
    crate::fmu::camera_fmu(
        &repo_file("workspaces/robots/schunk-lwa3-endoscope.toml"),
        &start,
        &fmu_file,
    )
    .map_err(|e| fail(e.0))?;
    let fmu = trocar_fmi::Fmu::open_and_load(&fmu_file).map_err(|e| fail(e.to_string()))?;
    let _ = std::fs::remove_dir_all(&fmu_dir);
    let var = |n: &str| {
        fmu.model
            .require(n)
            .cloned()
            .map_err(|e| fail(e.to_string()))
    };
    let q_in = (1..=7)
        .map(|i| var(&format!("q_{i}")).map(|v| v.value_reference))
        .collect::<Result<Vec<_>, _>>()?;
    let q_out = (1..=7)
        .map(|i| var(&format!("q_cmd_{i}")).map(|v| v.value_reference))
        .collect::<Result<Vec<_>, _>>()?;
    let mut inst = fmu.instantiate("bench").map_err(|e| fail(e.to_string()))?;
    inst.enter_initialization(None, 0.0, None)
        .map_err(|e| fail(e.to_string()))?;
    inst.exit_initialization()
        .map_err(|e| fail(e.to_string()))?;
    for (name, u) in ["u_alpha", "u_beta", "u_gamma", "u_z"]
        .iter()
        .zip(cmd.to_array())
    {
        inst.set(&var(name)?, &trocar_fmi::Value::Real(u))
            .map_err(|e| fail(e.to_string()))?;
    }
    let mut qf = start;
    let mut n = 0u32;
    let mut fmu_ok = true;
    figures.push(measure(
        "RCM step via the exported FMU (set 7, doStep, get 7)",
        batches,
        2_000 * scale,
        || {
            fmu_ok &= inst.set_reals(&q_in, &qf).is_ok();
            fmu_ok &= inst.do_step(f64::from(n), 1.0).is_ok();
            n += 1;
            fmu_ok &= inst.get_reals(&q_out, &mut qf).is_ok();
        },
    ));
    if !fmu_ok {
        return Err(fail(
            "the exported FMU refused a step: its figure would time errors".into(),
        ));
    }
    let mut native = RcmController::new(
        endo.clone(),
        &start,
        RcmConfig {
            gain: 0.3,
            period: 1.0,
            ..RcmConfig::default()
        },
    )
    .map_err(|e| fail(e.to_string()))?;
    let mut qn = start;
    figures.push(measure(
        "the same RCM step natively (for the FMI overhead)",
        batches,
        2_000 * scale,
        || {
            if native.step(&qn, &cmd, &mut next).is_ok() {
                qn = next;
            }
        },
    ));

    // The safety supervisor checking a small step (limits, speed, RCM,
    // singularity: one FKM and one SVD of the twist Jacobian per step).
    let params =
        trocar_runtime::safety::resolve(&trocar_runtime::workspace::SafetySpec::default(), &endo)
            .map_err(|e| fail(e.join("; ")))?;
    let mut sup = trocar_runtime::safety::Supervisor::new(
        "arm",
        endo.clone(),
        params,
        0.001,
        vec!["c".into()],
    );
    sup.set_start(&start);
    let mut t_ns = 0u64;
    let mut qs = start.to_vec();
    let mut sign = 1.0;
    figures.push(measure(
        "supervisor step (checks + forward)",
        batches,
        2_000 * scale,
        || {
            t_ns += 1_000_000;
            let state = trocar_msg::JointState {
                time_ns: t_ns,
                position: qs.clone(),
                velocity: vec![0.0; 7],
            };
            sign = -sign;
            let mut v = qs.clone();
            v[6] += sign * 1e-4; // a wrist wiggle: keeps the RCM
            let c = trocar_msg::JointCommand {
                time_ns: t_ns,
                mode: trocar_msg::CommandMode::Position,
                values: v,
            };
            if let Some(out) = sup.cycle(t_ns, Some(&state), Some(&c)) {
                qs = out.values;
            }
        },
    ));
    if sup.state() != trocar_runtime::safety::State::Engaged || sup.counts().refused > 0 {
        return Err(fail(format!(
            "the supervisor bench left ENGAGED ({:?}, {:?}): its figure would time standing commands",
            sup.state(),
            sup.counts()
        )));
    }

    // The plugin boundary and the bus.
    let dirs = plugin_search_path(&[]);
    let lib = trocar_runtime::find_plugin("test-homing", &dirs)
        .ok_or_else(|| fail("the test-homing plugin (tests/plugins/homing, a no-op step without input) is not built".into()))
        .and_then(|p| PluginLibrary::load(&p).map_err(|e| fail(e.to_string())))?;
    let run_cfg = "target = [0.0]\nspeed = 1.0\n[run]\nworkspace = \"b\"\ninstance = \"b\"\nrate_hz = 100.0\ndir = \"/tmp\"\nworkspace_dir = \"/tmp\"\n";
    let mut noop =
        PluginInstance::create_unbound(&lib, "noop", run_cfg).map_err(|e| fail(e.to_string()))?;
    figures.push(measure(
        "plugin step through the C ABI (no-op step)",
        batches,
        100_000 * scale,
        || {
            black_box(noop.step(black_box(0)));
        },
    ));
    #[inline(never)]
    fn direct(x: u64) -> i32 {
        i32::from(x == u64::MAX)
    }
    figures.push(measure(
        "direct call (no-op)",
        batches,
        100_000 * scale,
        || {
            black_box(direct(black_box(0)));
        },
    ));
    let mut bus = trocar_runtime::bus::Bus::default();
    let slot = bus.slot("trocar/b/x/camera_command");
    let mut ports = trocar_runtime::bus::Ports::default();
    ports.add_input("in", Some(slot));
    let msg = trocar_msg::Message::encode(&trocar_msg::CameraCommandMsg {
        time_ns: 1,
        u_beta: 0.2,
        ..Default::default()
    });
    figures.push(measure(
        "in-process bus hop (publish → deliver)",
        batches,
        100_000 * scale,
        || {
            bus.publish(slot, black_box(&msg));
            ports.pull(&bus);
        },
    ));

    // The main workspace, end to end.
    let (cycles, runs) = if a.quick { (1000, 3) } else { (5000, 7) };
    let cycle = crate::bench_cycle::cycle_figures(cycles, runs).map_err(fail)?;
    let per_cycle_ns = cycle[0].median_ns;
    figures.extend(cycle);
    let cps = 1e9 / per_cycle_ns;
    let input_to_driver =
        crate::bench_latency::input_to_driver_cycles(&repo_file("workspaces/lwa3-camera.toml"))
            .map_err(fail)?;
    let loop_s = if a.quick { 0.25 } else { 3.0 };
    eprintln!("timing 4 kHz wall-clock loops ({loop_s} s each)…");
    eprintln!("timing endoscope frames…");
    figures.extend(crate::bench_camera::render_figures(if a.quick {
        3
    } else {
        20
    }));
    let camera_s = if a.quick { 1.0 } else { 10.0 };
    eprintln!("timing the 100 Hz live workspace with and without the camera ({camera_s} s each)…");
    let loops = vec![
        crate::bench_loops::bare_loop(4000.0, loop_s),
        crate::bench_loops::omega_loop(4000.0, loop_s).map_err(fail)?,
        crate::bench_camera::camera_loop(camera_s, false).map_err(fail)?,
        crate::bench_camera::camera_loop(camera_s, true).map_err(fail)?,
    ];
    let zenoh = if a.zenoh {
        let n = if a.quick { 500 } else { 5000 };
        eprintln!("timing {n} round trips across three processes on Zenoh…");
        Some(crate::bench_zenoh::measure(
            n,
            &repo_file("workspaces/robots/schunk-lwa3-endoscope.toml"),
        )?)
    } else {
        None
    };
    let out = Output {
        tool: "trocar",
        version: env!("CARGO_PKG_VERSION"),
        machine: machine(),
        figures,
        zenoh,
        main_workspace_cycles_per_s: cps,
        main_workspace_real_time_factor_at_100hz: cps / 100.0,
        input_to_driver_cycles: input_to_driver,
        loops,
        qp,
    };
    if a.json {
        println!(
            "{}",
            serde_json::to_string(&out).map_err(|e| CliError(e.to_string()))?
        );
        return Ok(());
    }
    println!(
        "trocar {} on {} ({} cores, {})",
        out.version, out.machine.cpu, out.machine.cores, out.machine.os
    );
    println!(
        "{:<58} {:>12} {:>12} {:>12}",
        "figure", "median", "p99", "samples"
    );
    let fmt = |ns: f64| {
        if ns >= 1e6 {
            format!("{:.3} ms", ns / 1e6)
        } else if ns >= 1e3 {
            format!("{:.3} µs", ns / 1e3)
        } else {
            format!("{ns:.1} ns")
        }
    };
    for f in &out.figures {
        println!(
            "{:<58} {:>12} {:>12} {:>12}",
            f.name,
            fmt(f.median_ns),
            fmt(f.p99_ns),
            f.samples
        );
    }
    println!(
        "main workspace: {:.0} cycles/s simulated = {:.0}× real time at 100 Hz",
        out.main_workspace_cycles_per_s, out.main_workspace_real_time_factor_at_100hz
    );
    println!(
        "camera command → driver: {} cycle(s) late (main workspace, instances listed driver first)",
        out.input_to_driver_cycles
    );
    if let Some(z) = &out.zenoh {
        println!(
            "zenoh, 3 processes, {} round trips A → B → C → A: raw {:.1} µs median / {:.1} µs p99; trocar (input → RCM controller → supervisor + driver) {:.1} / {:.1} µs; ratio {:.2} / {:.2}",
            z.samples,
            z.raw_us.0,
            z.raw_us.1,
            z.trocar_us.0,
            z.trocar_us.1,
            z.ratio_median,
            z.ratio_p99
        );
    }
    println!(
        "{:<64} {:>8} {:>10} {:>10} {:>10} {:>10} {:>9}",
        "wall-clock loop", "cycles", "period", "max", "jitter rms", "jitter max", "overruns"
    );
    for l in &out.loops {
        println!(
            "{:<64} {:>8} {:>7.1} µs {:>7.1} µs {:>7.1} µs {:>7.1} µs {:>9}",
            format!("{} @ {:.0} Hz", l.name, l.rate_hz),
            l.cycles,
            l.period_mean_us,
            l.period_max_us,
            l.jitter_rms_us,
            l.jitter_max_us,
            l.overruns
        );
    }
    Ok(())
}
