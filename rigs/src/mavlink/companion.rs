//! What `evade run --trigger mavlink:PORT` is on the vehicle: a companion computer that sends
//! each warning to the autopilot (rate-limited) and, when asked to, flies the escape.

use std::sync::Arc;
use std::thread::JoinHandle;

use nalgebra::Vector3;

use super::link::{Link, LinkConfig, LinkError};
use super::offboard::{ManeuverOptions, Outcome, Refusal, check_interlocks, fly, plan};
use super::warning::{FlightLink, FlightLinkError, FlightOptions, Warning};
use crate::clock::Clock;

/// What a run did on the link.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CompanionReport {
    /// Warnings sent.
    pub sent: u64,
    /// Warnings held back by the rate limit.
    pub held_back: u64,
    /// Incoming messages dropped because the inbox was full.
    pub dropped: u64,
    /// Reboots of the autopilot noticed.
    pub reboots: usize,
    /// HEARTBEAT losses noticed.
    pub losses: usize,
    /// Escapes flown, and how they ended.
    pub escapes: Vec<Outcome>,
    /// Escapes refused by an interlock.
    pub refusals: Vec<Refusal>,
}

/// The companion: the flight link, and the escape when enabled.
pub struct Companion {
    flight: FlightLink,
    maneuver: Option<ManeuverOptions>,
    velocity_body: Option<Vector3<f64>>,
    escape: Option<JoinHandle<Outcome>>,
    escape_ended: Option<std::time::Instant>,
    report: CompanionReport,
}

/// After an escape, warnings start no new one for this long (the same ball).
const ESCAPE_COOLDOWN: std::time::Duration = std::time::Duration::from_secs(2);

impl Companion {
    /// Opens `port` at `baud` as a companion `(system, component)`, waits for the autopilot
    /// and synchronises clocks. `down_body` is gravity's direction in the body frame; with
    /// `maneuver`, warnings start the escape.
    pub fn open(
        port: &str,
        baud: u32,
        ids: (u8, u8),
        options: FlightOptions,
        maneuver: Option<ManeuverOptions>,
        down_body: Vector3<f64>,
    ) -> Result<Self, FlightLinkError> {
        let (reader, writer) = super::open_serial(port, baud)?;
        let link = Link::new(
            reader,
            writer,
            Clock::real(),
            LinkConfig::companion(ids.0, ids.1),
        );
        Self::start(link, options, maneuver, down_body)
    }

    /// [`Companion::open`] on a link already made.
    pub fn start(
        link: Link,
        options: FlightOptions,
        maneuver: Option<ManeuverOptions>,
        down_body: Vector3<f64>,
    ) -> Result<Self, FlightLinkError> {
        Ok(Companion {
            flight: FlightLink::connect(link, options, down_body)?,
            maneuver,
            velocity_body: None,
            escape: None,
            escape_ended: None,
            report: CompanionReport::default(),
        })
    }

    /// The autopilot: `(system, component)`.
    pub fn target(&self) -> (u8, u8) {
        self.flight.target()
    }

    /// The ball's latest velocity estimate (body frame, m/s): the escape goes across it.
    pub fn state(&mut self, velocity_body_mps: [f64; 3]) {
        self.velocity_body = Some(Vector3::from(velocity_body_mps));
    }

    /// Sends `w` (rate-limited) and, with the maneuver on and none flying, starts the escape.
    pub fn warn(&mut self, w: &Warning) -> Result<(), LinkError> {
        self.flight.warn(w)?;
        let Some(options) = self.maneuver else {
            return Ok(());
        };
        if let Some(h) = &self.escape {
            if !h.is_finished() {
                return Ok(());
            }
            if let Some(h) = self.escape.take() {
                self.report
                    .escapes
                    .push(h.join().unwrap_or(Outcome::NoAnswer));
                self.escape_ended = Some(std::time::Instant::now());
            }
        }
        // One escape per ball: a new one only well after the last ended.
        if self
            .escape_ended
            .is_some_and(|t| t.elapsed() < ESCAPE_COOLDOWN)
        {
            return Ok(());
        }
        let link = Arc::clone(self.flight.link());
        let target = self.flight.target();
        let now = link.clock().now_us();
        let started = check_interlocks(
            link.peer(target.0, target.1).as_ref(),
            link.attitude().as_ref(),
            now,
            &options,
        )
        .and_then(|start| {
            let v = self.velocity_body.unwrap_or_else(Vector3::zeros);
            let t_crit_s = (w.t_crit_us - w.t_us) as f64 * 1e-6;
            plan(
                Vector3::from(w.miss_vector_m),
                v,
                t_crit_s,
                &start,
                &options,
            )
            .map(|e| (start, e))
        });
        match started {
            Ok((start, escape)) => {
                tracing::warn!(
                    "escape: {:.1} m/s² towards NED ({:.2}, {:.2}, {:.2}) for {:.2} s; predicted clearance {:.2} m (without: {:.2} m)",
                    escape.accel_mps2.norm(),
                    escape.direction.x,
                    escape.direction.y,
                    escape.direction.z,
                    escape.hold_s,
                    escape.clearance_m,
                    escape.clearance_without_m
                );
                self.escape = Some(std::thread::spawn(move || {
                    fly(&link, target, &escape, &start, &options)
                }));
            }
            Err(r) => {
                if self.report.refusals.last() != Some(&r) {
                    tracing::warn!("escape refused: {r}");
                }
                self.report.refusals.push(r);
            }
        }
        Ok(())
    }

    /// Waits for a flying escape and reports.
    pub fn finish(mut self) -> CompanionReport {
        if let Some(h) = self.escape.take() {
            self.report
                .escapes
                .push(h.join().unwrap_or(Outcome::NoAnswer));
        }
        let (sent, held_back) = self.flight.counts();
        let (reboots, losses) = self.flight.incidents();
        self.report.sent = sent;
        self.report.held_back = held_back;
        self.report.reboots = reboots;
        self.report.losses = losses;
        self.report.dropped = self.flight.link().dropped();
        self.report
    }
}
