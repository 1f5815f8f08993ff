#![doc = include_str!("../README.md")]

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::{Duration, Instant};

use trocar_runtime::distributed::{Incoming, NodePlan, Remote};
use zenoh::Wait;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::SampleKind;

pub mod security;

/// Why the Zenoh bus could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The Zenoh configuration (file or option) is invalid.
    #[error("zenoh configuration: {0}")]
    Config(String),
    /// The session could not be opened (an endpoint in use, unreachable…).
    #[error("cannot open the zenoh session: {0}")]
    Open(String),
    /// A publisher, subscriber or token could not be declared.
    #[error("zenoh: cannot declare {what}: {message}")]
    Declare {
        /// What was declared.
        what: String,
        /// Zenoh's reason.
        message: String,
    },
    /// Credentials missing or unusable, or a run that is not secure.
    #[error("security: {0}")]
    Security(String),
    /// Some nodes did not appear in time.
    #[error(
        "nodes {missing:?} did not appear within {waited_s:.0} s; start them (trocar run FILE --node NAME) with endpoints that reach this one, or raise --wait"
    )]
    NodesMissing {
        /// The nodes never seen.
        missing: Vec<String>,
        /// How long we waited, s.
        waited_s: f64,
    },
}

/// Peer or client.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Talk to other peers directly (the default).
    #[default]
    Peer,
    /// Talk through a router.
    Client,
    /// Be a router (`trocar router`).
    Router,
}

/// How to open the session.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Peer, client or router.
    pub mode: Mode,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// A Zenoh JSON5 configuration file, applied first (TLS, access
    /// control, QoS…); the options above override its fields.
    pub config_file: Option<PathBuf>,
    /// Multicast scouting (off unless asked for: explicit endpoints are
    /// predictable, and tests must not find each other by accident).
    pub multicast: bool,
    /// Mutual TLS with this credential (`None`: whatever the file says,
    /// plain TCP by default — an insecure run).
    pub tls: Option<security::Tls>,
    /// The access control to enforce (with `tls`), from
    /// [`security::acl`].
    pub acl: Option<serde_json::Value>,
}

fn json_list(v: &[String]) -> String {
    let items: Vec<String> = v.iter().map(|e| format!("{e:?}")).collect();
    format!("[{}]", items.join(","))
}

/// The Zenoh configuration for `opts`.
///
/// # Errors
/// [`Error::Config`] for an unreadable file or a refused value.
pub fn config(opts: &Options) -> Result<zenoh::Config, Error> {
    let mut c = match &opts.config_file {
        Some(f) => zenoh::Config::from_file(f)
            .map_err(|e| Error::Config(format!("{}: {e}", f.display())))?,
        None => zenoh::Config::default(),
    };
    let set = |c: &mut zenoh::Config, k: &str, v: &str| {
        c.insert_json5(k, v)
            .map_err(|e| Error::Config(format!("{k} = {v}: {e}")))
    };
    let mode = match opts.mode {
        Mode::Peer => "\"peer\"",
        Mode::Client => "\"client\"",
        Mode::Router => "\"router\"",
    };
    set(&mut c, "mode", mode)?;
    if !opts.listen.is_empty() {
        set(&mut c, "listen/endpoints", &json_list(&opts.listen))?;
    }
    if !opts.connect.is_empty() {
        set(&mut c, "connect/endpoints", &json_list(&opts.connect))?;
    }
    if let Some(tls) = &opts.tls {
        let endpoints: Vec<String> = opts.listen.iter().chain(&opts.connect).cloned().collect();
        security::apply(&mut c, tls, opts.acl.as_ref(), &endpoints)?;
        if opts.listen.is_empty() {
            // Not Zenoh's default plain-TCP listener.
            set(&mut c, "listen/endpoints", "[]")?;
        }
    }
    if opts.config_file.is_none() || opts.multicast {
        set(
            &mut c,
            "scouting/multicast/enabled",
            if opts.multicast { "true" } else { "false" },
        )?;
    }
    Ok(c)
}

/// Opens a Zenoh session.
///
/// # Errors
/// [`Error::Config`] or [`Error::Open`].
pub fn open(opts: &Options) -> Result<zenoh::Session, Error> {
    let c = config(opts)?;
    zenoh::open(c)
        .wait()
        .map_err(|e| Error::Open(e.to_string()))
}

/// Publishes `bytes` once on `key` as soon as a subscriber is known to
/// the session (a supervisor's order must not be lost to discovery), or
/// fails after `timeout`.
///
/// # Errors
/// [`Error::Declare`] when nobody subscribes in time or the put fails.
pub fn put_when_matched(
    session: &zenoh::Session,
    key: &str,
    bytes: &[u8],
    envelope: &trocar_msg::Envelope,
    timeout: Duration,
) -> Result<(), Error> {
    let p = session
        .declare_publisher(key.to_string())
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .express(true)
        .wait()
        .map_err(|e| declare_err(key, e))?;
    let start = Instant::now();
    loop {
        let matched = p
            .matching_status()
            .wait()
            .map(|m| m.matching())
            .unwrap_or(false);
        if matched {
            break;
        }
        if start.elapsed() >= timeout {
            return Err(Error::Declare {
                what: key.to_string(),
                message: format!(
                    "no subscriber within {:.0} s: is the workspace running, and are the endpoints right?",
                    timeout.as_secs_f64()
                ),
            });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    p.put(bytes.to_vec())
        .attachment(envelope.encode())
        .wait()
        .map_err(|e| declare_err(key, e))?;
    // Let the message leave before the session closes.
    std::thread::sleep(Duration::from_millis(100));
    Ok(())
}

/// The payloads published on a key, as they arrive.
#[derive(Debug)]
pub struct Listener {
    rx: Receiver<Vec<u8>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Listener {
    /// The next payload, or `Err` after `timeout`.
    ///
    /// # Errors
    /// When nothing arrives within `timeout`.
    pub fn recv_timeout(
        &self,
        timeout: Duration,
    ) -> Result<Vec<u8>, std::sync::mpsc::RecvTimeoutError> {
        self.rx.recv_timeout(timeout)
    }
}

/// Subscribes to `key`.
///
/// # Errors
/// [`Error::Declare`].
pub fn subscribe(session: &zenoh::Session, key: &str) -> Result<Listener, Error> {
    let (tx, rx) = channel();
    let s = session
        .declare_subscriber(key.to_string())
        .callback(move |sample| {
            let _ = tx.send(sample.payload().to_bytes().into_owned());
        })
        .wait()
        .map_err(|e| declare_err(key, e))?;
    Ok(Listener { rx, _subscriber: s })
}

/// A TCP port on loopback that was free a moment ago, for test and bench
/// endpoints, below the kernel's ephemeral range (32768 and up on Linux):
/// a port the kernel hands out could meanwhile be taken by one of the
/// nodes' own outgoing connections. Spread by process id, so concurrent
/// processes rarely pick the same one.
#[must_use]
pub fn free_loopback_port() -> u16 {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let seed = std::process::id().wrapping_mul(7919);
    for _ in 0..10_000 {
        let k = NEXT.fetch_add(1, Ordering::Relaxed);
        let port = 20_000 + (seed.wrapping_add(k.wrapping_mul(104_729)) % 12_000);
        if let Ok(port) = u16::try_from(port)
            && std::net::TcpListener::bind(("127.0.0.1", port)).is_ok()
        {
            return port;
        }
    }
    // Everything in the range is taken: let the kernel choose.
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_or(0, |a| a.port())
}

/// The liveliness token key of node `node` of workspace `ws`.
#[must_use]
pub fn node_token(ws: &str, node: &str) -> String {
    format!("trocar/{ws}/_nodes/{node}")
}

/// The liveliness token key of instance `instance` of workspace `ws`.
#[must_use]
pub fn instance_token(ws: &str, instance: &str) -> String {
    format!("trocar/{ws}/{instance}/_alive")
}

/// The workspace's ports on Zenoh, for one process: publishers for its
/// keys, subscribers for the keys it needs, liveliness tokens for its nodes
/// and instances, and a liveliness watch on the instances its supervisors
/// depend on.
pub struct ZenohBus {
    session: zenoh::Session,
    publishers: HashMap<String, Publisher<'static>>,
    rx: Receiver<Incoming>,
    live_rx: Receiver<(String, bool)>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _tokens: Vec<zenoh::liveliness::LivelinessToken>,
    /// Publications that failed (counted, never fatal).
    pub failed_puts: u64,
}

impl std::fmt::Debug for ZenohBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohBus")
            .field("publishers", &self.publishers.len())
            .field("failed_puts", &self.failed_puts)
            .finish_non_exhaustive()
    }
}

fn declare_err(what: &str, e: impl std::fmt::Display) -> Error {
    Error::Declare {
        what: what.to_string(),
        message: e.to_string(),
    }
}

impl ZenohBus {
    /// Declares everything `plan` needs on `session`.
    ///
    /// Control data (commands, states) is published express (not batched),
    /// at real-time priority, dropping rather than blocking when congested:
    /// a late command is worth less than the next one, and the supervisor's
    /// stale watchdog covers a gap.
    ///
    /// # Errors
    /// [`Error::Declare`].
    pub fn new(session: zenoh::Session, plan: &NodePlan) -> Result<Self, Error> {
        let mut publishers = HashMap::new();
        for key in &plan.publish {
            let p = session
                .declare_publisher(key.clone())
                .congestion_control(CongestionControl::Drop)
                .priority(Priority::RealTime)
                .express(true)
                .wait()
                .map_err(|e| declare_err(key, e))?;
            publishers.insert(key.clone(), p);
        }
        let (tx, rx) = channel();
        let mut subscribers = Vec::new();
        for (key, _) in &plan.subscribe {
            let tx: Sender<Incoming> = tx.clone();
            let s = session
                .declare_subscriber(key.clone())
                .callback(move |sample| {
                    let _ = tx.send(Incoming {
                        key: sample.key_expr().as_str().to_string(),
                        bytes: sample.payload().to_bytes().into_owned(),
                        envelope: sample.attachment().map(|a| a.to_bytes().into_owned()),
                    });
                })
                .wait()
                .map_err(|e| declare_err(key, e))?;
            subscribers.push(s);
        }
        let mut tokens = Vec::new();
        let keys = plan
            .nodes
            .iter()
            .map(|n| node_token(&plan.workspace, n))
            .chain(
                plan.alive
                    .iter()
                    .map(|i| instance_token(&plan.workspace, i)),
            );
        for k in keys {
            tokens.push(
                session
                    .liveliness()
                    .declare_token(k.clone())
                    .wait()
                    .map_err(|e| declare_err(&k, e))?,
            );
        }
        let (live_tx, live_rx) = channel();
        for inst in &plan.watch {
            let k = instance_token(&plan.workspace, inst);
            let tx = live_tx.clone();
            let name = inst.clone();
            let s = session
                .liveliness()
                .declare_subscriber(k.clone())
                .callback(move |sample| {
                    let _ = tx.send((name.clone(), sample.kind() == SampleKind::Put));
                })
                .wait()
                .map_err(|e| declare_err(&k, e))?;
            subscribers.push(s);
        }
        Ok(Self {
            session,
            publishers,
            rx,
            live_rx,
            _subscribers: subscribers,
            _tokens: tokens,
            failed_puts: 0,
        })
    }

    /// The session.
    #[must_use]
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Waits until every node of `nodes` has declared its token, calling
    /// `progress(missing, waited)` about twice a second.
    ///
    /// # Errors
    /// [`Error::NodesMissing`] after `timeout`.
    pub fn wait_for_nodes(
        &self,
        workspace: &str,
        nodes: &[String],
        timeout: Duration,
        mut progress: impl FnMut(&[String], Duration),
    ) -> Result<(), Error> {
        let start = Instant::now();
        let mut last = Instant::now();
        loop {
            let missing: Vec<String> = nodes
                .iter()
                .filter(|n| {
                    let k = node_token(workspace, n);
                    self.session
                        .liveliness()
                        .get(k)
                        .timeout(Duration::from_millis(200))
                        .wait()
                        .map(|replies| replies.iter().next().is_none())
                        .unwrap_or(true)
                })
                .cloned()
                .collect();
            if missing.is_empty() {
                return Ok(());
            }
            let waited = start.elapsed();
            if waited >= timeout {
                return Err(Error::NodesMissing {
                    missing,
                    waited_s: waited.as_secs_f64(),
                });
            }
            if last.elapsed() >= Duration::from_millis(500) {
                progress(&missing, waited);
                last = Instant::now();
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Remote for ZenohBus {
    fn publish(&mut self, key: &str, bytes: &[u8], envelope: &[u8]) {
        if let Some(p) = self.publishers.get(key)
            && p.put(bytes.to_vec())
                .attachment(envelope.to_vec())
                .wait()
                .is_err()
        {
            self.failed_puts += 1;
        }
    }

    fn poll(&mut self, out: &mut Vec<Incoming>) {
        while let Ok(m) = self.rx.try_recv() {
            out.push(m);
        }
    }

    fn liveliness(&mut self, out: &mut Vec<(String, bool)>) {
        while let Ok(m) = self.live_rx.try_recv() {
            out.push(m);
        }
    }
}
