//! A PX4 autopilot on the other end of a serial line, for testing the bench without hardware:
//! it speaks MAVLink v2 (HEARTBEAT, TIMESYNC, COMMAND_LONG → COMMAND_ACK, CAMERA_TRIGGER) and
//! drives a simulated LED with PX4's timing: the receiver's delay, the camera-trigger driver
//! polling `vehicle_command` every 5 ms, a TRIG_ACT_TIME pulse, and actuator outputs updated at
//! 400 Hz. Faults can be injected: a board that never answers, or one that vanishes.

use std::io::{Read, Write};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mavlink::dialects::common::{
    CAMERA_TRIGGER_DATA, COMMAND_ACK_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage,
    MavResult, MavType, TIMESYNC_DATA,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::clock::Clock;
use crate::mav::Link;

/// The LED's true history on the bench clock: what a simulated sensor sees.
#[derive(Debug, Default)]
pub struct LedLine {
    /// `(time µs, on)` edges in time order.
    pub edges: Vec<(f64, bool)>,
}

impl LedLine {
    /// Records an edge (kept in time order).
    pub fn push(&mut self, t_us: f64, on: bool) {
        let i = self.edges.partition_point(|e| e.0 <= t_us);
        self.edges.insert(i, (t_us, on));
    }

    /// The first edge to `on` at or after `t_us`.
    pub fn next_edge(&self, t_us: f64, on: bool) -> Option<f64> {
        self.edges
            .iter()
            .find(|e| e.0 >= t_us && e.1 == on)
            .map(|e| e.0)
    }
}

/// Faults to inject.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Faults {
    /// Never answer anything.
    pub silent: bool,
    /// Close the line after this many commands.
    pub vanish_after_commands: Option<usize>,
}

/// How the emulated board behaves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Px4Config {
    /// TRIG_ACT_TIME: how long the camera-trigger pulse stays on, ms.
    pub trig_act_time_ms: f64,
    /// The camera-trigger driver's polling interval, µs (PX4: 5000).
    pub trigger_poll_us: f64,
    /// Extra time each poll cycle takes (run time and work-queue scheduling), µs range. PX4
    /// reschedules the driver 5 ms after each run, so its poll grid wanders; without this the
    /// pin edges would be phase-locked to a fixed 5 ms grid and alias with a camera's frames.
    pub poll_overrun_us: (f64, f64),
    /// USB and receiver-thread delay before a command is published, µs range.
    pub rx_delay_us: (f64, f64),
    /// Actuator output update interval, µs (400 Hz PWM: 2500).
    pub actuator_update_us: f64,
    /// Board boot time minus host time, µs.
    pub board_offset_us: f64,
    /// Faults to inject.
    pub faults: Faults,
}

impl Default for Px4Config {
    fn default() -> Self {
        Px4Config {
            trig_act_time_ms: 500.0,
            trigger_poll_us: 5000.0,
            poll_overrun_us: (20.0, 250.0),
            rx_delay_us: (150.0, 1100.0),
            actuator_update_us: 2500.0,
            board_offset_us: 987_654_321.0,
            faults: Faults::default(),
        }
    }
}

/// Runs the emulator on `reader`/`writer` (a pty master) until the line closes or a vanish
/// fault fires. Blocks: run it on its own thread.
pub fn run(
    reader: Box<dyn Read + Send>,
    writer: Box<dyn Write + Send>,
    clock: Clock,
    config: Px4Config,
    led: Arc<Mutex<LedLine>>,
    seed: u64,
) {
    let mut link = Link::new(reader, writer, clock.clone(), 1, 1);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut next_poll = rng.random_range(0.0..config.trigger_poll_us);
    let act_phase = rng.random_range(0.0..config.actuator_update_us);
    let board = |host_us: f64| host_us + config.board_offset_us;
    let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        mavlink_version: 3,
        ..HEARTBEAT_DATA::DEFAULT
    });
    let (mut commands, mut seq) = (0usize, 0u32);
    loop {
        if !config.faults.silent && link.send(&heartbeat).is_err() {
            return;
        }
        let got = match link.wait_for(Duration::from_millis(200), |_| true) {
            Ok(Some(m)) => m,
            Ok(None) => continue,
            Err(_) => return,
        };
        if config.faults.silent {
            continue;
        }
        match got.msg {
            MavMessage::TIMESYNC(t) if t.tc1 == 0 => {
                let reply = TIMESYNC_DATA {
                    tc1: (board(clock.now_us()) * 1000.0) as i64,
                    ts1: t.ts1,
                };
                if link.send(&MavMessage::TIMESYNC(reply)).is_err() {
                    return;
                }
            }
            MavMessage::COMMAND_LONG(c) => {
                commands += 1;
                if config
                    .faults
                    .vanish_after_commands
                    .is_some_and(|n| commands > n)
                {
                    return;
                }
                let t_rx =
                    clock.now_us() + rng.random_range(config.rx_delay_us.0..config.rx_delay_us.1);
                let result = match c.command {
                    MavCmd::MAV_CMD_DO_DIGICAM_CONTROL if c.param5 == 1.0 => {
                        // The driver sees the command at its next poll and engages at once.
                        while next_poll < t_rx {
                            next_poll += config.trigger_poll_us
                                + rng.random_range(
                                    config.poll_overrun_us.0..=config.poll_overrun_us.1,
                                );
                        }
                        let engage = next_poll;
                        let release = engage + config.trig_act_time_ms * 1000.0;
                        if let Ok(mut l) = led.lock() {
                            l.push(engage, true);
                            l.push(release, false);
                        }
                        seq += 1;
                        let ack = ack(c.command, MavResult::MAV_RESULT_ACCEPTED);
                        let trig = MavMessage::CAMERA_TRIGGER(CAMERA_TRIGGER_DATA {
                            time_usec: board(engage).max(0.0) as u64,
                            seq,
                        });
                        if link.send(&ack).is_err() || link.send(&trig).is_err() {
                            return;
                        }
                        continue;
                    }
                    MavCmd::MAV_CMD_DO_SET_ACTUATOR => {
                        let k = ((t_rx - act_phase) / config.actuator_update_us).ceil();
                        let t = act_phase + k * config.actuator_update_us;
                        if let Ok(mut l) = led.lock() {
                            l.push(t, c.param1 > 0.0);
                        }
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    _ => MavResult::MAV_RESULT_UNSUPPORTED,
                };
                if link.send(&ack(c.command, result)).is_err() {
                    return;
                }
            }
            _ => {}
        }
    }
}

fn ack(command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result })
}
