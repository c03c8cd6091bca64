//! `evade calib`: stereo (or mono) calibration from LED-board recordings, or live from two
//! DVS128.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use evade_calib::checker::{CheckerConfig, as_grid_board};
use evade_calib::live::LiveCollector;
use evade_calib::output::{write_mono, write_stereo};
use evade_calib::session::{
    self, CameraViews, MonoOutcome, Options, StereoOutcome, calibrate_mono_views, calibrate_views,
};
use evade_calib::views::ViewConfig;
use evade_rigs::board::BoardSpec;
use evade_rigs::recording;
use evade_rigs::{Board, Rig, catalog};
use indicatif::ProgressBar;

use crate::cli::CalibArgs;

fn options(args: &CalibArgs) -> anyhow::Result<Options> {
    if !(args.window_ms.is_finite() && args.window_ms >= 5.0) {
        bail!("--window-ms must be at least 5 (it holds several blink periods)");
    }
    if !(args.still_px.is_finite() && args.still_px > 0.0) {
        bail!("--still-px must be positive");
    }
    use evade_calib::calibrate::{LensModel, Tangential};
    let mut flags = 0;
    if !args.k3 {
        flags |= evade_calib::calibrate::flags::FIX_K3;
    }
    let tangential = match args.tangential {
        crate::cli::TangentialArg::Auto => Tangential::Auto,
        crate::cli::TangentialArg::Fit => Tangential::Fit,
        crate::cli::TangentialArg::Prior => Tangential::Prior,
        crate::cli::TangentialArg::Zero => Tangential::Zero,
    };
    Ok(Options {
        view: ViewConfig {
            window_us: (args.window_ms * 1000.0).round() as i64,
            still_px: args.still_px,
            ..ViewConfig::default()
        },
        model: LensModel { flags, tangential },
        refine_jointly: !args.no_joint,
        max_views: args.max_views.max(evade_calib::calibrate::MIN_VIEWS),
    })
}

/// Reads one recording and finds its views, at the size [`file_size`] gives it.
fn detect_file(
    path: &Path,
    sizes: &Sizes,
    board: &Board,
    options: &Options,
    bar: &ProgressBar,
    offset: u64,
) -> anyhow::Result<CameraViews> {
    let mut reader = recording::open(path)?;
    let size = file_size(reader.as_ref(), sizes).with_context(|| path.display().to_string())?;
    let views = session::detect(reader.as_mut(), size, board, &options.view, &mut |p| {
        bar.set_position(offset + p)
    })?;
    tracing::info!(
        "{}: {} events, {} windows, {} still views",
        path.display(),
        views.events,
        views.windows.len(),
        views.views.len()
    );
    Ok(views)
}

fn base_rig(args: &CalibArgs) -> anyhow::Result<Rig> {
    Ok(match &args.rig {
        Some(r) => catalog::load_rig(r)?,
        None => {
            let mut rig = Rig::paper();
            rig.name = "calibrated".into();
            rig
        }
    })
}

fn board_name(spec: &str) -> String {
    Path::new(spec)
        .file_stem()
        .map_or_else(|| spec.to_string(), |s| s.to_string_lossy().into_owned())
}

/// Runs `evade calib`.
pub fn run(args: &CalibArgs) -> anyhow::Result<ExitCode> {
    let spec = catalog::load_board_spec(&args.board)?;
    let options = options(args)?;
    let rig = base_rig(args)?;
    let size = (rig.left.width, rig.left.height);
    let sizes = Sizes {
        declared: args.sensor_size,
        rig: args.rig.is_some().then_some(size),
    };
    let name = board_name(&args.board);
    let started = Instant::now();
    if !args.events.is_empty() {
        let (views, board) = match &spec {
            BoardSpec::Led(board) => {
                let mut parts = Vec::new();
                for path in &args.events {
                    parts.push(detect_one(path, |reader, bar| {
                        let size = file_size(reader, &sizes)?;
                        Ok(session::detect(
                            reader,
                            size,
                            board,
                            &options.view,
                            &mut |p| bar.set_position(p),
                        )?)
                    })?);
                }
                (parts, *board)
            }
            BoardSpec::Checkerboard(cb) => {
                let config = CheckerConfig::default();
                let mut parts = Vec::new();
                for path in &args.events {
                    parts.push(detect_one(path, |reader, bar| {
                        let size = file_size(reader, &sizes)?;
                        Ok(session::detect_checker(
                            reader,
                            size,
                            cb,
                            &config,
                            &mut |p| bar.set_position(p),
                        )?)
                    })?);
                }
                (parts, as_grid_board(cb))
            }
        };
        if let Some(w) = views.windows(2).find(|w| w[0].size != w[1].size) {
            bail!(
                "--events: the recordings come from sensors of different sizes ({}x{} and {}x{})",
                w[0].size.0,
                w[0].size.1,
                w[1].size.0,
                w[1].size.1
            );
        }
        let views = CameraViews::concat(views).context("--events: no recording given")?;
        let outcome = calibrate_mono_views(views, &board, &options).with_context(|| {
            format!(
                "calibrating from {}",
                args.events
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
        let files = super::outdir::write_set(&args.out, |dir| {
            Ok(write_mono(dir, &outcome, &board, &name)?)
        })?;
        mono_summary(&outcome, started.elapsed().as_secs_f64())?;
        print_files(&files)?;
        return Ok(ExitCode::SUCCESS);
    }
    let BoardSpec::Led(board) = spec else {
        bail!(
            "--board {}: a checkerboard calibrates one camera at a time: give --events FILE...",
            args.board
        );
    };
    let (Some(left), Some(right)) = (&args.left, &args.right) else {
        bail!(
            "give --left L --right R (recordings, or serials with --live), or --events E for one camera"
        );
    };
    let [l, r] = if args.live {
        live(left, right, size, &board, &options, args)?
    } else {
        let (lp, rp) = (PathBuf::from(left), PathBuf::from(right));
        let (ll, rl) = (file_len(&lp)?, file_len(&rp)?);
        let b = crate::progress::bytes(ll + rl, "detecting");
        let l = detect_file(&lp, &sizes, &board, &options, &b, 0)?;
        let r = detect_file(&rp, &sizes, &board, &options, &b, ll)?;
        b.finish_and_clear();
        [l, r]
    };
    let hint = input_hint(&l, &r);
    if let Some(h) = &hint {
        eprintln!("hint: {h}");
    }
    let outcome = calibrate_views(l, r, &board, &options).with_context(|| match &hint {
        Some(h) => format!("stereo calibration (hint: {h})"),
        None => "stereo calibration".into(),
    })?;
    if let Some(h) = swap_hint(&outcome) {
        eprintln!("hint: {h}");
    }
    let files = super::outdir::write_set(&args.out, |dir| {
        Ok(write_stereo(dir, &outcome, &rig, &board, &name)?)
    })?;
    summary(&outcome, started.elapsed().as_secs_f64())?;
    print_files(&files)?;
    Ok(ExitCode::SUCCESS)
}

/// The sizes a recording's own may be checked against or stand in for.
struct Sizes {
    /// `--sensor-size`: for recordings that do not state theirs.
    declared: Option<(u16, u16)>,
    /// The `--rig` cameras' size, when a rig is given.
    rig: Option<(u16, u16)>,
}

/// The sensor size a recording states, else `--sensor-size`, else the `--rig` cameras'; a
/// recording of unknown size without either is an error, and so is one whose size differs
/// from `--sensor-size` or the `--rig` cameras' (rather than silently calibrated at it). The
/// caller names the recording in the error.
fn file_size(reader: &dyn recording::EventReader, sizes: &Sizes) -> anyhow::Result<(u16, u16)> {
    let stated = reader.info().geometry.map(|g| (g.width, g.height));
    if let (Some(s), Some(d)) = (stated, sizes.declared)
        && s != d
    {
        bail!(
            "the recording is {}x{} but --sensor-size says {}x{}",
            s.0,
            s.1,
            d.0,
            d.1
        );
    }
    let Some(size) = stated.or(sizes.declared).or(sizes.rig) else {
        bail!(
            "a {} recording does not state its sensor size: give --sensor-size \
             WIDTHxHEIGHT (e.g. 128x128 for a DVS128, 346x260 for a DAVIS346) or --rig RIG",
            reader.info().format
        );
    };
    if let Some(r) = sizes.rig
        && size != r
    {
        bail!(
            "the recording is {}x{} but the --rig cameras are {}x{}",
            size.0,
            size.1,
            r.0,
            r.1
        );
    }
    Ok(size)
}

/// The byte length of the file a recording path names (`rec.bag#/topic` is `rec.bag`'s).
fn file_len(path: &Path) -> anyhow::Result<u64> {
    let (file, _) = recording::split_topic(path);
    std::fs::metadata(&file)
        .map(|m| m.len())
        .with_context(|| format!("cannot read {}", file.display()))
}

/// Opens `path` and finds its views with `detect`, behind a progress bar.
fn detect_one(
    path: &Path,
    detect: impl FnOnce(&mut dyn recording::EventReader, &ProgressBar) -> anyhow::Result<CameraViews>,
) -> anyhow::Result<CameraViews> {
    let bar = crate::progress::bytes(file_len(path)?, "detecting");
    let mut reader = recording::open(path)?;
    let views = detect(reader.as_mut(), &bar).with_context(|| format!("{}", path.display()))?;
    bar.finish_and_clear();
    tracing::info!(
        "{}: {} events, {} windows, {} still views",
        path.display(),
        views.events,
        views.windows.len(),
        views.views.len()
    );
    Ok(views)
}

fn mono_summary(outcome: &MonoOutcome, secs: f64) -> std::io::Result<()> {
    let c = &outcome.calibration;
    outln!(
        "mono: {} views found, {} used, RMS {:.3} px ({:.1} s)",
        outcome.camera.views.len(),
        c.per_view_px.len(),
        c.rms_px,
        secs
    )?;
    camera_lines("", &c.camera, &c.sigma)
}

/// One camera's intrinsics and distortion with their σ, two lines, each after `prefix`.
fn camera_lines(
    prefix: &str,
    cam: &evade_rigs::CameraModel,
    s: &evade_calib::calibrate::IntrinsicSigma,
) -> std::io::Result<()> {
    let (i, d, sd) = (cam.intrinsics, cam.distortion, s.distortion);
    outln!(
        "{prefix}fx {:.2} ± {:.2}  fy {:.2} ± {:.2}  cx {:.2} ± {:.2}  cy {:.2} ± {:.2} px (±1σ)",
        i.fx,
        s.fx,
        i.fy,
        s.fy,
        i.cx,
        s.cx,
        i.cy,
        s.cy
    )?;
    outln!(
        "{prefix}k1 {:.4} ± {:.4}  k2 {:.4} ± {:.4}  p1 {:.5} ± {:.5}  p2 {:.5} ± {:.5}  k3 {:.4} ± {:.4}",
        d.k1,
        sd[0],
        d.k2,
        sd[1],
        d.p1,
        sd[2],
        d.p2,
        sd[3],
        d.k3,
        sd[4]
    )
}

fn print_files(files: &[PathBuf]) -> std::io::Result<()> {
    let names: Vec<String> = files
        .iter()
        .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    if let Some(dir) = files.first().and_then(|f| f.parent()) {
        outln!("wrote {}: {}", dir.display(), names.join(", "))?;
    }
    Ok(())
}

fn summary(o: &StereoOutcome, secs: f64) -> std::io::Result<()> {
    let c = &o.calibration;
    outln!(
        "stereo: {} views found (left {}, right {}), {} used, {} rejected",
        o.pairs_found,
        o.cameras[0].views.len(),
        o.cameras[1].views.len(),
        c.pairs.len(),
        o.rejected.len()
    )?;
    outln!(
        "RMS left {:.3} px, right {:.3} px, stereo {:.3} px",
        c.left.rms_px,
        c.right.rms_px,
        c.rms_px
    )?;
    for (name, cam, s) in [
        ("left  ", &c.left.camera, c.left.sigma),
        ("right ", &c.right.camera, c.right.sigma),
    ] {
        camera_lines(name, cam, &s)?;
    }
    if let Some(s) = c.sigma {
        let deg = s.rotation_rad.map(f64::to_degrees);
        outln!(
            "σ: rotation vector ({:.3}, {:.3}, {:.3}) deg, T ({:.2}, {:.2}, {:.2}) mm, baseline {:.2} mm",
            deg[0],
            deg[1],
            deg[2],
            1e3 * s.translation_m[0],
            1e3 * s.translation_m[1],
            1e3 * s.translation_m[2],
            1e3 * s.baseline_m
        )?;
    }
    outln!(
        "baseline {:.4} m, relative rotation {:.3} deg ({secs:.1} s)",
        c.extrinsics.baseline_m(),
        c.extrinsics.r.angle().to_degrees()
    )?;
    Ok(())
}

/// Collects views live from two DVS128 (left master), recording both streams into `--out`.
fn live(
    left: &str,
    right: &str,
    size: (u16, u16),
    board: &Board,
    options: &Options,
    args: &CalibArgs,
) -> anyhow::Result<[CameraViews; 2]> {
    let live = super::live::start(left, right, Some(&args.out))?;
    let (rx, stop) = (&live.rx, Arc::clone(&live.stop));
    eprintln!(
        "move the board slowly and hold it still in many places and tilts; Ctrl-C ends collection"
    );
    let mut collector = LiveCollector::new(size, board, &options.view, args.views);
    let mut last = Instant::now();
    loop {
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok((k, events)) => collector.push(k, &events),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if last.elapsed() >= Duration::from_secs(1) {
            last = Instant::now();
            let s = collector.status();
            let missing = s.missing();
            eprintln!(
                "views: left {}, right {}, stereo {} / {}{}",
                s.views[0],
                s.views[1],
                s.pairs,
                args.views,
                if missing.is_empty() {
                    String::new()
                } else {
                    format!("; still needed: {}", missing.join(", "))
                }
            );
            if s.done {
                eprintln!("enough well-spread views");
                stop.store(true, Ordering::SeqCst);
            }
        }
        if stop.load(Ordering::SeqCst) {
            // Drain what the cameras already sent.
            while let Ok((k, events)) = rx.try_recv() {
                collector.push(k, &events);
            }
            break;
        }
    }
    super::live::finish(live)?;
    Ok(collector.finish())
}

/// The time span of a camera's detection windows, µs (`None` without windows).
fn window_span(v: &CameraViews) -> Option<(i64, i64)> {
    Some((v.windows.first()?.start_us, v.windows.last()?.start_us))
}

/// A hint when the two recordings cannot be one stereo session: one without events or board
/// views, identical board views (the same recording twice, or a copy), or clocks that do not
/// overlap (the recordings of different sessions, or a clock offset).
fn input_hint(l: &CameraViews, r: &CameraViews) -> Option<String> {
    for (name, v) in [("left", l), ("right", r)] {
        if v.events == 0 {
            return Some(format!("the {name} recording has no events"));
        }
        if v.views.is_empty() {
            return Some(format!(
                "the {name} recording shows the board in no still view"
            ));
        }
    }
    if l.views == r.views {
        return Some(
            "the left and right recordings give identical board views: is the same recording \
             given twice (--left and --right must be the two cameras)?"
                .into(),
        );
    }
    let (a, b) = (window_span(l)?, window_span(r)?);
    (a.1 < b.0 || b.1 < a.0).then(|| {
        format!(
            "the recordings' clocks do not overlap (left {:.3}-{:.3} s, right {:.3}-{:.3} s): \
             are they of the same session, with synchronised cameras?",
            a.0 as f64 * 1e-6,
            a.1 as f64 * 1e-6,
            b.0 as f64 * 1e-6,
            b.1 as f64 * 1e-6
        )
    })
}

/// A hint when the calibrated right camera sits on the left of the left one (`X_r = R X_l +
/// T`, so its centre is `-Rᵀ T`): the recordings were probably given the wrong way round.
fn swap_hint(o: &StereoOutcome) -> Option<String> {
    let e = &o.calibration.extrinsics;
    let centre = -(e.r.inverse() * e.t);
    (centre.x < 0.0).then(|| {
        format!(
            "the right camera comes out {:.3} m to the LEFT of the left one: are --left and \
             --right swapped? (evade expects the left camera as --left)",
            -centre.x
        )
    })
}
