//! The collision warning as MAVLink messages, and the link that sends them to the autopilot.
//!
//! The standard message is COLLISION (247): `time_to_minimum_delta` (s until the closest
//! approach), `altitude_minimum_delta` and `horizontal_minimum_delta` (the miss distance split
//! along gravity and across it, m), `threat_level` HIGH, `action` what evade does about it.
//! DEBUG_VECT "EVADE" (the miss vector in the body frame, `time_usec` the closest approach on
//! the autopilot's clock through TIMESYNC) is kept as a logging option: PX4 republishes it on
//! its `debug_vect` uORB topic (and logs it), stamping its own receive time.
//!
//! [`FlightLink`] is the companion's side: it waits for the autopilot's HEARTBEAT before it
//! sends anything, keeps TIMESYNC fresh (noticing a reboot by the offset's jump), notices
//! HEARTBEAT loss and its return, and rate-limits warnings.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mavlink::dialects::common::{
    COLLISION_DATA, DEBUG_VECT_DATA, MavCollisionAction, MavCollisionSrc, MavCollisionThreatLevel,
    MavMessage,
};
use nalgebra::Vector3;

use super::link::{Link, LinkError, Peer};
use super::ratelimit::RateLimit;
use super::timesync::{ClockMap, JUMP_TOLERANCE_US, synchronise};

/// One warning of the predictor, in the calibration's body frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Warning {
    /// Time of the state that predicts it (recording or sensor clock), µs.
    pub t_us: i64,
    /// Predicted time of the closest approach, same clock, µs.
    pub t_crit_us: i64,
    /// The ball's position relative to the body origin at the closest approach, m.
    pub miss_vector_m: [f64; 3],
    /// Its length, m.
    pub miss_distance_m: f64,
}

/// Which messages carry a warning.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WarningMessages {
    /// COLLISION (the standard message).
    pub collision: bool,
    /// DEBUG_VECT "EVADE" (for logs).
    pub debug_vect: bool,
}

/// The COLLISION message of `w`: `down_body` is the direction of gravity in the body frame
/// (the calibration's), `id` numbers the threat, `action` what the vehicle does.
pub fn collision_message(
    w: &Warning,
    down_body: Vector3<f64>,
    id: u32,
    action: MavCollisionAction,
) -> COLLISION_DATA {
    let m = Vector3::from(w.miss_vector_m);
    let down = down_body.try_normalize(1e-9).unwrap_or_else(Vector3::zeros);
    let vertical = m.dot(&down);
    let horizontal = (m - vertical * down).norm();
    COLLISION_DATA {
        id,
        time_to_minimum_delta: ((w.t_crit_us - w.t_us) as f64 * 1e-6) as f32,
        altitude_minimum_delta: vertical.abs() as f32,
        horizontal_minimum_delta: horizontal as f32,
        // MAVLink has no source for an onboard sensor; "MAVLink" with our own numbering.
        src: MavCollisionSrc::MAV_COLLISION_SRC_MAVLINK_GPS_GLOBAL_INT,
        action,
        threat_level: MavCollisionThreatLevel::MAV_COLLISION_THREAT_LEVEL_HIGH,
    }
}

/// The DEBUG_VECT "EVADE" of `w`: `time_usec` the closest approach on the board's clock, given
/// the board's time `board_now_us` when the state of `w` is current.
pub fn debug_vect_message(w: &Warning, board_now_us: f64) -> DEBUG_VECT_DATA {
    let mut name = [0u8; 10];
    name[..5].copy_from_slice(b"EVADE");
    DEBUG_VECT_DATA {
        time_usec: (board_now_us + (w.t_crit_us - w.t_us) as f64).max(0.0) as u64,
        x: w.miss_vector_m[0] as f32,
        y: w.miss_vector_m[1] as f32,
        z: w.miss_vector_m[2] as f32,
        name: name.into(),
    }
}

/// Why the flight-controller link could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FlightLinkError {
    /// The link failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// No autopilot HEARTBEAT.
    #[error("no autopilot HEARTBEAT{} within {timeout:?} (heard: {heard})", target.map_or(String::new(), |s| format!(" from system {s}")))]
    NoAutopilot {
        /// The system asked for.
        target: Option<u8>,
        /// How long we waited.
        timeout: Duration,
        /// What we heard instead.
        heard: String,
    },
    /// No TIMESYNC answer.
    #[error("the autopilot {}/{} does not answer TIMESYNC", target.0, target.1)]
    NoTimesync {
        /// The autopilot.
        target: (u8, u8),
    },
}

/// How the companion talks to its autopilot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlightOptions {
    /// The autopilot's system id (default: the first autopilot HEARTBEAT).
    pub target_system: Option<u8>,
    /// How long to wait for it at start.
    pub heartbeat_timeout: Duration,
    /// HEARTBEAT silence after which the autopilot counts as lost, real time.
    pub heartbeat_loss: Duration,
    /// Warnings a second at most (the first always at once).
    pub warning_rate_hz: f64,
    /// Which messages to send.
    pub messages: WarningMessages,
    /// What COLLISION says the vehicle does.
    pub action: MavCollisionAction,
}

impl Default for FlightOptions {
    fn default() -> Self {
        FlightOptions {
            target_system: None,
            heartbeat_timeout: Duration::from_secs(5),
            heartbeat_loss: Duration::from_secs(3),
            warning_rate_hz: super::ratelimit::DEFAULT_WARNING_RATE_HZ,
            messages: WarningMessages {
                collision: true,
                debug_vect: false,
            },
            action: MavCollisionAction::MAV_COLLISION_ACTION_REPORT,
        }
    }
}

/// What the monitor thread knows.
#[derive(Debug, Default)]
struct Health {
    map: Option<ClockMap>,
    lost: bool,
    reboots: usize,
    losses: usize,
}

/// The companion's link to its autopilot, for warnings and the escape.
pub struct FlightLink {
    link: Arc<Link>,
    target: (u8, u8),
    options: FlightOptions,
    limit: RateLimit,
    health: Arc<Mutex<Health>>,
    stop: Arc<AtomicBool>,
    down_body: Vector3<f64>,
    threat_id: u32,
    last_warning_t_us: Option<i64>,
    sent: u64,
}

fn describe(peers: &[Peer]) -> String {
    if peers.is_empty() {
        return "nothing".into();
    }
    peers
        .iter()
        .map(|p| {
            format!(
                "{}/{} {:?}",
                p.system_id, p.component_id, p.heartbeat.mavtype
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl FlightLink {
    /// Waits for the autopilot (sending only our HEARTBEAT meanwhile), synchronises clocks and
    /// starts the monitor. `down_body` is gravity's direction in the body frame.
    pub fn connect(
        link: Link,
        options: FlightOptions,
        down_body: Vector3<f64>,
    ) -> Result<Self, FlightLinkError> {
        let peer = link
            .wait_for_peer(options.heartbeat_timeout, |p| {
                p.is_autopilot() && options.target_system.is_none_or(|s| p.system_id == s)
            })?
            .ok_or_else(|| FlightLinkError::NoAutopilot {
                target: options.target_system,
                timeout: options.heartbeat_timeout,
                heard: describe(&link.peers()),
            })?;
        let target = (peer.system_id, peer.component_id);
        let map = synchronise(&link, target, 5, Duration::from_millis(300))?
            .ok_or(FlightLinkError::NoTimesync { target })?;
        let link = Arc::new(link);
        let health = Arc::new(Mutex::new(Health {
            map: Some(map),
            ..Health::default()
        }));
        let stop = Arc::new(AtomicBool::new(false));
        {
            let (link, health, stop) = (Arc::clone(&link), Arc::clone(&health), Arc::clone(&stop));
            std::thread::spawn(move || {
                monitor(&link, target, options.heartbeat_loss, &health, &stop)
            });
        }
        Ok(FlightLink {
            link,
            target,
            limit: RateLimit::new(options.warning_rate_hz).unwrap_or_else(|| {
                RateLimit::new(super::ratelimit::DEFAULT_WARNING_RATE_HZ).expect("positive")
            }),
            options,
            health,
            stop,
            down_body,
            threat_id: 0,
            last_warning_t_us: None,
            sent: 0,
        })
    }

    /// The autopilot: `(system, component)`.
    pub fn target(&self) -> (u8, u8) {
        self.target
    }

    /// The link (for the escape).
    pub fn link(&self) -> &Arc<Link> {
        &self.link
    }

    /// Whether the autopilot's HEARTBEAT is currently lost.
    pub fn is_lost(&self) -> bool {
        lock(&self.health).lost
    }

    /// The board's clock on ours, when known.
    pub fn clock_map(&self) -> Option<ClockMap> {
        lock(&self.health).map
    }

    /// Reboots noticed (TIMESYNC offset jumps) and HEARTBEAT losses.
    pub fn incidents(&self) -> (usize, usize) {
        let h = lock(&self.health);
        (h.reboots, h.losses)
    }

    /// Warnings sent and held back by the rate limit.
    pub fn counts(&self) -> (u64, u64) {
        (self.sent, self.limit.held_back())
    }

    /// Sends `w` unless the rate limit holds it back; `Ok(true)` when sent.
    pub fn warn(&mut self, w: &Warning) -> Result<bool, LinkError> {
        let now = self.link.clock().now_us();
        if !self.limit.allow(now) {
            return Ok(false);
        }
        // A new threat when the last warning is long past.
        if self.last_warning_t_us.is_none_or(|t| w.t_us - t > 500_000) {
            self.threat_id = self.threat_id.wrapping_add(1);
        }
        self.last_warning_t_us = Some(w.t_us);
        if self.options.messages.collision {
            let c = collision_message(w, self.down_body, self.threat_id, self.options.action);
            self.link.send(&MavMessage::COLLISION(c))?;
        }
        if self.options.messages.debug_vect {
            let board_now = self.clock_map().map_or(0.0, |m| m.to_board_us(now));
            self.link
                .send(&MavMessage::DEBUG_VECT(debug_vect_message(w, board_now)))?;
        }
        self.sent += 1;
        Ok(true)
    }
}

impl Drop for FlightLink {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}

/// Watches the autopilot: HEARTBEAT loss and return, and TIMESYNC every second (a jump is a
/// reboot).
fn monitor(
    link: &Link,
    target: (u8, u8),
    loss: Duration,
    health: &Mutex<Health>,
    stop: &AtomicBool,
) {
    let mut last_count = link.peer(target.0, target.1).map_or(0, |p| p.count);
    let mut last_change = std::time::Instant::now();
    let mut tick = 0u64;
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(200));
        tick += 1;
        let count = link.peer(target.0, target.1).map_or(0, |p| p.count);
        let mut h = lock(health);
        if count != last_count {
            last_count = count;
            last_change = std::time::Instant::now();
            if h.lost {
                h.lost = false;
                tracing::warn!("autopilot {}/{}: HEARTBEAT is back", target.0, target.1);
            }
        } else if !h.lost && last_change.elapsed() > loss {
            h.lost = true;
            h.losses += 1;
            tracing::warn!(
                "autopilot {}/{}: no HEARTBEAT for {loss:?}: the link is lost (warnings still go out)",
                target.0,
                target.1
            );
        }
        let lost = h.lost;
        drop(h);
        // TIMESYNC once a second while the autopilot is there.
        if lost || tick % 5 != 0 {
            continue;
        }
        match synchronise(link, target, 1, Duration::from_millis(300)) {
            Ok(Some(fresh)) => {
                let mut h = lock(health);
                if let Some(old) = h.map
                    && old.is_jump(&fresh, JUMP_TOLERANCE_US)
                {
                    h.reboots += 1;
                    tracing::warn!(
                        "autopilot {}/{} rebooted (its clock moved by {:.3} s): clocks re-synchronised",
                        target.0,
                        target.1,
                        (fresh.offset_us - old.offset_us) * 1e-6
                    );
                    h.map = Some(fresh);
                } else if h.map.is_none_or(|m| fresh.rtt_us <= m.rtt_us * 1.5) {
                    h.map = Some(fresh);
                }
            }
            Ok(None) => {}
            Err(_) => return,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collision_splits_the_miss_along_gravity() {
        let w = Warning {
            t_us: 1_000_000,
            t_crit_us: 1_250_000,
            // Body = camera axes: 0.3 m right, 0.4 m below (y down), at the camera's depth.
            miss_vector_m: [0.3, 0.4, 0.0],
            miss_distance_m: 0.5,
        };
        let c = collision_message(
            &w,
            Vector3::new(0.0, 9.81, 0.0),
            7,
            MavCollisionAction::MAV_COLLISION_ACTION_REPORT,
        );
        assert_eq!(c.id, 7);
        assert!((c.time_to_minimum_delta - 0.25).abs() < 1e-6);
        assert!((c.altitude_minimum_delta - 0.4).abs() < 1e-6);
        assert!((c.horizontal_minimum_delta - 0.3).abs() < 1e-6);
        let d = debug_vect_message(&w, 5_000_000.0);
        assert_eq!(d.time_usec, 5_250_000);
        assert_eq!(&d.name[..5], b"EVADE");
    }
}
