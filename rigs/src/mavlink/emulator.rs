//! A PX4 autopilot on the other end of a serial line, for testing without hardware.
//!
//! It behaves as PX4 does on a companion link, as far as evade relies on it:
//! - HEARTBEAT at 1 Hz (quadrotor, PX4, its arming state and flight mode); optionally a ground
//!   station's HEARTBEAT (255/190) on the same wire, sent before the autopilot's, and ACKs
//!   addressed to that station.
//! - COMMAND_ACK addressed to the sender (MAVLink 2 extension fields).
//! - TIMESYNC answers with its boot time, and its own TIMESYNC requests; an ATTITUDE stream
//!   (50-250 Hz).
//! - Parameters (PARAM_REQUEST_READ → PARAM_VALUE, integers bytewise) with PX4's defaults or a
//!   bench setup.
//! - The camera-trigger driver: DO_DIGICAM_CONTROL seen at the driver's next 5 ms poll, a
//!   TRIG_ACT_TIME pulse on the pin, a shot during a pulse re-arms its release (one rising and
//!   one falling edge), CAMERA_TRIGGER with `seq` from 0; TRIG_MODE 0 answers nothing,
//!   TRIG_INTERFACE other than GPIO moves no pin, TRIG_POLARITY 0 inverts the pin,
//!   CAM_CAP_FBACK 1 sends no CAMERA_TRIGGER. DO_SET_ACTUATOR at the 400 Hz output update.
//! - Offboard rules: DO_SET_MODE to offboard only while setpoints stream (3 in the last
//!   second); a stream that stops for COM_OF_LOSS_T (1 s) falls back to hold; a pilot's mode
//!   switch can be injected.
//!
//! Faults: silence, a port that vanishes, lost and duplicated ACKs, a reboot mid-run (silence,
//! then a new boot time and `seq` from 0).

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mavlink::dialects::common::{
    ATTITUDE_DATA, CAMERA_TRIGGER_DATA, COLLISION_DATA, COMMAND_ACK_DATA, HEARTBEAT_DATA,
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, PARAM_VALUE_DATA,
    TIMESYNC_DATA,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::link::{Link, LinkConfig, Received};
use super::params::{ParamValue, TriggerParams, param_id, param_name};
use super::px4::Px4Mode;
use crate::clock::Clock;

/// The LED's true history on the host clock: what a simulated sensor sees.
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

    /// Removes the edge at exactly `t_us` to `on`, if there is one.
    pub fn remove(&mut self, t_us: f64, on: bool) {
        if let Some(i) = self.edges.iter().position(|e| *e == (t_us, on)) {
            self.edges.remove(i);
        }
    }

    /// The first edge to `on` at or after `t_us`.
    pub fn next_edge(&self, t_us: f64, on: bool) -> Option<f64> {
        self.edges
            .iter()
            .find(|e| e.0 >= t_us && e.1 == on)
            .map(|e| e.0)
    }
}

/// What the emulated board saw and did, for tests.
#[derive(Debug, Default)]
pub struct BoardLog {
    /// The last HEARTBEAT of every peer that sent one: `(system, component, message)`.
    pub heartbeats: Vec<(u8, u8, HEARTBEAT_DATA)>,
    /// COMMAND_LONGs received: `(command, confirmation)`.
    pub commands: Vec<(MavCmd, u8)>,
    /// Camera shots fired (engage times, host µs).
    pub shots: Vec<f64>,
    /// SET_POSITION_TARGET_LOCAL_NED received: `(arrival µs, acceleration NED m/s²)`.
    pub setpoints: Vec<(f64, [f32; 3])>,
    /// Flight-mode changes: `(time µs, mode, why)`.
    pub modes: Vec<(f64, Px4Mode, &'static str)>,
    /// COLLISION messages received.
    pub collisions: Vec<COLLISION_DATA>,
    /// DEBUG_VECT messages received.
    pub debug_vects: usize,
    /// Answers to the board's own TIMESYNC requests.
    pub timesync_answers: usize,
    /// Reboots done.
    pub reboots: usize,
}

/// Faults to inject.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Faults {
    /// Never answer anything, send nothing.
    pub silent: bool,
    /// Close the line after this many commands.
    pub vanish_after_commands: Option<usize>,
    /// Lose every n-th COMMAND_ACK (1: all of them).
    pub lose_ack_every: Option<usize>,
    /// Send every COMMAND_ACK twice.
    pub duplicate_acks: bool,
    /// Reboot on this command (it is lost): silent for `reboot_silence_ms` of real time, then
    /// a new boot time and camera-trigger `seq` from 0.
    pub reboot_at_command: Option<usize>,
    /// How long a reboot is silent, real ms.
    pub reboot_silence_ms: f64,
    /// Reboot once at this time (µs on the emulator's clock), whatever the commands.
    pub reboot_at_us: Option<f64>,
    /// A ground station (255/190) on the same link: its HEARTBEAT comes first, and the board
    /// answers its (emulated) commands with ACKs addressed to it.
    pub ground_station: bool,
    /// The pilot switches to position mode after this many offboard setpoints.
    pub pilot_takes_over_after_setpoints: Option<usize>,
}

/// How the emulated board behaves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Px4Config {
    /// Its system id.
    pub system_id: u8,
    /// The camera-trigger parameters it reports and obeys.
    pub params: TriggerParams,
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
    /// ATTITUDE stream rate, Hz (0: none).
    pub attitude_hz: f64,
    /// Its attitude: roll, pitch, yaw, rad.
    pub attitude_rad: [f32; 3],
    /// Its own TIMESYNC requests, period µs (0: none).
    pub timesync_period_us: f64,
    /// Armed.
    pub armed: bool,
    /// Flight mode at start.
    pub mode: Px4Mode,
    /// COM_OF_LOSS_T: offboard setpoints older than this trigger the failsafe, µs.
    pub offboard_loss_us: f64,
    /// Faults to inject.
    pub faults: Faults,
}

impl Px4Config {
    /// A board set up for the latency bench: camera trigger on command, GPIO, active high,
    /// 500 ms pulses, no capture feedback.
    pub const BENCH_PARAMS: TriggerParams = TriggerParams {
        mode: Some(1),
        interface: Some(1),
        act_time_ms: Some(500.0),
        pins: Some(56),
        polarity: Some(1),
        capture_feedback: Some(0),
    };

    /// A board with PX4's default parameters.
    pub fn px4_defaults() -> Self {
        Px4Config {
            params: TriggerParams::PX4_DEFAULTS,
            ..Px4Config::default()
        }
    }
}

impl Default for Px4Config {
    fn default() -> Self {
        Px4Config {
            system_id: 1,
            params: Px4Config::BENCH_PARAMS,
            trigger_poll_us: 5000.0,
            poll_overrun_us: (20.0, 250.0),
            rx_delay_us: (150.0, 1100.0),
            actuator_update_us: 2500.0,
            board_offset_us: 987_654_321.0,
            attitude_hz: 100.0,
            attitude_rad: [0.0, 0.0, 0.0],
            timesync_period_us: 1e6,
            armed: false,
            mode: Px4Mode::POSITION,
            offboard_loss_us: 1e6,
            faults: Faults::default(),
        }
    }
}

const GCS: (u8, u8) = (255, 190);

struct Board {
    link: Link,
    clock: Clock,
    config: Px4Config,
    led: Arc<Mutex<LedLine>>,
    log: Arc<Mutex<BoardLog>>,
    rng: ChaCha8Rng,
    offset_us: f64,
    next_poll: f64,
    act_phase: f64,
    seq: u32,
    /// The pending release of an active pulse, host µs.
    release_us: Option<f64>,
    commands: usize,
    acks: usize,
    mode: Px4Mode,
    armed: bool,
    setpoints: VecDeque<f64>,
    offboard_setpoints: usize,
    next_attitude_us: f64,
    next_timesync_us: f64,
    next_gcs_us: f64,
    rebooted_on_time: bool,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Runs the emulator on `reader`/`writer` (a pty master) until the line closes or a vanish
/// fault fires. Blocks: run it on its own thread.
pub fn run(
    reader: Box<dyn Read + Send>,
    writer: Box<dyn Write + Send>,
    clock: Clock,
    config: Px4Config,
    led: Arc<Mutex<LedLine>>,
    log: Arc<Mutex<BoardLog>>,
    seed: u64,
) {
    let link = Link::new(
        reader,
        writer,
        clock.clone(),
        LinkConfig {
            system_id: config.system_id,
            component_id: 1,
            heartbeat: None,
            heartbeat_period_us: 1e6,
            inbox_capacity: 4096,
        },
    );
    link.set_timesync_offset_us(config.board_offset_us);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let next_poll = rng.random_range(0.0..config.trigger_poll_us);
    let act_phase = rng.random_range(0.0..config.actuator_update_us);
    let mut b = Board {
        link,
        clock,
        config,
        led,
        log,
        rng,
        offset_us: config.board_offset_us,
        next_poll,
        act_phase,
        seq: 0,
        release_us: None,
        commands: 0,
        acks: 0,
        mode: config.mode,
        armed: config.armed,
        setpoints: VecDeque::new(),
        offboard_setpoints: 0,
        next_attitude_us: 0.0,
        next_timesync_us: 0.0,
        next_gcs_us: 0.0,
        rebooted_on_time: false,
    };
    if config.params.polarity == Some(0) && config.params.interface == Some(1) {
        // Active low: the pin idles high.
        lock(&b.led).push(0.0, true);
    }
    if !config.faults.silent {
        b.periodic();
        b.link.set_heartbeat(Some(b.heartbeat()));
        let _ = b.link.send_heartbeat();
    }
    b.serve();
    b.link.set_heartbeat(None);
}

impl Board {
    fn board_us(&self, host_us: f64) -> f64 {
        host_us + self.offset_us
    }

    fn heartbeat(&self) -> HEARTBEAT_DATA {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        HEARTBEAT_DATA {
            custom_mode: self.mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: base,
            system_status: if self.armed {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        }
    }

    fn set_mode(&mut self, mode: Px4Mode, why: &'static str) {
        self.mode = mode;
        if mode != Px4Mode::OFFBOARD {
            self.offboard_setpoints = 0;
        }
        lock(&self.log).modes.push((self.clock.now_us(), mode, why));
        self.link.set_heartbeat(Some(self.heartbeat()));
        let _ = self.link.send_heartbeat();
    }

    /// The streams and timers: ground-station heartbeat, ATTITUDE, TIMESYNC requests, the
    /// offboard failsafe.
    fn periodic(&mut self) {
        let now = self.clock.now_us();
        if !self.rebooted_on_time && self.config.faults.reboot_at_us.is_some_and(|t| now >= t) {
            self.rebooted_on_time = true;
            self.reboot();
            return;
        }
        lock(&self.log).heartbeats = self
            .link
            .peers()
            .into_iter()
            .map(|p| (p.system_id, p.component_id, p.heartbeat))
            .collect();
        if self.config.faults.ground_station && now >= self.next_gcs_us {
            self.next_gcs_us = now + 1e6;
            let hb = HEARTBEAT_DATA {
                mavtype: MavType::MAV_TYPE_GCS,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                mavlink_version: 3,
                ..HEARTBEAT_DATA::DEFAULT
            };
            let _ = self.link.send_from(GCS, &MavMessage::HEARTBEAT(hb));
        }
        if self.config.attitude_hz > 0.0 {
            let period = 1e6 / self.config.attitude_hz;
            // A virtual clock jumps: send at most a burst, then carry on from now.
            let mut n = 0;
            while self.next_attitude_us <= now && n < 16 {
                let t = self.next_attitude_us;
                let [roll, pitch, yaw] = self.config.attitude_rad;
                let a = ATTITUDE_DATA {
                    time_boot_ms: (self.board_us(t).max(0.0) / 1000.0) as u32,
                    roll,
                    pitch,
                    yaw,
                    ..ATTITUDE_DATA::DEFAULT
                };
                let _ = self.link.send(&MavMessage::ATTITUDE(a));
                self.next_attitude_us += period;
                n += 1;
            }
            if self.next_attitude_us <= now {
                self.next_attitude_us = now + period;
            }
        }
        if self.config.timesync_period_us > 0.0 && now >= self.next_timesync_us {
            self.next_timesync_us = now + self.config.timesync_period_us;
            let ts1 = (self.board_us(now) * 1000.0) as i64;
            let _ = self.link.send(&MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: 0,
                ts1,
                target_system: 0,
                target_component: 0,
            }));
        }
        if self.mode == Px4Mode::OFFBOARD
            && self
                .setpoints
                .back()
                .is_none_or(|&t| now - t > self.config.offboard_loss_us)
        {
            self.set_mode(
                Px4Mode::HOLD,
                "offboard setpoints stopped: failsafe to hold",
            );
        }
    }

    fn serve(&mut self) {
        loop {
            let got = match self.link.wait_for(Duration::from_millis(20), |_| true) {
                Ok(g) => g,
                Err(_) => return,
            };
            if self.config.faults.silent {
                continue;
            }
            self.periodic();
            let Some(m) = got else { continue };
            if !self.handle(m) {
                return;
            }
        }
    }

    /// Handles one message; `false` ends the emulator.
    fn handle(&mut self, m: Received) -> bool {
        let from = m.from();
        match m.msg {
            MavMessage::TIMESYNC(t) if t.tc1 != 0 => {
                lock(&self.log).timesync_answers += 1;
            }
            MavMessage::COLLISION(c) => lock(&self.log).collisions.push(c),
            MavMessage::DEBUG_VECT(_) => lock(&self.log).debug_vects += 1,
            MavMessage::PARAM_REQUEST_READ(r) if r.target_system == self.config.system_id => {
                let name = param_name(&PARAM_VALUE_DATA {
                    param_id: r.param_id,
                    ..PARAM_VALUE_DATA::DEFAULT
                });
                if let Some(v) = self.param(&name) {
                    let _ = self.link.send(&MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                        param_value: v.raw,
                        param_count: 6,
                        param_index: 0,
                        param_id: param_id(&name).into(),
                        param_type: v.kind,
                    }));
                }
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(s)
                if s.target_system == self.config.system_id =>
            {
                let now = self.clock.now_us();
                self.setpoints.push_back(now);
                while self.setpoints.len() > 64 {
                    self.setpoints.pop_front();
                }
                lock(&self.log).setpoints.push((now, [s.afx, s.afy, s.afz]));
                if self.mode == Px4Mode::OFFBOARD {
                    self.offboard_setpoints += 1;
                    if self
                        .config
                        .faults
                        .pilot_takes_over_after_setpoints
                        .is_some_and(|n| self.offboard_setpoints >= n)
                    {
                        self.set_mode(Px4Mode::POSITION, "the pilot switched to position mode");
                    }
                }
            }
            MavMessage::COMMAND_LONG(c) if c.target_system == self.config.system_id => {
                return self.command(from, c);
            }
            _ => {}
        }
        true
    }

    fn param(&self, name: &str) -> Option<ParamValue> {
        let p = self.config.params;
        let int = |v: Option<i64>| v.map(|v| ParamValue::int32_bytewise(v as i32));
        match name {
            "TRIG_MODE" => int(p.mode),
            "TRIG_INTERFACE" => int(p.interface),
            "TRIG_ACT_TIME" => p.act_time_ms.map(|v| ParamValue::real32(v as f32)),
            "TRIG_PINS" => int(p.pins),
            "TRIG_POLARITY" => int(p.polarity),
            "CAM_CAP_FBACK" => int(p.capture_feedback),
            _ => None,
        }
    }

    fn ack(&mut self, to: (u8, u8), command: MavCmd, result: MavResult) -> bool {
        self.acks += 1;
        if self
            .config
            .faults
            .lose_ack_every
            .is_some_and(|n| n > 0 && self.acks % n == 0)
        {
            return true;
        }
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result,
            target_system: to.0,
            target_component: to.1,
            ..COMMAND_ACK_DATA::DEFAULT
        });
        let copies = if self.config.faults.duplicate_acks {
            2
        } else {
            1
        };
        (0..copies).all(|_| self.link.send(&ack).is_ok())
    }

    fn command(&mut self, from: (u8, u8), c: mavlink::dialects::common::COMMAND_LONG_DATA) -> bool {
        self.commands += 1;
        lock(&self.log).commands.push((c.command, c.confirmation));
        let faults = self.config.faults;
        if faults
            .vanish_after_commands
            .is_some_and(|n| self.commands > n)
        {
            return false;
        }
        if faults.reboot_at_command == Some(self.commands) {
            self.reboot();
            return true;
        }
        if faults.ground_station {
            // The station's own traffic: an ACK of the same command, addressed to it.
            let stray = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command: c.command,
                result: MavResult::MAV_RESULT_ACCEPTED,
                target_system: GCS.0,
                target_component: GCS.1,
                ..COMMAND_ACK_DATA::DEFAULT
            });
            if self.link.send(&stray).is_err() {
                return false;
            }
        }
        let t_rx = self.clock.now_us()
            + self
                .rng
                .random_range(self.config.rx_delay_us.0..self.config.rx_delay_us.1);
        let p = self.config.params;
        let result = match c.command {
            MavCmd::MAV_CMD_DO_DIGICAM_CONTROL if p.mode == Some(0) => {
                // The camera-trigger driver is not running: nobody answers.
                return true;
            }
            MavCmd::MAV_CMD_DO_DIGICAM_CONTROL if c.param5 == 1.0 => {
                let engage = self.shot(t_rx);
                if !self.ack(from, c.command, MavResult::MAV_RESULT_ACCEPTED) {
                    return false;
                }
                if p.capture_feedback != Some(1) {
                    let trig = MavMessage::CAMERA_TRIGGER(CAMERA_TRIGGER_DATA {
                        time_usec: self.board_us(engage).max(0.0) as u64,
                        seq: self.seq,
                    });
                    self.seq += 1;
                    if self.link.send(&trig).is_err() {
                        return false;
                    }
                }
                return true;
            }
            MavCmd::MAV_CMD_DO_SET_ACTUATOR => {
                let k = ((t_rx - self.act_phase) / self.config.actuator_update_us).ceil();
                let t = self.act_phase + k * self.config.actuator_update_us;
                lock(&self.led).push(t, c.param1 > 0.0);
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let mode = Px4Mode {
                    main: c.param2 as u8,
                    sub: c.param3 as u8,
                };
                let now = self.clock.now_us();
                let recent = self.setpoints.iter().filter(|&&t| now - t <= 1e6).count();
                if mode == Px4Mode::OFFBOARD && recent < 3 {
                    MavResult::MAV_RESULT_DENIED
                } else {
                    self.set_mode(mode, "DO_SET_MODE");
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        self.ack(from, c.command, result)
    }

    /// Fires the camera trigger for a command published at `t_rx`; returns the engage time.
    fn shot(&mut self, t_rx: f64) -> f64 {
        // The driver sees the command at its next poll and engages at once.
        while self.next_poll < t_rx {
            self.next_poll += self.config.trigger_poll_us
                + self
                    .rng
                    .random_range(self.config.poll_overrun_us.0..=self.config.poll_overrun_us.1);
        }
        let engage = self.next_poll;
        let p = self.config.params;
        let release = engage + p.act_time_ms.unwrap_or(40.0) * 1000.0;
        lock(&self.log).shots.push(engage);
        if p.interface == Some(1) {
            let active = p.polarity != Some(0);
            let mut led = lock(&self.led);
            match self.release_us {
                // A shot during a pulse re-arms the release timer: the pin stays, its
                // release moves.
                Some(r) if r > engage => led.remove(r, !active),
                _ => led.push(engage, active),
            }
            led.push(release, !active);
        }
        self.release_us = Some(release);
        engage
    }

    fn reboot(&mut self) {
        self.link.set_heartbeat(None);
        std::thread::sleep(Duration::from_secs_f64(
            self.config.faults.reboot_silence_ms.max(0.0) * 1e-3,
        ));
        self.link.discard(|_| true);
        let now = self.clock.now_us();
        // A new boot: the board's clock starts again near 0.
        self.offset_us = -now + 1000.0;
        self.link.set_timesync_offset_us(self.offset_us);
        self.seq = 0;
        self.setpoints.clear();
        self.mode = self.config.mode;
        self.armed = false;
        lock(&self.log).reboots += 1;
        self.link.set_heartbeat(Some(self.heartbeat()));
        let _ = self.link.send_heartbeat();
    }
}

/// An emulated board behind a pseudo-terminal: open [`EmulatedBoard::path`] as its serial port.
pub struct EmulatedBoard {
    /// The pseudo-terminal to open.
    pub path: String,
    /// The LED on its trigger pin.
    pub led: Arc<Mutex<LedLine>>,
    /// What it saw and did.
    pub log: Arc<Mutex<BoardLog>>,
    // The slave end stays open while the board runs.
    _slave: serialport::TTYPort,
}

impl EmulatedBoard {
    /// Starts [`run`] on a new pty pair, on its own thread, logging into `log`.
    pub fn spawn(
        clock: Clock,
        config: Px4Config,
        seed: u64,
        log: Arc<Mutex<BoardLog>>,
    ) -> std::io::Result<Self> {
        use serialport::SerialPort;
        let io = |e: serialport::Error| std::io::Error::other(e.to_string());
        let (mut master, slave) = serialport::TTYPort::pair().map_err(io)?;
        master.set_timeout(Duration::from_millis(50)).map_err(io)?;
        let path = slave
            .name()
            .ok_or_else(|| std::io::Error::other("the pseudo-terminal has no name"))?;
        let reader = master.try_clone_native().map_err(io)?;
        let led = Arc::new(Mutex::new(LedLine::default()));
        let (l, g) = (Arc::clone(&led), Arc::clone(&log));
        std::thread::spawn(move || {
            run(
                Box::new(reader),
                Box::new(master),
                clock,
                config,
                l,
                g,
                seed,
            )
        });
        Ok(EmulatedBoard {
            path,
            led,
            log,
            _slave: slave,
        })
    }
}
