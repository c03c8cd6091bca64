//! The board's clock on ours, by MAVLink TIMESYNC (message 111).
//!
//! A request carries our time (`ts1`, ns) and `tc1 = 0`; the autopilot answers at once with its
//! boot time in `tc1`. With `t0` the send time and `t1` the reply's arrival, the board's clock
//! minus ours is `tc1 - (t0 + t1) / 2`; the reply with the shortest round trip is the most
//! trustworthy (PX4 filters the same way). A board that reboots restarts its clock: the offset
//! jumps by seconds, which [`ClockMap::is_jump`] notices.

use std::time::Duration;

use mavlink::dialects::common::{MavMessage, TIMESYNC_DATA};

use super::link::{Link, LinkError};

/// Board time minus host time, from the best of a few TIMESYNC exchanges.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockMap {
    /// Board clock minus host clock, µs.
    pub offset_us: f64,
    /// The round trip of the exchange it came from, µs.
    pub rtt_us: f64,
}

impl ClockMap {
    /// The mapping from one exchange: request sent at `t0_us`, reply with board time `tc1_ns`
    /// received at `t1_us` (host µs).
    pub fn from_exchange(t0_us: f64, tc1_ns: i64, t1_us: f64) -> Self {
        ClockMap {
            offset_us: tc1_ns as f64 / 1000.0 - (t0_us + t1_us) / 2.0,
            rtt_us: t1_us - t0_us,
        }
    }

    /// A board time (µs since its boot) on the host clock.
    pub fn to_host_us(&self, board_us: f64) -> f64 {
        board_us - self.offset_us
    }

    /// A host time on the board's clock (µs since its boot).
    pub fn to_board_us(&self, host_us: f64) -> f64 {
        host_us + self.offset_us
    }

    /// Whether `other` disagrees by more than the round trips and `tolerance_us` explain: the
    /// board's clock restarted (a reboot) or jumped.
    pub fn is_jump(&self, other: &ClockMap, tolerance_us: f64) -> bool {
        (other.offset_us - self.offset_us).abs() > tolerance_us + self.rtt_us + other.rtt_us
    }
}

/// The tolerance of [`ClockMap::is_jump`] beyond the round trips: clocks drift by tens of ppm,
/// a reboot moves the offset by seconds.
pub const JUMP_TOLERANCE_US: f64 = 20_000.0;

/// Runs `exchanges` TIMESYNC exchanges with the board and keeps the shortest round trip;
/// `None` when no reply came.
pub fn synchronise(
    link: &Link,
    target: (u8, u8),
    exchanges: usize,
    timeout: Duration,
) -> Result<Option<ClockMap>, LinkError> {
    let mut best: Option<ClockMap> = None;
    for _ in 0..exchanges {
        let t0 = link.clock().now_us();
        let ts1 = (t0 * 1000.0) as i64;
        link.send(&MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1,
            target_system: target.0,
            target_component: target.1,
        }))?;
        let reply = link.wait_for(timeout, |m| {
            m.from().0 == target.0
                && matches!(&m.msg, MavMessage::TIMESYNC(t) if t.tc1 != 0 && t.ts1 == ts1)
        })?;
        if let Some(r) = reply
            && let MavMessage::TIMESYNC(t) = r.msg
        {
            let m = ClockMap::from_exchange(t0, t.tc1, r.at_us);
            if best.is_none_or(|b| m.rtt_us < b.rtt_us) {
                best = Some(m);
            }
        }
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_symmetric_exchange_gives_the_true_offset() {
        // Board = host + 1 s; 400 µs each way: request at 100, board answers at host 500
        // (board 1_000_500), reply arrives at 900.
        let m = ClockMap::from_exchange(100.0, 1_000_500_000, 900.0);
        assert!((m.offset_us - 1_000_000.0).abs() < 1e-9);
        assert_eq!(m.rtt_us, 800.0);
        assert_eq!(m.to_host_us(1_000_600.0), 600.0);
        assert_eq!(m.to_board_us(600.0), 1_000_600.0);
    }

    #[test]
    fn a_reboot_is_a_jump_and_drift_is_not() {
        let a = ClockMap {
            offset_us: 5e9,
            rtt_us: 900.0,
        };
        let drift = ClockMap {
            offset_us: 5e9 + 300.0,
            rtt_us: 1200.0,
        };
        let reboot = ClockMap {
            offset_us: -20e6,
            rtt_us: 900.0,
        };
        assert!(!a.is_jump(&drift, JUMP_TOLERANCE_US));
        assert!(a.is_jump(&reboot, JUMP_TOLERANCE_US));
    }
}
