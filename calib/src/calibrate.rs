//! The OpenCV calls: per-camera `calibrateCamera` (CALIB_FIX_K3 by default) with outlier
//! views (above mean + 2σ of per-view RMS) dropped and the fit redone, then `stereoCalibrate`
//! with the intrinsics fixed. Degenerate input is an error that says what to do.

use evade_rigs::Board;
use evade_rigs::camera::{CameraModel, Distortion, Intrinsics, StereoExtrinsics};
use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
use opencv::calib3d;
use opencv::core::{Mat, Point2f, Point3f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::prelude::*;

/// Why a calibration failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibError {
    /// Too few usable views.
    #[error(
        "{got} usable views, need at least {need}: hold the board still in more places, with more tilt"
    )]
    TooFewViews {
        /// Views available.
        got: usize,
        /// Views needed.
        need: usize,
    },
    /// All views nearly fronto-parallel: focal length and distortion are not constrained.
    #[error(
        "the views are all within {max_tilt_deg:.0}° of fronto-parallel: tilt the board by 20-40° in several directions"
    )]
    FrontoParallel {
        /// The largest tilt seen.
        max_tilt_deg: f64,
    },
    /// OpenCV refused.
    #[error("OpenCV {call} failed: {message}")]
    OpenCv {
        /// The function.
        call: &'static str,
        /// Its message.
        message: String,
    },
}

/// OpenCV's calibration flags, for callers that do not link OpenCV themselves.
pub mod flags {
    /// Keep the radial coefficient k3 at zero.
    pub const FIX_K3: i32 = opencv::calib3d::CALIB_FIX_K3;
    /// Keep the tangential coefficients at zero.
    pub const ZERO_TANGENT_DIST: i32 = opencv::calib3d::CALIB_ZERO_TANGENT_DIST;
}

/// How the tangential distortion coefficients `p1`, `p2` are chosen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Tangential {
    /// Fitted only when they reduce the residuals significantly: the model without them is
    /// fitted too, and an F-test decides at `p <` [`TANGENTIAL_P_VALUE`] (for a stereo rig on
    /// the joint fit of both cameras, for one camera on its own fit). On a small sensor the
    /// decentering terms trade off against the principal point (a pair the data do not need
    /// moves it by tenths of a pixel or more), so an unneeded pair costs accuracy. When the
    /// joint fit leaves them out, its standard deviations include what p1, p2 of real lenses'
    /// size ([`TANGENTIAL_PRIOR_SD`]) would move: the test cannot tell such terms from none,
    /// and leaving them out biases the principal points and the rotation by that much.
    #[default]
    Auto,
    /// Always fitted (OpenCV's default).
    Fit,
    /// For a stereo rig with the joint refinement, fitted with a zero-mean Gaussian prior of
    /// σ [`TANGENTIAL_PRIOR_SD`] (the joint problem's maximum a posteriori estimate); for one
    /// camera, as [`Tangential::Fit`].
    Prior,
    /// Always zero (`CALIB_ZERO_TANGENT_DIST`).
    Zero,
}

/// The significance level at which [`Tangential::Auto`] keeps `p1`, `p2`. Strict, because the
/// test's i.i.d. model is optimistic: detection errors are correlated within a view (pixel
/// locking, per-pixel threshold mismatch), and on simulated lenses without decentering the
/// joint F-statistic reached 6.2 (nominal p = 6e-5) in one sweep of five, while a lens with a
/// typical decentering of 1e-3 gives 39-71 (p < 1e-30).
pub const TANGENTIAL_P_VALUE: f64 = 1e-6;

/// The size of `p1`, `p2` of real DVS128 lenses, as a standard deviation: they lie within
/// ±0.002 (issue 15), taken as ±2σ. On a 128-pixel sensor with f = 110-160 px the data hardly
/// separate decentering of that size from the principal point (on random rigs the joint
/// F-statistic of |p| = 0.001-0.0016 was 0.5-9, of none up to 6.2), so the F-test drops them,
/// and dropping them moves the principal points by up to a pixel and the rotation by up to
/// half a degree: [`Tangential::Auto`] counts that in its standard deviations, and
/// [`Tangential::Prior`] fits them under this prior.
pub const TANGENTIAL_PRIOR_SD: f64 = 0.001;

/// The lens model fitted: OpenCV's calibration flags and the choice of the tangential terms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LensModel {
    /// OpenCV calibration flags (`CALIB_ZERO_TANGENT_DIST` among them overrides `tangential`).
    pub flags: i32,
    /// How `p1`, `p2` are chosen.
    pub tangential: Tangential,
}

impl Default for LensModel {
    /// `CALIB_FIX_K3`, tangential terms only when significant.
    fn default() -> Self {
        LensModel {
            flags: calib3d::CALIB_FIX_K3,
            tangential: Tangential::Auto,
        }
    }
}

/// The outcome of [`Tangential::Auto`]'s F-test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TangentialTest {
    /// `((RSS_without - RSS_with) / q) / (RSS_with / dof)`, with `q` the number of tangential
    /// coefficients tested.
    pub f_statistic: f64,
    /// `P(F(q, dof) > f)`.
    pub p_value: f64,
    /// `q`: 2 for one camera, 4 for a stereo rig's joint fit.
    pub coefficients: usize,
    /// Residual degrees of freedom of the model with them.
    pub dof: usize,
}

impl TangentialTest {
    /// The test of `q` coefficients from the RMS errors (per point) of the fits without and
    /// with them over `points` points, the model with them having `parameters` parameters.
    fn new(rms_without: f64, rms_with: f64, points: usize, q: usize, parameters: usize) -> Self {
        let (rss0, rss1) = (
            rms_without * rms_without * points as f64,
            rms_with * rms_with * points as f64,
        );
        let dof = (2 * points).saturating_sub(parameters).max(1);
        let f_statistic = if rss1 > 0.0 {
            ((rss0 - rss1) / q as f64).max(0.0) / (rss1 / dof as f64)
        } else {
            f64::INFINITY
        };
        let p_value = f_survival(q, f_statistic, dof);
        TangentialTest {
            f_statistic,
            p_value,
            coefficients: q,
            dof,
        }
    }

    /// Whether the coefficients are kept.
    pub fn significant(&self) -> bool {
        self.p_value < TANGENTIAL_P_VALUE
    }
}

/// Free radial coefficients under `flags` (of k1, k2, k3).
fn free_radial(flags: i32) -> usize {
    3 - [
        calib3d::CALIB_FIX_K1,
        calib3d::CALIB_FIX_K2,
        calib3d::CALIB_FIX_K3,
    ]
    .iter()
    .filter(|&&f| flags & f != 0)
    .count()
}

/// `P(F > f)` for an F distribution with `q` and `dof` degrees of freedom (1 for `f <= 0`).
pub fn f_survival(q: usize, f: f64, dof: usize) -> f64 {
    use statrs::distribution::{ContinuousCDF, FisherSnedecor};
    if f.is_nan() || f <= 0.0 {
        return 1.0;
    }
    FisherSnedecor::new(q.max(1) as f64, dof.max(1) as f64).map_or(1.0, |d| d.sf(f))
}

/// A board pose: board frame → camera frame.
pub type BoardPose = (Rotation3<f64>, Vector3<f64>);

/// Iterate to convergence (30 Levenberg-Marquardt iterations or a relative change of 1e-9).
fn criteria() -> Result<TermCriteria, CalibError> {
    TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        30,
        1e-9,
    )
    .map_err(cv("TermCriteria"))
}

/// The smallest number of views evade calibrates from.
pub const MIN_VIEWS: usize = 4;

fn cv(call: &'static str) -> impl Fn(opencv::Error) -> CalibError {
    move |e| CalibError::OpenCv {
        call,
        message: e.message,
    }
}

fn object_points(board: &Board) -> Vector<Point3f> {
    board
        .leds()
        .map(|(_, _, p, _)| Point3f::new(p.x as f32, p.y as f32, 0.0))
        .collect()
}

fn image_points(view: &[Vector2<f64>]) -> Vector<Point2f> {
    view.iter()
        .map(|p| Point2f::new(p.x as f32, p.y as f32))
        .collect()
}

/// Standard deviations of a camera's intrinsics and distortion (zero for a coefficient held
/// fixed), from the covariance of the fit that produced them: `σ² (JᵀJ)⁻¹`, with `σ²` the
/// residual variance per coordinate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntrinsicSigma {
    /// Of fx, px.
    pub fx: f64,
    /// Of fy, px.
    pub fy: f64,
    /// Of cx, px.
    pub cx: f64,
    /// Of cy, px.
    pub cy: f64,
    /// Of k1, k2, p1, p2, k3.
    pub distortion: [f64; 5],
}

/// One camera's calibration.
#[derive(Clone, Debug)]
pub struct MonoCalibration {
    /// The camera.
    pub camera: CameraModel,
    /// Standard deviations of its intrinsics from the final fit (OpenCV's
    /// `calibrateCameraExtended`; replaced by the joint fit's in a stereo calibration).
    pub sigma: IntrinsicSigma,
    /// RMS reprojection error of the final fit, px.
    pub rms_px: f64,
    /// Per used view: index into the input and its RMS error, px.
    pub per_view_px: Vec<(usize, f64)>,
    /// Views dropped as outliers, with their RMS error.
    pub rejected: Vec<(usize, f64)>,
    /// Board poses of the used views (board → camera).
    pub poses: Vec<BoardPose>,
    /// The OpenCV flags of the final fit (with `CALIB_ZERO_TANGENT_DIST` when the tangential
    /// terms were left out).
    pub flags: i32,
    /// [`Tangential::Auto`]'s test, when it ran.
    pub tangential_test: Option<TangentialTest>,
}

fn k_of(k: &Mat) -> Result<Intrinsics, CalibError> {
    let at = |i: i32, j: i32| k.at_2d::<f64>(i, j).copied().map_err(cv("Mat::at"));
    Ok(Intrinsics {
        fx: at(0, 0)?,
        fy: at(1, 1)?,
        cx: at(0, 2)?,
        cy: at(1, 2)?,
    })
}

fn d_of(d: &Mat) -> Result<Distortion, CalibError> {
    let v: Vec<f64> = (0..d.total() as i32)
        .map(|i| d.at::<f64>(i).copied().unwrap_or(0.0))
        .collect();
    Ok(Distortion::from_slice(&v[..v.len().min(5)]).unwrap_or_default())
}

fn rvec_to_rotation(r: &Mat) -> Rotation3<f64> {
    let g = |i| r.at::<f64>(i).copied().unwrap_or(0.0);
    Rotation3::new(Vector3::new(g(0), g(1), g(2)))
}

fn tvec(t: &Mat) -> Vector3<f64> {
    let g = |i| t.at::<f64>(i).copied().unwrap_or(0.0);
    Vector3::new(g(0), g(1), g(2))
}

/// The board's LEDs projected by `camera` at `pose` (board order).
pub fn view_reprojection(
    camera: &CameraModel,
    board: &Board,
    pose: &BoardPose,
) -> Vec<Vector2<f64>> {
    board
        .leds()
        .map(|(_, _, p, _)| {
            camera
                .project(&(pose.0 * p + pose.1))
                .unwrap_or(Vector2::new(f64::NAN, f64::NAN))
        })
        .collect()
}

fn view_rms(
    camera: &CameraModel,
    board: &Board,
    pose: &(Rotation3<f64>, Vector3<f64>),
    view: &[Vector2<f64>],
) -> f64 {
    let mut s = 0.0;
    for ((_, _, p, _), q) in board.leds().zip(view) {
        let uv = camera
            .project(&(pose.0 * p + pose.1))
            .unwrap_or(Vector2::new(f64::NAN, f64::NAN));
        s += (uv - q).norm_squared();
    }
    (s / view.len() as f64).sqrt()
}

/// OpenCV runs single-threaded here: its thread pool only adds waiting on small problems
/// and the calibrator must keep to one core.
fn single_threaded() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = opencv::core::set_num_threads(1);
    });
}

/// One fit: the camera, its RMS error, the board poses and the intrinsics' standard
/// deviations.
type MonoFit = (CameraModel, f64, Vec<BoardPose>, IntrinsicSigma);

fn fit_mono(
    views: &[&Vec<Vector2<f64>>],
    board: &Board,
    size: (u16, u16),
    flags: i32,
) -> Result<MonoFit, CalibError> {
    single_threaded();
    let obj: Vector<Vector<Point3f>> = views.iter().map(|_| object_points(board)).collect();
    let img: Vector<Vector<Point2f>> = views.iter().map(|v| image_points(v)).collect();
    let mut k = Mat::default();
    let mut d = Mat::default();
    let mut rvecs = Vector::<Mat>::new();
    let mut tvecs = Vector::<Mat>::new();
    let crit = criteria()?;
    let (mut sd_intrinsics, mut sd_extrinsics, mut per_view) =
        (Mat::default(), Mat::default(), Mat::default());
    let rms = calib3d::calibrate_camera_extended(
        &obj,
        &img,
        Size::new(size.0 as i32, size.1 as i32),
        &mut k,
        &mut d,
        &mut rvecs,
        &mut tvecs,
        &mut sd_intrinsics,
        &mut sd_extrinsics,
        &mut per_view,
        flags,
        crit,
    )
    .map_err(cv("calibrateCamera"))?;
    let sd = |i: i32| sd_intrinsics.at::<f64>(i).copied().unwrap_or(f64::NAN);
    let sigma = IntrinsicSigma {
        fx: sd(0),
        fy: sd(1),
        cx: sd(2),
        cy: sd(3),
        distortion: [sd(4), sd(5), sd(6), sd(7), sd(8)],
    };
    let camera = CameraModel {
        width: size.0,
        height: size.1,
        intrinsics: k_of(&k)?,
        distortion: d_of(&d)?,
    };
    camera.validate().map_err(|m| CalibError::OpenCv {
        call: "calibrateCamera",
        message: m,
    })?;
    let poses = rvecs
        .iter()
        .zip(tvecs.iter())
        .map(|(r, t)| (rvec_to_rotation(&r), tvec(&t)))
        .collect();
    Ok((camera, rms, poses, sigma))
}

/// Calibrates one camera from ordered views (row-major board points): a first fit, views
/// whose error exceeds mean + 2 sigma dropped, a refit; with [`Tangential::Auto`], the refit
/// with and without `p1`, `p2`, keeping them only when significant.
pub fn calibrate_mono(
    views: &[Vec<Vector2<f64>>],
    board: &Board,
    size: (u16, u16),
    model: LensModel,
) -> Result<MonoCalibration, CalibError> {
    if views.len() < MIN_VIEWS {
        return Err(CalibError::TooFewViews {
            got: views.len(),
            need: MIN_VIEWS,
        });
    }
    let mut flags = model.flags;
    if model.tangential == Tangential::Zero {
        flags |= calib3d::CALIB_ZERO_TANGENT_DIST;
    }
    let all: Vec<&Vec<Vector2<f64>>> = views.iter().collect();
    let (camera, _, poses, _) = fit_mono(&all, board, size, flags)?;
    let max_tilt = poses
        .iter()
        .map(|(r, _)| {
            (r * Vector3::z())
                .z
                .abs()
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees()
        })
        .fold(0.0, f64::max);
    if max_tilt < 8.0 {
        return Err(CalibError::FrontoParallel {
            max_tilt_deg: max_tilt,
        });
    }
    let errs: Vec<f64> = poses
        .iter()
        .zip(views)
        .map(|(p, v)| view_rms(&camera, board, p, v))
        .collect();
    let mean = errs.iter().sum::<f64>() / errs.len() as f64;
    let sd = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / errs.len() as f64).sqrt();
    let limit = mean + 2.0 * sd;
    let keep: Vec<usize> = (0..views.len()).filter(|&i| errs[i] <= limit).collect();
    let rejected: Vec<(usize, f64)> = (0..views.len())
        .filter(|&i| errs[i] > limit)
        .map(|i| (i, errs[i]))
        .collect();
    if keep.len() < MIN_VIEWS {
        return Err(CalibError::TooFewViews {
            got: keep.len(),
            need: MIN_VIEWS,
        });
    }
    let used: Vec<&Vec<Vector2<f64>>> = keep.iter().map(|&i| &views[i]).collect();
    let (mut camera, mut rms, mut poses, mut sigma) = fit_mono(&used, board, size, flags)?;
    let mut tangential_test = None;
    if model.tangential == Tangential::Auto && flags & calib3d::CALIB_ZERO_TANGENT_DIST == 0 {
        let without = flags | calib3d::CALIB_ZERO_TANGENT_DIST;
        let (camera0, rms0, poses0, sigma0) = fit_mono(&used, board, size, without)?;
        let points = used.iter().map(|v| v.len()).sum::<usize>();
        // fx, fy, cx, cy, the free radial terms, p1, p2, and six pose parameters per view.
        let parameters = 4 + free_radial(flags) + 2 + 6 * used.len();
        let test = TangentialTest::new(rms0, rms, points, 2, parameters);
        tracing::debug!("tangential terms: {test:?}");
        if !test.significant() {
            (camera, rms, poses, sigma, flags) = (camera0, rms0, poses0, sigma0, without);
        }
        tangential_test = Some(test);
    }
    let per_view_px = keep
        .iter()
        .zip(&poses)
        .map(|(&i, p)| (i, view_rms(&camera, board, p, &views[i])))
        .collect();
    Ok(MonoCalibration {
        camera,
        sigma,
        rms_px: rms,
        per_view_px,
        rejected,
        poses,
        flags,
        tangential_test,
    })
}

/// A stereo calibration.
#[derive(Clone, Debug)]
pub struct StereoCalibration {
    /// Left camera (from its mono calibration).
    pub left: MonoCalibration,
    /// Right camera.
    pub right: MonoCalibration,
    /// `X_right = R X_left + T`.
    pub extrinsics: StereoExtrinsics,
    /// RMS of `stereoCalibrate`, px.
    pub rms_px: f64,
    /// Essential and fundamental matrices.
    pub e: Matrix3<f64>,
    /// Fundamental matrix.
    pub f: Matrix3<f64>,
    /// Pairs used: (left view, right view).
    pub pairs: Vec<(usize, usize)>,
    /// Per pair: RMS reprojection error over both cameras with the final model, px.
    pub per_pair_px: Vec<f64>,
    /// [`Tangential::Auto`]'s test on the joint fit, when it ran (the joint fit's choice
    /// replaces the cameras' own).
    pub tangential_test: Option<TangentialTest>,
    /// The prior standard deviation p1, p2 were fitted under in the joint fit, if any.
    pub tangential_prior_sd: Option<f64>,
    /// Standard deviations from the joint fit's covariance (with the joint refinement; the
    /// cameras' `sigma` are then the joint fit's too).
    pub sigma: Option<crate::covariance::StereoSigma>,
}

fn mat3(m: &Mat) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| {
        m.at_2d::<f64>(i as i32, j as i32)
            .copied()
            .unwrap_or(f64::NAN)
    })
}

/// `E = [T]ₓ R` and `F = K_r⁻ᵀ E K_l⁻¹` of a rig (OpenCV's convention, `X_r = R X_l + T`).
fn essential_fundamental(
    left: &CameraModel,
    right: &CameraModel,
    extrinsics: &StereoExtrinsics,
) -> (Matrix3<f64>, Matrix3<f64>) {
    let t = extrinsics.t;
    let tx = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
    let e = tx * extrinsics.r.matrix();
    let k = |c: &CameraModel| {
        let i = c.intrinsics;
        Matrix3::new(i.fx, 0.0, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0)
    };
    let f = match (k(left).try_inverse(), k(right).try_inverse()) {
        (Some(kl), Some(kr)) => kr.transpose() * e * kl,
        _ => Matrix3::from_element(f64::NAN),
    };
    (e, f)
}

fn k_mat(c: &CameraModel) -> Result<Mat, CalibError> {
    let i = c.intrinsics;
    Mat::from_slice_2d(&[[i.fx, 0.0, i.cx], [0.0, i.fy, i.cy], [0.0, 0.0, 1.0]]).map_err(cv("Mat"))
}

fn d_mat(c: &CameraModel) -> Result<Mat, CalibError> {
    Mat::from_slice_2d(&[c.distortion.to_array()]).map_err(cv("Mat"))
}

/// Calibrates both cameras, then their extrinsics from the paired views with the intrinsics
/// fixed; with `refine_jointly`, a second `stereoCalibrate` then refines intrinsics and
/// extrinsics together from that start (each board pose then constrains both cameras), and
/// [`crate::covariance::joint_refine`] gives the standard deviations at the optimum of the
/// joint problem (with [`Tangential::Prior`], it also gives the estimates: p1 and p2 under
/// the prior [`TANGENTIAL_PRIOR_SD`]).
pub fn calibrate_stereo(
    left_views: &[Vec<Vector2<f64>>],
    right_views: &[Vec<Vector2<f64>>],
    pairs: &[(usize, usize)],
    board: &Board,
    sizes: [(u16, u16); 2],
    model: LensModel,
    refine_jointly: bool,
) -> Result<StereoCalibration, CalibError> {
    let left = calibrate_mono(left_views, board, sizes[0], model)?;
    let right = calibrate_mono(right_views, board, sizes[1], model)?;
    // A view that is an outlier in either camera leaves the stereo fit too.
    let pairs: Vec<(usize, usize)> = pairs
        .iter()
        .copied()
        .filter(|(i, j)| {
            !left.rejected.iter().any(|r| r.0 == *i) && !right.rejected.iter().any(|r| r.0 == *j)
        })
        .collect();
    let pairs = &pairs[..];
    if pairs.len() < MIN_VIEWS {
        return Err(CalibError::TooFewViews {
            got: pairs.len(),
            need: MIN_VIEWS,
        });
    }
    let obj: Vector<Vector<Point3f>> = pairs.iter().map(|_| object_points(board)).collect();
    let il: Vector<Vector<Point2f>> = pairs
        .iter()
        .map(|&(i, _)| image_points(&left_views[i]))
        .collect();
    let ir: Vector<Vector<Point2f>> = pairs
        .iter()
        .map(|&(_, j)| image_points(&right_views[j]))
        .collect();
    let (mut k1, mut d1, mut k2, mut d2) = (
        k_mat(&left.camera)?,
        d_mat(&left.camera)?,
        k_mat(&right.camera)?,
        d_mat(&right.camera)?,
    );
    let (mut r, mut t, mut e, mut f) = (
        Mat::default(),
        Mat::default(),
        Mat::default(),
        Mat::default(),
    );
    let crit = criteria()?;
    let size = Size::new(sizes[0].0 as i32, sizes[0].1 as i32);
    let mut rms = calib3d::stereo_calibrate(
        &obj,
        &il,
        &ir,
        &mut k1,
        &mut d1,
        &mut k2,
        &mut d2,
        size,
        &mut r,
        &mut t,
        &mut e,
        &mut f,
        calib3d::CALIB_FIX_INTRINSIC,
        crit,
    )
    .map_err(cv("stereoCalibrate"))?;
    let (mut left, mut right) = (left, right);
    let mut tangential_test = None;
    if refine_jointly {
        let base =
            (model.flags & !calib3d::CALIB_FIX_INTRINSIC) | calib3d::CALIB_USE_INTRINSIC_GUESS;
        let free = base & !calib3d::CALIB_ZERO_TANGENT_DIST;
        let zero = base | calib3d::CALIB_ZERO_TANGENT_DIST;
        let joint_fit = |flags: i32| -> Result<_, CalibError> {
            let (mut k1, mut d1, mut k2, mut d2) = (k1.clone(), d1.clone(), k2.clone(), d2.clone());
            let (mut r, mut t, mut e, mut f) = (r.clone(), t.clone(), e.clone(), f.clone());
            let rms = calib3d::stereo_calibrate(
                &obj, &il, &ir, &mut k1, &mut d1, &mut k2, &mut d2, size, &mut r, &mut t, &mut e,
                &mut f, flags, crit,
            )
            .map_err(cv("stereoCalibrate (joint)"))?;
            Ok((rms, k1, d1, k2, d2, r, t, e, f))
        };
        let tangential = if model.flags & calib3d::CALIB_ZERO_TANGENT_DIST != 0 {
            Tangential::Zero
        } else {
            model.tangential
        };
        let (chosen, joint) = match tangential {
            Tangential::Fit => (joint_fit(free)?, free),
            Tangential::Zero => (joint_fit(zero)?, zero),
            Tangential::Auto => {
                let with = joint_fit(free)?;
                let without = joint_fit(zero)?;
                let points = 2 * pairs.len() * board.leds().count();
                // Both cameras' intrinsics and distortion, the extrinsics, one board pose per
                // pair.
                let parameters = 2 * (4 + free_radial(model.flags) + 2) + 6 + 6 * pairs.len();
                let test = TangentialTest::new(without.0, with.0, points, 4, parameters);
                tracing::debug!("tangential terms (joint fit): {test:?}");
                tangential_test = Some(test);
                if test.significant() {
                    (with, free)
                } else {
                    (without, zero)
                }
            }
            // Fitted, the lens prior (below) keeping them near zero where the data hardly
            // constrain them.
            Tangential::Prior => (joint_fit(free)?, free),
        };
        (rms, k1, d1, k2, d2, r, t, e, f) = chosen;
        for (mono, k, d) in [(&mut left, &k1, &d1), (&mut right, &k2, &d2)] {
            mono.flags = (mono.flags & !calib3d::CALIB_ZERO_TANGENT_DIST)
                | (joint & calib3d::CALIB_ZERO_TANGENT_DIST);
            mono.camera.intrinsics = k_of(k)?;
            mono.camera.distortion = d_of(d)?;
            mono.camera.validate().map_err(|m| CalibError::OpenCv {
                call: "stereoCalibrate (joint)",
                message: m,
            })?;
        }
    }
    let rm = mat3(&r);
    let rotation = Rotation3::from_matrix(&rm);
    let tv = Vector3::new(
        t.at::<f64>(0).copied().unwrap_or(f64::NAN),
        t.at::<f64>(1).copied().unwrap_or(f64::NAN),
        t.at::<f64>(2).copied().unwrap_or(f64::NAN),
    );
    if !tv.iter().all(|v| v.is_finite()) || tv.norm() < 1e-6 {
        return Err(CalibError::OpenCv {
            call: "stereoCalibrate",
            message: "degenerate translation".into(),
        });
    }
    let mut extrinsics = StereoExtrinsics { r: rotation, t: tv };
    let (mut e, mut f) = (mat3(&e), mat3(&f));
    let mut sigma = None;
    let mut tangential_prior_sd = None;
    if refine_jointly {
        let object: Vec<Vector3<f64>> = board.leds().map(|(_, _, p, _)| p).collect();
        let mut views = Vec::new();
        let mut poses = Vec::new();
        for &(i, j) in pairs {
            if let Some(k) = left.per_view_px.iter().position(|p| p.0 == i) {
                views.push((&left_views[i][..], &right_views[j][..]));
                poses.push(left.poses[k]);
            }
        }
        let free_of = |m: &MonoCalibration| {
            let f = m.flags;
            let tangential = f & calib3d::CALIB_ZERO_TANGENT_DIST == 0;
            [
                true,
                true,
                true,
                true,
                f & calib3d::CALIB_FIX_K1 == 0,
                f & calib3d::CALIB_FIX_K2 == 0,
                tangential,
                tangential,
                f & calib3d::CALIB_FIX_K3 == 0,
            ]
        };
        let problem = crate::covariance::JointProblem {
            object: &object,
            views,
        };
        // With the prior, p1 and p2 are fitted under it; when the F-test dropped them, the
        // covariance counts what p1, p2 of real lenses' size would move (joint_refine).
        let prior = model.tangential == Tangential::Prior;
        let dropped = tangential_test.is_some_and(|t| !t.significant());
        let mut priors = crate::covariance::NO_PRIORS;
        if prior || dropped {
            for p in &mut priors {
                p[6] = TANGENTIAL_PRIOR_SD;
                p[7] = TANGENTIAL_PRIOR_SD;
            }
        }
        if prior {
            tangential_prior_sd = Some(TANGENTIAL_PRIOR_SD);
        }
        let fit = crate::covariance::joint_refine(
            &problem,
            [&left.camera, &right.camera],
            &extrinsics,
            &poses,
            [free_of(&left), free_of(&right)],
            &priors,
        );
        if let Some(fit) = &fit {
            sigma = Some(fit.sigma);
            left.sigma = fit.sigma.left;
            right.sigma = fit.sigma.right;
        }
        // Without a prior the refinement only converges OpenCV's optimum further: its
        // estimates stay.
        if let Some(fit) = fit.filter(|_| prior) {
            for (mono, c) in [(&mut left, &fit.cameras[0]), (&mut right, &fit.cameras[1])] {
                c.validate().map_err(|m| CalibError::OpenCv {
                    call: "joint refinement",
                    message: m,
                })?;
                mono.camera = *c;
            }
            if fit.extrinsics.t.iter().all(|v| v.is_finite()) && fit.extrinsics.t.norm() >= 1e-6 {
                extrinsics = fit.extrinsics;
            }
            rms = fit.rms_px;
            (e, f) = essential_fundamental(&left.camera, &right.camera, &extrinsics);
        }
    }
    // Per pair: the left pose from the left fit, the right pose through the extrinsics.
    let per_pair_px = pairs
        .iter()
        .map(|&(i, j)| {
            let Some(k) = left.per_view_px.iter().position(|p| p.0 == i) else {
                return f64::NAN;
            };
            let (rl, tl) = left.poses[k];
            let pr = (extrinsics.r * rl, extrinsics.r * tl + extrinsics.t);
            let el = view_rms(&left.camera, board, &(rl, tl), &left_views[i]);
            let er = view_rms(&right.camera, board, &pr, &right_views[j]);
            ((el * el + er * er) / 2.0).sqrt()
        })
        .collect();
    Ok(StereoCalibration {
        sigma,
        left,
        right,
        extrinsics,
        rms_px: rms,
        e,
        f,
        pairs: pairs.to_vec(),
        per_pair_px,
        tangential_test,
        tangential_prior_sd,
    })
}
