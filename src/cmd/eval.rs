//! `evade eval throws`: simulated throws (half aimed at the vehicle, half past it) through the
//! predictor, in parallel; a table, a CSV of every throw and the margin histogram (Fig. 11).
//! `--random-rigs` draws each throw's rig at random, `--vary-throws` its ball size, speed and
//! whether the vehicle hovers.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::eval::throws::{Summary, ThrowResult, run_throw, summarise};
use evade_rigs::catalog;
use evade_rigs::plot::{Figure, write_svg_png};
use evade_rigs::recording::AtomicFile;
use evade_rigs::sim::PixelParams;
use evade_rigs::sim::throw::{Aim, RigRanges, ThrowConfig, ThrowVariation, random_rig};
use indicatif::ProgressBar;
use plotters::prelude::*;

use crate::cli::{EvalCommand, EvalThrowsArgs};

/// The free-fall escape time the paper's Fig. 11 marks, s.
pub const ESCAPE_S: f64 = 0.32;

/// Runs `evade eval`.
pub fn run(cmd: &EvalCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        EvalCommand::Throws(a) => throws(a),
    }
}

/// Runs the throws of `a`, returning the results in seed order.
pub fn evaluate(a: &EvalThrowsArgs, bar: &ProgressBar) -> anyhow::Result<Vec<ThrowResult>> {
    let true_rig = catalog::load_rig(&a.rig)?;
    let calibration = match &a.calibration {
        Some(c) => super::run::load_calibration(c)?,
        None => true_rig.clone(),
    };
    evaluate_with(a, &true_rig, &calibration, bar)
}

/// [`evaluate`] with the rigs given.
pub fn evaluate_with(
    a: &EvalThrowsArgs,
    true_rig: &evade_rigs::Rig,
    calibration: &evade_rigs::Rig,
    bar: &ProgressBar,
) -> anyhow::Result<Vec<ThrowResult>> {
    let config = super::run::load_config(a.config.as_deref())?;
    if !(a.noise_hz.is_finite() && a.noise_hz >= 0.0) {
        anyhow::bail!("--noise-hz must be a non-negative number");
    }
    let pixel = PixelParams {
        noise_hz: a.noise_hz,
        ..PixelParams::default()
    };
    if !(a.drag.is_finite() && a.drag >= 0.0) {
        anyhow::bail!("--drag must be a non-negative number");
    }
    let throw_config = ThrowConfig {
        drag_per_m: a.drag,
        ..ThrowConfig::default()
    };
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let next = AtomicU64::new(0);
    let results = Mutex::new(Vec::new());
    let first_error = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    if i >= a.n {
                        return;
                    }
                    let aim = if i % 2 == 0 { Aim::Hit } else { Aim::Miss };
                    let seed = a.seed + i;
                    let drawn = a
                        .random_rigs
                        .then(|| random_rig(true_rig, &RigRanges::default(), seed));
                    let (truth_rig, cal) = match &drawn {
                        Some(r) => (r, r),
                        None => (true_rig, calibration),
                    };
                    let tc = if a.vary_throws {
                        ThrowVariation::default().apply(&throw_config, seed)
                    } else {
                        throw_config.clone()
                    };
                    let r = run_throw(truth_rig, cal, aim, seed, &tc, &pixel, &config);
                    match r {
                        Ok(r) => results.lock().map(|mut v| v.push(r)).unwrap_or(()),
                        Err(e) => {
                            if let Ok(mut f) = first_error.lock() {
                                f.get_or_insert(format!("throw {}: {e}", a.seed + i));
                            }
                        }
                    }
                    bar.inc(1);
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().ok().flatten() {
        anyhow::bail!(e);
    }
    let mut results = results.into_inner().unwrap_or_default();
    results.sort_by_key(|r| r.seed);
    Ok(results)
}

/// The summary table in Markdown, beside the paper's numbers.
pub fn table(s: &Summary) -> String {
    let pct = |a: usize, b: usize| {
        if b == 0 {
            0.0
        } else {
            100.0 * a as f64 / b as f64
        }
    };
    let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.0} ms", v * 1e3));
    let mut t = String::new();
    let _ = writeln!(t, "| | evade | paper |");
    let _ = writeln!(t, "|---|---|---|");
    let _ = writeln!(
        t,
        "| hits predicted | {}/{} ({:.0} %) | 12/15 (80 %) |",
        s.hits_predicted,
        s.hits,
        pct(s.hits_predicted, s.hits)
    );
    let _ = writeln!(
        t,
        "| misses rejected | {}/{} ({:.0} %) | 3/4 (75 %) |",
        s.misses_rejected,
        s.misses,
        pct(s.misses_rejected, s.misses)
    );
    let _ = writeln!(
        t,
        "| median margin | {} | typically 250 ms |",
        ms(s.median_margin_s)
    );
    let _ = writeln!(t, "| 10th percentile margin | {} | |", ms(s.p10_margin_s));
    let _ = writeln!(t, "| smallest margin | {} | |", ms(s.min_margin_s));
    let _ = writeln!(
        t,
        "| median time from the ball's image reaching 1 px to entry (the resolution's bound) | {} | |",
        ms(s.median_resolved_margin_s)
    );
    t
}

struct Margins<'a>(&'a [f64]);

impl Figure for Margins<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
        text: bool,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let bin = 0.025;
        let top = self.0.iter().fold(0.5f64, |a, &b| a.max(b)) + bin;
        let nb = (top / bin).ceil() as usize;
        let mut counts = vec![0u32; nb];
        for &m in self.0 {
            if m >= 0.0 {
                counts[((m / bin) as usize).min(nb - 1)] += 1;
            }
        }
        let ymax = counts.iter().copied().max().unwrap_or(1).max(1) + 1;
        let mut b = ChartBuilder::on(&root);
        b.margin(12).x_label_area_size(36).y_label_area_size(40);
        if text {
            b.caption(
                "time margin: entry into the safety sphere minus first warning",
                ("sans-serif", 16),
            );
        }
        let mut chart = b.build_cartesian_2d(0.0..top, 0u32..ymax).map_err(e)?;
        if text {
            chart
                .configure_mesh()
                .x_desc("margin (s)")
                .y_desc("throws")
                .draw()
                .map_err(e)?;
        }
        chart
            .draw_series(counts.iter().enumerate().map(|(i, &c)| {
                let x0 = i as f64 * bin;
                Rectangle::new(
                    [(x0, 0), (x0 + bin * 0.9, c)],
                    RGBColor(31, 119, 180).filled(),
                )
            }))
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                [(ESCAPE_S, 0), (ESCAPE_S, ymax)],
                RED.stroke_width(2),
            ))
            .map_err(e)?;
        Ok(())
    }
}

fn throws(a: &EvalThrowsArgs) -> anyhow::Result<ExitCode> {
    if !(1..=100_000).contains(&a.n) {
        anyhow::bail!("--n must be 1-100000 throws, got {}", a.n);
    }
    let bar = crate::progress::items(a.n, "throws");
    let results = evaluate(a, &bar)?;
    bar.finish_and_clear();
    let files = write_report(&a.out, &results)?;
    let s = summarise(&results);
    let mut out = std::io::stdout().lock();
    write!(out, "{}", table(&s))?;
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    writeln!(out, "wrote {}", names.join(", "))?;
    Ok(ExitCode::SUCCESS)
}

/// Writes throws.csv, summary.md, summary.json and margins.svg/png into `dir`, which they
/// replace together or not at all.
pub fn write_report(
    dir: &std::path::Path,
    results: &[ThrowResult],
) -> anyhow::Result<Vec<PathBuf>> {
    super::outdir::write_set(dir, |tmp| write_report_into(tmp, results))
}

fn write_report_into(
    dir: &std::path::Path,
    results: &[ThrowResult],
) -> anyhow::Result<Vec<PathBuf>> {
    let s = summarise(results);
    let mut csv = String::from(
        "seed,aimed_hit,hit,closest_m,launch_us,entry_us,first_warning_us,margin_s,resolved_us,events_left,events_right,measurements,resets\n",
    );
    let opt = |v: Option<i64>| v.map_or(String::new(), |v| v.to_string());
    for r in results {
        let _ = writeln!(
            csv,
            "{},{},{},{:.4},{},{},{},{},{},{},{},{},{}",
            r.seed,
            r.aimed_hit,
            r.hit,
            r.closest_m,
            r.launch_us,
            opt(r.entry_us),
            opt(r.first_warning_us),
            r.margin_s.map_or(String::new(), |m| format!("{m:.4}")),
            opt(r.resolved_us),
            r.events[0],
            r.events[1],
            r.measurements,
            r.resets
        );
    }
    let mut files = Vec::new();
    for (name, text) in [
        ("throws.csv", csv),
        ("summary.md", table(&s)),
        (
            "summary.json",
            serde_json::to_string_pretty(&s).unwrap_or_default(),
        ),
    ] {
        let p = dir.join(name);
        AtomicFile::write_all_to(&p, text.as_bytes())?;
        files.push(p);
    }
    let margins: Vec<f64> = results
        .iter()
        .filter(|r| r.hit)
        .filter_map(|r| r.margin_s)
        .collect();
    files.extend(
        write_svg_png(dir, "margins", (900, 420), &Margins(&margins))
            .map_err(anyhow::Error::msg)?,
    );
    Ok(files)
}
