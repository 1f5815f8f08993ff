//! `trocar plan`: will each arm reach, keep dexterity and stay clear of
//! the others at its trocar (docs/operating-room.md#planning-a-room).

use std::path::{Path, PathBuf};

use trocar_plan::{Plan, Verdict, arms, plan_room, plot, suggest};
use trocar_runtime::Workspace;

use crate::error::{CliError, CliResult};

/// Arguments of `trocar plan`.
#[derive(Debug, clap::Args)]
pub(crate) struct PlanArgs {
    /// The workspace file.
    file: PathBuf,
    /// One JSON object on stdout: every robot's figures and samples, every
    /// pair, the verdict and its reasons (docs/cli.md#trocar-plan).
    #[arg(long)]
    json: bool,
    /// Write the pictures into DIR: each robot's cone map and a top view
    /// of the room where two arms come closest.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
    /// Search base placements for the robots that fail or warn and print
    /// the change as a workspace diff (the file is not touched).
    #[arg(long)]
    suggest: bool,
    /// With --suggest: write the change into the file (then plan it again).
    #[arg(long, requires = "suggest")]
    write: bool,
}

fn load(file: &Path, src: &str) -> CliResult<Workspace> {
    Workspace::parse(file, src).map_err(|p| CliError(p.to_string()))
}

fn plan_text(file: &Path, src: &str, quiet: bool) -> CliResult<(Plan, Vec<trocar_plan::Arm>)> {
    let ws = load(file, src)?;
    let (arms, skipped) = arms(&ws).map_err(|e| CliError(e.to_string()))?;
    if arms.is_empty() {
        return Err(CliError(format!(
            "{}: no robot to plan: a plan needs a robot with a trocar and an RCM controller ({})",
            file.display(),
            skipped
                .iter()
                .map(|s| format!("{}: {}", s.name, s.why))
                .collect::<Vec<_>>()
                .join("; ")
        )));
    }
    let progress = |line: &str| {
        if !quiet {
            eprintln!("plan: {line}");
        }
    };
    Ok((plan_room(&ws.name, &arms, skipped, &progress), arms))
}

/// `trocar plan FILE [--json] [--plot DIR] [--suggest [--write]]`.
pub(crate) fn run_plan(a: &PlanArgs) -> CliResult {
    let src = std::fs::read_to_string(&a.file)
        .map_err(|e| CliError(format!("cannot read {}: {e}", a.file.display())))?;
    let (plan, arms) = plan_text(&a.file, &src, false)?;
    // With --write, the file's verdict is the one it plans to now.
    let mut verdict = plan.verdict();
    if a.json {
        let mut out = plan.to_json();
        if let Some(dir) = &a.plot {
            let files = plot::write_all(dir, &arms, &plan).map_err(|e| CliError(e.to_string()))?;
            out["plots"] = files.iter().map(|f| f.display().to_string()).collect();
        }
        if a.suggest {
            let s = suggestion(a, &src, &arms, &plan)?;
            verdict = written_verdict(a, &s, verdict);
            out["suggestion"] = s;
        }
        let text = serde_json::to_string_pretty(&out).map_err(|e| CliError(e.to_string()))?;
        println!("{text}");
    } else {
        print_plan(&plan);
        if let Some(dir) = &a.plot {
            for f in plot::write_all(dir, &arms, &plan).map_err(|e| CliError(e.to_string()))? {
                println!("wrote {}", f.display());
            }
        }
        if a.suggest {
            let s = suggestion(a, &src, &arms, &plan)?;
            verdict = written_verdict(a, &s, verdict);
        }
    }
    if verdict == Verdict::Fail {
        return Err(CliError(format!(
            "{}: the room fails its plan{}",
            a.file.display(),
            if a.write {
                " as written by --write"
            } else {
                " (the reasons above)"
            }
        )));
    }
    Ok(())
}

/// The verdict the file has after `--write` (the suggestion's), else
/// `before`.
fn written_verdict(a: &PlanArgs, s: &serde_json::Value, before: Verdict) -> Verdict {
    if !a.write || s["written"] != true {
        return before;
    }
    match s["verdict"].as_str() {
        Some("ok") => Verdict::Ok,
        Some("warn") => Verdict::Warn,
        _ => Verdict::Fail,
    }
}

/// Prints the suggestion (a diff and the new plan's verdict; JSON with
/// `--json`), writes it with `--write`, and returns its JSON.
fn suggestion(
    a: &PlanArgs,
    src: &str,
    arms: &[trocar_plan::Arm],
    plan: &Plan,
) -> CliResult<serde_json::Value> {
    use serde_json::json;
    let progress = |line: &str| eprintln!("suggest: {line}");
    let found = suggest::suggest(arms, plan, &progress);
    if found.is_empty() {
        if !a.json {
            println!(
                "suggest: {}",
                if plan.verdict() == Verdict::Ok {
                    "nothing to change: the room plans ok"
                } else {
                    "no base placement in the search area does better than where the robots stand (each robot's line above says how many reach its trocar); widen plan.area_m, move the trocar or ease the task"
                }
            );
        }
        return Ok(json!({"changes": [], "diff": "", "verdict": plan.verdict()}));
    }
    let new = suggest::apply(src, &found).map_err(|e| CliError(e.to_string()))?;
    let name = a.file.display().to_string();
    let diff = suggest::diff(&name, src, &new);
    let (replanned, _) = plan_text(&a.file, &new, true)?;
    if a.write {
        let tmp = a.file.with_extension("toml.plan-tmp");
        std::fs::write(&tmp, &new)
            .and_then(|()| std::fs::rename(&tmp, &a.file))
            .map_err(|e| CliError(format!("cannot write {name}: {e}")))?;
    }
    if !a.json {
        print!("{diff}");
        println!(
            "suggest: with this change the room plans {}{}",
            replanned.verdict(),
            if a.write {
                format!("; written to {name}")
            } else {
                " (the file is unchanged; --write writes it)".to_string()
            }
        );
        for r in replanned.reasons() {
            println!("  {r}");
        }
    }
    let changes: Vec<_> = found
        .iter()
        .map(|s| json!({"robot": s.robot, "base": s.base, "initial_joints": s.initial_joints}))
        .collect();
    Ok(json!({
        "changes": changes,
        "diff": diff,
        "verdict": replanned.verdict(),
        "reasons": replanned.reasons(),
        "written": a.write,
    }))
}

fn print_plan(plan: &Plan) {
    println!("plan of {}:", plan.workspace);
    for r in &plan.robots {
        let verdict = r.findings.verdict();
        println!(
            "  {} ({} via {}): {verdict}",
            r.name, r.controller.0, r.controller.1
        );
        if r.outcomes.is_empty() {
            println!("    not sampled: it cannot start at its trocar");
        } else {
            let reached = r.outcomes.iter().filter(|o| o.reached).count();
            println!(
                "    reached {reached} of {} samples ({:.1} %); smallest σ_min(N) {:.3e}; smallest joint margin {:.3} ({}); worst RCM error {:.3} mm",
                r.outcomes.len(),
                (r.reachable_fraction * 1000.0).floor() / 10.0,
                r.min_sigma.value,
                r.min_joint_margin.0.value,
                r.min_joint_margin.1,
                r.max_rcm_error.value * 1e3
            );
        }
    }
    for s in &plan.skipped {
        println!("  {}: not planned ({})", s.name, s.why);
    }
    for p in &plan.pairs {
        println!(
            "  {} – {}: bodies {:.0} mm apart at the closest{}",
            p.a,
            p.b,
            p.bodies.distance_m * 1e3,
            p.shafts.as_ref().map_or(String::new(), |s| format!(
                ", shafts {:.1} mm (margin {:.0} mm)",
                s.distance_m * 1e3,
                p.shaft_margin_m * 1e3
            ))
        );
    }
    println!(
        "verdict: {} ({} control steps in {:.2} s)",
        plan.verdict(),
        plan.steps(),
        plan.time_s
    );
    for r in plan.reasons() {
        println!("  {r}");
    }
}
