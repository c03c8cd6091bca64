//! `evade devices`: the DVS128 cameras on the USB bus.

use std::io::Write;
use std::process::ExitCode;

use evade_rigs::dvs128::{self, protocol::FIRMWARE_VERSION};
use serde_json::json;

use crate::cli::DevicesArgs;

/// Runs `evade devices`.
pub fn run(args: &DevicesArgs) -> anyhow::Result<ExitCode> {
    let mut out = std::io::stdout().lock();
    let found = match dvs128::list() {
        Ok(found) => found,
        Err(e @ dvs128::UsbError::NoUsb { .. }) => {
            writeln!(out, "none found: {e}")?;
            return Ok(ExitCode::SUCCESS);
        }
        Err(e) => return Err(e.into()),
    };
    if args.json {
        let list: Vec<_> = found
            .iter()
            .map(|d| {
                json!({"serial": d.serial, "firmware": d.firmware, "bus": d.bus, "address": d.address})
            })
            .collect();
        writeln!(out, "{}", serde_json::Value::Array(list))?;
        return Ok(ExitCode::SUCCESS);
    }
    if found.is_empty() {
        writeln!(
            out,
            "none found: no DVS128 (USB 152a:8400) is connected, or it is not visible to this user.\n\
             For non-root access install the udev rule:\n  \
             sudo cp rigs/udev/65-evade-dvs128.rules /etc/udev/rules.d/ && \
             sudo udevadm control --reload-rules && sudo udevadm trigger\nthen replug the camera."
        )?;
        return Ok(ExitCode::SUCCESS);
    }
    writeln!(
        out,
        "{:<10} {:<9} {:<6} {:<7}",
        "serial", "firmware", "bus", "address"
    )?;
    for d in &found {
        let fw = if d.firmware_ok() {
            d.firmware.to_string()
        } else {
            format!("{} (expected {FIRMWARE_VERSION})", d.firmware)
        };
        writeln!(
            out,
            "{:<10} {:<9} {:<6} {:<7}",
            d.serial, fw, d.bus, d.address
        )?;
    }
    Ok(ExitCode::SUCCESS)
}
