//! `evade demo`: the end-to-end demonstration. Until the simulator, calibrator, latency bench
//! and predictor exist, it summarises a shared real recording and says what is still to come.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use crate::cli::DemoArgs;

/// Runs `evade demo`.
pub fn run(args: &DemoArgs) -> anyhow::Result<ExitCode> {
    let _ = args.quick;
    let mut out = std::io::stdout().lock();
    let candidates = [
        "../shared/realdata/ouyang_alex_walking_again.aedat",
        "../shared/realdata/redpob_dvSave-2024_06_13_16_16_25.aedat4",
    ];
    let mut shown = false;
    for c in candidates {
        let path = PathBuf::from(c);
        if path.exists() {
            let s = super::info::summarise(&path, None)?;
            writeln!(
                out,
                "{}: {} {}x{}, {} events ({} on, {} off) over {:.2} s, peak {} events/ms, {}",
                path.display(),
                s.format,
                s.width,
                s.height,
                s.stats.events,
                s.stats.on,
                s.stats.off,
                s.stats.duration_s(),
                s.stats.peak_events_per_ms,
                if s.stats.monotonic() {
                    "monotonic"
                } else {
                    "NOT monotonic"
                }
            )?;
            shown = true;
        }
    }
    if !shown {
        writeln!(
            out,
            "no shared real recording found under ../shared/realdata"
        )?;
    }
    writeln!(
        out,
        "still to come: simulator, {}, {}, {}",
        evade_calib::STATUS,
        evade_latency::STATUS,
        evade_runtime::STATUS
    )?;
    Ok(ExitCode::SUCCESS)
}
