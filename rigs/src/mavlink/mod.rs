//! evade's MAVLink layer, shared by the latency bench and the onboard runtime: the link
//! ([`link`]), TIMESYNC clock mapping ([`timesync`]), commands and their ACKs ([`command`]),
//! parameters and PX4's camera-trigger check ([`params`]), PX4 flight modes ([`px4`]), body and
//! NED frames ([`frames`]), warning messages ([`warning`]) and their rate limit
//! ([`ratelimit`]), the escape maneuver ([`escape`]) and its offboard streaming
//! ([`offboard`]), and a PX4 emulator with faults ([`emulator`]) for tests without a board.
//!
//! MAVLink 2 with the message extensions (COMMAND_ACK's target fields), common dialect.

pub mod command;
pub mod companion;
pub mod emulator;
pub mod escape;
pub mod frames;
pub mod link;
pub mod offboard;
pub mod params;
pub mod px4;
pub mod ratelimit;
pub mod timesync;
pub mod warning;

pub use link::{Link, LinkConfig, LinkError, Peer, Received};

use std::time::Duration;

/// A serial port spec `PORT[:BAUD]` split into its parts (`default_baud` when none is given).
/// `None` when the baud rate is not a positive number.
pub fn parse_port(spec: &str, default_baud: u32) -> Option<(String, u32)> {
    match spec.rsplit_once(':') {
        Some((p, b)) if !b.is_empty() && b.chars().all(|c| c.is_ascii_digit()) => {
            let baud: u32 = b.parse().ok()?;
            (baud > 0 && !p.is_empty()).then(|| (p.to_string(), baud))
        }
        _ => (!spec.is_empty()).then(|| (spec.to_string(), default_baud)),
    }
}

/// The two halves of a byte stream a [`Link`] runs on.
pub type Halves = (
    Box<dyn std::io::Read + Send>,
    Box<dyn std::io::Write + Send>,
);

/// Opens a serial port (or pseudo-terminal) for a [`Link`]: a reader and a writer.
pub fn open_serial(port: &str, baud: u32) -> Result<Halves, LinkError> {
    let serial = serialport::new(port, baud)
        .timeout(Duration::from_millis(50))
        .open()
        .map_err(|e| LinkError::Closed(format!("cannot open {port}: {e}")))?;
    let reader = serial
        .try_clone()
        .map_err(|e| LinkError::Closed(format!("cannot share {port}: {e}")))?;
    Ok((Box::new(reader), Box::new(serial)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn port_specs() {
        assert_eq!(
            parse_port("/dev/ttyACM0", 921_600),
            Some(("/dev/ttyACM0".into(), 921_600))
        );
        assert_eq!(
            parse_port("/dev/ttyS1:57600", 921_600),
            Some(("/dev/ttyS1".into(), 57_600))
        );
        assert_eq!(parse_port("/dev/ttyS1:0", 921_600), None);
        assert_eq!(parse_port("/dev/ttyS1:99999999999", 921_600), None);
        assert_eq!(parse_port("", 921_600), None);
    }
}
