//! Reading autopilot parameters (PARAM_REQUEST_READ → PARAM_VALUE) and checking PX4's
//! camera-trigger setup before a bench trusts it.
//!
//! PX4 sends integer parameters "bytewise": the int32's bits in the float field
//! (`MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE`); ArduPilot casts them. [`ParamValue`] keeps
//! the raw field and decodes by the sender's encoding.

use std::time::Duration;

use mavlink::dialects::common::{
    MavMessage, MavParamType, PARAM_REQUEST_READ_DATA, PARAM_VALUE_DATA,
};

use super::link::{Link, LinkError};

/// How integer parameters travel in PARAM_VALUE's float.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamEncoding {
    /// The integer's bits (PX4).
    Bytewise,
    /// A numeric cast (ArduPilot).
    CCast,
}

/// One parameter's value as received.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamValue {
    /// The float field as sent.
    pub raw: f32,
    /// Its declared type.
    pub kind: MavParamType,
}

impl ParamValue {
    /// The value as a number, decoding integers by `encoding`.
    pub fn value(&self, encoding: ParamEncoding) -> f64 {
        let int = matches!(
            self.kind,
            MavParamType::MAV_PARAM_TYPE_INT32
                | MavParamType::MAV_PARAM_TYPE_UINT32
                | MavParamType::MAV_PARAM_TYPE_INT16
                | MavParamType::MAV_PARAM_TYPE_UINT16
                | MavParamType::MAV_PARAM_TYPE_INT8
                | MavParamType::MAV_PARAM_TYPE_UINT8
        );
        match (int, encoding) {
            (true, ParamEncoding::Bytewise) => match self.kind {
                MavParamType::MAV_PARAM_TYPE_UINT32 => f64::from(self.raw.to_bits()),
                _ => f64::from(self.raw.to_bits() as i32),
            },
            _ => f64::from(self.raw),
        }
    }

    /// The PARAM_VALUE field for an integer, bytewise (as PX4 sends it).
    pub fn int32_bytewise(v: i32) -> Self {
        ParamValue {
            raw: f32::from_bits(v as u32),
            kind: MavParamType::MAV_PARAM_TYPE_INT32,
        }
    }

    /// The PARAM_VALUE field for a float.
    pub fn real32(v: f32) -> Self {
        ParamValue {
            raw: v,
            kind: MavParamType::MAV_PARAM_TYPE_REAL32,
        }
    }
}

/// A parameter name as MAVLink's 16-byte id.
pub fn param_id(name: &str) -> [u8; 16] {
    let mut id = [0u8; 16];
    for (d, s) in id.iter_mut().zip(name.bytes()) {
        *d = s;
    }
    id
}

/// The name in a PARAM_VALUE.
pub fn param_name(p: &PARAM_VALUE_DATA) -> String {
    let bytes: &[u8] = &p.param_id[..];
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// Reads `name` from `target`: `attempts` requests, `timeout` each. `None` when it never
/// answered.
pub fn read_param(
    link: &Link,
    target: (u8, u8),
    name: &str,
    attempts: usize,
    timeout: Duration,
) -> Result<Option<ParamValue>, LinkError> {
    for _ in 0..attempts.max(1) {
        link.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: target.0,
            target_component: target.1,
            param_id: param_id(name).into(),
        }))?;
        let got = link.wait_for(timeout, |m| {
            m.from().0 == target.0
                && matches!(&m.msg, MavMessage::PARAM_VALUE(p) if param_name(p) == name)
        })?;
        if let Some(m) = got
            && let MavMessage::PARAM_VALUE(p) = m.msg
        {
            return Ok(Some(ParamValue {
                raw: p.param_value,
                kind: p.param_type,
            }));
        }
    }
    Ok(None)
}

/// The camera-trigger parameters a DO_DIGICAM_CONTROL bench depends on.
pub const TRIGGER_PARAMS: [&str; 6] = [
    "TRIG_MODE",
    "TRIG_INTERFACE",
    "TRIG_ACT_TIME",
    "TRIG_PINS",
    "TRIG_POLARITY",
    "CAM_CAP_FBACK",
];

/// PX4's camera-trigger setup as read from the board (`None`: not answered).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TriggerParams {
    /// TRIG_MODE: 0 off (the driver does not run), 1 time-based on command, 2 time-based
    /// always on, 3 distance-based always on, 4 distance-based on command.
    pub mode: Option<i64>,
    /// TRIG_INTERFACE: 1 GPIO, 2 Seagull MAP2, 3 MAVLink, 4 generic PWM.
    pub interface: Option<i64>,
    /// TRIG_ACT_TIME, ms: how long the pin stays active per shot.
    pub act_time_ms: Option<f64>,
    /// TRIG_PINS: the AUX pins, as decimal digits (56 = pins 5 and 6).
    pub pins: Option<i64>,
    /// TRIG_POLARITY: 0 active low, 1 active high.
    pub polarity: Option<i64>,
    /// CAM_CAP_FBACK: 1 sends CAMERA_TRIGGER only on capture feedback.
    pub capture_feedback: Option<i64>,
}

impl TriggerParams {
    /// PX4's defaults (v1.14/1.15): the camera trigger off, PWM, 40 ms, pins 5 and 6, active
    /// low, no capture feedback.
    pub const PX4_DEFAULTS: TriggerParams = TriggerParams {
        mode: Some(0),
        interface: Some(4),
        act_time_ms: Some(40.0),
        pins: Some(56),
        polarity: Some(0),
        capture_feedback: Some(0),
    };

    /// Reads all six from `target`.
    pub fn read(
        link: &Link,
        target: (u8, u8),
        encoding: ParamEncoding,
        timeout: Duration,
    ) -> Result<Self, LinkError> {
        let get = |name| -> Result<Option<f64>, LinkError> {
            Ok(read_param(link, target, name, 3, timeout)?.map(|v| v.value(encoding)))
        };
        let int = |v: Option<f64>| v.map(|v| v.round() as i64);
        Ok(TriggerParams {
            mode: int(get("TRIG_MODE")?),
            interface: int(get("TRIG_INTERFACE")?),
            act_time_ms: get("TRIG_ACT_TIME")?,
            pins: int(get("TRIG_PINS")?),
            polarity: int(get("TRIG_POLARITY")?),
            capture_feedback: int(get("CAM_CAP_FBACK")?),
        })
    }

    /// What stops a DO_DIGICAM_CONTROL bench with an LED on a trigger pin (active high),
    /// one line per parameter naming the value to set. Empty when it can work.
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        match self.mode {
            Some(1 | 4) => {}
            Some(0) => p.push(
                "TRIG_MODE is 0: the camera-trigger driver is not running and will not answer \
                 DO_DIGICAM_CONTROL; set TRIG_MODE to 1 (time based, on command) and reboot"
                    .to_string(),
            ),
            Some(v) => p.push(format!(
                "TRIG_MODE is {v}: the camera triggers by itself; set TRIG_MODE to 1 (time based, on command)"
            )),
            None => {}
        }
        match self.interface {
            Some(1) | None => {}
            Some(v) => p.push(format!(
                "TRIG_INTERFACE is {v}: the trigger is not a GPIO pulse; set TRIG_INTERFACE to 1 (GPIO) and reboot"
            )),
        }
        match self.act_time_ms {
            Some(t) if t.is_finite() && t > 0.0 => {}
            Some(t) => p.push(format!(
                "TRIG_ACT_TIME is {t} ms: the pulse has no length; set TRIG_ACT_TIME to e.g. 40 (ms)"
            )),
            None => {}
        }
        if self.pins == Some(0) {
            p.push(
                "TRIG_PINS is 0: no output pin; set TRIG_PINS to the AUX pin of the LED (e.g. 56 for AUX 5 and 6)"
                    .to_string(),
            );
        }
        match self.polarity {
            Some(1) | None => {}
            Some(v) => p.push(format!(
                "TRIG_POLARITY is {v} (active low): the LED would be on between shots; set TRIG_POLARITY to 1 (active high)"
            )),
        }
        match self.capture_feedback {
            Some(0) | None => {}
            Some(v) => p.push(format!(
                "CAM_CAP_FBACK is {v}: PX4 sends CAMERA_TRIGGER only on capture feedback; set CAM_CAP_FBACK to 0"
            )),
        }
        p
    }

    /// The parameters that did not answer.
    pub fn unread(&self) -> Vec<&'static str> {
        let present = [
            self.mode.is_some(),
            self.interface.is_some(),
            self.act_time_ms.is_some(),
            self.pins.is_some(),
            self.polarity.is_some(),
            self.capture_feedback.is_some(),
        ];
        TRIGGER_PARAMS
            .iter()
            .zip(present)
            .filter(|(_, p)| !p)
            .map(|(n, _)| *n)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_integers_are_bytewise_and_floats_are_floats() {
        let v = ParamValue::int32_bytewise(56);
        assert_eq!(v.value(ParamEncoding::Bytewise), 56.0);
        // The same field read as a cast is a denormal near zero: the encoding matters.
        assert!(v.value(ParamEncoding::CCast).abs() < 1e-30);
        assert_eq!(
            ParamValue::int32_bytewise(-3).value(ParamEncoding::Bytewise),
            -3.0
        );
        assert_eq!(
            ParamValue::real32(40.0).value(ParamEncoding::Bytewise),
            40.0
        );
    }

    #[test]
    fn px4_defaults_are_refused_naming_each_parameter() {
        let p = TriggerParams::PX4_DEFAULTS.problems();
        let text = p.join("\n");
        for name in ["TRIG_MODE", "TRIG_INTERFACE", "TRIG_POLARITY"] {
            assert!(text.contains(name), "{text}");
        }
        assert!(text.contains("set TRIG_MODE to 1"), "{text}");
        assert!(text.contains("set TRIG_INTERFACE to 1"), "{text}");
        assert_eq!(p.len(), 3, "{text}");
        let good = TriggerParams {
            mode: Some(1),
            interface: Some(1),
            polarity: Some(1),
            ..TriggerParams::PX4_DEFAULTS
        };
        assert!(good.problems().is_empty());
        let feedback = TriggerParams {
            capture_feedback: Some(1),
            ..good
        };
        assert!(feedback.problems()[0].contains("set CAM_CAP_FBACK to 0"));
        assert_eq!(TriggerParams::default().unread(), TRIGGER_PARAMS.to_vec());
    }
}
