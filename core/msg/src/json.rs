//! Messages as JSON, with a JSON Schema per type: the encoding of trocar's
//! MCAP logs (`message_encoding = "json"`, `schema_encoding = "jsonschema"`),
//! which Foxglove opens natively and any JSON reader can parse. Numbers are
//! written in their shortest round-trip form, so JSON → message is exact.

use serde_json::{Map, Value, json};

use crate::{
    CameraCommandMsg, CommandMode, DecodeError, Event, EventKind, GripperCommand, GripperState,
    Image, ImageEncoding, JointCommand, JointState, Log, LogLevel, LogLine, Message, Metrics,
    PoseMsg, SafetyAction, SafetyCommand, ToolCommand, peek,
};
use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;

/// The schema name of a type id (`trocar.JointState`, …).
#[must_use]
pub fn schema_name(type_id: u8) -> String {
    format!("trocar.{}", crate::type_name(type_id))
}

fn num_array(desc: &str) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "description": desc})
}

/// The JSON Schema of a type id.
#[must_use]
pub fn schema(type_id: u8) -> Value {
    let time = json!({"type": "integer", "description": "time on the run's clock, ns"});
    let (props, desc): (Value, &str) = match type_id {
        JointState::TYPE_ID => (
            json!({"time_ns": time, "position": num_array("joint positions, rad or m"), "velocity": num_array("joint velocities, rad/s or m/s")}),
            "measured joint state",
        ),
        JointCommand::TYPE_ID => (
            json!({"time_ns": time, "mode": {"type": "string", "enum": ["position", "velocity"]}, "values": num_array("one value per joint")}),
            "joint command to a driver",
        ),
        PoseMsg::TYPE_ID => (
            json!({"time_ns": time, "vec8": num_array("unit dual quaternion [P; D]")}),
            "pose",
        ),
        CameraCommandMsg::TYPE_ID => (
            json!({
                "time_ns": time,
                "u_alpha": {"type": "number", "description": "up-down, rad"},
                "u_beta": {"type": "number", "description": "right-left, rad"},
                "u_gamma": {"type": "number", "description": "around-itself, rad"},
                "u_z": {"type": "number", "description": "in-out, m"},
                "buttons": {"type": "integer"}
            }),
            "surgeon's camera command (thesis §3.2.1)",
        ),
        Event::TYPE_ID => (
            json!({"time_ns": time, "kind": {"type": "string", "enum": ["info", "hold", "fault", "watchdog", "estop"]}, "source": {"type": "string"}, "text": {"type": "string"}}),
            "state change or fault",
        ),
        Metrics::TYPE_ID => (
            json!({"time_ns": time, "values": {"type": "object", "additionalProperties": {"type": "number"}}}),
            "named measurements",
        ),
        SafetyCommand::TYPE_ID => (
            json!({"time_ns": time, "action": {"type": "string", "enum": ["engage", "hold", "reset", "estop"]}, "robot": {"type": "string", "description": "empty: every robot"}, "source": {"type": "string"}}),
            "order to the safety supervisor",
        ),
        ToolCommand::TYPE_ID => (
            json!({"time_ns": time, "position": num_array("hand position in the device frame, m"), "roll": {"type": "number", "description": "wrist roll, rad"}, "grip": {"type": "number", "description": "0 closed … 1 open"}, "buttons": {"type": "integer"}}),
            "surgeon's hand for an instrument",
        ),
        GripperCommand::TYPE_ID => (
            json!({"time_ns": time, "opening": {"type": "number", "description": "jaw opening to go to, 0 closed … 1 open"}, "speed": {"type": "number", "description": "largest opening speed, fraction per second (0 stands still)"}}),
            "command to an instrument's jaw (through the supervisor)",
        ),
        GripperState::TYPE_ID => (
            json!({"time_ns": time, "opening": {"type": "number", "description": "measured jaw opening, 0 closed … 1 open"}, "velocity": {"type": "number", "description": "opening speed, fraction per second"}}),
            "measured jaw of an instrument",
        ),
        Log::TYPE_ID => (
            json!({"time_ns": time, "lines": {"type": "array", "items": {"type": "object", "properties": {
                "seq": {"type": "integer", "description": "the line's number among its instance's lines"},
                "time_ns": time,
                "level": {"type": "string", "enum": ["fault", "error", "warn", "info", "debug"]},
                "source": {"type": "string", "description": "the instance"},
                "text": {"type": "string"}
            }}}}),
            "plugins' log lines of the current and the previous cycle",
        ),
        Image::TYPE_ID => (
            json!({
                "time_ns": time,
                "frame": {"type": "string", "description": "the camera frame (x right, y down, z forward)"},
                "encoding": {"type": "string", "enum": ["rgb8", "jpeg"]},
                "width": {"type": "integer", "description": "px"},
                "height": {"type": "integer", "description": "px"},
                "fx": {"type": "number", "description": "focal length along x, px"},
                "fy": {"type": "number", "description": "focal length along y, px"},
                "cx": {"type": "number", "description": "principal point x, px"},
                "cy": {"type": "number", "description": "principal point y, px"},
                "data": {"type": "string", "contentEncoding": "base64", "description": "the pixels (rgb8 rows, top first) or the JPEG file"}
            }),
            "a camera frame with its pinhole intrinsics",
        ),
        _ => (json!({}), "unknown"),
    };
    json!({"title": schema_name(type_id), "description": desc, "type": "object", "properties": props})
}

/// The JSON of an encoded message.
///
/// # Errors
/// When the bytes do not decode.
pub fn to_json(bytes: &[u8]) -> Result<Value, DecodeError> {
    let (t, _) = peek(bytes)?;
    Ok(match t {
        JointState::TYPE_ID => {
            let m = JointState::decode(bytes)?;
            json!({"time_ns": m.time_ns, "position": m.position, "velocity": m.velocity})
        }
        JointCommand::TYPE_ID => {
            let m = JointCommand::decode(bytes)?;
            let mode = if m.mode == CommandMode::Position {
                "position"
            } else {
                "velocity"
            };
            json!({"time_ns": m.time_ns, "mode": mode, "values": m.values})
        }
        PoseMsg::TYPE_ID => {
            let m = PoseMsg::decode(bytes)?;
            json!({"time_ns": m.time_ns, "vec8": m.vec8})
        }
        CameraCommandMsg::TYPE_ID => {
            let m = CameraCommandMsg::decode(bytes)?;
            json!({"time_ns": m.time_ns, "u_alpha": m.u_alpha, "u_beta": m.u_beta, "u_gamma": m.u_gamma, "u_z": m.u_z, "buttons": m.buttons})
        }
        Event::TYPE_ID => {
            let m = Event::decode(bytes)?;
            json!({"time_ns": m.time_ns, "kind": m.kind.name(), "source": m.source, "text": m.text})
        }
        Metrics::TYPE_ID => {
            let m = Metrics::decode(bytes)?;
            let values: Map<String, Value> =
                m.values.into_iter().map(|(k, v)| (k, json!(v))).collect();
            json!({"time_ns": m.time_ns, "values": values})
        }
        ToolCommand::TYPE_ID => {
            let m = ToolCommand::decode(bytes)?;
            json!({"time_ns": m.time_ns, "position": m.position, "roll": m.roll, "grip": m.grip, "buttons": m.buttons})
        }
        SafetyCommand::TYPE_ID => {
            let m = SafetyCommand::decode(bytes)?;
            json!({"time_ns": m.time_ns, "action": m.action.name(), "robot": m.robot, "source": m.source})
        }
        GripperCommand::TYPE_ID => {
            let m = GripperCommand::decode(bytes)?;
            json!({"time_ns": m.time_ns, "opening": m.opening, "speed": m.speed})
        }
        GripperState::TYPE_ID => {
            let m = GripperState::decode(bytes)?;
            json!({"time_ns": m.time_ns, "opening": m.opening, "velocity": m.velocity})
        }
        Log::TYPE_ID => {
            let m = Log::decode(bytes)?;
            let lines: Vec<Value> = m
                .lines
                .iter()
                .map(|l| json!({"seq": l.seq, "time_ns": l.time_ns, "level": l.level.name(), "source": l.source, "text": l.text}))
                .collect();
            json!({"time_ns": m.time_ns, "lines": lines})
        }
        Image::TYPE_ID => {
            let m = Image::decode(bytes)?;
            json!({"time_ns": m.time_ns, "frame": m.frame, "encoding": m.encoding.name(),
                "width": m.width, "height": m.height, "fx": m.fx, "fy": m.fy, "cx": m.cx, "cy": m.cy,
                "data": BASE64.encode(&m.data)})
        }
        other => {
            return Err(DecodeError::WrongType {
                expected: 0,
                got: other,
            });
        }
    })
}

fn field_f64(v: &Value, k: &'static str) -> Result<f64, DecodeError> {
    v[k].as_f64()
        .ok_or(DecodeError::InvalidValue { field: k, value: 0 })
}

fn field_u64(v: &Value, k: &'static str) -> Result<u64, DecodeError> {
    v[k].as_u64()
        .ok_or(DecodeError::InvalidValue { field: k, value: 0 })
}

fn field_u32(v: &Value, k: &'static str) -> Result<u32, DecodeError> {
    u32::try_from(field_u64(v, k)?).map_err(|_| DecodeError::InvalidValue { field: k, value: 0 })
}

fn field_f64s(v: &Value, k: &'static str) -> Result<Vec<f64>, DecodeError> {
    v[k].as_array()
        .ok_or(DecodeError::InvalidValue { field: k, value: 0 })?
        .iter()
        .map(|x| {
            x.as_f64()
                .ok_or(DecodeError::InvalidValue { field: k, value: 0 })
        })
        .collect()
}

fn field_str(v: &Value, k: &'static str) -> Result<String, DecodeError> {
    v[k].as_str()
        .map(str::to_string)
        .ok_or(DecodeError::InvalidValue { field: k, value: 0 })
}

/// The encoded message of type `type_id` from its JSON (the inverse of
/// [`to_json`]: encoding is deterministic and numbers round-trip, so the
/// bytes are those that were logged).
///
/// # Errors
/// A missing or mistyped field, or a value the message refuses.
pub fn from_json(type_id: u8, v: &Value) -> Result<Vec<u8>, DecodeError> {
    let time_ns = field_u64(v, "time_ns")?;
    let bytes = match type_id {
        JointState::TYPE_ID => JointState {
            time_ns,
            position: field_f64s(v, "position")?,
            velocity: field_f64s(v, "velocity")?,
        }
        .encode(),
        JointCommand::TYPE_ID => {
            let mode = match v["mode"].as_str() {
                Some("position") => CommandMode::Position,
                Some("velocity") => CommandMode::Velocity,
                _ => {
                    return Err(DecodeError::InvalidValue {
                        field: "mode",
                        value: 0,
                    });
                }
            };
            JointCommand {
                time_ns,
                mode,
                values: field_f64s(v, "values")?,
            }
            .encode()
        }
        PoseMsg::TYPE_ID => {
            let a = field_f64s(v, "vec8")?;
            let vec8: [f64; 8] = a.try_into().map_err(|_| DecodeError::InvalidValue {
                field: "vec8",
                value: 0,
            })?;
            PoseMsg { time_ns, vec8 }.encode()
        }
        CameraCommandMsg::TYPE_ID => CameraCommandMsg {
            time_ns,
            u_alpha: field_f64(v, "u_alpha")?,
            u_beta: field_f64(v, "u_beta")?,
            u_gamma: field_f64(v, "u_gamma")?,
            u_z: field_f64(v, "u_z")?,
            buttons: field_u32(v, "buttons")?,
        }
        .encode(),
        Event::TYPE_ID => {
            let kind = match v["kind"].as_str() {
                Some("info") => EventKind::Info,
                Some("hold") => EventKind::Hold,
                Some("fault") => EventKind::Fault,
                Some("watchdog") => EventKind::Watchdog,
                Some("estop") => EventKind::EStop,
                _ => {
                    return Err(DecodeError::InvalidValue {
                        field: "kind",
                        value: 0,
                    });
                }
            };
            Event {
                time_ns,
                kind,
                source: field_str(v, "source")?,
                text: field_str(v, "text")?,
            }
            .encode()
        }
        Metrics::TYPE_ID => {
            let obj = v["values"].as_object().ok_or(DecodeError::InvalidValue {
                field: "values",
                value: 0,
            })?;
            let values = obj
                .iter()
                .map(|(k, x)| {
                    Ok((
                        k.clone(),
                        x.as_f64().ok_or(DecodeError::InvalidValue {
                            field: "values",
                            value: 0,
                        })?,
                    ))
                })
                .collect::<Result<_, DecodeError>>()?;
            Metrics { time_ns, values }.encode()
        }
        ToolCommand::TYPE_ID => {
            let p = field_f64s(v, "position")?;
            let [x, y, z] = p[..] else {
                return Err(DecodeError::InvalidValue {
                    field: "position",
                    value: p.len() as u64,
                });
            };
            ToolCommand {
                time_ns,
                position: [x, y, z],
                roll: field_f64(v, "roll")?,
                grip: field_f64(v, "grip")?,
                buttons: field_u32(v, "buttons")?,
            }
            .encode()
        }
        SafetyCommand::TYPE_ID => SafetyCommand {
            time_ns,
            action: v["action"]
                .as_str()
                .and_then(SafetyAction::from_name)
                .ok_or(DecodeError::InvalidValue {
                    field: "action",
                    value: 0,
                })?,
            robot: field_str(v, "robot")?,
            source: field_str(v, "source")?,
        }
        .encode(),
        GripperCommand::TYPE_ID => GripperCommand {
            time_ns,
            opening: field_f64(v, "opening")?,
            speed: field_f64(v, "speed")?,
        }
        .encode(),
        GripperState::TYPE_ID => GripperState {
            time_ns,
            opening: field_f64(v, "opening")?,
            velocity: field_f64(v, "velocity")?,
        }
        .encode(),
        Log::TYPE_ID => {
            let lines = v["lines"]
                .as_array()
                .ok_or(DecodeError::InvalidValue {
                    field: "lines",
                    value: 0,
                })?
                .iter()
                .map(|l| {
                    let level = [
                        LogLevel::Fault,
                        LogLevel::Error,
                        LogLevel::Warn,
                        LogLevel::Info,
                        LogLevel::Debug,
                    ]
                    .into_iter()
                    .find(|x| Some(x.name()) == l["level"].as_str())
                    .ok_or(DecodeError::InvalidValue {
                        field: "level",
                        value: 0,
                    })?;
                    Ok(LogLine {
                        seq: field_u64(l, "seq")?,
                        time_ns: field_u64(l, "time_ns")?,
                        level,
                        source: field_str(l, "source")?,
                        text: field_str(l, "text")?,
                    })
                })
                .collect::<Result<_, DecodeError>>()?;
            Log { time_ns, lines }.encode()
        }
        Image::TYPE_ID => Image {
            time_ns,
            frame: field_str(v, "frame")?,
            encoding: match v["encoding"].as_str() {
                Some("rgb8") => ImageEncoding::Rgb8,
                Some("jpeg") => ImageEncoding::Jpeg,
                _ => {
                    return Err(DecodeError::InvalidValue {
                        field: "encoding",
                        value: 0,
                    });
                }
            },
            width: field_u32(v, "width")?,
            height: field_u32(v, "height")?,
            fx: field_f64(v, "fx")?,
            fy: field_f64(v, "fy")?,
            cx: field_f64(v, "cx")?,
            cy: field_f64(v, "cy")?,
            data: BASE64
                .decode(field_str(v, "data")?)
                .map_err(|_| DecodeError::InvalidValue {
                    field: "data (not base64)",
                    value: 0,
                })?,
        }
        .encode(),
        other => {
            return Err(DecodeError::WrongType {
                expected: 0,
                got: other,
            });
        }
    };
    // Refuse what the binary form refuses (NaN cannot be in JSON, but lengths can be wrong).
    crate::validate(&bytes)?;
    Ok(bytes)
}

/// Appends the JSON of an encoded message to `out` without building a
/// [`Value`] — the logger's hot path. Same text as `to_json(..).to_string()`.
///
/// # Errors
/// When the bytes do not decode.
pub fn write_json(bytes: &[u8], out: &mut String) -> Result<(), DecodeError> {
    use std::fmt::Write as _;
    let (t, _) = peek(bytes)?;
    let mut ryu = ryu_like::Buffer::default();
    let mut num = |out: &mut String, v: f64| out.push_str(ryu.format(v));
    let nums = |out: &mut String, v: &[f64], num: &mut dyn FnMut(&mut String, f64)| {
        out.push('[');
        for (i, x) in v.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            num(out, *x);
        }
        out.push(']');
    };
    let string =
        |out: &mut String, s: &str| out.push_str(&Value::String(s.to_string()).to_string());
    match t {
        JointState::TYPE_ID => {
            let m = JointState::decode(bytes)?;
            let _ = write!(out, "{{\"time_ns\":{},\"position\":", m.time_ns);
            nums(out, &m.position, &mut num);
            out.push_str(",\"velocity\":");
            nums(out, &m.velocity, &mut num);
            out.push('}');
        }
        JointCommand::TYPE_ID => {
            let m = JointCommand::decode(bytes)?;
            let mode = if m.mode == CommandMode::Position {
                "position"
            } else {
                "velocity"
            };
            let _ = write!(
                out,
                "{{\"time_ns\":{},\"mode\":\"{mode}\",\"values\":",
                m.time_ns
            );
            nums(out, &m.values, &mut num);
            out.push('}');
        }
        CameraCommandMsg::TYPE_ID => {
            let m = CameraCommandMsg::decode(bytes)?;
            let _ = write!(out, "{{\"time_ns\":{},\"u_alpha\":", m.time_ns);
            num(out, m.u_alpha);
            out.push_str(",\"u_beta\":");
            num(out, m.u_beta);
            out.push_str(",\"u_gamma\":");
            num(out, m.u_gamma);
            out.push_str(",\"u_z\":");
            num(out, m.u_z);
            let _ = write!(out, ",\"buttons\":{}}}", m.buttons);
        }
        Metrics::TYPE_ID => {
            let m = Metrics::decode(bytes)?;
            // Keys sorted, as serde_json's map writes them.
            let mut values = m.values;
            values.sort_by(|a, b| a.0.cmp(&b.0));
            values.dedup_by(|a, b| a.0 == b.0);
            let _ = write!(out, "{{\"time_ns\":{},\"values\":{{", m.time_ns);
            for (i, (k, v)) in values.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                string(out, k);
                out.push(':');
                num(out, *v);
            }
            out.push_str("}}");
        }
        _ => out.push_str(&to_json(bytes)?.to_string()),
    }
    Ok(())
}

/// Shortest round-trip float text, exactly as serde_json writes it (both
/// use ryu's `format_finite`).
mod ryu_like {
    /// A reusable formatting buffer.
    #[derive(Default)]
    pub(super) struct Buffer(ryu::Buffer);

    impl Buffer {
        pub(super) fn format(&mut self, v: f64) -> &str {
            // Decoded messages hold finite numbers only.
            self.0.format_finite(v)
        }
    }
}
