//! `trocar check`, `trocar graph`, `trocar plugins`: what a workspace is,
//! without running it.

use std::path::{Path, PathBuf};

use trocar_runtime::{Workspace, check, discover, plugin_search_path};

use crate::error::{CliError, CliResult};

/// Arguments of `trocar check`.
#[derive(Debug, clap::Args)]
pub(crate) struct CheckArgs {
    /// The workspace file.
    file: PathBuf,
    /// Also create (and destroy) every instance: configuration errors the
    /// plugins find (NaN gains, missing files, unknown keys) show here,
    /// each with the line of the key at fault.
    #[arg(long)]
    create: bool,
    /// One JSON object: valid or not, every problem with file, line,
    /// column and message (docs/cli.md).
    #[arg(long)]
    json: bool,
}

/// Arguments of `trocar graph`.
#[derive(Debug, clap::Args)]
pub(crate) struct GraphArgs {
    /// The workspace file.
    file: PathBuf,
    /// One JSON object: nodes, edges, order.
    #[arg(long, conflicts_with = "dot")]
    json: bool,
    /// Graphviz DOT (render with `dot -Tpng`).
    #[arg(long)]
    dot: bool,
}

/// Arguments of `trocar plugins`.
#[derive(Debug, clap::Args)]
pub(crate) struct PluginsArgs {
    /// Also search this directory.
    #[arg(long, value_name = "DIR")]
    dir: Vec<PathBuf>,
    /// Print the configuration keys plugin NAME declares (name, type,
    /// default, unit, description) instead of the list.
    #[arg(long, value_name = "NAME")]
    config: Option<String>,
    /// One JSON object: the search path, each plugin with its version,
    /// kind, ABI, ports and declared keys, and what was refused.
    #[arg(long)]
    json: bool,
}

pub(crate) fn load_checked(file: &Path) -> CliResult<trocar_runtime::Checked> {
    let ws = Workspace::load(file).map_err(|p| CliError(p.to_string()))?;
    check(ws).map_err(|p| CliError(p.to_string()))
}

/// FMU instances (`driver-fmu`, `fmu`), checked as far as possible
/// without stepping: the FMU
/// opened and loaded, its binding resolved against the model description,
/// and one instance made, initialised and freed (a wrong guid or missing
/// resources show here). Only the instances marked in `local` (all when
/// it is empty). Returns one summary line per FMU instance.
pub(crate) fn check_fmus(ws: &Workspace, local: &[bool]) -> CliResult<Vec<String>> {
    let mut lines = Vec::new();
    let mut problems = Vec::new();
    let dir = ws.path.parent().unwrap_or(Path::new("."));
    let period = 1.0 / ws.rate_hz;
    let summary = |l: &trocar_fmi::binding::Loaded| {
        format!(
            "FMU \"{}\" (FMI {}), {} step(s) per cycle: instantiated and initialised, bindings match",
            l.fmu().model.model_name,
            l.fmu().model.fmi_version.as_str(),
            l.substeps()
        )
    };
    for inst in ws
        .instances
        .iter()
        .zip(local.iter().chain(std::iter::repeat(&true)))
        .filter(|(i, here)| **here && (i.plugin == "driver-fmu" || i.plugin == "fmu"))
        .map(|(i, _)| i)
    {
        let config = toml::Value::Table(inst.config.clone());
        let bad_config = |e: toml::de::Error| format!("configuration: {}", e.message());
        let result = (|| -> Result<String, String> {
            if inst.plugin == "fmu" {
                let binding: trocar_fmi::binding::ModelBinding =
                    config.try_into().map_err(bad_config)?;
                let model = binding.resolve(dir, period)?;
                let line = summary(model.loaded());
                model.start(&inst.name).map_err(|e| e.to_string())?;
                return Ok(line);
            }
            let binding: trocar_fmi::binding::DriverBinding =
                config.try_into().map_err(bad_config)?;
            let robot = inst
                .robot
                .as_ref()
                .and_then(|r| ws.robots.iter().find(|x| &x.name == r))
                .ok_or("driver-fmu needs a robot: set `robot = \"<name>\"` on the instance")?;
            let chain = trocar_kinematics::load_robot(
                &robot.model,
                robot.base_link.as_deref(),
                robot.tip_link.as_deref(),
            )
            .map_err(|e| e.to_string())?;
            let driver = binding.resolve(dir, chain.dof(), period, &robot.initial_joints)?;
            let line = summary(driver.loaded());
            driver
                .start(&inst.name)
                .map_err(|e| e.to_string())?
                .check_start(&robot.initial_joints)?;
            Ok(line)
        })();
        match result {
            Ok(l) => lines.push(format!("  {:<20} {l}", inst.name)),
            Err(e) => problems.push(trocar_runtime::Problem {
                file: ws.path.clone(),
                at: Some(inst.at),
                message: format!("instance `{}` ({}): {e}", inst.name, inst.plugin),
            }),
        }
    }
    if problems.is_empty() {
        Ok(lines)
    } else {
        Err(CliError(trocar_runtime::Problems(problems).to_string()))
    }
}

pub(crate) fn run_check(a: &CheckArgs) -> CliResult {
    if a.json {
        return check_json(a);
    }
    let c = load_checked(&a.file)?;
    let ws = &c.workspace;
    let fmu_lines = check_fmus(ws, &[])?;
    println!(
        "{}: workspace `{}` is valid: {} robots, {} instances, {} bindings, {:?} clock at {} Hz",
        a.file.display(),
        ws.name,
        ws.robots.len(),
        ws.instances.len(),
        ws.bindings.len(),
        ws.clock,
        ws.rate_hz
    );
    for (inst, lib) in ws.instances.iter().zip(&c.libraries) {
        let info = lib.info();
        println!(
            "  {:<20} {} {} ({})",
            inst.name,
            info.name,
            info.version,
            info.path.display()
        );
    }
    for l in &fmu_lines {
        println!("{l}");
    }
    println!(
        "  graph: {} nodes, {} edges; schedule: {}",
        c.graph.nodes.len(),
        c.graph.edges.len(),
        c.graph.order_names().join(" → ")
    );
    for (at, text) in &c.rewired {
        println!(
            "  line {}: {text} (actuator commands go through the supervisor)",
            at.line
        );
    }
    for (robot, params) in &c.safety {
        let guarded = c.guards.iter().find(|g| &g.robot == robot);
        println!(
            "  safety of `{robot}`{}:",
            guarded.map_or_else(
                || " (no driver: nothing to guard)".to_string(),
                |g| format!(
                    " (supervisor between {} and {})",
                    g.command_key, ws.instances[g.driver].name
                )
            )
        );
        for line in params.to_string().lines() {
            println!("    {line}");
        }
        if let Some(g) = guarded {
            println!("    watched for staleness: {}", g.sources.join(", "));
        }
    }
    if a.create {
        create_all(c)?;
    }
    Ok(())
}

/// `trocar check --json`: the workspace's summary, or every problem; the
/// exit status says which, as without `--json`.
fn check_json(a: &CheckArgs) -> CliResult {
    use serde_json::{Value, json};
    let file = a.file.display().to_string();
    let problems = |e: trocar_runtime::Error| -> Vec<Value> {
        match e {
            trocar_runtime::Error::Workspace(p) => p.0.iter().map(problem_json).collect(),
            other => vec![json!({"file": file, "line": null, "column": null,
                                 "message": other.to_string()})],
        }
    };
    let checked = Workspace::load(&a.file)
        .map_err(|p| p.0.iter().map(problem_json).collect::<Vec<_>>())
        .and_then(|ws| check(ws).map_err(problems));
    let result = checked.and_then(|c| {
        let ws = &c.workspace;
        check_fmus(ws, &[]).map_err(|e| {
            vec![json!({"file": file, "line": null, "column": null, "message": e.0})]
        })?;
        let summary = json!({
            "file": file,
            "valid": true,
            "workspace": ws.name,
            "clock": format!("{:?}", ws.clock).to_lowercase(),
            "rate_hz": ws.rate_hz,
            "robots": c.robots,
            "instances": ws.instances.iter().zip(&c.libraries).map(|(i, l)| {
                let info = l.info();
                json!({"name": i.name, "plugin": i.plugin, "version": info.version,
                       "library": info.path.display().to_string()})
            }).collect::<Vec<_>>(),
            "bindings": ws.bindings.len(),
            "graph": {"nodes": c.graph.nodes.len(), "edges": c.graph.edges.len(),
                      "schedule": c.graph.order_names()},
            "created": a.create,
            "problems": [],
        });
        if a.create {
            create_each(c).map_err(problems)?;
        }
        Ok(summary)
    });
    let (out, bad) = match result {
        Ok(summary) => (summary, 0),
        Err(p) => {
            let n = p.len();
            (json!({"file": file, "valid": false, "problems": p}), n)
        }
    };
    let text = serde_json::to_string_pretty(&out).map_err(|e| CliError(e.to_string()))?;
    println!("{text}");
    if bad > 0 {
        return Err(CliError(format!(
            "{file}: {bad} problem(s), listed as JSON on stdout"
        )));
    }
    Ok(())
}

/// One problem as `check --json` lists it.
fn problem_json(p: &trocar_runtime::Problem) -> serde_json::Value {
    serde_json::json!({
        "file": p.file.display().to_string(),
        "line": p.at.map(|l| l.line),
        "column": p.at.map(|l| l.column),
        "message": p.message,
    })
}

pub(crate) fn run_plugins(a: &PluginsArgs) -> CliResult {
    let dirs = plugin_search_path(&a.dir);
    if a.json {
        return plugins_json(a, &dirs);
    }
    println!(
        "search path: {}",
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(":")
    );
    if let Some(name) = &a.config {
        return print_config(name, &dirs);
    }
    for d in &a.dir {
        if !d.is_dir() {
            println!("{}: not a directory", d.display());
        }
        for (path, name) in trocar_runtime::shared_libraries(d) {
            if !trocar_runtime::is_plugin_file_name(&name) {
                println!(
                    "skipped {}: not named libtrocar_plugin_<name>.so, so no workspace can load it by name",
                    path.display()
                );
            }
        }
    }
    let found = discover(&dirs);
    if found.is_empty() {
        println!("no plugins found; build them with: cargo build --release --workspace");
    }
    for f in found {
        match f {
            Ok(info) => {
                let kind = trocar_plugin_api::Kind::from_raw(info.kind)
                    .map_or("?", trocar_plugin_api::Kind::name);
                println!(
                    "{} {} ({kind}, ABI {}.{}) — {}",
                    info.name,
                    info.version,
                    info.abi.0,
                    info.abi.1,
                    info.path.display()
                );
                match &info.config {
                    Some(keys) => println!(
                        "    config: {} key(s) declared (trocar plugins --config {})",
                        keys.len(),
                        info.name
                    ),
                    None => println!("    config: not declared (the plugin checks it)"),
                }
                for p in &info.ports {
                    let t = if p.msg_type == trocar_plugin_api::raw::MSG_ANY {
                        "any"
                    } else {
                        trocar_msg::type_name(p.msg_type)
                    };
                    println!(
                        "    {:<6} {:<18} {t}",
                        if p.input { "input" } else { "output" },
                        p.name
                    );
                }
            }
            Err(e) => println!("refused: {e}"),
        }
    }
    Ok(())
}

/// `trocar plugins --json` (with `--config NAME`: that plugin only).
fn plugins_json(a: &PluginsArgs, dirs: &[PathBuf]) -> CliResult {
    use serde_json::json;
    let plugin = |info: &trocar_runtime::PluginInfo| {
        let kind =
            trocar_plugin_api::Kind::from_raw(info.kind).map_or("?", trocar_plugin_api::Kind::name);
        let ports: Vec<_> = info
            .ports
            .iter()
            .map(|p| {
                let ty = if p.msg_type == trocar_plugin_api::raw::MSG_ANY {
                    "any"
                } else {
                    trocar_msg::type_name(p.msg_type)
                };
                json!({"name": p.name, "direction": if p.input { "input" } else { "output" }, "type": ty})
            })
            .collect();
        let config = info.config.as_ref().map(|keys| {
            keys.iter()
                .map(|k| {
                    json!({"name": k.name, "type": k.value_type.name(),
                           "required": k.required, "default": k.default, "unit": k.unit, "doc": k.doc})
                })
                .collect::<Vec<_>>()
        });
        json!({"name": info.name, "version": info.version, "kind": kind,
               "abi": [info.abi.0, info.abi.1], "path": info.path.display().to_string(),
               "ports": ports, "config": config})
    };
    let (mut plugins, mut refused) = (Vec::new(), Vec::new());
    if let Some(name) = &a.config {
        let path = trocar_runtime::find_plugin(name, dirs)
            .ok_or_else(|| CliError(trocar_runtime::not_found_message(name, dirs)))?;
        let lib =
            trocar_runtime::PluginLibrary::load(&path).map_err(|e| CliError(e.to_string()))?;
        plugins.push(plugin(lib.info()));
    } else {
        for f in discover(dirs) {
            match f {
                Ok(info) => plugins.push(plugin(&info)),
                Err(e) => refused.push(e.to_string()),
            }
        }
    }
    let out = json!({
        "search_path": dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>(),
        "plugins": plugins,
        "refused": refused,
    });
    let text = serde_json::to_string_pretty(&out).map_err(|e| CliError(e.to_string()))?;
    println!("{text}");
    Ok(())
}

/// `trocar plugins --config NAME`: the declared keys of one plugin.
fn print_config(name: &str, dirs: &[PathBuf]) -> CliResult {
    let path = trocar_runtime::find_plugin(name, dirs)
        .ok_or_else(|| CliError(trocar_runtime::not_found_message(name, dirs)))?;
    let lib = trocar_runtime::PluginLibrary::load(&path).map_err(|e| CliError(e.to_string()))?;
    let info = lib.info();
    println!("{} {} — {}", info.name, info.version, info.path.display());
    match &info.config {
        None => println!(
            "declares no configuration keys (ABI {}.{}): it checks its configuration itself",
            info.abi.0, info.abi.1
        ),
        Some(keys) if keys.is_empty() => println!("takes no configuration keys"),
        Some(keys) => print!("{}", trocar_plugin_api::declared::table(keys)),
    }
    Ok(())
}

/// Creates every instance of `c` in a scratch run directory and destroys
/// them again.
fn create_all(c: trocar_runtime::Checked) -> CliResult {
    let file = c.workspace.path.clone();
    let n = create_each(c).map_err(|e| CliError(e.to_string()))?;
    println!(
        "{}: every instance created and destroyed ({n})",
        file.display()
    );
    Ok(())
}

/// Creates every instance of `c` in a scratch run directory, then
/// destroys them (each plugin's destroy runs once); how many.
fn create_each(c: trocar_runtime::Checked) -> Result<usize, trocar_runtime::Error> {
    let scratch = std::env::temp_dir().join(format!("trocar-check-create-{}", std::process::id()));
    let n = c.workspace.instances.len();
    let result = trocar_runtime::prepare(c, &scratch);
    let _ = std::fs::remove_dir_all(&scratch);
    drop(result?);
    Ok(n)
}

pub(crate) fn run_graph(a: &GraphArgs) -> CliResult {
    let c = load_checked(&a.file)?;
    let g = &c.graph;
    if a.json {
        println!("{}", g.to_json());
        return Ok(());
    }
    if a.dot {
        print!("{}", g.to_dot(&c.workspace.name));
        return Ok(());
    }
    println!(
        "{}: workspace `{}`: {} nodes, {} edges",
        a.file.display(),
        c.workspace.name,
        g.nodes.len(),
        g.edges.len()
    );
    println!("schedule (each cycle, in this order):");
    for (k, &i) in g.order.iter().enumerate() {
        let n = &g.nodes[i];
        println!(
            "  {:>2}. {:<28} {:<22} {}{}",
            k + 1,
            n.name,
            n.plugin,
            n.kind.name(),
            n.robot
                .as_deref()
                .map_or_else(String::new, |r| format!(", robot {r}"))
        );
    }
    println!("edges (~ : feedback, read the previous cycle):");
    for e in &g.edges {
        println!(
            "  {} {} → {}  {}",
            if e.feedback { "~" } else { " " },
            g.endpoint(&e.from),
            g.endpoint(&e.to),
            trocar_runtime::graph::type_label(e.msg_type)
        );
    }
    Ok(())
}
