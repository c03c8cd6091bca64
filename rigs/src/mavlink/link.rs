//! A MAVLink v2 link over any byte stream (a serial port, a pseudo-terminal).
//!
//! A reader thread parses frames with the `mavlink` crate and keeps what the owner needs
//! without letting anything grow: every peer's last HEARTBEAT, the last ATTITUDE, and a bounded
//! inbox of the other messages (the oldest is dropped and counted when it is full). It answers
//! TIMESYNC requests (`tc1 = 0`) itself, as PX4 does and as PX4 expects of a companion. A
//! heartbeat thread sends our HEARTBEAT at a fixed rate on the link's clock.

use std::collections::{HashMap, VecDeque};
use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use mavlink::dialects::common::{
    ATTITUDE_DATA, HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType,
    TIMESYNC_DATA,
};
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};

use crate::clock::Clock;

/// A message and when it arrived (µs on the link's clock).
#[derive(Clone, Debug)]
pub struct Received {
    /// Arrival time.
    pub at_us: f64,
    /// Sender.
    pub header: MavHeader,
    /// The message.
    pub msg: MavMessage,
}

impl Received {
    /// The sender: `(system id, component id)`.
    pub fn from(&self) -> (u8, u8) {
        (self.header.system_id as u8, self.header.component_id)
    }
}

/// Why the link failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LinkError {
    /// The port closed or failed while reading.
    #[error("the serial link closed: {0}")]
    Closed(String),
    /// Writing failed.
    #[error("cannot write to the serial link: {0}")]
    Write(String),
}

/// A peer seen on the link, from its last HEARTBEAT.
#[derive(Clone, Debug, PartialEq)]
pub struct Peer {
    /// Its system id.
    pub system_id: u8,
    /// Its component id.
    pub component_id: u8,
    /// Its last HEARTBEAT.
    pub heartbeat: HEARTBEAT_DATA,
    /// When that HEARTBEAT arrived, µs on the link's clock.
    pub last_us: f64,
    /// When its first HEARTBEAT arrived, µs.
    pub first_us: f64,
    /// HEARTBEATs received from it: loss shows as a count that stops, whatever the clock.
    pub count: u64,
    /// When the last one arrived in real time (a virtual clock may stand still).
    pub seen: Instant,
}

impl Peer {
    /// Whether it is an autopilot: a real autopilot type, and not a ground station, a
    /// companion, a gimbal or a camera (MAVLink's heartbeat rules).
    pub fn is_autopilot(&self) -> bool {
        is_autopilot(&self.heartbeat)
    }
}

/// Whether a HEARTBEAT comes from a flight controller: `autopilot` is not
/// `MAV_AUTOPILOT_INVALID` and the type is not a ground station or a peripheral.
pub fn is_autopilot(hb: &HEARTBEAT_DATA) -> bool {
    hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
        && !matches!(
            hb.mavtype,
            MavType::MAV_TYPE_GCS
                | MavType::MAV_TYPE_ONBOARD_CONTROLLER
                | MavType::MAV_TYPE_GIMBAL
                | MavType::MAV_TYPE_CAMERA
                | MavType::MAV_TYPE_ADSB
                | MavType::MAV_TYPE_ANTENNA_TRACKER
                | MavType::MAV_TYPE_SERVO
                | MavType::MAV_TYPE_ODID
                | MavType::MAV_TYPE_GENERIC
        )
}

/// The last ATTITUDE of a system and when it arrived.
#[derive(Clone, Debug, PartialEq)]
pub struct Attitude {
    /// Sender's system id.
    pub system_id: u8,
    /// The message.
    pub data: ATTITUDE_DATA,
    /// Arrival, µs on the link's clock.
    pub at_us: f64,
}

/// How our end of the link introduces itself.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkConfig {
    /// Our system id.
    pub system_id: u8,
    /// Our component id.
    pub component_id: u8,
    /// The HEARTBEAT we send, or none.
    pub heartbeat: Option<HEARTBEAT_DATA>,
    /// Heartbeat period, µs on the link's clock (MAVLink: 1 Hz).
    pub heartbeat_period_us: f64,
    /// Messages kept for the owner before the oldest is dropped.
    pub inbox_capacity: usize,
}

/// The MAVLink component id of an onboard computer (`MAV_COMP_ID_ONBOARD_COMPUTER`).
pub const COMPANION_COMPONENT_ID: u8 = 191;

impl LinkConfig {
    /// A companion computer of vehicle `system_id`: HEARTBEAT as
    /// `MAV_TYPE_ONBOARD_CONTROLLER` / `MAV_AUTOPILOT_INVALID` at 1 Hz.
    pub fn companion(system_id: u8, component_id: u8) -> Self {
        LinkConfig {
            system_id,
            component_id,
            heartbeat: Some(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }),
            heartbeat_period_us: 1e6,
            inbox_capacity: 1024,
        }
    }
}

struct Inbox {
    queue: VecDeque<Received>,
    capacity: usize,
    dropped: u64,
    closed: Option<String>,
}

#[derive(Default)]
struct Peers {
    by_id: HashMap<(u8, u8), Peer>,
    attitude: Option<Attitude>,
}

struct Writer {
    out: Box<dyn Write + Send>,
    seq: u8,
}

struct Shared {
    writer: Mutex<Writer>,
    inbox: Mutex<Inbox>,
    arrived: Condvar,
    peers: Mutex<Peers>,
    /// Added to the clock (ns) in our answers to TIMESYNC requests: our boot time.
    timesync_offset_ns: AtomicI64,
    next_heartbeat_us: Mutex<f64>,
    heartbeat: Mutex<Option<HEARTBEAT_DATA>>,
    stop: AtomicBool,
    config: LinkConfig,
    clock: Clock,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Shared {
    fn send(&self, msg: &MavMessage) -> Result<f64, LinkError> {
        self.send_from((self.config.system_id, self.config.component_id), msg)
    }

    fn send_from(&self, from: (u8, u8), msg: &MavMessage) -> Result<f64, LinkError> {
        let mut w = lock(&self.writer);
        let header = MavHeader {
            system_id: u32::from(from.0),
            component_id: from.1,
            sequence: w.seq,
        };
        w.seq = w.seq.wrapping_add(1);
        let t = self.clock.now_us();
        mavlink::write_versioned_msg(&mut w.out, MavlinkVersion::V2, header, msg)
            .map_err(|e| LinkError::Write(e.to_string()))?;
        w.out.flush().map_err(|e| LinkError::Write(e.to_string()))?;
        Ok(t)
    }

    /// Sends our HEARTBEAT if one is due (or `force`).
    fn heartbeat(&self, force: bool) -> Result<(), LinkError> {
        let Some(hb) = lock(&self.heartbeat).clone() else {
            return Ok(());
        };
        let now = self.clock.now_us();
        {
            let mut next = lock(&self.next_heartbeat_us);
            if !force && now < *next {
                return Ok(());
            }
            *next = now + self.config.heartbeat_period_us;
        }
        self.send(&MavMessage::HEARTBEAT(hb)).map(|_| ())
    }

    fn close(&self, why: String) {
        let mut inbox = lock(&self.inbox);
        inbox.closed.get_or_insert(why);
        self.arrived.notify_all();
    }

    fn take(&self, header: MavHeader, msg: MavMessage) {
        let at_us = self.clock.now_us();
        match &msg {
            MavMessage::HEARTBEAT(hb) => {
                let key = (header.system_id as u8, header.component_id);
                let mut peers = lock(&self.peers);
                let (first_us, count) = peers
                    .by_id
                    .get(&key)
                    .map_or((at_us, 0), |p| (p.first_us, p.count));
                peers.by_id.insert(
                    key,
                    Peer {
                        system_id: key.0,
                        component_id: key.1,
                        heartbeat: hb.clone(),
                        last_us: at_us,
                        first_us,
                        count: count + 1,
                        seen: Instant::now(),
                    },
                );
                drop(peers);
                // Kept per peer, not queued: waiters poll `peers`.
                let _guard = lock(&self.inbox);
                self.arrived.notify_all();
                return;
            }
            MavMessage::ATTITUDE(a) => {
                // A stream: only the latest matters, and it must not fill the inbox.
                lock(&self.peers).attitude = Some(Attitude {
                    system_id: header.system_id as u8,
                    data: a.clone(),
                    at_us,
                });
                return;
            }
            MavMessage::TIMESYNC(t) if t.tc1 == 0 => {
                // A request: answer at once with our time (ns), as PX4 does.
                let now_ns =
                    (at_us * 1000.0) as i64 + self.timesync_offset_ns.load(Ordering::SeqCst);
                let reply = TIMESYNC_DATA {
                    tc1: now_ns,
                    ts1: t.ts1,
                    target_system: header.system_id as u8,
                    target_component: header.component_id,
                };
                if let Err(e) = self.send(&MavMessage::TIMESYNC(reply)) {
                    tracing::debug!("cannot answer a TIMESYNC request: {e}");
                }
                return;
            }
            _ => {}
        }
        let mut inbox = lock(&self.inbox);
        if inbox.queue.len() >= inbox.capacity {
            inbox.queue.pop_front();
            inbox.dropped += 1;
        }
        inbox.queue.push_back(Received { at_us, header, msg });
        self.arrived.notify_all();
    }
}

/// One end of a MAVLink conversation. Dropping it stops its heartbeat thread; its reader thread
/// ends when the port does.
pub struct Link {
    shared: Arc<Shared>,
}

impl Link {
    /// Starts reading `reader` and sending heartbeats on threads.
    pub fn new(
        reader: Box<dyn Read + Send>,
        writer: Box<dyn Write + Send>,
        clock: Clock,
        config: LinkConfig,
    ) -> Self {
        let shared = Arc::new(Shared {
            writer: Mutex::new(Writer {
                out: writer,
                seq: 0,
            }),
            inbox: Mutex::new(Inbox {
                queue: VecDeque::new(),
                capacity: config.inbox_capacity.max(1),
                dropped: 0,
                closed: None,
            }),
            arrived: Condvar::new(),
            peers: Mutex::new(Peers::default()),
            timesync_offset_ns: AtomicI64::new(0),
            next_heartbeat_us: Mutex::new(f64::NEG_INFINITY),
            heartbeat: Mutex::new(config.heartbeat.clone()),
            stop: AtomicBool::new(false),
            config,
            clock,
        });
        let s = Arc::clone(&shared);
        std::thread::spawn(move || read_loop(reader, &s));
        let s = Arc::clone(&shared);
        std::thread::spawn(move || heartbeat_loop(&s));
        Link { shared }
    }

    /// The link's clock.
    pub fn clock(&self) -> &Clock {
        &self.shared.clock
    }

    /// Our identity.
    pub fn config(&self) -> &LinkConfig {
        &self.shared.config
    }

    /// Sets what we add to our clock when answering TIMESYNC requests, µs (an emulated board's
    /// boot time; a companion leaves it at 0).
    pub fn set_timesync_offset_us(&self, offset_us: f64) {
        self.shared
            .timesync_offset_ns
            .store((offset_us * 1000.0) as i64, Ordering::SeqCst);
    }

    /// Sends `msg`; returns the send time (µs). Sends our HEARTBEAT first when one is due.
    pub fn send(&self, msg: &MavMessage) -> Result<f64, LinkError> {
        self.shared.heartbeat(false)?;
        self.shared.send(msg)
    }

    /// Sends `msg` as another system on the same wire (an emulated ground station).
    pub fn send_from(&self, from: (u8, u8), msg: &MavMessage) -> Result<f64, LinkError> {
        self.shared.send_from(from, msg)
    }

    /// Changes the HEARTBEAT we send (`None`: stop sending it, as a rebooting board).
    pub fn set_heartbeat(&self, hb: Option<HEARTBEAT_DATA>) {
        *lock(&self.shared.heartbeat) = hb;
    }

    /// Sends our HEARTBEAT now (the heartbeat thread also sends it on schedule).
    pub fn send_heartbeat(&self) -> Result<(), LinkError> {
        self.shared.heartbeat(true)
    }

    /// Messages dropped because the inbox was full.
    pub fn dropped(&self) -> u64 {
        lock(&self.shared.inbox).dropped
    }

    /// Messages waiting in the inbox.
    pub fn queued(&self) -> usize {
        lock(&self.shared.inbox).queue.len()
    }

    /// Every peer seen so far, by the last HEARTBEAT of each.
    pub fn peers(&self) -> Vec<Peer> {
        let mut v: Vec<Peer> = lock(&self.shared.peers).by_id.values().cloned().collect();
        v.sort_by(|a, b| a.first_us.total_cmp(&b.first_us));
        v
    }

    /// The peer `(system, component)`, if it sent a HEARTBEAT.
    pub fn peer(&self, system_id: u8, component_id: u8) -> Option<Peer> {
        lock(&self.shared.peers)
            .by_id
            .get(&(system_id, component_id))
            .cloned()
    }

    /// The last ATTITUDE received.
    pub fn attitude(&self) -> Option<Attitude> {
        lock(&self.shared.peers).attitude.clone()
    }

    /// Waits up to `timeout` (real time) for a queued or arriving message matching `want`;
    /// others stay queued (up to the inbox's capacity). `Ok(None)` on timeout.
    pub fn wait_for(
        &self,
        timeout: Duration,
        mut want: impl FnMut(&Received) -> bool,
    ) -> Result<Option<Received>, LinkError> {
        let deadline = Instant::now() + timeout;
        let mut inbox = lock(&self.shared.inbox);
        loop {
            if let Some(i) = inbox.queue.iter().position(&mut want) {
                return Ok(inbox.queue.remove(i));
            }
            if let Some(why) = &inbox.closed {
                return Err(LinkError::Closed(why.clone()));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            inbox = self
                .shared
                .arrived
                .wait_timeout(inbox, left.min(Duration::from_millis(20)))
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .0;
            // A due heartbeat goes out while we wait (without the lock on the inbox).
            drop(inbox);
            self.shared.heartbeat(false)?;
            inbox = lock(&self.shared.inbox);
        }
    }

    /// Waits up to `timeout` (real time) for a peer whose HEARTBEAT satisfies `want`.
    pub fn wait_for_peer(
        &self,
        timeout: Duration,
        mut want: impl FnMut(&Peer) -> bool,
    ) -> Result<Option<Peer>, LinkError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(p) = self.peers().into_iter().find(|p| want(p)) {
                return Ok(Some(p));
            }
            let inbox = lock(&self.shared.inbox);
            if let Some(why) = &inbox.closed {
                return Err(LinkError::Closed(why.clone()));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            drop(
                self.shared
                    .arrived
                    .wait_timeout(inbox, left.min(Duration::from_millis(20)))
                    .unwrap_or_else(std::sync::PoisonError::into_inner),
            );
            self.shared.heartbeat(false)?;
        }
    }

    /// Removes queued messages matching `stale` and returns how many.
    pub fn discard(&self, mut stale: impl FnMut(&Received) -> bool) -> usize {
        let mut inbox = lock(&self.shared.inbox);
        let before = inbox.queue.len();
        inbox.queue.retain(|m| !stale(m));
        before - inbox.queue.len()
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
    }
}

fn read_loop(reader: Box<dyn Read + Send>, shared: &Shared) {
    let mut r = MavlinkReader::new(reader);
    loop {
        if shared.stop.load(Ordering::SeqCst) {
            return;
        }
        match r.read_any_message::<MavMessage>() {
            Ok((header, msg)) => shared.take(header, msg),
            Err(mavlink::error::MessageReadError::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::Interrupted
                ) => {}
            Err(mavlink::error::MessageReadError::Io(e)) => {
                shared.close(e.to_string());
                return;
            }
            Err(mavlink::error::MessageReadError::Parse(_)) => {}
        }
    }
}

fn heartbeat_loop(shared: &Shared) {
    // The link's clock decides when a heartbeat is due; a real second without one sends it
    // anyway (a virtual clock may stand still while the other end waits).
    let mut last = Instant::now();
    let real_period = Duration::from_secs_f64(shared.config.heartbeat_period_us.max(1e4) * 1e-6);
    while !shared.stop.load(Ordering::SeqCst) {
        let force = last.elapsed() >= real_period;
        let before = *lock(&shared.next_heartbeat_us);
        if shared.heartbeat(force).is_err() {
            return;
        }
        if force || *lock(&shared.next_heartbeat_us) != before {
            last = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ground_stations_and_companions_are_not_autopilots() {
        let hb = |mavtype, autopilot| HEARTBEAT_DATA {
            mavtype,
            autopilot,
            ..HEARTBEAT_DATA::DEFAULT
        };
        assert!(is_autopilot(&hb(
            MavType::MAV_TYPE_QUADROTOR,
            MavAutopilot::MAV_AUTOPILOT_PX4
        )));
        assert!(!is_autopilot(&hb(
            MavType::MAV_TYPE_GCS,
            MavAutopilot::MAV_AUTOPILOT_INVALID
        )));
        // QGroundControl sends GCS with autopilot INVALID; some tools send GCS + GENERIC.
        assert!(!is_autopilot(&hb(
            MavType::MAV_TYPE_GCS,
            MavAutopilot::MAV_AUTOPILOT_GENERIC
        )));
        assert!(!is_autopilot(&hb(
            MavType::MAV_TYPE_QUADROTOR,
            MavAutopilot::MAV_AUTOPILOT_INVALID
        )));
        assert!(!is_autopilot(&hb(
            MavType::MAV_TYPE_ONBOARD_CONTROLLER,
            MavAutopilot::MAV_AUTOPILOT_PX4
        )));
    }
}
