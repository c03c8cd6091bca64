//! Checkerboards on a flickering screen: the corner detector on synthetic count images with
//! known corners, and a mono calibration of the real DVS128 set in
//! `../shared/realdata/dvs128-checkerboard/` (24 static views, 8 x 4 inner corners, 55 mm).

use std::path::{Path, PathBuf};

use evade_calib::checker::{CheckerConfig, as_grid_board, find_corners};
use evade_calib::session::{CameraViews, Options, calibrate_mono_views, detect_checker};
use evade_rigs::board::Checkerboard;
use evade_rigs::camera::{CameraModel, Distortion, Intrinsics};
use nalgebra::{Rotation3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Poisson};

const BOARD: Checkerboard = Checkerboard {
    rows: 4,
    cols: 8,
    square_m: 0.055,
    flicker_hz: None,
};

/// A count image of `board` at `(r, t)` seen by `cam`: each pixel's white fraction by 8 x 8
/// supersampling through the lens, counts a saturating (log) function of it with Poisson
/// noise; only white squares make events.
fn render(
    cam: &CameraModel,
    board: &Checkerboard,
    r: &Rotation3<f64>,
    t: &Vector3<f64>,
    rate: f64,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Vec<u32> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let n = r * Vector3::z();
    let rt = r.inverse();
    let s = board.square_m;
    let mut img = vec![0u32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut white = 0.0;
            for sy in 0..8 {
                for sx in 0..8 {
                    let (u, v) = (
                        x as f64 - 0.5 + (sx as f64 + 0.5) / 8.0,
                        y as f64 - 0.5 + (sy as f64 + 0.5) / 8.0,
                    );
                    let ray = cam.ray(u, v);
                    let lambda = n.dot(t) / n.dot(&ray);
                    if lambda <= 0.0 {
                        continue;
                    }
                    let b = rt * (ray * lambda - t);
                    let (j, i) = ((b.x / s + 1.0).floor(), (b.y / s + 1.0).floor());
                    let inside =
                        j >= 0.0 && i >= 0.0 && j <= board.cols as f64 && i <= board.rows as f64;
                    if inside && (i as i64 + j as i64) % 2 == 0 {
                        white += 1.0 / 64.0;
                    }
                }
            }
            let lambda = rate * (1.0f64 + 8.0 * white).ln() / 9.0f64.ln() + 0.05;
            img[y * w + x] = Poisson::new(lambda).map_or(0, |p| p.sample(rng) as u32);
        }
    }
    img
}

fn project(
    cam: &CameraModel,
    board: &Checkerboard,
    r: &Rotation3<f64>,
    t: &Vector3<f64>,
) -> Vec<Vector2<f64>> {
    board
        .corners()
        .iter()
        .map(|p| cam.project(&(r * p + t)).expect("in front"))
        .collect()
}

#[test]
fn corners_of_synthetic_count_images_sit_on_the_truth() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
    let (mut sum, mut sum2, mut n, mut found, mut tried) = (Vector2::zeros(), 0.0, 0.0, 0, 0);
    let mut radial = 0.0;
    for _ in 0..12 {
        let f = rng.random_range(70.0..130.0);
        let cam = CameraModel {
            width: 128,
            height: 128,
            intrinsics: Intrinsics {
                fx: f,
                fy: f,
                cx: rng.random_range(58.0..70.0),
                cy: rng.random_range(58.0..70.0),
            },
            distortion: Distortion::from_slice(&[rng.random_range(-0.35..0.0), 0.1, 0.0, 0.0, 0.0])
                .expect("five"),
        };
        let r = Rotation3::from_euler_angles(
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.3..0.3),
        );
        let centre = Vector3::new(3.5 * BOARD.square_m, 1.5 * BOARD.square_m, 0.0);
        let z = f * 0.6 / 128.0 * 1.2;
        let want = cam.ray(rng.random_range(50.0..78.0), rng.random_range(50.0..78.0)) * z;
        let t = want - r * centre;
        let truth = project(&cam, &BOARD, &r, &t);
        if truth
            .iter()
            .any(|p| p.x < 8.0 || p.y < 8.0 || p.x > 119.0 || p.y > 119.0)
        {
            continue;
        }
        tried += 1;
        let img = render(&cam, &BOARD, &r, &t, 40.0, &mut rng);
        let Ok(pts) = find_corners(&img, 128, 128, &BOARD) else {
            continue;
        };
        found += 1;
        // The order may be the 180° turn of the truth's.
        let direct: f64 = pts.iter().zip(&truth).map(|(a, b)| (a - b).norm()).sum();
        let turned: f64 = pts
            .iter()
            .rev()
            .zip(&truth)
            .map(|(a, b)| (a - b).norm())
            .sum();
        let pts: Vec<_> = if direct <= turned {
            pts
        } else {
            pts.into_iter().rev().collect()
        };
        let pp = Vector2::new(cam.intrinsics.cx, cam.intrinsics.cy);
        for (p, q) in pts.iter().zip(&truth) {
            radial += (p - q).dot(&(q - pp).normalize());
            sum += p - q;
            sum2 += (p - q).norm_squared();
            n += 1.0;
        }
    }
    assert!(
        tried >= 6 && found * 10 >= tried * 9,
        "corners found in {found} of {tried} renders"
    );
    let (mean, rms, radial) = (sum / n, (sum2 / n).sqrt(), radial / n);
    eprintln!(
        "synthetic corners: {found} of {tried} renders, mean error ({:+.3}, {:+.3}) px, mean radial {radial:+.3} px, RMS {rms:.3} px",
        mean.x, mean.y
    );
    // Unbiased (a radial bias would shorten or lengthen the focal length); the RMS is the
    // Poisson noise of one window's counts.
    assert!(
        mean.norm() < 0.03 && radial.abs() < 0.03 && rms < 0.25,
        "mean {mean:?}, radial {radial:+.3}, RMS {rms:.3}"
    );
}

fn real_files() -> Vec<PathBuf> {
    let dir =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/realdata/dvs128-checkerboard");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{} must exist (CI has ../shared): {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "aedat"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 24, "the real checkerboard set has 24 files");
    files
}

fn detect_all(files: &[PathBuf]) -> Vec<CameraViews> {
    files
        .iter()
        .map(|p| {
            let mut reader = evade_rigs::recording::open(p).expect("readable");
            detect_checker(
                reader.as_mut(),
                (128, 128),
                &BOARD,
                &CheckerConfig::default(),
                &mut |_| {},
            )
            .expect("read")
        })
        .collect()
}

#[test]
fn real_dvs128_checkerboard_set_calibrates() {
    let files = real_files();
    let parts = detect_all(&files);
    let found = parts.iter().filter(|p| !p.views.is_empty()).count();
    for (f, p) in files.iter().zip(&parts) {
        eprintln!(
            "{}: {} windows, {} views",
            f.file_name().unwrap_or_default().to_string_lossy(),
            p.windows.len(),
            p.views.len()
        );
    }
    eprintln!("corners found in {found} of 24 views");
    assert!(found >= 20, "corners found in {found} of 24 views");
    let board = as_grid_board(&BOARD);
    let o = Options::default();
    let all = CameraViews::concat(parts.clone()).expect("views");
    let full = calibrate_mono_views(all, &board, &o).expect("calibrates");
    let c = &full.calibration;
    let (i, d) = (c.camera.intrinsics, c.camera.distortion);
    eprintln!(
        "real set: {} views used, RMS {:.3} px, fx {:.2} fy {:.2} cx {:.2} cy {:.2}, k1 {:.4} k2 {:.4} p1 {:.5} p2 {:.5}",
        c.per_view_px.len(),
        c.rms_px,
        i.fx,
        i.fy,
        i.cx,
        i.cy,
        d.k1,
        d.k2,
        d.p1,
        d.p2
    );
    assert!(c.rms_px <= 0.3, "RMS {:.3} px", c.rms_px);
    // Leave one view (file) out.
    let (mut worst_f, mut worst_pp): (f64, f64) = (0.0, 0.0);
    for k in 0..parts.len() {
        if parts[k].views.is_empty() {
            continue;
        }
        let rest: Vec<CameraViews> = parts
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != k)
            .map(|(_, p)| p.clone())
            .collect();
        let one = calibrate_mono_views(CameraViews::concat(rest).expect("views"), &board, &o)
            .expect("calibrates without one view");
        let j = one.calibration.camera.intrinsics;
        worst_f = worst_f
            .max((j.fx / i.fx - 1.0).abs())
            .max((j.fy / i.fy - 1.0).abs());
        worst_pp = worst_pp.max((j.cx - i.cx).abs()).max((j.cy - i.cy).abs());
    }
    eprintln!(
        "leave-one-view-out: focal within {:.3} %, principal point within {worst_pp:.3} px",
        100.0 * worst_f
    );
    assert!(
        worst_f <= 0.01 && worst_pp <= 1.5,
        "focal {worst_f}, pp {worst_pp}"
    );
}
