//! Orders to the supervisor: engage, hold, reset, e-stop — obeyed, or
//! refused with the reason its acknowledgement carries.

use trocar_msg::{EventKind, SafetyAction, SafetyCommand};

use super::{State, Supervisor};

impl Supervisor {
    /// Handles an order (engage, hold, reset, e-stop) addressed to this
    /// robot or to every robot: `None` when it is for another robot, else
    /// what was done (`Ok`) or why it was refused (`Err`), for the
    /// acknowledgement.
    pub fn command(&mut self, now: u64, cmd: &SafetyCommand) -> Option<Result<String, String>> {
        if !(cmd.robot.is_empty() || cmd.robot == self.robot) {
            return None;
        }
        let who = if cmd.source.is_empty() {
            "(unnamed)"
        } else {
            cmd.source.as_str()
        };
        let refuse = |s: &mut Self, r: String| {
            s.refuse_request(now, format!("{} by {who} refused: {r}", cmd.action.name()));
            Err(r)
        };
        Some(match cmd.action {
            SafetyAction::EStop => {
                self.estop(now, who);
                Ok("e-stopped: FAULT".into())
            }
            SafetyAction::Hold => {
                if matches!(self.state, State::Engaged | State::Ready) {
                    self.hold(now, format!("hold ordered by {who}"));
                    Ok("held".into())
                } else {
                    Ok(format!("nothing to hold in {}", self.state.name()))
                }
            }
            SafetyAction::Engage => match self.state {
                State::Ready | State::Hold => {
                    if let Some(r) = self.stale_reason(now) {
                        refuse(self, r)
                    } else {
                        self.engage(now, format!("engaged by {who}"));
                        Ok("engaged".into())
                    }
                }
                State::Engaged => Ok("engaged already".into()),
                State::Idle => refuse(self, "no joint state from the driver yet".into()),
                State::Fault => refuse(self, "in FAULT, reset first".into()),
            },
            SafetyAction::Reset => {
                if self.state != State::Fault {
                    return Some(Ok(format!("nothing to reset in {}", self.state.name())));
                }
                if let Some(r) = self.fault_persists(now) {
                    refuse(self, r)
                } else {
                    self.cause = None;
                    self.go(
                        now,
                        State::Ready,
                        EventKind::Info,
                        format!("reset by {who}"),
                    );
                    Ok("reset: READY".into())
                }
            }
        })
    }

    /// Refuses an order its sender may not give (`why`), for the log.
    pub fn refuse_order(&mut self, now: u64, cmd: &SafetyCommand, why: &str) {
        let who = if cmd.source.is_empty() {
            "(unnamed)"
        } else {
            cmd.source.as_str()
        };
        self.refuse_request(
            now,
            format!("{} by {who} refused: {why}", cmd.action.name()),
        );
    }
}
