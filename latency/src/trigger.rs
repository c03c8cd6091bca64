//! What switches the LED: a PX4 over MAVLink, or a modem-control line of a USB-serial adapter.

use std::time::Duration;

use evade_rigs::clock::Clock;
use evade_rigs::mavlink::command::{Answer, CommandError, command_long};
use evade_rigs::mavlink::params::{ParamEncoding, TriggerParams};
use evade_rigs::mavlink::timesync::{ClockMap, JUMP_TOLERANCE_US, synchronise};
use evade_rigs::mavlink::{Link, Peer, Received};
use mavlink::dialects::common::{MavAutopilot, MavCmd, MavMessage};

use crate::bench::BenchError;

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
    /// an on pulse of TRIG_ACT_TIME per command, timed by CAMERA_TRIGGER.
    DigiCam {
        /// The pulse length, ms, overriding the board's TRIG_ACT_TIME (with a warning).
        pulse_ms: Option<f64>,
    },
    /// MAV_CMD_DO_SET_ACTUATOR, output set 1 (`+1` on, `-1` off); no board timestamp.
    Actuator,
}

/// How to find and trust the board.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConnectOptions {
    /// The autopilot's system id (default: the first autopilot HEARTBEAT).
    pub target_system: Option<u8>,
    /// How long to wait for it.
    pub heartbeat_timeout: Duration,
    /// How long to wait for a lost board to come back (a reboot) before giving up.
    pub reconnect_timeout: Duration,
}

impl Default for ConnectOptions {
    fn default() -> Self {
        ConnectOptions {
            target_system: None,
            heartbeat_timeout: Duration::from_secs(3),
            reconnect_timeout: Duration::from_secs(10),
        }
    }
}

/// Between a pulse's release and the next shot, µs: two camera-trigger polls and the link's
/// jitter, so no shot falls inside a pulse (PX4 would re-arm it: one long pulse).
const PULSE_GUARD_US: f64 = 15_000.0;

/// HEARTBEAT silence (real time) after which an unanswered command means the board is gone,
/// not that an ACK was lost (MAVLink heartbeats come at 1 Hz).
const HEARTBEAT_LOSS: Duration = Duration::from_millis(1200);

/// A PX4 over MAVLink v2.
pub struct MavlinkTrigger {
    link: Link,
    target: (u8, u8),
    mode: MavMode,
    map: ClockMap,
    pulse_ms: f64,
    encoding: ParamEncoding,
    last_seq: Option<u32>,
    last_on_edge_us: Option<f64>,
    /// When the last pulse ends (host µs, estimated when no CAMERA_TRIGGER came).
    pulse_end_us: Option<f64>,
    timeout: Duration,
    retries: usize,
    options: ConnectOptions,
    port: String,
    /// CAMERA_TRIGGERs dropped as stale.
    pub stale_triggers: usize,
    /// Reboots noticed.
    pub reboots: usize,
}

fn board_err(port: &str, e: impl std::fmt::Display) -> BenchError {
    BenchError::Board(format!("{port}: {e}"))
}

fn describe_peers(link: &Link) -> String {
    let peers = link.peers();
    if peers.is_empty() {
        return "no HEARTBEAT at all".into();
    }
    peers
        .iter()
        .map(|p| {
            format!(
                "{}/{} ({:?}, {:?})",
                p.system_id, p.component_id, p.heartbeat.mavtype, p.heartbeat.autopilot
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Waits for the autopilot's HEARTBEAT: the one named by `target_system`, else the first
/// autopilot (a ground station or companion on the same link is skipped).
pub fn find_autopilot(
    link: &Link,
    target_system: Option<u8>,
    timeout: Duration,
    port: &str,
) -> Result<Peer, BenchError> {
    link.wait_for_peer(timeout, |p| {
        p.is_autopilot() && target_system.is_none_or(|s| p.system_id == s)
    })
    .map_err(|e| board_err(port, e))?
    .ok_or_else(|| {
        let want = match target_system {
            Some(s) => format!("an autopilot HEARTBEAT from system {s}"),
            None => "an autopilot HEARTBEAT".into(),
        };
        BenchError::Board(format!(
            "{port}: no {want} within {timeout:?} (heard: {}): is a PX4 connected, at the right \
             baud rate, with MAVLink on this port{}?",
            describe_peers(link),
            if target_system.is_some() {
                ", and is --target-system right"
            } else {
                ""
            }
        ))
    })
}

impl MavlinkTrigger {
    /// Finds the autopilot, synchronises clocks with TIMESYNC and, in camera-trigger mode,
    /// checks PX4's camera-trigger parameters (refusing settings that cannot work).
    pub fn connect(
        link: Link,
        mode: MavMode,
        port: &str,
        options: ConnectOptions,
    ) -> Result<Self, BenchError> {
        let peer = find_autopilot(
            &link,
            options.target_system,
            options.heartbeat_timeout,
            port,
        )?;
        let target = (peer.system_id, peer.component_id);
        let encoding = match peer.heartbeat.autopilot {
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => ParamEncoding::CCast,
            _ => ParamEncoding::Bytewise,
        };
        let map = synchronise(&link, target, 8, Duration::from_millis(500))
            .map_err(|e| board_err(port, e))?
            .ok_or_else(|| board_err(port, "no TIMESYNC reply"))?;
        let mut pulse_ms = 0.0;
        if let MavMode::DigiCam { pulse_ms: given } = mode {
            let p = TriggerParams::read(&link, target, encoding, Duration::from_millis(300))
                .map_err(|e| board_err(port, e))?;
            let problems = p.problems();
            if !problems.is_empty() {
                return Err(BenchError::Board(format!(
                    "{port}: PX4's camera trigger cannot drive the LED:\n  {}",
                    problems.join("\n  ")
                )));
            }
            let unread = p.unread();
            if !unread.is_empty() {
                tracing::warn!(
                    "{port}: the board did not report {}: their values are not checked",
                    unread.join(", ")
                );
            }
            pulse_ms = match (given, p.act_time_ms) {
                (Some(g), Some(board)) => {
                    if (g - board).abs() > 1e-3 {
                        tracing::warn!(
                            "{port}: --pulse-ms {g} overrides the board's TRIG_ACT_TIME {board} ms"
                        );
                    }
                    g
                }
                (Some(g), None) => g,
                (None, Some(board)) => board,
                (None, None) => {
                    return Err(board_err(
                        port,
                        "the board did not report TRIG_ACT_TIME: give the pulse length with --pulse-ms",
                    ));
                }
            };
            if !(pulse_ms.is_finite() && pulse_ms > 0.0) {
                return Err(board_err(
                    port,
                    format!("the pulse length {pulse_ms} ms is not positive"),
                ));
            }
        }
        Ok(MavlinkTrigger {
            link,
            target,
            mode,
            map,
            pulse_ms,
            encoding,
            last_seq: None,
            last_on_edge_us: None,
            pulse_end_us: None,
            timeout: Duration::from_millis(500),
            retries: 3,
            options,
            port: port.to_string(),
            stale_triggers: 0,
            reboots: 0,
        })
    }

    /// The board's clock on ours.
    pub fn clock_map(&self) -> ClockMap {
        self.map
    }

    /// The pulse length in use, ms (camera-trigger mode).
    pub fn pulse_ms(&self) -> f64 {
        self.pulse_ms
    }

    /// How integers in the board's parameters are encoded.
    pub fn param_encoding(&self) -> ParamEncoding {
        self.encoding
    }

    /// Real time since the board's last HEARTBEAT.
    fn heartbeat_silence(&self) -> Duration {
        self.link
            .peer(self.target.0, self.target.1)
            .map_or(Duration::MAX, |p| p.seen.elapsed())
    }

    fn heartbeats(&self) -> u64 {
        self.link
            .peer(self.target.0, self.target.1)
            .map_or(0, |p| p.count)
    }

    /// Re-synchronises clocks; says so when the offset jumped (a reboot).
    fn resync(&mut self, why: &str) -> Result<(), BenchError> {
        let fresh = synchronise(&self.link, self.target, 8, Duration::from_millis(500))
            .map_err(|e| board_err(&self.port, e))?
            .ok_or_else(|| board_err(&self.port, "no TIMESYNC reply after a reboot"))?;
        if self.map.is_jump(&fresh, JUMP_TOLERANCE_US) {
            tracing::warn!(
                "{}: the board rebooted ({why}; its clock moved by {:.3} s): clocks re-synchronised",
                self.port,
                (fresh.offset_us - self.map.offset_us) * 1e-6
            );
            self.reboots += 1;
            self.last_seq = None;
        }
        self.map = fresh;
        Ok(())
    }

    fn command(
        &mut self,
        command: MavCmd,
        params: [f32; 7],
        mut evidence: impl FnMut(&Received) -> bool,
    ) -> Result<(f64, Answer), BenchError> {
        let first = command_long(
            &self.link,
            self.target,
            command,
            params,
            self.retries,
            self.timeout,
            &mut evidence,
        );
        match first {
            Err(CommandError::NoAck { .. }) if self.heartbeat_silence() > HEARTBEAT_LOSS => {
                // Not a lost ACK: the board is gone. Wait for it (a reboot), then go on.
                tracing::warn!(
                    "{}: lost the board's HEARTBEAT; waiting up to {:?} for it to come back",
                    self.port,
                    self.options.reconnect_timeout
                );
                let seen = self.heartbeats();
                let back = self
                    .link
                    .wait_for_peer(self.options.reconnect_timeout, |p| {
                        (p.system_id, p.component_id) == self.target && p.count > seen
                    })
                    .map_err(|e| board_err(&self.port, e))?;
                if back.is_none() {
                    return Err(board_err(
                        &self.port,
                        format!(
                            "the board stopped sending HEARTBEAT and did not come back within {:?}",
                            self.options.reconnect_timeout
                        ),
                    ));
                }
                tracing::warn!("{}: the board is back", self.port);
                self.resync("HEARTBEAT lost")?;
                command_long(
                    &self.link,
                    self.target,
                    command,
                    params,
                    self.retries,
                    self.timeout,
                    &mut evidence,
                )
                .map_err(|e| self.explain(e))
            }
            other => other.map_err(|e| self.explain(e)),
        }
    }

    fn explain(&self, e: CommandError) -> BenchError {
        let hint = match (&e, self.mode) {
            (CommandError::NoAck { .. }, MavMode::DigiCam { .. }) => {
                " (is TRIG_MODE 1? With TRIG_MODE 0 the camera-trigger driver does not run and nobody answers)"
            }
            _ => "",
        };
        BenchError::Board(format!("{}: {e}{hint}", self.port))
    }

    fn is_trigger(&self, m: &Received) -> bool {
        m.from().0 == self.target.0 && matches!(m.msg, MavMessage::CAMERA_TRIGGER(_))
    }

    /// One camera shot: waits out the last pulse, commands, and times the pin by the board's
    /// CAMERA_TRIGGER (matched by `seq` and an expected time window).
    fn shoot(&mut self) -> Result<Edge, BenchError> {
        if let Some(end) = self.pulse_end_us {
            self.link.clock().sleep_until_us(end + PULSE_GUARD_US);
        }
        let target_sys = self.target.0;
        let stale = self.link.discard(|m| {
            m.from().0 == target_sys && matches!(m.msg, MavMessage::CAMERA_TRIGGER(_))
        });
        if stale > 0 {
            self.stale_triggers += stale;
            tracing::warn!(
                "{}: dropped {stale} stale CAMERA_TRIGGER before a shot",
                self.port
            );
        }
        let start = self.link.clock().now_us();
        let (sent, answer) = self.command(
            MavCmd::MAV_CMD_DO_DIGICAM_CONTROL,
            [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
            |m| m.from().0 == target_sys && matches!(m.msg, MavMessage::CAMERA_TRIGGER(_)),
        )?;
        let mut first: Option<(u32, f64)> = None;
        let mut last_edge = None;
        let mut pending = match answer {
            Answer::Evidence(m) => Some(*m),
            Answer::Ack(_) => None,
        };
        let deadline = std::time::Instant::now() + Duration::from_millis(500);
        loop {
            let m = match pending.take() {
                Some(m) => Some(m),
                None => {
                    let left = deadline.saturating_duration_since(std::time::Instant::now());
                    // After the first, only what is already here (a retry's second shot).
                    let wait = if first.is_some() {
                        Duration::ZERO
                    } else {
                        left
                    };
                    self.link
                        .wait_for(wait, |m| self.is_trigger(m))
                        .map_err(|e| board_err(&self.port, e))?
                }
            };
            let Some(m) = m else { break };
            let MavMessage::CAMERA_TRIGGER(c) = m.msg else {
                continue;
            };
            if self.last_seq.is_some_and(|l| c.seq <= l) {
                self.resync(&format!("CAMERA_TRIGGER seq restarted at {}", c.seq))?;
            }
            let edge = self.map.to_host_us(c.time_usec as f64);
            // The pin cannot move before the command left, nor after its trigger arrived. The
            // clock map is good to a round trip; 20 ms more above also admits an emulated board
            // on a virtual clock, which announces a shot before its pin moves.
            let slack = self.map.rtt_us + 2000.0;
            if edge < start - slack || edge > m.at_us + slack + 20_000.0 {
                self.stale_triggers += 1;
                tracing::warn!(
                    "{}: dropped a stale CAMERA_TRIGGER (seq {}, {:.1} ms outside the command's window)",
                    self.port,
                    c.seq,
                    if edge < start {
                        (start - edge) / 1e3
                    } else {
                        (edge - m.at_us) / 1e3
                    }
                );
                self.last_seq = Some(c.seq);
                continue;
            }
            self.last_seq = Some(c.seq);
            if first.is_none() {
                first = Some((c.seq, edge));
            }
            last_edge = Some(edge);
        }
        let edge = first.map(|f| f.1);
        if edge.is_none() {
            tracing::warn!(
                "{}: no CAMERA_TRIGGER after the shot (CAM_CAP_FBACK must be 0, and PX4 streams \
                 CAMERA_TRIGGER only on MAVLink instances in onboard, config or external-vision mode)",
                self.port
            );
        }
        // A second shot (a retry whose ACK was lost) re-armed the pulse: it ends after the last.
        let release_from = last_edge.unwrap_or(sent + self.map.rtt_us + 10_000.0);
        self.pulse_end_us = Some(release_from + self.pulse_ms * 1000.0);
        self.last_on_edge_us = edge;
        Ok(Edge {
            sent_us: sent,
            board_edge_us: edge,
        })
    }
}

impl Trigger for MavlinkTrigger {
    fn switch(&mut self, on: bool) -> Result<Edge, BenchError> {
        match self.mode {
            MavMode::DigiCam { .. } => {
                if on {
                    return self.shoot();
                }
                let edge = self.last_on_edge_us.and(self.pulse_end_us);
                let sent = self.link.clock().now_us();
                Ok(Edge {
                    sent_us: edge.unwrap_or(sent).min(sent),
                    board_edge_us: edge,
                })
            }
            MavMode::Actuator => {
                let v = if on { 1.0 } else { -1.0 };
                let (sent, _) = self.command(
                    MavCmd::MAV_CMD_DO_SET_ACTUATOR,
                    [v, v, v, v, v, v, 0.0],
                    |_| false,
                )?;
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
            MavMode::DigiCam { .. } => format!(
                "PX4 {}/{} on {} (DO_DIGICAM_CONTROL, {} ms pulse, CAMERA_TRIGGER + TIMESYNC, rtt {:.0} us)",
                self.target.0, self.target.1, self.port, self.pulse_ms, self.map.rtt_us
            ),
            MavMode::Actuator => format!(
                "PX4 {}/{} on {} (DO_SET_ACTUATOR)",
                self.target.0, self.target.1, self.port
            ),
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
