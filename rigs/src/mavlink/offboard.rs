//! The opt-in escape (`--maneuver offboard`) flown through PX4's offboard mode.
//!
//! Interlocks, all checked before anything is sent ([`check_interlocks`]):
//! - off unless asked for; evade never arms (it refuses a disarmed vehicle);
//! - it refuses without a fresh autopilot HEARTBEAT or a fresh ATTITUDE (needed to turn the
//!   body-frame escape into local NED);
//! - the pilot wins: once in offboard, any other mode in the autopilot's HEARTBEAT (a switch on
//!   the remote, a failsafe) ends the escape at once, and evade does not switch back.
//!
//! [`fly`] streams SET_POSITION_TARGET_LOCAL_NED acceleration setpoints before asking for
//! offboard (PX4 refuses the switch without a stream), keeps streaming while the switch is
//! acknowledged and for the escape's bounded hold, then hands back: to the previous mode when it
//! holds position by itself, else to hold.

use std::time::{Duration, Instant};

use mavlink::dialects::common::{
    COMMAND_LONG_DATA, MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult,
    PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use nalgebra::Vector3;

use super::command::{command_long, is_ack_for};
use super::escape::{Escape, EscapeLimits, escape};
use super::frames::{BodyAxes, frd_to_ned};
use super::link::{Attitude, Link, Peer};
use super::px4::Px4Mode;

/// The maneuver's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ManeuverOptions {
    /// The vehicle's limits.
    pub limits: EscapeLimits,
    /// The calibration's body axes.
    pub body_axes: BodyAxes,
    /// Setpoint stream rate, Hz (PX4 wants more than 2).
    pub setpoint_hz: f64,
    /// Setpoints streamed before the mode switch, s.
    pub prestream_s: f64,
    /// An ATTITUDE older than this is not trusted, µs.
    pub attitude_max_age_us: f64,
    /// A HEARTBEAT older than this is not trusted, µs.
    pub heartbeat_max_age_us: f64,
}

impl Default for ManeuverOptions {
    fn default() -> Self {
        ManeuverOptions {
            limits: EscapeLimits::default(),
            body_axes: BodyAxes::Camera,
            setpoint_hz: 50.0,
            prestream_s: 0.1,
            attitude_max_age_us: 500_000.0,
            heartbeat_max_age_us: 3e6,
        }
    }
}

/// Why an escape was not flown.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Refusal {
    /// No fresh HEARTBEAT of the autopilot.
    #[error("no fresh HEARTBEAT from the autopilot")]
    NoHeartbeat,
    /// Disarmed: evade never arms.
    #[error("the vehicle is not armed (evade never arms it)")]
    NotArmed,
    /// No fresh ATTITUDE.
    #[error("no fresh ATTITUDE from the autopilot (needed for the body-to-NED conversion)")]
    NoAttitude,
    /// The prediction gives no escape.
    #[error("no escape for this prediction (closest approach passed or bad values)")]
    NoEscape,
}

/// The state the escape starts from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Start {
    /// The mode to hand back to.
    pub mode: Px4Mode,
    /// Roll, pitch, yaw, rad.
    pub rpy: [f64; 3],
}

/// Checks the interlocks against the autopilot's last HEARTBEAT and ATTITUDE at `now_us`.
pub fn check_interlocks(
    peer: Option<&Peer>,
    attitude: Option<&Attitude>,
    now_us: f64,
    options: &ManeuverOptions,
) -> Result<Start, Refusal> {
    let peer = peer
        .filter(|p| now_us - p.last_us <= options.heartbeat_max_age_us)
        .ok_or(Refusal::NoHeartbeat)?;
    if !peer
        .heartbeat
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
    {
        return Err(Refusal::NotArmed);
    }
    let a = attitude
        .filter(|a| {
            a.system_id == peer.system_id && now_us - a.at_us <= options.attitude_max_age_us
        })
        .ok_or(Refusal::NoAttitude)?;
    Ok(Start {
        mode: Px4Mode::from_custom_mode(peer.heartbeat.custom_mode),
        rpy: [
            f64::from(a.data.roll),
            f64::from(a.data.pitch),
            f64::from(a.data.yaw),
        ],
    })
}

/// The escape in local NED for a prediction in the body frame: `miss_body` the ball's position
/// at `t_crit`, `velocity_body` its velocity, `t_crit_s` from now; the vehicle's attitude in
/// `start`. Gravity is NED's down.
pub fn plan(
    miss_body: Vector3<f64>,
    velocity_body: Vector3<f64>,
    t_crit_s: f64,
    start: &Start,
    options: &ManeuverOptions,
) -> Result<Escape, Refusal> {
    let r = frd_to_ned(start.rpy[0], start.rpy[1], start.rpy[2]) * options.body_axes.to_frd();
    escape(
        r * miss_body,
        r * velocity_body,
        Vector3::z(),
        t_crit_s,
        &options.limits,
    )
    .ok_or(Refusal::NoEscape)
}

/// How an escape ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Flown and handed back to this mode.
    HandedBack(Px4Mode),
    /// The autopilot left offboard during the escape (the pilot, or a failsafe): evade
    /// stopped at once.
    PilotTookOver(Px4Mode),
    /// PX4 refused offboard.
    Refused(MavResult),
    /// No answer to the mode switch.
    NoAnswer,
    /// The link failed.
    LinkFailed(String),
}

/// The acceleration-only setpoint (position, velocity and yaw ignored), local NED.
pub fn accel_setpoint(target: (u8, u8), accel_ned: Vector3<f64>, time_boot_ms: u32) -> MavMessage {
    let mask = PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        afx: accel_ned.x as f32,
        afy: accel_ned.y as f32,
        afz: accel_ned.z as f32,
        type_mask: mask,
        target_system: target.0,
        target_component: target.1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..SET_POSITION_TARGET_LOCAL_NED_DATA::DEFAULT
    })
}

fn set_mode_command(target: (u8, u8), mode: Px4Mode, confirmation: u8) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32,
        param2: f32::from(mode.main),
        param3: f32::from(mode.sub),
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        target_system: target.0,
        target_component: target.1,
        confirmation,
        ..COMMAND_LONG_DATA::DEFAULT
    })
}

fn mode_of(link: &Link, target: (u8, u8)) -> Option<(Px4Mode, u64)> {
    link.peer(target.0, target.1)
        .map(|p| (Px4Mode::from_custom_mode(p.heartbeat.custom_mode), p.count))
}

/// Flies `escape` (local NED) from `start`: blocks for its hold (real time), so run it on its
/// own thread.
pub fn fly(
    link: &Link,
    target: (u8, u8),
    escape: &Escape,
    start: &Start,
    options: &ManeuverOptions,
) -> Outcome {
    let period = Duration::from_secs_f64(1.0 / options.setpoint_hz.clamp(5.0, 200.0));
    let us = (link.config().system_id, link.config().component_id);
    let setpoint = |accel: Vector3<f64>| accel_setpoint(target, accel, 0);
    let fail = |e: super::link::LinkError| Outcome::LinkFailed(e.to_string());
    // 1. The stream first: PX4 refuses offboard without one.
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < options.prestream_s {
        if let Err(e) = link.send(&setpoint(escape.accel_mps2)) {
            return fail(e);
        }
        std::thread::sleep(period);
    }
    // 2. The switch, streaming on while it is acknowledged.
    link.discard(|m| is_ack_for(m, MavCmd::MAV_CMD_DO_SET_MODE, target, us));
    let mut accepted = false;
    let mut attempts = 0u8;
    let mut last_try = Instant::now() - Duration::from_secs(1);
    while !accepted {
        if last_try.elapsed() >= Duration::from_millis(300) {
            if attempts == 3 {
                return Outcome::NoAnswer;
            }
            if let Err(e) = link.send(&set_mode_command(target, Px4Mode::OFFBOARD, attempts)) {
                return fail(e);
            }
            attempts += 1;
            last_try = Instant::now();
        }
        if let Err(e) = link.send(&setpoint(escape.accel_mps2)) {
            return fail(e);
        }
        match link.wait_for(period, |m| {
            is_ack_for(m, MavCmd::MAV_CMD_DO_SET_MODE, target, us)
        }) {
            Ok(Some(m)) => {
                if let MavMessage::COMMAND_ACK(a) = m.msg {
                    match a.result {
                        MavResult::MAV_RESULT_ACCEPTED => accepted = true,
                        MavResult::MAV_RESULT_IN_PROGRESS => {}
                        r => return Outcome::Refused(r),
                    }
                }
            }
            Ok(None) => {}
            Err(e) => return fail(e),
        }
    }
    // 3. The bounded hold; any mode other than offboard reported after the switch wins.
    let switched = Instant::now();
    let seen_at_switch = mode_of(link, target).map_or(0, |m| m.1);
    let mut in_offboard = false;
    while switched.elapsed().as_secs_f64() < escape.hold_s {
        if let Some((mode, count)) = mode_of(link, target) {
            if mode == Px4Mode::OFFBOARD {
                in_offboard = true;
            } else if in_offboard || count > seen_at_switch + 1 {
                // Left offboard (or never showed it in two heartbeats): hands off.
                return Outcome::PilotTookOver(mode);
            }
        }
        if let Err(e) = link.send(&setpoint(escape.accel_mps2)) {
            return fail(e);
        }
        std::thread::sleep(period);
    }
    // 4. Hand back: the previous mode if it holds position, else hold.
    if let Some((mode, _)) = mode_of(link, target)
        && mode != Px4Mode::OFFBOARD
    {
        return Outcome::PilotTookOver(mode);
    }
    let back = if start.mode.holds_position() && start.mode != Px4Mode::OFFBOARD {
        start.mode
    } else {
        Px4Mode::HOLD
    };
    // A zero-acceleration setpoint until the switch is made.
    let _ = link.send(&setpoint(Vector3::zeros()));
    match command_long(
        link,
        target,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [
            MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32,
            f32::from(back.main),
            f32::from(back.sub),
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        3,
        Duration::from_millis(300),
        |_| false,
    ) {
        Ok(_) => Outcome::HandedBack(back),
        Err(super::command::CommandError::Refused { result, .. }) => Outcome::Refused(result),
        Err(super::command::CommandError::NoAck { .. }) => Outcome::NoAnswer,
        Err(e) => Outcome::LinkFailed(e.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{ATTITUDE_DATA, HEARTBEAT_DATA, MavAutopilot, MavType};

    fn peer(armed: bool, last_us: f64) -> Peer {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        Peer {
            system_id: 1,
            component_id: 1,
            heartbeat: HEARTBEAT_DATA {
                custom_mode: Px4Mode::POSITION.custom_mode(),
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                base_mode: base,
                ..HEARTBEAT_DATA::DEFAULT
            },
            last_us,
            first_us: 0.0,
            count: 3,
            seen: std::time::Instant::now(),
        }
    }

    fn attitude(yaw: f32, at_us: f64) -> Attitude {
        Attitude {
            system_id: 1,
            data: ATTITUDE_DATA {
                yaw,
                ..ATTITUDE_DATA::DEFAULT
            },
            at_us,
        }
    }

    #[test]
    fn interlocks() {
        let o = ManeuverOptions::default();
        let now = 10e6;
        let a = attitude(0.0, now - 1e4);
        assert_eq!(
            check_interlocks(None, Some(&a), now, &o),
            Err(Refusal::NoHeartbeat)
        );
        let stale = peer(true, now - 5e6);
        assert_eq!(
            check_interlocks(Some(&stale), Some(&a), now, &o),
            Err(Refusal::NoHeartbeat)
        );
        let disarmed = peer(false, now - 1e5);
        assert_eq!(
            check_interlocks(Some(&disarmed), Some(&a), now, &o),
            Err(Refusal::NotArmed)
        );
        let armed = peer(true, now - 1e5);
        assert_eq!(
            check_interlocks(Some(&armed), None, now, &o),
            Err(Refusal::NoAttitude)
        );
        let old = attitude(0.0, now - 2e6);
        assert_eq!(
            check_interlocks(Some(&armed), Some(&old), now, &o),
            Err(Refusal::NoAttitude)
        );
        let s = check_interlocks(Some(&armed), Some(&a), now, &o).expect("ok");
        assert_eq!(s.mode, Px4Mode::POSITION);
    }

    #[test]
    fn the_plan_turns_with_the_heading() {
        let o = ManeuverOptions::default();
        // Camera axes: the ball passes 0.2 m to the camera's right (x), flying back along -z.
        let miss = Vector3::new(0.2, 0.0, 0.0);
        let v = Vector3::new(0.0, 0.0, -8.0);
        let north = Start {
            mode: Px4Mode::POSITION,
            rpy: [0.0, 0.0, 0.0],
        };
        // Heading north the camera's right is east: escape west.
        let e = plan(miss, v, 0.6, &north, &o).expect("plan");
        assert!(
            (e.direction - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-9,
            "{:?}",
            e.direction
        );
        // Heading east (yaw 90°) its right is south: escape north.
        let east = Start {
            rpy: [0.0, 0.0, std::f64::consts::FRAC_PI_2],
            ..north
        };
        let e = plan(miss, v, 0.6, &east, &o).expect("plan");
        assert!(
            (e.direction - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-9,
            "{:?}",
            e.direction
        );
    }
}
