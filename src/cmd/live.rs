//! The CLI side of `--live`: starts rigs' [`LiveStereo`] on the two serials with the Ctrl-C
//! flag, and prints the cameras' errors as warnings when it ends.

use std::path::Path;

use anyhow::{Context, bail};
use evade_rigs::dvs128::stereo::LiveStereo;

/// Opens `left` (timestamp master) and `right` by serial and starts streaming; with
/// `record_dir`, both streams are also written to `left.aedat` and `right.aedat` there.
pub fn start(left: &str, right: &str, record_dir: Option<&Path>) -> anyhow::Result<LiveStereo> {
    if left == right {
        bail!("--left and --right name the same camera {left}");
    }
    LiveStereo::start(left, right, record_dir, crate::signals::stop_flag())
        .with_context(|| format!("starting the DVS128 pair {left} + {right}"))
}

/// Stops the cameras and reports their errors as warnings.
pub fn finish(live: LiveStereo) -> anyhow::Result<()> {
    let reports = live.finish().context("the recording thread panicked")?;
    for r in &reports {
        if let Some(e) = &r.error {
            eprintln!("warning: {}: {e}", r.serial);
        }
    }
    Ok(())
}
