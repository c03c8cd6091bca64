//! What switches the LED: a PX4 over MAVLink, or a modem-control line of a USB-serial adapter.

use std::time::Duration;

use mavlink::dialects::common::{COMMAND_LONG_DATA, MavCmd, MavMessage, MavResult, TIMESYNC_DATA};

use crate::bench::BenchError;
use crate::clock::Clock;
use crate::mav::Link;

/// One commanded LED edge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// When the command left the host, µs.
    pub sent_us: f64,
    /// When the pin moved, on the host clock, when the board reports it.
    pub board_edge_us: Option<f64>,
}

/// Something that switches the LED.
pub trait Trigger {
    /// Switches the LED on or off.
    fn switch(&mut self, on: bool) -> Result<Edge, BenchError>;
    /// Whether the next off edge follows the last on edge by itself (a camera-trigger pulse).
    fn off_is_automatic(&self) -> bool {
        false
    }
    /// A description for reports.
    fn describe(&self) -> String;
}

/// How the PX4 moves the LED.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MavMode {
    /// MAV_CMD_DO_DIGICAM_CONTROL through the camera-trigger driver (GPIO, TRIG_INTERFACE 1):
    /// an on pulse of `pulse_ms` (TRIG_ACT_TIME) per command, timed by CAMERA_TRIGGER.
    DigiCam {
        /// The board's TRIG_ACT_TIME, ms.
        pulse_ms: f64,
    },
    /// MAV_CMD_DO_SET_ACTUATOR, output set 1 (`+1` on, `-1` off); no board timestamp.
    Actuator,
}

/// A PX4 over MAVLink v2.
pub struct MavlinkTrigger {
    link: Link,
    target: (u8, u8),
    mode: MavMode,
    /// Board boot time minus host time, µs (from TIMESYNC, minimum round trip).
    offset_us: f64,
    /// The best TIMESYNC round trip, µs.
    pub rtt_us: f64,
    last_on_edge_us: Option<f64>,
    timeout: Duration,
    retries: usize,
    port: String,
}

impl MavlinkTrigger {
    /// Waits for a HEARTBEAT (3 s), then synchronises clocks with TIMESYNC.
    pub fn connect(mut link: Link, mode: MavMode, port: &str) -> Result<Self, BenchError> {
        let hb = link
            .wait_for(Duration::from_secs(3), |m| matches!(m.msg, MavMessage::HEARTBEAT(_)))
            .map_err(|e| BenchError::Board(format!("{port}: {e}")))?
            .ok_or_else(|| {
                BenchError::Board(format!(
                    "{port}: no MAVLink HEARTBEAT within 3 s: is a PX4 connected, at the right baud rate, with MAVLink on this port?"
                ))
            })?;
        let target = (hb.header.system_id as u8, hb.header.component_id);
        let mut best: Option<(f64, f64)> = None;
        for _ in 0..8 {
            let clock = link.clock().clone();
            let t0 = clock.now_us();
            let ts1 = (t0 * 1000.0) as i64;
            link.send(&MavMessage::TIMESYNC(TIMESYNC_DATA { tc1: 0, ts1 }))
                .map_err(|e| BenchError::Board(format!("{port}: {e}")))?;
            let reply = link
                .wait_for(
                    Duration::from_millis(500),
                    |m| matches!(&m.msg, MavMessage::TIMESYNC(t) if t.tc1 != 0 && t.ts1 == ts1),
                )
                .map_err(|e| BenchError::Board(format!("{port}: {e}")))?;
            if let Some(r) = reply
                && let MavMessage::TIMESYNC(t) = r.msg
            {
                let rtt = r.at_us - t0;
                let offset = t.tc1 as f64 / 1000.0 - (t0 + r.at_us) / 2.0;
                if best.is_none_or(|(b, _)| rtt < b) {
                    best = Some((rtt, offset));
                }
            }
        }
        let (rtt_us, offset_us) =
            best.ok_or_else(|| BenchError::Board(format!("{port}: no TIMESYNC reply")))?;
        Ok(MavlinkTrigger {
            link,
            target,
            mode,
            offset_us,
            rtt_us,
            last_on_edge_us: None,
            timeout: Duration::from_millis(500),
            retries: 3,
            port: port.to_string(),
        })
    }

    fn command(&mut self, command: MavCmd, params: [f32; 7]) -> Result<f64, BenchError> {
        for attempt in 0..self.retries {
            let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: params[0],
                param2: params[1],
                param3: params[2],
                param4: params[3],
                param5: params[4],
                param6: params[5],
                param7: params[6],
                command,
                target_system: self.target.0,
                target_component: self.target.1,
                confirmation: attempt as u8,
            });
            let sent = self
                .link
                .send(&msg)
                .map_err(|e| BenchError::Board(format!("{}: {e}", self.port)))?;
            let ack = self
                .link
                .wait_for(
                    self.timeout,
                    |m| matches!(&m.msg, MavMessage::COMMAND_ACK(a) if a.command == command),
                )
                .map_err(|e| BenchError::Board(format!("{}: {e}", self.port)))?;
            match ack.map(|m| m.msg) {
                Some(MavMessage::COMMAND_ACK(a)) if a.result == MavResult::MAV_RESULT_ACCEPTED => {
                    return Ok(sent);
                }
                Some(MavMessage::COMMAND_ACK(a)) => {
                    return Err(BenchError::Board(format!(
                        "{}: {command:?} refused: {:?}",
                        self.port, a.result
                    )));
                }
                _ => tracing::warn!(
                    "{}: no COMMAND_ACK for {command:?} (attempt {})",
                    self.port,
                    attempt + 1
                ),
            }
        }
        Err(BenchError::Board(format!(
            "{}: the board did not acknowledge {command:?} after {} attempts of {:?}",
            self.port, self.retries, self.timeout
        )))
    }
}

impl Trigger for MavlinkTrigger {
    fn switch(&mut self, on: bool) -> Result<Edge, BenchError> {
        match self.mode {
            MavMode::DigiCam { pulse_ms } => {
                if !on {
                    let edge = self.last_on_edge_us.map(|t| t + pulse_ms * 1000.0);
                    let sent = self.link.clock().now_us();
                    return Ok(Edge {
                        sent_us: edge.unwrap_or(sent).min(sent),
                        board_edge_us: edge,
                    });
                }
                let sent = self.command(
                    MavCmd::MAV_CMD_DO_DIGICAM_CONTROL,
                    [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
                )?;
                let trig = self
                    .link
                    .wait_for(Duration::from_millis(500), |m| {
                        matches!(m.msg, MavMessage::CAMERA_TRIGGER(_))
                    })
                    .map_err(|e| BenchError::Board(format!("{}: {e}", self.port)))?;
                let edge = match trig.map(|m| m.msg) {
                    Some(MavMessage::CAMERA_TRIGGER(c)) => {
                        Some(c.time_usec as f64 - self.offset_us)
                    }
                    _ => {
                        tracing::warn!(
                            "{}: no CAMERA_TRIGGER after the trigger command",
                            self.port
                        );
                        None
                    }
                };
                self.last_on_edge_us = edge;
                Ok(Edge {
                    sent_us: sent,
                    board_edge_us: edge,
                })
            }
            MavMode::Actuator => {
                let v = if on { 1.0 } else { -1.0 };
                let sent =
                    self.command(MavCmd::MAV_CMD_DO_SET_ACTUATOR, [v, v, v, v, v, v, 0.0])?;
                Ok(Edge {
                    sent_us: sent,
                    board_edge_us: None,
                })
            }
        }
    }

    fn off_is_automatic(&self) -> bool {
        matches!(self.mode, MavMode::DigiCam { .. })
    }

    fn describe(&self) -> String {
        match self.mode {
            MavMode::DigiCam { pulse_ms } => format!(
                "PX4 on {} (DO_DIGICAM_CONTROL, {pulse_ms} ms pulse, CAMERA_TRIGGER + TIMESYNC, rtt {:.0} us)",
                self.port, self.rtt_us
            ),
            MavMode::Actuator => format!("PX4 on {} (DO_SET_ACTUATOR)", self.port),
        }
    }
}

/// A USB-serial adapter's RTS or DTR line driving the LED (through a transistor or directly
/// with a series resistor).
pub struct ModemLineTrigger {
    port: Box<dyn serialport::SerialPort>,
    rts: bool,
    clock: Clock,
    name: String,
}

impl ModemLineTrigger {
    /// Opens `path` and drives RTS (`rts`) or DTR.
    pub fn open(path: &str, rts: bool, clock: Clock) -> Result<Self, BenchError> {
        let port = serialport::new(path, 115_200)
            .timeout(Duration::from_millis(100))
            .open()
            .map_err(|e| BenchError::Board(format!("cannot open {path}: {e}")))?;
        Ok(ModemLineTrigger {
            port,
            rts,
            clock,
            name: path.to_string(),
        })
    }
}

impl Trigger for ModemLineTrigger {
    fn switch(&mut self, on: bool) -> Result<Edge, BenchError> {
        let r = if self.rts {
            self.port.write_request_to_send(on)
        } else {
            self.port.write_data_terminal_ready(on)
        };
        let t = self.clock.now_us();
        r.map_err(|e| BenchError::Board(format!("{}: cannot set the line: {e}", self.name)))?;
        Ok(Edge {
            sent_us: t,
            board_edge_us: Some(t),
        })
    }

    fn describe(&self) -> String {
        format!(
            "{} line of {}",
            if self.rts { "RTS" } else { "DTR" },
            self.name
        )
    }
}
