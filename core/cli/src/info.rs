//! `trocar info RUN.mcap`: what a log holds (as `ros2 bag info` does).

use std::path::PathBuf;

use trocar_experiments::log_info::{LogInfo, log_info};

use crate::error::{CliError, CliResult};

/// `trocar info`'s arguments.
#[derive(Debug, clap::Args)]
pub(crate) struct InfoArgs {
    /// The log (runs/<name>-<timestamp>/run.mcap).
    file: PathBuf,
    /// Print it as JSON (docs/cli.md gives the fields).
    #[arg(long)]
    json: bool,
}

/// Prints what the log holds.
pub(crate) fn run_info(a: &InfoArgs) -> CliResult {
    let info = log_info(&a.file).map_err(|e| CliError(e.to_string()))?;
    if a.json {
        let text = serde_json::to_string_pretty(&info).map_err(|e| CliError(e.to_string()))?;
        println!("{text}");
    } else {
        print!("{}", table(&info));
    }
    Ok(())
}

/// The human form: the run, then one line per channel and attachment.
fn table(i: &LogInfo) -> String {
    use std::fmt::Write as _;
    let meta = |record: &str, key: &str| {
        i.metadata
            .get(record)
            .and_then(|m| m.get(key))
            .map_or("?", String::as_str)
            .to_owned()
    };
    let mut s = String::new();
    let _ = writeln!(s, "file:         {} ({})", i.file.display(), size(i.bytes));
    let _ = writeln!(
        s,
        "workspace:    {} (written by trocar {}, profile {:?})",
        meta("trocar.run", "workspace"),
        meta("trocar.run", "trocar_version"),
        i.profile
    );
    let clock = match meta("trocar.clock", "clock").as_str() {
        "wall" => format!(
            "wall, stamped in epoch time from {}",
            meta("trocar.clock", "start_time")
        ),
        "simulated" => "simulated, stamped from 0".to_owned(),
        other => other.to_owned(),
    };
    let _ = writeln!(s, "clock:        {clock}");
    let _ = writeln!(s, "duration:     {:.3} s", i.duration_s);
    let _ = writeln!(s, "messages:     {}", i.messages);
    let packing = if i.chunks == 0 {
        "no chunks".to_owned()
    } else {
        let codec = if i.compression.iter().all(String::is_empty) {
            "uncompressed".to_owned()
        } else {
            i.compression.join(", ")
        };
        format!(
            "{} chunks, {codec}, {:.1}x smaller",
            i.chunks, i.compression_ratio
        )
    };
    let _ = writeln!(s, "chunks:       {packing}");
    if !i.summary {
        let _ = writeln!(
            s,
            "summary:      none (the run did not finish its file): read through, up to its last whole record"
        );
    }
    let width = i.channels.iter().map(|c| c.topic.len()).max().unwrap_or(5);
    let swidth = i.channels.iter().map(|c| c.schema.len()).max().unwrap_or(6);
    let _ = writeln!(s, "channels:     {}", i.channels.len());
    for c in &i.channels {
        let _ = writeln!(
            s,
            "  {:width$}  {:swidth$}  {:>8} msgs  {:>9.2} Hz",
            c.topic, c.schema, c.messages, c.rate_hz
        );
    }
    let _ = writeln!(s, "attachments:  {}", i.attachments.len());
    for a in &i.attachments {
        let _ = writeln!(s, "  {}  {}", a.name, size(a.bytes));
    }
    s
}

/// A size in B, kB or MB.
fn size(bytes: u64) -> String {
    #[allow(clippy::cast_precision_loss, reason = "a size to read")]
    let b = bytes as f64;
    if b < 1e3 {
        format!("{bytes} B")
    } else if b < 1e6 {
        format!("{:.1} kB", b / 1e3)
    } else {
        format!("{:.1} MB", b / 1e6)
    }
}
