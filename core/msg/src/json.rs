//! Messages as JSON, with a JSON Schema per type: the encoding of trocar's
//! MCAP logs (`message_encoding = "json"`, `schema_encoding = "jsonschema"`),
//! which Foxglove opens natively and any JSON reader can parse. Numbers are
//! written in their shortest round-trip form, so JSON → message is exact.

use serde_json::{Map, Value, json};

use crate::{
    CameraCommandMsg, CommandMode, DecodeError, Event, EventKind, JointCommand, JointState,
    Message, Metrics, PoseMsg, peek,
};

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
        _ => (json!({}), "unknown"),
    };
    json!({"title": schema_name(type_id), "description": desc, "type": "object", "properties": props})
}

fn kind_name(k: EventKind) -> &'static str {
    match k {
        EventKind::Info => "info",
        EventKind::Hold => "hold",
        EventKind::Fault => "fault",
        EventKind::Watchdog => "watchdog",
        EventKind::EStop => "estop",
    }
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
            json!({"time_ns": m.time_ns, "kind": kind_name(m.kind), "source": m.source, "text": m.text})
        }
        Metrics::TYPE_ID => {
            let m = Metrics::decode(bytes)?;
            let values: Map<String, Value> =
                m.values.into_iter().map(|(k, v)| (k, json!(v))).collect();
            json!({"time_ns": m.time_ns, "values": values})
        }
        other => {
            return Err(DecodeError::WrongType {
                expected: 0,
                got: other,
            });
        }
    })
}
