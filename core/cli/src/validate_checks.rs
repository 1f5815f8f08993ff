//! The checks of `trocar plugin validate`, each run in a child process by
//! `trocar plugin check LIB NAME`: the plugin is driven through
//! `trocar_plugin_api::testing` (the host's side of the ABI).

use std::path::{Path, PathBuf};
use std::time::Instant;

use trocar_plugin_api::describe::Description;
use trocar_plugin_api::msg::{
    CameraCommandMsg, CommandMode, Event, EventKind, GripperCommand, GripperState, Image,
    JointCommand, JointState, Log, LogLevel, LogLine, Message, Metrics, PoseMsg, SafetyAction,
    SafetyCommand, ToolCommand,
};
use trocar_plugin_api::raw;
use trocar_plugin_api::testing::{Harness, Setup as HarnessSetup};

use crate::validate::{Outcome, Setup};

const LWA3: &str = include_str!("../../../workspaces/robots/schunk-lwa3-endoscope.toml");
const LWA3_JOINTS: [f64; 7] = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];

/// Runs check `name` on `lib`.
pub(crate) fn run_check(lib: &Path, name: &str, s: &Setup) -> Outcome {
    let scratch = std::env::temp_dir().join(format!("trocar-validate-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&scratch);
    let ctx = Ctx::new(lib, s, &scratch);
    let result = match name {
        "descriptor" => ctx.descriptor(),
        "file-name" => ctx.file_name(),
        "create-empty" => ctx.create_empty(),
        "create-garbage" => ctx.create_garbage(),
        "create-unknown-key" => ctx.create_unknown_key(),
        "step-no-inputs" => ctx.step_no_inputs(),
        "step-nan" => ctx.step_bad_inputs(Bad::Nan),
        "step-wrong-length" => ctx.step_bad_inputs(Bad::Length),
        "outputs-valid" => ctx.outputs_valid(),
        "lifecycle" => ctx.lifecycle(),
        "performance" => ctx.performance(),
        other => Err(format!("no check named `{other}`")),
    };
    let _ = std::fs::remove_dir_all(&scratch);
    match result {
        Ok((reason, figures)) => Outcome {
            name: name.to_string(),
            pass: true,
            reason,
            figures,
        },
        Err(reason) => Outcome {
            name: name.to_string(),
            pass: false,
            reason,
            figures: Vec::new(),
        },
    }
}

type CheckResult = Result<(String, Vec<(String, f64)>), String>;

fn ok(reason: impl Into<String>) -> CheckResult {
    Ok((reason.into(), Vec::new()))
}

#[derive(Debug, Clone, Copy)]
enum Bad {
    Nan,
    Length,
}

struct Ctx<'a> {
    lib: &'a Path,
    setup: &'a Setup,
    scratch: &'a Path,
    model: PathBuf,
    joints: Vec<f64>,
}

impl<'a> Ctx<'a> {
    fn new(lib: &'a Path, setup: &'a Setup, scratch: &'a Path) -> Self {
        let model = setup.robot.clone().unwrap_or_else(|| {
            let p = scratch.join("schunk-lwa3-endoscope.toml");
            let _ = std::fs::write(&p, LWA3);
            p
        });
        let joints = if setup.joints.is_empty() {
            LWA3_JOINTS.to_vec()
        } else {
            setup.joints.clone()
        };
        Self {
            lib,
            setup,
            scratch,
            model,
            joints,
        }
    }

    /// The library, set up as a workspace would: 100 Hz, a scratch run
    /// directory and (except for an input plugin, unless `--robot` is
    /// given) a robot named `robot`.
    fn load(&self) -> Result<HarnessSetup, String> {
        let s = HarnessSetup::load(self.lib).map_err(|e| e.to_string())?;
        let input = s.description().kind == raw::KIND_INPUT;
        let mut s = s.rate_hz(100.0).dir(self.scratch);
        if let Some(other) = &self.setup.other_robot {
            s = s.other_robot(other, &self.model, &self.joints);
        }
        Ok(if input && self.setup.robot.is_none() {
            s
        } else {
            s.robot("robot", &self.model, &self.joints)
        })
    }

    fn description(&self) -> Result<Description, String> {
        Ok(self.load()?.description().clone())
    }

    /// An instance with the given configuration.
    fn create(&self) -> Result<Harness, String> {
        self.load()?
            .config(&self.setup.config)
            .create()
            .map_err(|e| {
                format!(
                    "cannot create it with --config '{}': {e}",
                    self.setup.config
                )
            })
    }

    fn descriptor(&self) -> CheckResult {
        let d = self.description()?;
        let mut problems = Vec::new();
        if d.abi.1 > raw::ABI_MINOR {
            problems.push(format!(
                "built for ABI {}.{}, newer than this host's {}.{}",
                d.abi.0,
                d.abi.1,
                raw::ABI_MAJOR,
                raw::ABI_MINOR
            ));
        }
        let name_ok = !d.name.is_empty()
            && d.name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-');
        if !name_ok {
            problems.push(format!(
                "name `{}`: use lowercase letters, digits and `-`",
                d.name
            ));
        }
        if d.version.trim().is_empty() {
            problems.push("the version is empty".into());
        }
        if trocar_plugin_api::Kind::from_raw(d.kind).is_none() {
            problems.push(format!("kind {} is not a TROCAR_KIND_*", d.kind));
        }
        if d.ports.is_empty() {
            problems.push("it declares no ports".into());
        }
        for (i, p) in d.ports.iter().enumerate() {
            if p.name.is_empty()
                || !p
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_')
            {
                problems.push(format!(
                    "port {i} name `{}`: use letters, digits and `_`",
                    p.name
                ));
            }
            if d.ports[..i]
                .iter()
                .any(|o| o.name == p.name && o.input == p.input)
            {
                problems.push(format!("port `{}` is declared twice", p.name));
            }
            if p.msg_type != raw::MSG_ANY
                && trocar_plugin_api::msg::type_name(p.msg_type) == "unknown"
            {
                problems.push(format!(
                    "port `{}` has message type {}, which no trocar message has",
                    p.name, p.msg_type
                ));
            }
        }
        if problems.is_empty() {
            Ok((
                format!(
                    "{} {} ({}, ABI {}.{}), {} ports, {}",
                    d.name,
                    d.version,
                    trocar_plugin_api::Kind::from_raw(d.kind)
                        .map_or("?", trocar_plugin_api::Kind::name),
                    d.abi.0,
                    d.abi.1,
                    d.ports.len(),
                    d.config.as_ref().map_or_else(
                        || "configuration not declared".to_string(),
                        |k| format!("{} config key(s) declared", k.len())
                    )
                ),
                Vec::new(),
            ))
        } else {
            Err(problems.join("; "))
        }
    }

    fn file_name(&self) -> CheckResult {
        let d = self.description()?;
        let want = trocar_runtime::plugin_file_name(&d.name);
        let have = self
            .lib
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if have == want {
            ok(have)
        } else {
            Err(format!(
                "the file is {have}, but the host looks for plugin `{}` as {want}: rename it (a Rust package is named trocar-plugin-{})",
                d.name, d.name
            ))
        }
    }

    fn create_empty(&self) -> CheckResult {
        match self.load()?.unchecked().create() {
            Ok(_) => ok("created with an empty configuration, and destroyed"),
            Err(trocar_plugin_api::Error::Create(r)) if !r.trim().is_empty() => {
                ok(format!("refused with a reason: {r}"))
            }
            Err(e) => Err(format!("create failed without a usable reason: {e}")),
        }
    }

    fn create_garbage(&self) -> CheckResult {
        for bytes in [
            &b"[[[ this is = not TOML"[..],
            &[0xff, 0xfe, 0x00, 0x80, b'=', b'\n'][..],
            &b"= = =\n[run\nrate_hz = \"fast"[..],
        ] {
            match self.load()?.raw_config(bytes).create() {
                Ok(_) => {
                    return Err(format!(
                        "create accepted {:?} as a configuration",
                        String::from_utf8_lossy(bytes)
                    ));
                }
                Err(trocar_plugin_api::Error::Create(r)) if !r.trim().is_empty() => {}
                Err(e) => return Err(format!("create refused garbage without a reason: {e}")),
            }
        }
        ok("refused 3 garbage configurations, each with a reason")
    }

    fn create_unknown_key(&self) -> CheckResult {
        let d = self.description()?;
        let cfg = format!("{}\nzz_not_a_key = 1\n", self.setup.config);
        if d.config.is_some() {
            // The host refuses it before create (what trocar check reports).
            return match self.load()?.config(&cfg).create() {
                Err(trocar_plugin_api::Error::Config(r)) => {
                    ok(format!("the host refuses it (declared keys): {r}"))
                }
                Err(e) => Err(format!("refused, but not as an unknown key: {e}")),
                Ok(_) => Err("a key the plugin does not declare was accepted".into()),
            };
        }
        self.create()?; // the base configuration must work first
        match self.load()?.config(&cfg).create() {
            Ok(_) => Err("an unknown key (zz_not_a_key) is accepted silently: declare the configuration (export_plugin! config: [...], or TrocarConfigKey in C) or refuse unknown keys in create".into()),
            Err(e) => ok(format!("refused: {e}")),
        }
    }

    fn step_no_inputs(&self) -> CheckResult {
        let mut h = self.create()?;
        for _ in 0..10 {
            h.step().map_err(|r| {
                format!(
                    "faulted before any input arrived (wait for the first message instead): {r}"
                )
            })?;
        }
        refusals(&h)?;
        ok("10 steps without inputs")
    }

    fn step_bad_inputs(&self, bad: Bad) -> CheckResult {
        let mut h = self.create()?;
        let d = h.description().clone();
        let inputs: Vec<(u32, u8)> = d
            .ports
            .iter()
            .enumerate()
            .filter(|(_, p)| p.input)
            .filter_map(|(i, p)| u32::try_from(i).ok().map(|i| (i, p.msg_type)))
            .collect();
        if inputs.is_empty() {
            return ok("no inputs to feed");
        }
        let mut faults = Vec::new();
        let variants: &[usize] = match bad {
            Bad::Nan => &[0],
            Bad::Length => &[1, 64],
        };
        for &n in variants {
            for &(port, t) in &inputs {
                let bytes = match bad {
                    Bad::Nan => nan_message(t, self.joints.len()),
                    Bad::Length => sample(t, &vec![0.1; n], 0),
                };
                h.feed_bytes(port, bytes);
            }
            if let Err(r) = h.step() {
                if r == "step panicked" || r.starts_with("panicked") {
                    return Err(format!("panicked: {r}"));
                }
                faults.push(r);
                break;
            }
        }
        refusals(&h)?;
        let what = match bad {
            Bad::Nan => "NaN on every input",
            Bad::Length => "1 and 64 joints on every input",
        };
        match faults.first() {
            Some(r) => ok(format!("{what}: faulted with a reason ({r})")),
            None => ok(format!("{what}: no crash, no invalid output")),
        }
    }

    fn feed_plausible(&self, h: &mut Harness, t_ns: u64) {
        let ports: Vec<(u32, u8)> = h
            .description()
            .ports
            .iter()
            .enumerate()
            .filter(|(_, p)| p.input)
            .filter_map(|(i, p)| u32::try_from(i).ok().map(|i| (i, p.msg_type)))
            .collect();
        for (port, t) in ports {
            h.feed_bytes(port, sample(t, &self.joints, t_ns));
        }
    }

    fn outputs_valid(&self) -> CheckResult {
        let mut h = self.create()?;
        let mut written = 0usize;
        for k in 0..200u64 {
            self.feed_plausible(&mut h, k * 10_000_000);
            h.step().map_err(|r| format!("faulted at step {k}: {r}"))?;
            let outs = h.description().ports.iter().filter(|p| !p.input).count();
            written += (0..outs)
                .filter(|i| {
                    h.description()
                        .ports
                        .iter()
                        .enumerate()
                        .filter(|(_, p)| !p.input)
                        .nth(*i)
                        .and_then(|(j, _)| u32::try_from(j).ok())
                        .and_then(|j| h.output_bytes(j))
                        .is_some()
                })
                .count();
        }
        refusals(&h)?;
        #[allow(clippy::cast_precision_loss, reason = "a count")]
        Ok((
            format!("200 steps, {written} writes, all valid"),
            vec![("writes".into(), written as f64)],
        ))
    }

    fn lifecycle(&self) -> CheckResult {
        drop(self.create()?);
        let before = rss_kib();
        for _ in 0..200 {
            drop(self.create()?);
        }
        let growth = rss_kib().saturating_sub(before);
        #[allow(clippy::cast_precision_loss, reason = "KiB")]
        let mib = growth as f64 / 1024.0;
        if mib > 16.0 {
            return Err(format!(
                "memory grew by {mib:.1} MiB over 200 create/destroy cycles: destroy frees less than create takes"
            ));
        }
        Ok((
            "200 create/destroy cycles".into(),
            vec![("memory_growth_mib".into(), mib)],
        ))
    }

    fn performance(&self) -> CheckResult {
        let mut h = self.create()?;
        let n = self.setup.steps.max(10);
        let mut times = Vec::with_capacity(usize::try_from(n).unwrap_or(0));
        let mut rss_start = 0;
        for k in 0..n {
            self.feed_plausible(&mut h, k * 10_000_000);
            let t0 = Instant::now();
            h.step().map_err(|r| format!("faulted at step {k}: {r}"))?;
            times.push(t0.elapsed().as_secs_f64() * 1e6);
            if k == n / 10 {
                rss_start = rss_kib();
            }
        }
        refusals(&h)?;
        let growth = rss_kib().saturating_sub(rss_start);
        times.sort_by(f64::total_cmp);
        let at = |q: f64| {
            #[allow(
                clippy::cast_possible_truncation,
                clippy::cast_sign_loss,
                clippy::cast_precision_loss,
                reason = "an index into the sorted times"
            )]
            let i = ((times.len() - 1) as f64 * q).round() as usize;
            times[i]
        };
        #[allow(clippy::cast_precision_loss, reason = "KiB")]
        let mib = growth as f64 / 1024.0;
        let figures = vec![
            ("median_us".into(), at(0.5)),
            ("p99_us".into(), at(0.99)),
            ("memory_growth_mib".into(), mib),
        ];
        if mib > 64.0 {
            return Err(format!(
                "memory grew by {mib:.1} MiB over {n} steps (after the first tenth): a leak per step"
            ));
        }
        Ok((format!("{n} steps"), figures))
    }
}

fn refusals(h: &Harness) -> Result<(), String> {
    match h.refusals().first() {
        None => Ok(()),
        Some(r) => Err(format!(
            "{} write(s) refused, the first at {} ns: {}",
            h.refusals().len(),
            r.time_ns,
            r.reason
        )),
    }
}

/// Resident memory of this process, KiB (Linux; 0 elsewhere).
fn rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .nth(1)
                .and_then(|v| v.parse::<u64>().ok())
        })
        .map_or(0, |pages| pages * 4)
}

/// A plausible message of type `t` for a robot at `q`.
fn sample(t: u8, q: &[f64], time_ns: u64) -> Vec<u8> {
    let zeros = vec![0.0; q.len()];
    match t {
        JointCommand::TYPE_ID => JointCommand {
            time_ns,
            mode: CommandMode::Position,
            values: q.to_vec(),
        }
        .encode(),
        PoseMsg::TYPE_ID => PoseMsg {
            time_ns,
            vec8: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        }
        .encode(),
        CameraCommandMsg::TYPE_ID => {
            CameraCommandMsg::from_u(time_ns, [0.0, 0.01, 0.0, 0.0], 0).encode()
        }
        Event::TYPE_ID => Event {
            time_ns,
            kind: EventKind::Info,
            source: "validate".into(),
            text: "move left".into(),
        }
        .encode(),
        Metrics::TYPE_ID => Metrics {
            time_ns,
            values: vec![("x".into(), 1.0)],
        }
        .encode(),
        SafetyCommand::TYPE_ID => SafetyCommand {
            time_ns,
            action: SafetyAction::Hold,
            robot: String::new(),
            source: "validate".into(),
        }
        .encode(),
        ToolCommand::TYPE_ID => ToolCommand {
            time_ns,
            position: [0.0; 3],
            roll: 0.0,
            grip: 0.5,
            buttons: 0,
        }
        .encode(),
        GripperCommand::TYPE_ID => GripperCommand {
            time_ns,
            opening: 0.5,
            speed: 1.0,
        }
        .encode(),
        GripperState::TYPE_ID => GripperState {
            time_ns,
            opening: 0.5,
            velocity: 0.0,
        }
        .encode(),
        Log::TYPE_ID => Log {
            time_ns,
            lines: vec![LogLine {
                seq: 1,
                time_ns,
                level: LogLevel::Info,
                source: "validator".into(),
                text: "a line".into(),
            }],
        }
        .encode(),
        Image::TYPE_ID => Image {
            time_ns,
            frame: "validator/camera".into(),
            width: 4,
            height: 3,
            fx: 3.0,
            fy: 3.0,
            cx: 2.0,
            cy: 1.5,
            data: vec![128; 36],
            ..Image::default()
        }
        .encode(),
        // JointState, and ports of any type.
        _ => JointState {
            time_ns,
            position: q.to_vec(),
            velocity: zeros,
        }
        .encode(),
    }
}

/// A message of type `t` whose numbers are NaN (bytes the host's decoder
/// would refuse: a plugin reading raw bytes must not trust them either).
fn nan_message(t: u8, n: usize) -> Vec<u8> {
    let q = vec![f64::NAN; n];
    match t {
        CameraCommandMsg::TYPE_ID => CameraCommandMsg::from_u(0, [f64::NAN; 4], 0).encode(),
        ToolCommand::TYPE_ID => ToolCommand {
            time_ns: 0,
            position: [f64::NAN; 3],
            roll: f64::NAN,
            grip: f64::NAN,
            buttons: 0,
        }
        .encode(),
        GripperCommand::TYPE_ID => GripperCommand {
            time_ns: 0,
            opening: f64::NAN,
            speed: f64::NAN,
        }
        .encode(),
        Metrics::TYPE_ID => Metrics {
            time_ns: 0,
            values: vec![("x".into(), f64::NAN)],
        }
        .encode(),
        _ => sample(t, &q, 0),
    }
}
