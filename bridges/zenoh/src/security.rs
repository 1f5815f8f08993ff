//! Secure by default: a workspace CA and one credential per node
//! (`trocar secure init`), mutual TLS with them, and Zenoh access control
//! generated from the checked graph (`trocar secure acl`): each node may
//! put only on the keys of the instances placed on it and receive only
//! what they read; every member may e-stop; only operators may engage,
//! reset and release a hold.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use serde_json::{Value, json};
use trocar_runtime::Checked;
use trocar_runtime::distributed::{NodePlan, plan};
use trocar_runtime::security::OPERATOR;
use trocar_runtime::workspace::SUPERVISOR;

use crate::Error;

/// What `trocar secure init` wrote.
#[derive(Debug, Clone)]
pub struct Credentials {
    /// The CA certificate every node trusts.
    pub ca: PathBuf,
    /// The CA's private key (keep it off the OR network: only needed to
    /// issue more credentials).
    pub ca_key: PathBuf,
    /// Per credential (each node, then `operator`): certificate and key.
    pub issued: Vec<(String, PathBuf, PathBuf)>,
}

fn io(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Security(format!("{}: {e}", path.display()))
}

fn write(path: &Path, text: &str, secret: bool) -> Result<(), Error> {
    use std::io::Write as _;
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create_new(true);
    #[cfg(unix)]
    if secret {
        use std::os::unix::fs::OpenOptionsExt as _;
        o.mode(0o600);
    }
    #[cfg(not(unix))]
    let _ = secret;
    let mut f = o.open(path).map_err(|e| io(path, e))?;
    f.write_all(text.as_bytes()).map_err(|e| io(path, e))
}

fn rc(e: rcgen::Error) -> Error {
    Error::Security(format!("certificate generation: {e}"))
}

/// The nodes a credential is made for: the workspace's, then `operator`.
///
/// # Errors
/// [`Error::Security`] when the workspace places no instance on a node or
/// names a node `operator`.
pub fn members(checked: &Checked) -> Result<Vec<String>, Error> {
    let nodes = NodePlan::node_names(checked);
    if nodes.is_empty() {
        return Err(Error::Security(format!(
            "{}: no instance has a node: place instances (node = \"…\") before making credentials",
            checked.workspace.path.display()
        )));
    }
    if nodes.contains(OPERATOR) {
        return Err(Error::Security(format!(
            "{}: `{OPERATOR}` is the people's credential; name the node otherwise",
            checked.workspace.path.display()
        )));
    }
    Ok(nodes
        .into_iter()
        .chain(std::iter::once(OPERATOR.to_string()))
        .collect())
}

/// Makes a CA and one credential per member in `out` (created; existing
/// files are never overwritten). Each certificate's common name is its
/// member's name: the access control knows nodes by it.
///
/// # Errors
/// [`Error::Security`] for a file that exists or cannot be written.
pub fn init(checked: &Checked, out: &Path) -> Result<Credentials, Error> {
    let names = members(checked)?;
    std::fs::create_dir_all(out).map_err(|e| io(out, e))?;
    let ws = &checked.workspace.name;
    let now = time::OffsetDateTime::now_utc();
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).map_err(rc)?;
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca_params
        .distinguished_name
        .push(DnType::CommonName, format!("trocar {ws} CA"));
    ca_params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    ca_params.not_before = now - time::Duration::days(1);
    ca_params.not_after = now + time::Duration::days(3650);
    let ca_key = KeyPair::generate().map_err(rc)?;
    let ca_cert = ca_params.self_signed(&ca_key).map_err(rc)?;
    let files = Credentials {
        ca: out.join("ca.pem"),
        ca_key: out.join("ca.key"),
        issued: names
            .iter()
            .map(|n| {
                (
                    n.clone(),
                    out.join(format!("{n}.pem")),
                    out.join(format!("{n}.key")),
                )
            })
            .collect(),
    };
    for p in std::iter::once(&files.ca)
        .chain(std::iter::once(&files.ca_key))
        .chain(files.issued.iter().flat_map(|(_, c, k)| [c, k]))
    {
        if p.exists() {
            return Err(Error::Security(format!(
                "{} exists: credentials are never overwritten; choose another --out or remove the old ones",
                p.display()
            )));
        }
    }
    write(&files.ca, &ca_cert.pem(), false)?;
    write(&files.ca_key, &ca_key.serialize_pem(), true)?;
    let issuer = Issuer::new(ca_params, ca_key);
    for (name, cert, key) in &files.issued {
        let mut p = CertificateParams::new(vec![name.clone()]).map_err(rc)?;
        p.distinguished_name.push(DnType::CommonName, name.clone());
        p.distinguished_name
            .push(DnType::OrganizationName, format!("trocar {ws}"));
        p.use_authority_key_identifier_extension = true;
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        p.not_before = now - time::Duration::days(1);
        p.not_after = now + time::Duration::days(365);
        let k = KeyPair::generate().map_err(rc)?;
        let c = p.signed_by(&k, &issuer).map_err(rc)?;
        write(cert, &c.pem(), false)?;
        write(key, &k.serialize_pem(), true)?;
    }
    Ok(files)
}

/// The Zenoh access control of a workspace (the same at every node): built
/// from each node's plan, so it allows exactly the graph's traffic.
///
/// # Errors
/// As [`members`], or when a node cannot be planned.
pub fn acl(checked: &Checked) -> Result<Value, Error> {
    let ws = &checked.workspace;
    let names = members(checked)?;
    let all = format!("trocar/{}/**", ws.name);
    let mut rules = vec![
        // Seeing who is there and what they want: subscriptions, queries
        // and liveliness watches (not tokens: those are per node, below).
        json!({
            "id": "members-watch",
            "permission": "allow",
            "flows": ["ingress", "egress"],
            "messages": ["declare_subscriber", "declare_queryable", "query", "reply",
                         "declare_liveliness_subscriber", "liveliness_query"],
            "key_exprs": [all],
        }),
        // Liveliness tokens, in and out: Zenoh peers relay each other's
        // declarations, so a node's tokens may arrive from another member.
        // (A member could thus keep a lost node's token alive; the stale
        // watchdog still holds the robot: docs/distributed.md, threat model.)
        json!({
            "id": "members-tokens",
            "permission": "allow",
            "flows": ["ingress", "egress"],
            "messages": ["liveliness_token"],
            "key_exprs": [all],
        }),
        json!({
            "id": "members-estop",
            "permission": "allow",
            "flows": ["ingress", "egress"],
            "messages": ["put"],
            "key_exprs": [ws.key(SUPERVISOR, "estop")],
        }),
        json!({
            "id": "members-hear-acks",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["put"],
            "key_exprs": [ws.key(SUPERVISOR, "ack"), ws.key(SUPERVISOR, "events")],
        }),
        json!({
            "id": "operators-order",
            "permission": "allow",
            "flows": ["ingress", "egress"],
            "messages": ["put"],
            "key_exprs": [ws.key(SUPERVISOR, "command")],
        }),
        json!({
            "id": "operators-watch",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["put"],
            "key_exprs": [all],
        }),
    ];
    let mut policies = Vec::new();
    let mut subjects = Vec::new();
    for name in &names {
        subjects.push(json!({ "id": name, "cert_common_names": [name] }));
        let mut mine = vec![
            "members-watch".to_string(),
            "members-estop".into(),
            "members-hear-acks".into(),
            "members-tokens".into(),
        ];
        if ws.security.is_operator(name) {
            mine.push("operators-order".into());
            mine.push("operators-watch".into());
        }
        if name != OPERATOR {
            let p = plan(checked, std::slice::from_ref(name))
                .map_err(|e| Error::Security(e.to_string()))?;
            let sends: BTreeSet<&String> = p.publish.iter().collect();
            let reads: BTreeSet<&String> = p.subscribe.iter().map(|(k, _)| k).collect();
            if !sends.is_empty() {
                rules.push(json!({
                    "id": format!("{name}-sends"),
                    "permission": "allow",
                    "flows": ["ingress"],
                    "messages": ["put"],
                    "key_exprs": sends,
                }));
                mine.push(format!("{name}-sends"));
            }
            if !reads.is_empty() {
                rules.push(json!({
                    "id": format!("{name}-reads"),
                    "permission": "allow",
                    "flows": ["egress"],
                    "messages": ["put"],
                    "key_exprs": reads,
                }));
                mine.push(format!("{name}-reads"));
            }
        }
        policies.push(json!({ "id": format!("{name}-policy"), "rules": mine, "subjects": [name] }));
    }
    Ok(json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }))
}

/// A node's credential: the directory `trocar secure init` wrote and
/// which of its credentials this process presents.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tls {
    /// The credentials directory.
    pub dir: PathBuf,
    /// The credential: a node's name, or `operator`.
    pub identity: String,
}

/// Makes `c` use `tls`: TLS with mutual authentication (the workspace CA
/// only), with `acl` as its access control when given (a node's; a
/// one-shot client such as `trocar safety` needs none). Every endpoint
/// must be `quic/…` (TLS 1.3 inside QUIC; see the error for why not
/// `tls/…`).
///
/// # Errors
/// [`Error::Security`] for a missing credential or a non-TLS endpoint.
pub fn apply(
    c: &mut zenoh::Config,
    tls: &Tls,
    acl: Option<&Value>,
    endpoints: &[String],
) -> Result<(), Error> {
    let dir = &tls.dir;
    let ca = dir.join("ca.pem");
    let cert = dir.join(format!("{}.pem", tls.identity));
    let key = dir.join(format!("{}.key", tls.identity));
    for f in [&ca, &cert, &key] {
        if !f.is_file() {
            return Err(Error::Security(format!(
                "{}: no such credential; make them with `trocar secure init WORKSPACE --out {}` (one per node, and `operator`)",
                f.display(),
                dir.display()
            )));
        }
    }
    if let Some(e) = endpoints.iter().find(|e| !e.starts_with("quic/")) {
        return Err(Error::Security(format!(
            "endpoint `{e}`: a secure run uses QUIC endpoints (quic/HOST:PORT: TLS 1.3 with both sides' certificates){}; --insecure for a loopback try-out",
            if e.starts_with("tls/") {
                ", not tls/: Zenoh 1.10's TLS-over-TCP link reads and writes one TLS stream from two threads and can corrupt memory under load (eclipse-zenoh/zenoh#2557)"
            } else {
                ""
            }
        )));
    }
    let s = |p: &Path| Value::String(p.display().to_string());
    let conf = json!({
        "root_ca_certificate": s(&ca),
        "listen_private_key": s(&key),
        "listen_certificate": s(&cert),
        "connect_private_key": s(&key),
        "connect_certificate": s(&cert),
        "enable_mtls": true,
        // Peers are known by their certificate's node name (the access
        // control's subjects), not by host names.
        "verify_name_on_connect": false,
    });
    let set = |c: &mut zenoh::Config, k: &str, v: &Value| {
        c.insert_json5(k, &v.to_string())
            .map_err(|e| Error::Config(format!("{k}: {e}")))
    };
    set(c, "transport/link/tls", &conf)?;
    if let Some(acl) = acl {
        set(c, "access_control", acl)?;
    }
    Ok(())
}
