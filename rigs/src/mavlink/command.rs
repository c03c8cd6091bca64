//! COMMAND_LONG with retries, and the COMMAND_ACK that answers it.
//!
//! An ACK answers our command only when it names the command, comes from the target we sent it
//! to, and is addressed to us (or to nobody: senders without MAVLink 2 extensions leave the
//! target fields 0). Anything else on the link (a ground station's ACKs, a duplicate of an
//! earlier ACK) is left alone or discarded before the next command.

use std::time::Duration;

use mavlink::dialects::common::{
    COMMAND_ACK_DATA, COMMAND_LONG_DATA, MavCmd, MavMessage, MavResult,
};

use super::link::{Link, LinkError, Received};

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CommandError {
    /// The link failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The target answered with something other than ACCEPTED.
    #[error("{command:?} refused by {}/{}: {result:?}", target.0, target.1)]
    Refused {
        /// The command.
        command: MavCmd,
        /// The target.
        target: (u8, u8),
        /// Its answer.
        result: MavResult,
    },
    /// No answer after every attempt.
    #[error("{}/{} did not acknowledge {command:?} after {attempts} attempts of {timeout:?}", target.0, target.1)]
    NoAck {
        /// The command.
        command: MavCmd,
        /// The target.
        target: (u8, u8),
        /// Attempts made.
        attempts: usize,
        /// Wait per attempt.
        timeout: Duration,
    },
}

/// Whether `m` is the COMMAND_ACK of `command` from `target` to `us`.
pub fn is_ack_for(m: &Received, command: MavCmd, target: (u8, u8), us: (u8, u8)) -> bool {
    match &m.msg {
        MavMessage::COMMAND_ACK(a) => {
            a.command == command && m.from() == target && addressed_to(a, us)
        }
        _ => false,
    }
}

fn addressed_to(a: &COMMAND_ACK_DATA, us: (u8, u8)) -> bool {
    (a.target_system == 0 || a.target_system == us.0)
        && (a.target_component == 0 || a.target_component == us.1)
}

/// How one attempt of a command ended.
#[derive(Clone, Debug)]
pub enum Answer {
    /// The matching ACK.
    Ack(COMMAND_ACK_DATA),
    /// Another message the caller accepts as proof that the command ran (a CAMERA_TRIGGER
    /// after a camera shot whose ACK was lost).
    Evidence(Box<Received>),
}

/// Sends `command` with `params` to `target` up to `attempts` times (`confirmation` counting
/// up, as MAVLink asks), waiting `timeout` for each answer. `evidence` may accept another
/// message as the answer. Returns the send time of the answered attempt and the answer.
pub fn command_long(
    link: &Link,
    target: (u8, u8),
    command: MavCmd,
    params: [f32; 7],
    attempts: usize,
    timeout: Duration,
    mut evidence: impl FnMut(&Received) -> bool,
) -> Result<(f64, Answer), CommandError> {
    let us = (link.config().system_id, link.config().component_id);
    // Duplicated or late ACKs of an earlier command would answer this one.
    let stale = link.discard(|m| is_ack_for(m, command, target, us));
    if stale > 0 {
        tracing::debug!("dropped {stale} stale COMMAND_ACK of {command:?}");
    }
    for attempt in 0..attempts.max(1) {
        let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            param5: params[4],
            param6: params[5],
            param7: params[6],
            command,
            target_system: target.0,
            target_component: target.1,
            confirmation: attempt.min(255) as u8,
        });
        let sent = link.send(&msg)?;
        loop {
            let got = link.wait_for(timeout, |m| {
                is_ack_for(m, command, target, us) || evidence(m)
            })?;
            match got {
                Some(m) => match m.msg {
                    MavMessage::COMMAND_ACK(a) if is_ack_for(&m, command, target, us) => {
                        match a.result {
                            MavResult::MAV_RESULT_ACCEPTED => {
                                return Ok((sent, Answer::Ack(a)));
                            }
                            // Still running: its final ACK follows.
                            MavResult::MAV_RESULT_IN_PROGRESS => continue,
                            result => {
                                return Err(CommandError::Refused {
                                    command,
                                    target,
                                    result,
                                });
                            }
                        }
                    }
                    _ => return Ok((sent, Answer::Evidence(Box::new(m)))),
                },
                None => {
                    tracing::warn!(
                        "no COMMAND_ACK for {command:?} from {}/{} (attempt {} of {attempts})",
                        target.0,
                        target.1,
                        attempt + 1
                    );
                    break;
                }
            }
        }
    }
    Err(CommandError::NoAck {
        command,
        target,
        attempts,
        timeout,
    })
}
