//! The CSV side of the logger: one row per message, numbers in their
//! shortest round-trip form, a header row MATLAB and pandas read.

use trocar_plugin_api::msg::{
    self, CameraCommandMsg, Event, GripperCommand, GripperState, Image, JointCommand, JointState,
    Log, Message, Metrics, PoseMsg, SafetyCommand, ToolCommand,
};

pub(crate) fn secs(ns: u64) -> f64 {
    #[allow(clippy::cast_precision_loss)]
    let s = ns as f64 * 1e-9;
    s
}

/// A CSV line being built: numbers in the shortest form that reads back to
/// the same bits (ryu), no allocation once the buffer has grown.
#[derive(Default)]
pub(crate) struct Line {
    pub(crate) buf: String,
    ryu: ryu::Buffer,
}

impl std::fmt::Debug for Line {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Line")
            .field("buf", &self.buf)
            .finish_non_exhaustive()
    }
}

impl Line {
    fn start(&mut self) {
        self.buf.clear();
    }
    fn sep(&mut self) {
        if !self.buf.is_empty() {
            self.buf.push(',');
        }
    }
    fn num(&mut self, v: f64) {
        self.sep();
        // Decoded messages hold finite numbers only.
        self.buf.push_str(self.ryu.format_finite(v));
    }
    fn nums(&mut self, v: &[f64]) {
        for x in v {
            self.num(*x);
        }
    }
    fn text(&mut self, s: &str) {
        self.sep();
        self.buf.push_str(s);
    }
    fn names(&mut self, prefix: &str, n: usize) {
        for i in 1..=n {
            self.sep();
            self.buf.push_str(prefix);
            self.buf.push_str(&i.to_string());
        }
    }
    fn end(&mut self) {
        self.buf.push('\n');
    }
}

/// Writes the header (when `header` is set) and the row of one message.
///
/// A Metrics file's columns are the names of its first message; later rows
/// are written by name into them (an empty cell for a name missing from the
/// message), and names not among the columns are left out of the CSV (they
/// stay in the MCAP) and counted in `*extra`.
pub(crate) fn csv(
    bytes: &[u8],
    header: Option<&mut Line>,
    row: &mut Line,
    columns: &mut Vec<String>,
    extra: &mut u64,
) -> Result<(), String> {
    let (t, _) = msg::peek(bytes).map_err(|e| e.to_string())?;
    let err = |e: msg::DecodeError| e.to_string();
    let mut h = header;
    // The header: `time_s`, then what `f` adds.
    let mut head = |f: &dyn Fn(&mut Line)| {
        if let Some(h) = h.as_deref_mut() {
            h.start();
            h.text("time_s");
            f(h);
            h.end();
        }
    };
    row.start();
    match t {
        JointState::TYPE_ID => {
            let m = JointState::decode(bytes).map_err(err)?;
            let n = m.position.len();
            head(&|h: &mut Line| {
                h.names("q", n);
                h.names("qd", n);
            });
            row.num(secs(m.time_ns));
            row.nums(&m.position);
            row.nums(&m.velocity);
        }
        JointCommand::TYPE_ID => {
            let m = JointCommand::decode(bytes).map_err(err)?;
            head(&|h: &mut Line| {
                h.text("mode");
                h.names("v", m.values.len());
            });
            row.num(secs(m.time_ns));
            row.text(if m.mode == msg::CommandMode::Position {
                "0"
            } else {
                "1"
            });
            row.nums(&m.values);
        }
        CameraCommandMsg::TYPE_ID => {
            let m = CameraCommandMsg::decode(bytes).map_err(err)?;
            head(&|h: &mut Line| {
                for k in ["u_alpha", "u_beta", "u_gamma", "u_z", "buttons"] {
                    h.text(k);
                }
            });
            row.nums(&[secs(m.time_ns), m.u_alpha, m.u_beta, m.u_gamma, m.u_z]);
            row.text(&m.buttons.to_string());
        }
        PoseMsg::TYPE_ID => {
            let m = PoseMsg::decode(bytes).map_err(err)?;
            head(&|h: &mut Line| {
                for k in ["p_w", "p_x", "p_y", "p_z", "d_w", "d_x", "d_y", "d_z"] {
                    h.text(k);
                }
            });
            row.num(secs(m.time_ns));
            row.nums(&m.vec8);
        }
        Metrics::TYPE_ID => {
            let m = Metrics::decode(bytes).map_err(err)?;
            head(&|h: &mut Line| {
                for (k, _) in &m.values {
                    h.text(k);
                }
            });
            if columns.is_empty() {
                columns.extend(m.values.iter().map(|(k, _)| k.clone()));
            }
            row.num(secs(m.time_ns));
            for c in columns.iter() {
                match m.values.iter().find(|(k, _)| k == c) {
                    Some((_, v)) => row.num(*v),
                    None => row.text(""),
                }
            }
            let known = m.values.iter().filter(|(k, _)| columns.contains(k)).count();
            *extra += (m.values.len() - known) as u64;
        }
        Event::TYPE_ID => {
            let m = Event::decode(bytes).map_err(err)?;
            head(&|h: &mut Line| {
                for k in ["kind", "source", "text"] {
                    h.text(k);
                }
            });
            row.num(secs(m.time_ns));
            row.text(&(m.kind as u8).to_string());
            row.text(&m.source);
            row.text(&format!("\"{}\"", m.text.replace('"', "'")));
        }
        ToolCommand::TYPE_ID => {
            let m = ToolCommand::decode(bytes).map_err(err)?;
            head(&|h: &mut Line| {
                for k in ["x", "y", "z", "roll", "grip", "buttons"] {
                    h.text(k);
                }
            });
            row.num(secs(m.time_ns));
            row.nums(&m.position);
            row.nums(&[m.roll, m.grip]);
            row.text(&m.buttons.to_string());
        }
        GripperCommand::TYPE_ID => {
            let m = GripperCommand::decode(bytes).map_err(err)?;
            head(&|h: &mut Line| {
                for k in ["opening", "speed"] {
                    h.text(k);
                }
            });
            row.num(secs(m.time_ns));
            row.nums(&[m.opening, m.speed]);
        }
        GripperState::TYPE_ID => {
            let m = GripperState::decode(bytes).map_err(err)?;
            head(&|h: &mut Line| {
                for k in ["opening", "velocity"] {
                    h.text(k);
                }
            });
            row.num(secs(m.time_ns));
            row.nums(&[m.opening, m.velocity]);
        }
        SafetyCommand::TYPE_ID => {
            let m = SafetyCommand::decode(bytes).map_err(err)?;
            head(&|h: &mut Line| {
                for k in ["action", "robot", "source"] {
                    h.text(k);
                }
            });
            row.num(secs(m.time_ns));
            row.text(m.action.name());
            row.text(&m.robot);
            row.text(&format!("\"{}\"", m.source.replace('"', "'")));
        }
        Log::TYPE_ID => {
            // One row per line (the caller passes only lines not written).
            let m = Log::decode(bytes).map_err(err)?;
            head(&|h: &mut Line| {
                for k in ["level", "source", "text"] {
                    h.text(k);
                }
            });
            for (i, l) in m.lines.iter().enumerate() {
                if i > 0 {
                    row.end();
                    // A new line: the next field starts without a comma.
                    row.buf.push_str(row.ryu.format_finite(secs(l.time_ns)));
                } else {
                    row.num(secs(l.time_ns));
                }
                row.text(l.level.name());
                row.text(&l.source);
                row.text(&format!(
                    "\"{}\"",
                    l.text.replace('"', "'").replace('\n', " ")
                ));
            }
        }
        Image::TYPE_ID => {
            // An index of the frames (the pixels are in run.mcap).
            let m = Image::decode(bytes).map_err(err)?;
            head(&|h: &mut Line| {
                for k in ["frame", "encoding", "width", "height", "bytes"] {
                    h.text(k);
                }
            });
            row.num(secs(m.time_ns));
            row.text(&m.frame);
            row.text(m.encoding.name());
            row.num(f64::from(m.width));
            row.num(f64::from(m.height));
            #[allow(clippy::cast_precision_loss, reason = "at most 1 MiB")]
            row.num(m.data.len() as f64);
        }
        other => return Err(format!("unknown message type {other}")),
    }
    row.end();
    Ok(())
}
