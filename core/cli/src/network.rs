//! Zenoh from the command line: how a process reaches the others and with
//! which credential (`--secure DIR`, or `--insecure`), `trocar safety`
//! (orders with acknowledgement), `trocar router`, and `trocar secure`.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use trocar_runtime::security::OPERATOR;

use crate::error::{CliError, CliResult};

/// How to reach the other Zenoh nodes, and as whom.
#[derive(Debug, clap::Args)]
pub(crate) struct ZenohArgs {
    /// Zenoh: listen on this endpoint (repeatable), e.g. quic/0.0.0.0:7447.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Zenoh: connect to this endpoint (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Zenoh: a JSON5 configuration file (QoS, anything else), applied first.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Zenoh: peer (default) or client (through a router).
    #[arg(long, value_enum, default_value = "peer")]
    mode: ZenohMode,
    /// Zenoh: find peers by multicast scouting.
    #[arg(long)]
    multicast: bool,
    /// The credentials `trocar secure init` made: mutual TLS, and the
    /// workspace's access control (default: the workspace's [security] dir).
    #[arg(long, value_name = "DIR")]
    secure: Option<PathBuf>,
    /// Which credential to present (default: the node run, or `operator`
    /// for `trocar safety`).
    #[arg(long = "as", value_name = "NAME")]
    identity: Option<String>,
    /// Run without authentication or access control (loopback try-outs
    /// only: anyone who reaches the session can order the supervisors).
    #[arg(long)]
    insecure: bool,
}

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ZenohMode {
    /// Peer to peer.
    Peer,
    /// Through a router.
    Client,
}

/// The warning every insecure start prints.
const INSECURE: &str = "warning: --insecure: this Zenoh session is neither authenticated nor access-controlled; any process that reaches it can read the run and order its robots' supervisors (use `trocar secure init` and --secure DIR off loopback)";

impl ZenohArgs {
    /// Whether any Zenoh option is given (they need `--bus zenoh`).
    pub(crate) fn given(&self) -> bool {
        !self.listen.is_empty()
            || !self.connect.is_empty()
            || self.zenoh_config.is_some()
            || self.secure.is_some()
            || self.identity.is_some()
            || self.insecure
    }

    /// The session options: secure with `dir` (or `--secure`) as
    /// `identity` (or `--as`), enforcing `acl` when given; or, with
    /// `--insecure`, plain (after a warning).
    ///
    /// # Errors
    /// Neither credentials nor `--insecure`; both; no identity.
    pub(crate) fn options(
        &self,
        dir: Option<&std::path::Path>,
        identity: Option<&str>,
        acl: Option<serde_json::Value>,
    ) -> CliResult<trocar_zenoh::Options> {
        let dir = self.secure.as_deref().or(dir);
        let tls = match (dir, self.insecure) {
            (Some(d), true) => {
                return Err(CliError(format!(
                    "--insecure and credentials ({}) both given: choose one (--secure uses them)",
                    d.display()
                )));
            }
            (None, false) => {
                return Err(CliError(
                    "a Zenoh session needs credentials: make them with `trocar secure init WORKSPACE --out DIR`, then give --secure DIR (or [security] dir in the workspace); --insecure for a loopback try-out"
                        .into(),
                ));
            }
            (None, true) => {
                eprintln!("{INSECURE}");
                None
            }
            (Some(d), false) => {
                let identity = self.identity.as_deref().or(identity).ok_or_else(|| {
                    CliError(
                        "which credential? give --as NAME (a node of the workspace, or operator)"
                            .into(),
                    )
                })?;
                Some(trocar_zenoh::security::Tls {
                    dir: d.to_path_buf(),
                    identity: identity.to_string(),
                })
            }
        };
        let acl = if tls.is_some() { acl } else { None };
        Ok(trocar_zenoh::Options {
            mode: match self.mode {
                ZenohMode::Peer => trocar_zenoh::Mode::Peer,
                ZenohMode::Client => trocar_zenoh::Mode::Client,
            },
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            config_file: self.zenoh_config.clone(),
            multicast: self.multicast,
            tls,
            acl,
        })
    }
}

/// Arguments of `trocar router`.
#[derive(Debug, clap::Args)]
pub(crate) struct RouterArgs {
    /// Listen on this endpoint (repeatable); default tcp/0.0.0.0:7447.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Connect to other routers (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// A Zenoh JSON5 configuration file (give TLS and access control here).
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Route without a configuration file: plain TCP, no access control.
    #[arg(long)]
    insecure: bool,
}

/// Arguments of `trocar safety`.
#[derive(Debug, clap::Args)]
pub(crate) struct SafetyArgs {
    /// engage, hold, reset or estop.
    action: String,
    /// The workspace's name (its `name`, not the file).
    #[arg(long, value_name = "NAME")]
    workspace: String,
    /// The robot (default: every robot).
    #[arg(long, value_name = "ROBOT", default_value = "")]
    robot: String,
    /// How long to wait for the supervisors' acknowledgement, s.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    timeout: f64,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Sends one order and waits for the supervisors' acknowledgements
/// (`supervisor/ack`): exits non-zero when one refused it or none answered
/// within `--timeout`.
pub(crate) fn run_safety(a: &SafetyArgs) -> CliResult {
    use trocar_msg::Message as _;
    let action = trocar_msg::SafetyAction::from_name(&a.action).ok_or_else(|| {
        CliError(format!(
            "action `{}`: write engage, hold, reset or estop",
            a.action
        ))
    })?;
    if !(a.timeout.is_finite() && a.timeout > 0.0 && a.timeout <= 600.0) {
        return Err(CliError(format!(
            "--timeout {}: a number of seconds, more than 0 and at most 600",
            a.timeout
        )));
    }
    let opts = a.zenoh.options(None, Some(OPERATOR), None)?;
    let identity = opts
        .tls
        .as_ref()
        .map_or_else(|| "trocar-safety".to_string(), |t| t.identity.clone());
    let session = trocar_zenoh::open(&opts).map_err(|e| CliError(e.to_string()))?;
    // E-stop and hold on the key every member may use; the others on the
    // operators' key.
    let port = if matches!(
        action,
        trocar_msg::SafetyAction::EStop | trocar_msg::SafetyAction::Hold
    ) {
        "estop"
    } else {
        "command"
    };
    let key = format!("trocar/{}/supervisor/{port}", a.workspace);
    // Which order an acknowledgement answers: ours has a source of its own.
    let epoch = trocar_runtime::net::wall_ns();
    let source = format!("trocar safety ({identity}) #{epoch:x}");
    let acks = trocar_zenoh::subscribe(&session, &format!("trocar/{}/supervisor/ack", a.workspace))
        .map_err(|e| CliError(e.to_string()))?;
    let msg = trocar_msg::SafetyCommand {
        time_ns: 0,
        action,
        robot: a.robot.clone(),
        source: source.clone(),
    };
    let envelope = trocar_msg::Envelope {
        node: identity.clone(),
        instance: "trocar-safety".into(),
        epoch_ns: epoch,
        seq: 1,
        sent_ns: trocar_runtime::net::wall_ns(),
    };
    trocar_zenoh::put_when_matched(
        &session,
        &key,
        &msg.encode(),
        &envelope,
        Duration::from_secs(5),
    )
    .map_err(|e| CliError(e.to_string()))?;
    let target = if a.robot.is_empty() {
        "every robot".to_string()
    } else {
        format!("`{}`", a.robot)
    };
    println!("{key}: {} sent to {target} as `{identity}`", action.name());
    let deadline = Instant::now() + Duration::from_secs_f64(a.timeout);
    let mut done = Vec::new();
    let mut refused = Vec::new();
    while let Some(left) = deadline.checked_duration_since(Instant::now()) {
        let Ok(bytes) = acks.recv_timeout(left) else {
            break;
        };
        let Ok(e) = trocar_msg::Event::decode(&bytes) else {
            continue;
        };
        if e.source != source {
            continue;
        }
        println!("    {}", e.text);
        if e.kind == trocar_msg::EventKind::Info {
            done.push(e.text);
        } else {
            refused.push(e.text);
        }
        // One robot asked for and it answered: no need to wait longer.
        if !a.robot.is_empty() {
            break;
        }
    }
    if !refused.is_empty() {
        return Err(CliError(format!(
            "{} refused: {}",
            action.name(),
            refused.join("; ")
        )));
    }
    if done.is_empty() {
        return Err(CliError(format!(
            "no supervisor acknowledged the {} within {:.1} s: the order was refused by the access control (is `{identity}` allowed to give it? engage and reset need an operator's credential), or no supervisor of workspace `{}` is reachable",
            action.name(),
            a.timeout,
            a.workspace
        )));
    }
    Ok(())
}

/// Runs a router in this process until a signal.
pub(crate) fn run_router(a: &RouterArgs) -> CliResult {
    if a.zenoh_config.is_none() && !a.insecure {
        return Err(CliError(
            "a router without a --zenoh-config routes anyone's traffic: give one with TLS and access control, or --insecure for a loopback try-out"
                .into(),
        ));
    }
    if a.insecure {
        eprintln!("{INSECURE}");
    }
    let opts = trocar_zenoh::Options {
        mode: trocar_zenoh::Mode::Router,
        listen: if a.listen.is_empty() {
            vec!["tcp/0.0.0.0:7447".into()]
        } else {
            a.listen.clone()
        },
        connect: a.connect.clone(),
        config_file: a.zenoh_config.clone(),
        multicast: false,
        tls: None,
        acl: None,
    };
    let session = trocar_zenoh::open(&opts).map_err(|e| CliError(e.to_string()))?;
    println!(
        "zenoh router {} listening on {}; Ctrl-C to stop",
        session.zid(),
        opts.listen.join(", ")
    );
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, std::sync::Arc::clone(&stop))
            .map_err(|e| CliError(format!("cannot install the signal handler: {e}")))?;
    }
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(100));
    }
    println!("router stopped");
    Ok(())
}

/// `trocar secure …`.
#[derive(Debug, clap::Subcommand)]
pub(crate) enum SecureCommand {
    /// Make a workspace CA and one credential per node, plus `operator`.
    Init {
        /// The workspace file.
        file: PathBuf,
        /// Where the credentials go (created; nothing is overwritten).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Print the Zenoh access control generated from the workspace's graph.
    Acl {
        /// The workspace file.
        file: PathBuf,
    },
}

pub(crate) fn run_secure(c: &SecureCommand) -> CliResult {
    match c {
        SecureCommand::Init { file, out } => {
            let checked = crate::inspect::load_checked(file)?;
            let made =
                trocar_zenoh::security::init(&checked, out).map_err(|e| CliError(e.to_string()))?;
            println!(
                "{}: CA {} (its key {} signs new credentials: keep it off the OR network)",
                checked.workspace.name,
                made.ca.display(),
                made.ca_key.display()
            );
            for (name, cert, key) in &made.issued {
                println!(
                    "    {name:<12} {} + {} (key readable by its owner only)",
                    cert.display(),
                    key.display()
                );
            }
            println!(
                "copy ca.pem and each node's own pair to its machine; run every node with --secure DIR"
            );
            Ok(())
        }
        SecureCommand::Acl { file } => {
            let checked = crate::inspect::load_checked(file)?;
            let acl = trocar_zenoh::security::acl(&checked).map_err(|e| CliError(e.to_string()))?;
            println!(
                "{}",
                serde_json::to_string_pretty(&acl).map_err(|e| CliError(e.to_string()))?
            );
            Ok(())
        }
    }
}
