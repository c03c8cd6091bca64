//! `evade demo`: the end-to-end demonstration: the shared real recordings; a simulated
//! LED-board sweep calibrated and compared with the truth; the latency bench against the
//! emulated PX4 for the paper's three sensors; simulated throws predicted with the recovered
//! calibration, beside the paper's 80 % / 75 % / 250 ms.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use evade_calib::output::write_stereo;
use evade_calib::session::{Options, calibrate_views, detect_events};
use evade_latency::paper;
use evade_latency::report::{self, RunReport};
use evade_latency::simbench::{self, SimBench};
use evade_rigs::sim::PixelParams;
use evade_rigs::sim::board_sweep::{self, BoardSweepConfig};
use evade_rigs::sim::throw::{Aim, ThrowConfig};
use evade_rigs::{Rig, catalog};

use crate::cli::DemoArgs;

/// Runs `evade demo`.
pub fn run(args: &DemoArgs) -> anyhow::Result<ExitCode> {
    let mut out = std::io::stdout().lock();
    // Everything is written into a temporary sibling of --out that replaces it at the end, so
    // the outputs appear together (an interrupted demo leaves the previous ones intact).
    let set = evade_rigs::recording::AtomicDir::create(&args.out)?;
    let root = set.path().to_path_buf();
    let shown_as = |p: &Path| {
        p.strip_prefix(&root)
            .map_or(p.to_path_buf(), |r| args.out.join(r))
    };

    writeln!(out, "1. Real recordings")?;
    let candidates = [
        "../shared/realdata/ouyang_alex_walking_again.aedat",
        "../shared/realdata/redpob_dvSave-2024_06_13_16_16_25.aedat4",
    ];
    let mut shown = false;
    for c in candidates {
        let path = PathBuf::from(c);
        if path.exists() {
            let s = super::info::summarise(&path, None, None)?;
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

    let rig = catalog::load_rig("paper")?;
    let recovered = calibration_step(&mut out, &rig, args, &root)?;
    if !args.quick {
        checkerboard_step(&mut out, &root)?;
    }

    writeln!(
        out,
        "3. Latency bench against the emulated PX4 (paper Table I, laptop)"
    )?;
    let trials = if args.quick { 600 } else { 2000 };
    let mut runs = Vec::new();
    let bar = crate::progress::items(3, "latency bench");
    for sensor in ["xtion", "bluefox", "dvs"] {
        let row = paper::lookup(sensor, "laptop").context("paper row")?;
        let dir = root.join(format!("latency-{sensor}"));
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
        bar.inc(1);
    }
    bar.finish_and_clear();
    let files = report::write(&root.join("latency"), &runs)?;
    for f in files {
        writeln!(out, "   wrote {}", shown_as(&f).display())?;
    }
    throws_step(&mut out, &rig, &recovered, args, &root)?;
    idle_step(&mut out, &rig, &recovered, args)?;
    set.commit()?;
    writeln!(out, "All outputs are in {}:", args.out.display())?;
    writeln!(
        out,
        "   calibration/ (calibration.yaml, left.yaml, right.yaml, stereo.yaml, camchain.yaml, report.json, pictures)"
    )?;
    writeln!(
        out,
        "   latency/ (report.md, report.json, histogram.svg/png), throws/ (throws.csv, summary.md/json, margins.svg/png), throw-plots/ (fig9_uvd, fig10_trajectory)"
    )?;
    Ok(ExitCode::SUCCESS)
}

/// Simulates throws with the true rig and runs the predictor with the recovered calibration.
fn throws_step(
    out: &mut impl Write,
    rig: &Rig,
    recovered: &Rig,
    args: &DemoArgs,
    root: &Path,
) -> anyhow::Result<()> {
    let n = if args.quick { 10 } else { 60 };
    writeln!(
        out,
        "4. {n} simulated throws (half aimed at the vehicle) at the true rig, predicted with the recovered calibration"
    )?;
    let started = std::time::Instant::now();
    let eval_args = crate::cli::EvalThrowsArgs {
        rig: "paper".into(),
        calibration: None,
        n,
        seed: 1,
        out: root.join("throws"),
        noise_hz: 0.1,
        drag: 0.0,
        jobs: None,
        config: None,
        random_rigs: false,
        vary_throws: false,
    };
    let results = super::eval::evaluate_with(
        &eval_args,
        rig,
        recovered,
        &indicatif::ProgressBar::hidden(),
    )?;
    super::eval::write_report(&eval_args.out, &results)?;
    let s = crate::eval::throws::summarise(&results);
    for line in super::eval::table(&s).lines() {
        writeln!(out, "   {line}")?;
    }
    writeln!(out, "   ({:.1} s)", started.elapsed().as_secs_f64())?;
    // One hit drawn as the paper's Fig. 9 and Fig. 10.
    let (truth, ev) = crate::eval::throws::simulate_throw(
        rig,
        Aim::Hit,
        7,
        &ThrowConfig::default(),
        &PixelParams::default(),
    )
    .map_err(anyhow::Error::msg)?;
    let geom = evade_runtime::RectifiedRig::new(recovered)?;
    let mut history = super::run_plot::History::new(&geom);
    let mut p =
        evade_runtime::Predictor::new(geom, &Default::default()).map_err(anyhow::Error::msg)?;
    evade_runtime::replay(&mut p, &ev[0], &ev[1], &mut |o| history.push(&o));
    super::run_plot::write_plots(&root.join("throw-plots"), &history, Some(&truth))?;
    Ok(())
}

/// The real recordings' false-warning figure: each DVS-sized shared recording paired with its
/// copy shifted sideways (nothing approaches), predicted with the paper's rig and with the
/// recovered calibration; every warning is false.
fn idle_step(
    out: &mut impl Write,
    rig: &Rig,
    recovered: &Rig,
    args: &DemoArgs,
) -> anyhow::Result<()> {
    use crate::eval::idle::{Shift, run_pair, shifted_pair};
    writeln!(
        out,
        "5. Real recordings with nothing approaching (each paired with its copy shifted 1-8 px)"
    )?;
    let dir = PathBuf::from("../shared/realdata");
    let mut files: Vec<PathBuf> = match std::fs::read_dir(&dir) {
        Ok(d) => d
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| e.starts_with("aedat"))
            })
            .collect(),
        Err(_) => {
            writeln!(
                out,
                "   no shared real recording found under {}",
                dir.display()
            )?;
            return Ok(());
        }
    };
    files.sort();
    files.push(dir.join("stereo-edvs-pendulum/left.txt"));
    let shifts: &[f64] = if args.quick {
        &[2.0, 3.4, 6.0]
    } else {
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 1.5, 2.3, 3.4, 5.5]
    };
    let started = std::time::Instant::now();
    let config = evade_runtime::PredictorConfig::default();
    let (mut minutes, mut warnings, mut pairs) = (0.0, 0u64, 0usize);
    for f in &files {
        let mut reader = match evade_rigs::recording::open(f) {
            Ok(r) => r,
            Err(_) => continue,
        };
        let stated = reader.info().geometry;
        let mut batch = evade_rigs::EventBatch::default();
        let mut ev: Vec<evade_rigs::Event> = Vec::new();
        while reader.read_batch(&mut batch)? {
            for e in &batch.events {
                if ev.last().is_none_or(|l| e.t_us >= l.t_us) {
                    ev.push(*e);
                }
            }
        }
        let fits = match stated {
            Some(g) => (g.width, g.height) == (128, 128),
            None => ev.iter().all(|e| e.x < 128 && e.y < 128),
        };
        if !fits {
            continue;
        }
        for (i, &shift_px) in shifts.iter().enumerate() {
            let s = Shift {
                shift_px,
                dy_px: 0,
                speed: if i % 2 == 0 { 1 } else { 2 },
                seed: i as u64 + 1,
            };
            let [l, r] = shifted_pair(&ev, 128, 128, &s);
            for cal in [rig, recovered] {
                let run = run_pair(cal, &config, &l, &r).map_err(anyhow::Error::msg)?;
                minutes += run.duration_us as f64 / 60e6;
                warnings += run.warnings;
                pairs += 1;
            }
        }
    }
    writeln!(
        out,
        "   {pairs} pairs (paper rig and recovered calibration): {minutes:.1} idle minutes, {warnings} false warnings ({:.2} per idle minute) ({:.1} s)",
        if minutes > 0.0 {
            warnings as f64 / minutes
        } else {
            0.0
        },
        started.elapsed().as_secs_f64()
    )?;
    Ok(())
}

/// Calibrates the real DVS128 checkerboard set (../shared/realdata/dvs128-checkerboard) and
/// prints its intrinsics, distortion and RMS.
fn checkerboard_step(out: &mut impl Write, root: &Path) -> anyhow::Result<()> {
    use evade_calib::checker::{CheckerConfig, as_grid_board};
    use evade_calib::session::{CameraViews, calibrate_mono_views, detect_checker};
    let dir = PathBuf::from("../shared/realdata/dvs128-checkerboard");
    let mut files: Vec<PathBuf> = match std::fs::read_dir(&dir) {
        Ok(d) => d
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "aedat"))
            .collect(),
        Err(_) => Vec::new(),
    };
    files.sort();
    writeln!(
        out,
        "   real DVS128 checkerboard set ({} files in {}):",
        files.len(),
        dir.display()
    )?;
    if files.is_empty() {
        writeln!(out, "   not found, skipped")?;
        return Ok(());
    }
    let board_name = "checkerboard-8x4-55mm";
    let evade_rigs::board::BoardSpec::Checkerboard(cb) = catalog::load_board_spec(board_name)?
    else {
        anyhow::bail!("catalog board {board_name} is not a checkerboard");
    };
    let started = std::time::Instant::now();
    let mut parts = Vec::new();
    for f in &files {
        let mut reader = evade_rigs::recording::open(f)?;
        let size = reader
            .info()
            .geometry
            .map_or((128, 128), |g| (g.width, g.height));
        parts.push(
            detect_checker(
                reader.as_mut(),
                size,
                &cb,
                &CheckerConfig::default(),
                &mut |_| {},
            )
            .with_context(|| format!("{}", f.display()))?,
        );
    }
    let found = parts.iter().filter(|p| !p.views.is_empty()).count();
    let views = CameraViews::concat(parts).context("no views")?;
    let board = as_grid_board(&cb);
    let outcome = calibrate_mono_views(views, &board, &Options::default())
        .context("calibrating the real checkerboard set")?;
    let out_dir = root.join("calibration-checkerboard");
    evade_calib::output::write_mono(&out_dir, &outcome, &board, board_name)?;
    let c = &outcome.calibration;
    let (i, d, s) = (c.camera.intrinsics, c.camera.distortion, c.sigma);
    writeln!(
        out,
        "   corners in {found} of {} files, {} views used, RMS {:.3} px; fx {:.2} ± {:.2}, fy {:.2} ± {:.2}, cx {:.2} ± {:.2}, cy {:.2} ± {:.2} px; k1 {:.4} ± {:.4}, k2 {:.4} ± {:.4} ({:.1} s)",
        files.len(),
        c.per_view_px.len(),
        c.rms_px,
        i.fx,
        s.fx,
        i.fy,
        s.fy,
        i.cx,
        s.cx,
        i.cy,
        s.cy,
        d.k1,
        s.distortion[0],
        d.k2,
        s.distortion[1],
        started.elapsed().as_secs_f64()
    )?;
    writeln!(out, "   wrote calibration-checkerboard/")?;
    Ok(())
}

/// Simulates a stereo LED-board sweep on `rig`, calibrates it, compares with the truth and
/// returns the recovered rig.
fn calibration_step(
    out: &mut impl Write,
    rig: &Rig,
    args: &DemoArgs,
    root: &Path,
) -> anyhow::Result<Rig> {
    let poses = if args.quick { 12 } else { 30 };
    writeln!(
        out,
        "2. LED-board calibration: {poses} simulated poses at the paper's rig, noise 1 Hz/px"
    )?;
    let board_name = "led-board-5x5-marker";
    let board = catalog::load_board(board_name)?;
    let started = std::time::Instant::now();
    let spin = crate::progress::spinner("simulating and calibrating the sweep");
    let mut events: [Vec<evade_rigs::Event>; 2] = [Vec::new(), Vec::new()];
    board_sweep::simulate(
        rig,
        &board,
        &BoardSweepConfig {
            poses,
            hold_s: 0.3,
            move_s: 0.2,
            ..BoardSweepConfig::default()
        },
        &PixelParams {
            noise_hz: 1.0,
            ..PixelParams::default()
        },
        3,
        &mut |k, e| {
            events[k].extend_from_slice(e);
            Ok(())
        },
    )?;
    let sim_s = started.elapsed().as_secs_f64();
    let options = Options::default();
    let size = (rig.left.width, rig.left.height);
    let [l, r] = [0, 1].map(|k| detect_events(&events[k], size, &board, &options.view));
    drop(events);
    let outcome = calibrate_views(l, r, &board, &options).context("calibrating the sweep")?;
    spin.finish_and_clear();
    let dir = root.join("calibration");
    write_stereo(&dir, &outcome, rig, &board, board_name)?;
    let c = &outcome.calibration;
    let mut f_err: f64 = 0.0;
    let mut c_err: f64 = 0.0;
    for (t, g) in [(&rig.left, &c.left.camera), (&rig.right, &c.right.camera)] {
        let (t, g) = (t.intrinsics, g.intrinsics);
        f_err = f_err
            .max((g.fx / t.fx - 1.0).abs())
            .max((g.fy / t.fy - 1.0).abs());
        c_err = c_err.max((g.cx - t.cx).abs()).max((g.cy - t.cy).abs());
    }
    writeln!(
        out,
        "   {} view pairs used; focal error {:.2} %, principal point {:.2} px, baseline {:.2} %, rotation {:.2} deg, stereo RMS {:.3} px (sim {sim_s:.1} s, total {:.1} s)",
        c.pairs.len(),
        f_err * 100.0,
        c_err,
        (c.extrinsics.baseline_m() / rig.extrinsics.baseline_m() - 1.0).abs() * 100.0,
        (c.extrinsics.r.inverse() * rig.extrinsics.r)
            .angle()
            .to_degrees(),
        c.rms_px,
        started.elapsed().as_secs_f64()
    )?;
    writeln!(out, "   wrote calibration/")?;
    Ok(evade_calib::output::calibrated_rig(rig, &outcome))
}
