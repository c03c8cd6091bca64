//! `evade latency fit`: the latency model fitted to sample files.

use std::io::Write;
use std::process::ExitCode;

use anyhow::{Context, bail};
use evade_latency::bench::{BenchConfig, Trial};
use evade_latency::fit::Period;
use evade_latency::hw::Dvs128Sensor;
use evade_latency::report::{self, RunReport};
use evade_latency::samples::{Direction, Limits, Samples};
use evade_latency::sensor::ChangeSensor;
use evade_latency::simbench::{self, SimBench};
use evade_latency::summary::{FitSummary, summarise_with};
use evade_latency::trigger::{ConnectOptions, MavMode, MavlinkTrigger, ModemLineTrigger, Trigger};
use evade_rigs::clock::Clock;
use evade_rigs::mavlink::{Link, LinkConfig};

use crate::cli::{
    LatencyBenchArgs, LatencyCommand, LatencyFitArgs, LatencyReportArgs, LatencySimArgs,
};

/// Runs `evade latency`.
pub fn run(cmd: &LatencyCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        LatencyCommand::Fit(a) => fit(a),
        LatencyCommand::Sim(a) => sim(a),
        LatencyCommand::Bench(a) => bench(a),
        LatencyCommand::Report(a) => report_cmd(a),
    }
}

fn fit(a: &LatencyFitArgs) -> anyhow::Result<ExitCode> {
    let samples = Samples::load_with(&a.samples, limits(a.max_rows)?)?;
    let (period, source) = match (a.frame_period_ms, a.estimate_period) {
        (_, true) => (Period::Estimate, "estimated"),
        (Some(dt), false) => {
            if !(dt.is_finite() && (0.0..=10_000.0).contains(&dt)) {
                bail!("--frame-period-ms must be 0-10000, got {dt}");
            }
            (Period::Known(dt), "given")
        }
        (None, false) => (Period::Known(0.0), "given"),
    };
    check_replicates(a.replicates)?;
    // One bar over every bootstrap replicate of the directions fitted (on, off, all), for
    // inputs large enough to take more than a moment.
    let fits = if samples.direction.is_some() { 3 } else { 1 };
    let work = (samples.latency_ms.len() as u64).saturating_mul(a.replicates as u64);
    let bar = if work >= BAR_FROM_SAMPLE_REPLICATES {
        crate::progress::items(fits * a.replicates as u64, "bootstrap replicates")
    } else {
        indicatif::ProgressBar::hidden()
    };
    let tick = || bar.inc(1);
    let run = |y: &[f64]| summarise_with(y, period, source, a.replicates, a.seed, &tick);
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
    bar.finish_and_clear();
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

fn row_for(sensor: &str, platform: &str) -> anyhow::Result<evade_latency::paper::Row> {
    let name = sensor.trim_start_matches("sim:");
    evade_latency::paper::lookup(name, platform).with_context(|| {
        format!("no simulated sensor '{sensor}' on '{platform}' (sensors: dvs, bluefox, xtion; platforms: laptop, embedded)")
    })
}

fn mode(name: &str, pulse_ms: Option<f64>) -> anyhow::Result<MavMode> {
    if let Some(p) = pulse_ms
        && !(p.is_finite() && p > 0.0 && p <= 10_000.0)
    {
        bail!("--pulse-ms must be a number of milliseconds in (0, 10000], got {p}");
    }
    match name {
        "digicam" => Ok(MavMode::DigiCam { pulse_ms }),
        "actuator" => Ok(MavMode::Actuator),
        other => bail!("unknown --mode '{other}' (digicam or actuator)"),
    }
}

fn progress(trials: usize) -> indicatif::ProgressBar {
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        indicatif::ProgressBar::new(trials as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} trials  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// Running mean and standard deviation of the latencies, for the progress bar.
#[derive(Default)]
struct Running {
    n: f64,
    mean: f64,
    m2: f64,
    misses: usize,
}

impl Running {
    fn add(&mut self, t: &Trial) {
        match t.latency_ms {
            Some(v) => {
                self.n += 1.0;
                let d = v - self.mean;
                self.mean += d / self.n;
                self.m2 += d * (v - self.mean);
            }
            None => self.misses += 1,
        }
    }

    fn message(&self) -> String {
        let sd = if self.n > 1.0 {
            (self.m2 / (self.n - 1.0)).sqrt()
        } else {
            0.0
        };
        format!(
            "mean {:.2} ms, sd {:.2} ms, {} missed",
            self.mean, sd, self.misses
        )
    }
}

/// `latency fit` shows progress from this many samples times replicates (about a second).
const BAR_FROM_SAMPLE_REPLICATES: u64 = 20_000_000;

/// Bootstrap replicates: at least 20 for an interval, at most [`MAX_REPLICATES`] so that the
/// run time is bounded.
const MAX_REPLICATES: usize = 100_000;
/// The most trials of one bench run.
const MAX_TRIALS: usize = 1_000_000;

fn check_replicates(n: usize) -> anyhow::Result<()> {
    if !(20..=MAX_REPLICATES).contains(&n) {
        bail!("--replicates must be 20-{MAX_REPLICATES}, got {n}");
    }
    Ok(())
}

/// The samples-file limits with `--max-rows`.
fn limits(max_rows: u64) -> anyhow::Result<Limits> {
    if max_rows == 0 {
        bail!("--max-rows must be at least 1, got 0");
    }
    Ok(Limits {
        max_rows,
        ..Limits::default()
    })
}

fn check_trials(n: usize) -> anyhow::Result<()> {
    if !(1..=MAX_TRIALS).contains(&n) {
        bail!("--trials must be 1-{MAX_TRIALS}, got {n}");
    }
    Ok(())
}

fn sim(a: &LatencySimArgs) -> anyhow::Result<ExitCode> {
    check_trials(a.trials)?;
    let row = row_for(&a.sensor, &a.platform)?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let samples = a.out.join("samples.csv");
    let config = SimBench {
        mode: mode(&a.mode, None)?,
        ..SimBench::new(row, a.trials, a.seed)
    };
    let bar = progress(a.trials);
    let mut running = Running::default();
    let (trigger, summary) = simbench::run(&config, &samples, a.resume, &mut |t| {
        running.add(t);
        bar.inc(1);
        bar.set_message(running.message());
    })?;
    bar.finish_and_clear();
    eprintln!(
        "{trigger}: {} trials, {} missed -> {}",
        summary.trials,
        summary.misses,
        samples.display()
    );
    let label = format!("{} ({})", row.sensor, row.platform);
    let report = RunReport::from_samples(&samples, &label, None, 300, a.seed)?;
    let files = report::write(&a.out, std::slice::from_ref(&report))?;
    print_table(&[report])?;
    for f in files {
        eprintln!("wrote {}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn print_table(runs: &[RunReport]) -> std::io::Result<()> {
    outln!(
        "{:<22} {:>8} {:>8} {:>8} {:>9} {:>6}",
        "sensor",
        "mu_on",
        "sig_on",
        "mu_off",
        "sig_off",
        "dt"
    )?;
    for r in runs {
        let [mu_on, sigma_on, mu_off, sigma_off] = r.table_cells();
        outln!(
            "{:<22} {mu_on:>8} {sigma_on:>8} {mu_off:>8} {sigma_off:>9} {:>6.1}",
            r.sensor,
            r.dt_ms
        )?;
    }
    Ok(())
}

fn open_trigger(
    spec: &str,
    a: &LatencyBenchArgs,
    clock: &Clock,
) -> anyhow::Result<Box<dyn Trigger>> {
    let (kind, rest) = spec.split_once(':').with_context(|| {
        format!("--trigger '{spec}': want mavlink:PORT[:BAUD], rts:PORT or dtr:PORT")
    })?;
    Ok(match kind {
        "mavlink" => {
            let (port, baud) =
                evade_rigs::mavlink::parse_port(rest, 921_600).with_context(|| {
                    format!(
                        "--trigger '{spec}': want mavlink:PORT[:BAUD] with a positive baud rate"
                    )
                })?;
            let (reader, writer) = evade_rigs::mavlink::open_serial(&port, baud)?;
            let m = &a.mavlink;
            let link = Link::new(
                reader,
                writer,
                clock.clone(),
                LinkConfig::companion(m.system_id, m.component_id),
            );
            let options = ConnectOptions {
                target_system: m.target_system,
                ..ConnectOptions::default()
            };
            Box::new(MavlinkTrigger::connect(
                link,
                mode(&a.mode, a.pulse_ms)?,
                &port,
                options,
            )?)
        }
        "rts" => Box::new(ModemLineTrigger::open(rest, true, clock.clone())?),
        "dtr" => Box::new(ModemLineTrigger::open(rest, false, clock.clone())?),
        other => bail!("unknown trigger '{other}' (mavlink, rts or dtr)"),
    })
}

fn open_sensor(spec: &str, clock: &Clock) -> anyhow::Result<Box<dyn ChangeSensor>> {
    let mut parts = spec.splitn(3, ':');
    let kind = parts.next().unwrap_or("");
    Ok(match kind {
        "dvs128" => Box::new(Dvs128Sensor::open(parts.next(), clock.clone())?),
        #[cfg(feature = "frame-camera")]
        "camera" => {
            let index: i32 = parts
                .next()
                .unwrap_or("0")
                .parse()
                .with_context(|| format!("--sensor '{spec}': camera index must be a number"))?;
            let roi = match parts.next() {
                Some(r) => {
                    let v: Vec<i32> = r
                        .split(',')
                        .map(|x| x.trim().parse::<i32>())
                        .collect::<Result<_, _>>()
                        .with_context(|| format!("--sensor '{spec}': ROI must be X,Y,W,H"))?;
                    if v.len() != 4 || v[2] <= 0 || v[3] <= 0 {
                        bail!(
                            "--sensor '{spec}': ROI must be X,Y,W,H with positive width and height"
                        );
                    }
                    Some((v[0], v[1], v[2], v[3]))
                }
                None => None,
            };
            Box::new(evade_latency::hw::FrameCameraSensor::open(
                index,
                roi,
                clock.clone(),
            )?)
        }
        #[cfg(not(feature = "frame-camera"))]
        "camera" => bail!(
            "--sensor {spec}: this evade was built without frame cameras (OpenCV videoio, which loads some 240 shared libraries): rebuild with `cargo build --release --features frame-camera`"
        ),
        "sim" => bail!(
            "simulated sensors need the emulated board: use `evade latency sim --sensor {spec}`"
        ),
        other => bail!("unknown --sensor '{other}' (dvs128[:SERIAL] or camera:INDEX[:X,Y,W,H])"),
    })
}

fn bench(a: &LatencyBenchArgs) -> anyhow::Result<ExitCode> {
    check_trials(a.trials)?;
    let clock = Clock::real();
    // The sensor first: without it nothing should move.
    let mut sensor = open_sensor(&a.sensor, &clock)?;
    let mut trigger = open_trigger(&a.trigger, a, &clock)?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let samples = a.out.join("samples.csv");
    let config = BenchConfig {
        trials: a.trials,
        timeout_ms: a.timeout_ms,
        max_consecutive_misses: a.max_misses,
        ..BenchConfig::default()
    };
    eprintln!(
        "{} -> {}; samples to {}",
        trigger.describe(),
        sensor.describe(),
        samples.display()
    );
    let bar = progress(a.trials);
    let mut running = Running::default();
    let result = evade_latency::bench::run(
        trigger.as_mut(),
        sensor.as_mut(),
        &clock,
        &config,
        &samples,
        a.resume,
        &mut |t| {
            running.add(t);
            bar.inc(1);
            bar.set_message(running.message());
        },
    );
    bar.finish_and_clear();
    let summary = result.with_context(|| {
        format!(
            "the bench stopped; the samples so far are in {}",
            samples.display()
        )
    })?;
    eprintln!("{} trials, {} missed", summary.trials, summary.misses);
    let report = RunReport::from_samples(&samples, &sensor.describe(), None, 500, 1)?;
    let files = report::write(&a.out, std::slice::from_ref(&report))?;
    print_table(&[report])?;
    for f in files {
        eprintln!("wrote {}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn report_cmd(a: &LatencyReportArgs) -> anyhow::Result<ExitCode> {
    check_replicates(a.replicates)?;
    if let Some(dt) = a.frame_period_ms
        && !(dt.is_finite() && (0.0..=10_000.0).contains(&dt))
    {
        bail!("--frame-period-ms must be 0-10000, got {dt}");
    }
    let period = a.frame_period_ms.map(Period::Known);
    let limits = limits(a.max_rows)?;
    let mut runs = Vec::new();
    for d in &a.dirs {
        let label = d
            .file_name()
            .map_or("run".to_string(), |n| n.to_string_lossy().into_owned());
        let path = d.join("samples.csv");
        let samples = Samples::load_with(&path, limits)?;
        runs.push(RunReport::fit(
            &path,
            &samples,
            &label,
            period,
            a.replicates,
            1,
        )?);
    }
    let out = a.out.clone().unwrap_or_else(|| a.dirs[0].clone());
    // The report files appear as one set: written into a temporary sibling folder that
    // replaces `out` whole, the folder's other files (its samples.csv) carried over untouched.
    let files = super::outdir::write_set(&out, |dir| Ok(report::write_into(dir, &runs)?))?;
    print_table(&runs)?;
    for f in files {
        eprintln!("wrote {}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}
