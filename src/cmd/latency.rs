//! `evade latency fit`: the latency model fitted to sample files.

use std::io::Write;
use std::process::ExitCode;

use anyhow::bail;
use evade_latency::fit::Period;
use evade_latency::samples::{Direction, Samples};
use evade_latency::summary::{FitSummary, summarise};

use crate::cli::{LatencyCommand, LatencyFitArgs};

/// Runs `evade latency`.
pub fn run(cmd: &LatencyCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        LatencyCommand::Fit(a) => fit(a),
    }
}

fn fit(a: &LatencyFitArgs) -> anyhow::Result<ExitCode> {
    let samples = Samples::load(&a.samples)?;
    let (period, source) = match (a.frame_period_ms, a.estimate_period) {
        (_, true) => (Period::Estimate, "estimated"),
        (Some(dt), false) => {
            if !(dt.is_finite() && dt >= 0.0) {
                bail!("--frame-period-ms must be zero or positive, got {dt}");
            }
            (Period::Known(dt), "given")
        }
        (None, false) => (Period::Known(0.0), "given"),
    };
    if a.replicates < 20 {
        bail!("--replicates must be at least 20");
    }
    let run = |y: &[f64]| summarise(y, period, source, a.replicates, a.seed);
    let mut parts: Vec<(&str, FitSummary)> = Vec::new();
    if samples.direction.is_some() {
        for (name, d) in [("on", Direction::On), ("off", Direction::Off)] {
            let y = samples.of(d);
            if !y.is_empty() {
                parts.push((
                    name,
                    run(&y).map_err(|e| anyhow::anyhow!("{}: {name}: {e}", a.samples.display()))?,
                ));
            }
        }
    }
    parts.push((
        "all",
        run(&samples.latency_ms).map_err(|e| anyhow::anyhow!("{}: {e}", a.samples.display()))?,
    ));
    let mut out = std::io::stdout().lock();
    if a.json {
        let v = if samples.direction.is_some() {
            let mut m = serde_json::Map::new();
            for (name, s) in &parts {
                m.insert((*name).to_string(), serde_json::to_value(s)?);
            }
            serde_json::Value::Object(m)
        } else {
            serde_json::to_value(&parts[0].1)?
        };
        writeln!(out, "{v}")?;
        return Ok(ExitCode::SUCCESS);
    }
    writeln!(
        out,
        "{:<5} {:>5} {:>9} {:>19} {:>8} {:>17} {:>8} {:>9} {:>9} {:>7} {:>7}",
        "", "n", "mu ms", "95% CI", "sigma", "95% CI", "dt ms", "MoM mu", "MoM sig", "KS p", "p99"
    )?;
    for (name, s) in &parts {
        writeln!(
            out,
            "{:<5} {:>5} {:>9.3} {:>19} {:>8.3} {:>17} {:>8.3} {:>9.3} {:>9} {:>7.3} {:>7.2}",
            name,
            s.n,
            s.mu_ms,
            format!("[{:.3}, {:.3}]", s.mu_ci95_ms[0], s.mu_ci95_ms[1]),
            s.sigma_ms,
            format!("[{:.3}, {:.3}]", s.sigma_ci95_ms[0], s.sigma_ci95_ms[1]),
            s.dt_ms,
            s.mom.mu_ms,
            s.mom
                .sigma_ms
                .map_or("n/a".to_string(), |v| format!("{v:.3}")),
            s.gof.p_value,
            s.percentiles_ms.p99
        )?;
    }
    writeln!(
        out,
        "dt {}; MLE on the exact density, parametric-bootstrap intervals ({} replicates); \
         MoM sigma n/a = its variance estimate was not positive",
        source, a.replicates
    )?;
    Ok(ExitCode::SUCCESS)
}
