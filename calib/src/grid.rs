//! Ordering the LED blobs of one view into the board's grid.
//!
//! 1. Exactly `rows · cols` blobs, no two closer than 2 px.
//! 2. The four grid corners are the four sharpest turns of the blobs' convex hull (OpenCV's
//!    `convexHull`).
//! 3. Every way of mapping the board's corners onto them that keeps the board's handedness
//!    (a board seen from the front is never mirrored) gives a homography (OpenCV's `findHomography`); the blobs are
//!    assigned to the projected grid nodes and the homography refitted to all of them. A view
//!    whose refitted residual exceeds [`MAX_RESIDUAL`] of the grid spacing is not a grid.
//! 4. The orientation: with a marker LED, the mapping that puts the marker blob at the marker's
//!    node (unique for a marker off the grid's symmetry centre). Without one, the documented
//!    rule: node (0, 0) is the grid corner nearest the image's top-left (smallest `u + v`), and
//!    for rows ≠ cols the columns run along the grid's longer side. Views where two corners tie
//!    for top-left (within 15 % of the grid's image size) are rejected, so both cameras of a rig
//!    always agree.

use nalgebra::{Matrix3, Vector2, Vector3};
use opencv::calib3d;
use opencv::core::{Mat, Point2d, Point2f, Vector};
use opencv::imgproc;
use opencv::prelude::*;

use crate::blobs::Blob;

/// Largest RMS homography residual, as a fraction of the grid spacing in the image.
pub const MAX_RESIDUAL: f64 = 0.12;
/// Largest single-LED homography residual, as a fraction of the grid spacing (lens distortion
/// bends a grid by far less; a misplaced or extra blob by more).
pub const MAX_POINT_RESIDUAL: f64 = 0.25;

/// Why a view was rejected.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GridError {
    /// Wrong number of LEDs (board partly out of view, a reflection, a dead LED).
    #[error("found {found} LEDs, the board has {want}")]
    Count {
        /// Blobs found.
        found: usize,
        /// LEDs on the board.
        want: usize,
    },
    /// An LED's spot touches the image border (the board is partly out of view; the spot may
    /// be cut off, its centre biased).
    #[error("an LED at the image border")]
    AtBorder,
    /// Two blobs almost on top of each other.
    #[error("two LEDs only {0:.2} px apart")]
    TooClose(f64),
    /// The blobs are not the projection of a grid.
    #[error("not a grid: homography residual {0:.2} of the spacing")]
    NotAGrid(f64),
    /// The orientation cannot be decided.
    #[error("ambiguous orientation: {0}")]
    Ambiguous(String),
    /// No checkerboard corners in a count image.
    #[error("no checkerboard: {0}")]
    Corners(String),
    /// An OpenCV call failed.
    #[error("OpenCV {0}")]
    OpenCv(String),
}

impl GridError {
    /// A short name for the kind of rejection, for counts in reports.
    pub fn kind(&self) -> &'static str {
        match self {
            GridError::Count { .. } => "wrong LED count (board partly out of view or moving)",
            GridError::AtBorder => "LED at the image border (board partly out of view)",
            GridError::TooClose(_) => "LEDs too close",
            GridError::NotAGrid(_) => "not a grid",
            GridError::Ambiguous(_) => "ambiguous orientation",
            GridError::Corners(_) => "no checkerboard corners found",
            GridError::OpenCv(_) => "OpenCV failed",
        }
    }
}

/// A grid in the board's row-major order.
#[derive(Clone, Debug, PartialEq)]
pub struct OrderedGrid {
    /// Image points, index `row · cols + col`.
    pub points: Vec<Vector2<f64>>,
    /// RMS homography residual, px.
    pub residual_px: f64,
}

/// Convex hull by OpenCV's `convexHull`: indices into `points`, counter-clockwise in a y-up
/// sense (OpenCV's `clockwise = false`).
fn hull(points: &[Vector2<f64>]) -> Result<Vec<usize>, GridError> {
    let pts: Vector<Point2f> = points
        .iter()
        .map(|p| Point2f::new(p.x as f32, p.y as f32))
        .collect();
    let mut idx = Vector::<i32>::new();
    imgproc::convex_hull(&pts, &mut idx, false, false).map_err(cv_err("convexHull"))?;
    Ok(idx.iter().map(|i| i as usize).collect())
}

/// Homography `H` with `H·(X, Y, 1) ∝ (u, v, 1)` from ≥ 4 correspondences: OpenCV's
/// `findHomography` on all points (method 0: normalised DLT refined by Levenberg-Marquardt on
/// the reprojection error, in single precision: about 1e-6 px on exact points), scaled to
/// `H₃₃ = 1`. `None` when OpenCV finds none.
fn homography(
    src: &[Vector2<f64>],
    dst: &[Vector2<f64>],
) -> Result<Option<Matrix3<f64>>, GridError> {
    let cv = |p: &[Vector2<f64>]| -> Vector<Point2d> {
        p.iter().map(|q| Point2d::new(q.x, q.y)).collect()
    };
    let mut mask = Mat::default();
    let m = calib3d::find_homography(&cv(src), &cv(dst), &mut mask, 0, 3.0)
        .map_err(cv_err("findHomography"))?;
    if m.rows() != 3 || m.cols() != 3 {
        return Ok(None);
    }
    let mut h = Matrix3::zeros();
    for r in 0..3 {
        for c in 0..3 {
            h[(r, c)] = *m
                .at_2d::<f64>(r as i32, c as i32)
                .map_err(cv_err("findHomography"))?;
        }
    }
    Ok((h.iter().all(|v| v.is_finite()) && h[(2, 2)].abs() > 1e-15).then(|| h / h[(2, 2)]))
}

fn cv_err(call: &'static str) -> impl Fn(opencv::Error) -> GridError {
    move |e| GridError::OpenCv(format!("{call}: {}", e.message))
}

fn apply(h: &Matrix3<f64>, p: Vector2<f64>) -> Vector2<f64> {
    let q = h * Vector3::new(p.x, p.y, 1.0);
    Vector2::new(q.x / q.z, q.y / q.z)
}

/// Orders `blobs` into a `rows x cols` grid; `marker` is the marker's `(row, col)` and the
/// index of the marker's blink frequency in the blobs.
pub fn order(
    blobs: &[Blob],
    rows: usize,
    cols: usize,
    marker: Option<((usize, usize), usize)>,
) -> Result<OrderedGrid, GridError> {
    let n = rows * cols;
    if blobs.len() != n {
        return Err(GridError::Count {
            found: blobs.len(),
            want: n,
        });
    }
    if blobs.iter().any(|b| b.at_border) {
        return Err(GridError::AtBorder);
    }
    let pts: Vec<Vector2<f64>> = blobs.iter().map(|b| Vector2::new(b.x, b.y)).collect();
    let mut closest = f64::MAX;
    for i in 0..n {
        for j in i + 1..n {
            closest = closest.min((pts[i] - pts[j]).norm());
        }
    }
    if closest < 2.0 {
        return Err(GridError::TooClose(closest));
    }
    // Corners: the four sharpest hull turns.
    let h = hull(&pts)?;
    if h.len() < 4 {
        return Err(GridError::NotAGrid(f64::INFINITY));
    }
    let mut turns: Vec<(f64, usize)> = (0..h.len())
        .map(|k| {
            let (p, c, q) = (
                pts[h[(k + h.len() - 1) % h.len()]],
                pts[h[k]],
                pts[h[(k + 1) % h.len()]],
            );
            let (a, b) = ((c - p).normalize(), (q - c).normalize());
            (a.dot(&b).clamp(-1.0, 1.0).acos(), k)
        })
        .collect();
    turns.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut corner_pos: Vec<usize> = turns.iter().take(4).map(|t| t.1).collect();
    corner_pos.sort_unstable();
    let corners: Vec<usize> = corner_pos.iter().map(|&k| h[k]).collect();
    let ideal_corners = [
        Vector2::new(0.0, 0.0),
        Vector2::new((cols - 1) as f64, 0.0),
        Vector2::new((cols - 1) as f64, (rows - 1) as f64),
        Vector2::new(0.0, (rows - 1) as f64),
    ];
    let nodes: Vec<Vector2<f64>> = (0..rows)
        .flat_map(|r| (0..cols).map(move |c| Vector2::new(c as f64, r as f64)))
        .collect();
    let mut candidates: Vec<(OrderedGrid, f64, usize)> = Vec::new();
    let mut best_residual = f64::INFINITY;
    for start in 0..4 {
        for dir in [1usize, 3] {
            let img: Vec<Vector2<f64>> = (0..4)
                .map(|k| pts[corners[(start + dir * k) % 4]])
                .collect();
            let Some(h0) = homography(&ideal_corners, &img)? else {
                continue;
            };
            // Handedness: the column axis × the row axis must point like the board's z towards
            // the camera, i.e. positive in image coordinates (y down).
            let o = apply(&h0, Vector2::new(0.0, 0.0));
            let cx = apply(&h0, Vector2::new(1.0, 0.0)) - o;
            let ry = apply(&h0, Vector2::new(0.0, 1.0)) - o;
            if cx.x * ry.y - cx.y * ry.x <= 0.0 {
                continue;
            }
            // Assign blobs to projected nodes, one-to-one, nearest first.
            let proj: Vec<Vector2<f64>> = nodes.iter().map(|&p| apply(&h0, p)).collect();
            let mut pairs: Vec<(f64, usize, usize)> = Vec::with_capacity(n * n);
            for (a, pn) in proj.iter().enumerate() {
                for (b, pb) in pts.iter().enumerate() {
                    pairs.push(((pn - pb).norm(), a, b));
                }
            }
            pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
            let (mut node_of, mut used) = (vec![usize::MAX; n], vec![false; n]);
            for (_, a, b) in pairs {
                if node_of[a] == usize::MAX && !used[b] {
                    node_of[a] = b;
                    used[b] = true;
                }
            }
            let ordered: Vec<Vector2<f64>> = node_of.iter().map(|&b| pts[b]).collect();
            let Some(h1) = homography(&nodes, &ordered)? else {
                continue;
            };
            let errs: Vec<f64> = nodes
                .iter()
                .zip(&ordered)
                .map(|(p, q)| (apply(&h1, *p) - q).norm())
                .collect();
            let res = (errs.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
            let worst = errs.iter().copied().fold(0.0, f64::max);
            // Local spacing: mean distance between horizontally adjacent nodes.
            let spacing = (0..rows)
                .flat_map(|r| (0..cols - 1).map(move |c| (r, c)))
                .map(|(r, c)| (ordered[r * cols + c + 1] - ordered[r * cols + c]).norm())
                .sum::<f64>()
                / (rows * (cols - 1)) as f64;
            let rel = res / spacing.max(1e-9);
            best_residual = best_residual.min(rel);
            if rel > MAX_RESIDUAL || worst > MAX_POINT_RESIDUAL * spacing {
                continue;
            }
            // (For rows ≠ cols, mapping the board's long side onto a short one cannot fit: the
            // side node counts differ, so the residual test above rejects it.)
            let marker_node = marker.and_then(|((mr, mc), f)| {
                let b = node_of[mr * cols + mc];
                (blobs[b].frequency == f).then_some(())
            });
            candidates.push((
                OrderedGrid {
                    points: ordered,
                    residual_px: res,
                },
                apply(&h0, Vector2::new(0.0, 0.0)).sum(),
                usize::from(marker_node.is_some()),
            ));
        }
    }
    if candidates.is_empty() {
        return Err(GridError::NotAGrid(best_residual));
    }
    if marker.is_some() {
        let hits: Vec<&(OrderedGrid, f64, usize)> =
            candidates.iter().filter(|c| c.2 == 1).collect();
        return match hits.len() {
            1 => Ok(hits[0].0.clone()),
            0 => Err(GridError::Ambiguous(
                "the marker LED is not at a grid corner orientation".into(),
            )),
            k => Err(GridError::Ambiguous(format!(
                "{k} orientations put the marker in place"
            ))),
        };
    }
    candidates.sort_by(|a, b| a.1.total_cmp(&b.1));
    if candidates.len() > 1 {
        let size = candidates[0]
            .0
            .points
            .iter()
            .map(|p| (p - candidates[0].0.points[0]).norm())
            .fold(0.0, f64::max);
        if candidates[1].1 - candidates[0].1 < 0.15 * size {
            return Err(GridError::Ambiguous(
                "two grid corners are about equally near the image's top-left and the board has no marker".into(),
            ));
        }
    }
    Ok(candidates.swap_remove(0).0)
}

#[cfg(test)]
mod tests {
    //! OpenCV's hull and homography against the plain versions they replaced.
    use super::*;
    use nalgebra::DMatrix;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn cross(o: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
        (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
    }

    /// The plain convex hull (Andrew's monotone chain), counter-clockwise in a y-up sense, no collinear points.
    fn plain_hull(points: &[Vector2<f64>]) -> Vec<usize> {
        let mut idx: Vec<usize> = (0..points.len()).collect();
        idx.sort_by(|&a, &b| {
            points[a]
                .x
                .total_cmp(&points[b].x)
                .then(points[a].y.total_cmp(&points[b].y))
        });
        let mut lower: Vec<usize> = Vec::new();
        for &i in &idx {
            while lower.len() >= 2
                && cross(
                    points[lower[lower.len() - 2]],
                    points[lower[lower.len() - 1]],
                    points[i],
                ) <= 0.0
            {
                lower.pop();
            }
            lower.push(i);
        }
        let mut upper: Vec<usize> = Vec::new();
        for &i in idx.iter().rev() {
            while upper.len() >= 2
                && cross(
                    points[upper[upper.len() - 2]],
                    points[upper[upper.len() - 1]],
                    points[i],
                ) <= 0.0
            {
                upper.pop();
            }
            upper.push(i);
        }
        lower.pop();
        upper.pop();
        lower.extend(upper);
        lower
    }

    /// The plain homography: normalised DLT, the eigenvector of `AᵀA` with the smallest
    /// eigenvalue.
    fn plain_homography(src: &[Vector2<f64>], dst: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
        let norm = |p: &[Vector2<f64>]| {
            let c = p.iter().fold(Vector2::zeros(), |a, b| a + b) / p.len() as f64;
            let d = p.iter().map(|q| (q - c).norm()).sum::<f64>() / p.len() as f64;
            let s = if d > 1e-12 {
                std::f64::consts::SQRT_2 / d
            } else {
                1.0
            };
            Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
        };
        let (ts, td) = (norm(src), norm(dst));
        let mut a = DMatrix::<f64>::zeros(2 * src.len(), 9);
        for (k, (s, d)) in src.iter().zip(dst).enumerate() {
            let s = ts * Vector3::new(s.x, s.y, 1.0);
            let d = td * Vector3::new(d.x, d.y, 1.0);
            let (x, y, u, v) = (s.x, s.y, d.x, d.y);
            let r = 2 * k;
            a.row_mut(r)
                .copy_from_slice(&[-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u]);
            a.row_mut(r + 1)
                .copy_from_slice(&[0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]);
        }
        let svd = (a.transpose() * &a).symmetric_eigen();
        let (i, _) = svd
            .eigenvalues
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))?;
        let h = svd.eigenvectors.column(i);
        let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
        let h = td.try_inverse()? * hn * ts;
        (h[(2, 2)].abs() > 1e-15).then(|| h / h[(2, 2)])
    }

    #[test]
    fn opencv_hull_is_the_monotone_chain_hull() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let n = rng.random_range(3..40);
            let pts: Vec<Vector2<f64>> = (0..n)
                .map(|_| Vector2::new(rng.random_range(0.0..128.0), rng.random_range(0.0..128.0)))
                .collect();
            let (got, want) = (hull(&pts).expect("hull"), plain_hull(&pts));
            // The same vertices in the same cyclic order.
            assert_eq!(got.len(), want.len(), "{pts:?}");
            let k = want
                .iter()
                .position(|&i| i == got[0])
                .expect("same vertices");
            let rotated: Vec<usize> = (0..want.len())
                .map(|j| want[(k + j) % want.len()])
                .collect();
            assert_eq!(got, rotated, "{pts:?}");
        }
    }

    #[test]
    fn opencv_homography_recovers_the_truth_and_agrees_with_the_plain_dlt() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let nodes: Vec<Vector2<f64>> = (0..5)
            .flat_map(|r| (0..5).map(move |c| Vector2::new(c as f64, r as f64)))
            .collect();
        for _ in 0..50 {
            // A board 20-40 px a spacing, tilted, somewhere on a 128 px sensor.
            let s = rng.random_range(8.0..20.0);
            let truth = Matrix3::new(
                s,
                rng.random_range(-3.0..3.0),
                rng.random_range(20.0..50.0),
                rng.random_range(-3.0..3.0),
                s,
                rng.random_range(20.0..50.0),
                rng.random_range(-0.02..0.02),
                rng.random_range(-0.02..0.02),
                1.0,
            );
            let exact: Vec<Vector2<f64>> = nodes.iter().map(|&p| apply(&truth, p)).collect();
            let h = homography(&nodes, &exact)
                .expect("opencv")
                .expect("homography");
            for (p, q) in nodes.iter().zip(&exact) {
                let e = (apply(&h, *p) - q).norm();
                // OpenCV fits in single precision: about 1e-6 px on exact points.
                assert!(e < 1e-4, "{e}: {h} vs {truth}");
            }
            // Four corners: exact too.
            let c4 = [nodes[0], nodes[4], nodes[24], nodes[20]];
            let i4 = c4.map(|p| apply(&truth, p));
            let h4 = homography(&c4, &i4).expect("opencv").expect("homography");
            assert!((apply(&h4, nodes[12]) - exact[12]).norm() < 1e-4);
            // With 0.1 px noise both fits land within a few hundredths of a pixel of each other.
            let noisy: Vec<Vector2<f64>> = exact
                .iter()
                .map(|q| q + Vector2::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1)))
                .collect();
            let a = homography(&nodes, &noisy)
                .expect("opencv")
                .expect("homography");
            let b = plain_homography(&nodes, &noisy).expect("plain");
            for p in &nodes {
                assert!((apply(&a, *p) - apply(&b, *p)).norm() < 0.05);
            }
        }
    }
}
