//! `evade demo`: the end-to-end demonstration. Until the calibrator and the predictor exist it
//! shows what does: the shared real recordings, a simulated stereo throw, and the latency bench
//! against the emulated PX4 for the paper's three sensors; then it says what is still to come.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use evade_latency::paper;
use evade_latency::report::{self, RunReport};
use evade_latency::simbench::{self, SimBench};
use evade_rigs::catalog;
use evade_rigs::sim::PixelParams;
use evade_rigs::sim::throw::{self, Aim, ThrowConfig};

use crate::cli::DemoArgs;

/// Runs `evade demo`.
pub fn run(args: &DemoArgs) -> anyhow::Result<ExitCode> {
    let mut out = std::io::stdout().lock();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;

    writeln!(out, "1. Real recordings")?;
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
                "   {}: {} {}x{}, {} events ({} on, {} off) over {:.2} s, peak {} events/ms, {}",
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
            "   no shared real recording found under ../shared/realdata"
        )?;
    }

    writeln!(out, "2. Simulated throws at the paper's rig")?;
    let rig = catalog::load_rig("paper")?;
    for (aim, name) in [(Aim::Hit, "hit"), (Aim::Miss, "miss")] {
        let mut counts = [0usize; 2];
        let t = throw::simulate(
            &rig,
            &ThrowConfig {
                aim,
                ..ThrowConfig::default()
            },
            &PixelParams::default(),
            7,
            &mut |k, e| {
                counts[k] += e.len();
                Ok(())
            },
        )?;
        writeln!(
            out,
            "   {name}: {} + {} events, closest approach {:.2} m at {:.3} s ({} the {:.1} m safety sphere)",
            counts[0],
            counts[1],
            t.closest_approach_m,
            t.closest_approach_us as f64 * 1e-6,
            if t.enters_safety_sphere {
                "enters"
            } else {
                "misses"
            },
            t.safety_radius_m
        )?;
    }

    writeln!(
        out,
        "3. Latency bench against the emulated PX4 (paper Table I, laptop)"
    )?;
    let trials = if args.quick { 600 } else { 2000 };
    let mut runs = Vec::new();
    for sensor in ["xtion", "bluefox", "dvs"] {
        let row = paper::lookup(sensor, "laptop").context("paper row")?;
        let dir = args.out.join(format!("latency-{sensor}"));
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        let sim = SimBench::new(row, trials, 1);
        let samples = dir.join("samples.csv");
        simbench::run(&sim, &samples, false, &mut |_| {})?;
        let r = RunReport::from_samples(
            &samples,
            sensor,
            None,
            if args.quick { 100 } else { 300 },
            1,
        )?;
        let [mu_on, sigma_on, mu_off, sigma_off] = r.table_cells();
        writeln!(
            out,
            "   {sensor:<8} mu_on {mu_on:>6} (paper {:>5.1})  sigma_on {sigma_on:>5} ({:>3.1})  mu_off {mu_off:>6} ({:>5.1})  sigma_off {sigma_off:>5} ({:>3.1})  dt {:.1} ms",
            row.on.mu_ms, row.on.sigma_ms, row.off.mu_ms, row.off.sigma_ms, r.dt_ms
        )?;
        runs.push(r);
    }
    let files = report::write(&args.out.join("latency"), &runs)?;
    for f in files {
        writeln!(out, "   wrote {}", f.display())?;
    }
    writeln!(
        out,
        "still to come: {}, {}",
        evade_calib::STATUS,
        evade_runtime::STATUS
    )?;
    Ok(ExitCode::SUCCESS)
}
