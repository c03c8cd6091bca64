//! The LED-board sweep: a static stereo rig watches an LED board held still at N poses with
//! smooth moves in between. LEDs are small bright discs blurred by the lens (a Gaussian spot
//! whose width combines the lens PSF and the disc's image), blinking as square waves at
//! their configured frequencies; board and background are faintly textured.

use nalgebra::{Rotation3, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::sensor::Sensor;
use super::texture::{Raster, Texture};
use super::truth::{BoardHold, BoardTruth};
use super::{SimError, Stereo, check_positive, check_range};
use crate::board::Board;
use crate::camera::CameraModel;
use crate::rig::{Rig, TransformFile};

/// How the board is moved and drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct BoardSweepConfig {
    /// Number of still poses.
    pub poses: usize,
    /// Seconds each pose is held.
    pub hold_s: f64,
    /// Seconds each move between poses takes (minimum-jerk profile).
    pub move_s: f64,
    /// Seconds before the first hold (the board already at pose 0).
    pub lead_in_s: f64,
    /// Distance range of the board centre, metres (`None`: chosen from the focal length so
    /// the grid spans 25-60 % of the image).
    pub distance_m: Option<(f64, f64)>,
    /// Largest tilt away from fronto-parallel, degrees.
    pub max_tilt_deg: f64,
    /// Largest in-plane rotation, degrees.
    pub max_roll_deg: f64,
    /// LED radiance relative to a white surface (1.0).
    pub led_radiance: f64,
    /// Board albedo.
    pub board_albedo: f64,
    /// Board texture contrast (relative).
    pub board_texture: f64,
    /// Wall albedo.
    pub wall_albedo: f64,
    /// Wall texture contrast (relative).
    pub wall_texture: f64,
    /// Distance of the wall behind the board, metres.
    pub wall_distance_m: f64,
    /// Lens blur, 1σ in pixels (of [`SpotModel::Gaussian`]).
    pub psf_sigma_px: f64,
    /// How an LED's spot is drawn.
    pub spot: SpotModel,
    /// Keep every LED at least this far inside both images, pixels; negative lets LEDs fall up
    /// to that far outside the images (boards partly out of view).
    pub margin_px: f64,
    /// Keep neighbouring LEDs at least this far apart in both images, pixels (closer, their
    /// blurred spots merge and no detector can separate them).
    pub min_led_spacing_px: f64,
    /// Step of the board texture while moving, µs.
    pub motion_step_us: f64,
    /// While moving, a motion step redraws the board (its outline and texture) only once a
    /// point of its outline has moved this far in the image since the last redraw, pixels (the
    /// last step of a move always redraws); 0 redraws at every step. Near the ends of a move the
    /// board creeps by hundredths of a pixel a step: these redraws change no pixel's input by
    /// more than a small fraction of a threshold.
    pub motion_step_px: f64,
}

/// The most poses of a sweep.
pub const MAX_POSES: usize = 10_000;
/// The longest simulated sweep, s.
pub const MAX_SWEEP_S: f64 = 36_000.0;

impl BoardSweepConfig {
    /// Checks every value for range and finiteness (the message names the option), so a
    /// sweep cannot succeed on nonsense (negative or NaN holds) or run without bound.
    pub fn validate(&self) -> Result<(), String> {
        if self.poses == 0 || self.poses > MAX_POSES {
            return Err(format!("poses must be 1-{MAX_POSES}, got {}", self.poses));
        }
        check_positive("hold (s)", self.hold_s, 3600.0)?;
        check_range("move (s)", self.move_s, 0.0, 3600.0)?;
        check_range("lead-in (s)", self.lead_in_s, 0.0, 3600.0)?;
        let total = self.lead_in_s + self.poses as f64 * (self.hold_s + self.move_s);
        if total > MAX_SWEEP_S {
            return Err(format!(
                "the sweep would last {total:.0} s, more than {MAX_SWEEP_S} s (fewer poses or shorter holds)"
            ));
        }
        if let Some((a, b)) = self.distance_m
            && !(a.is_finite() && b.is_finite() && a > 0.0 && a <= b && b <= 1000.0)
        {
            return Err(format!(
                "distance_m: want 0 < near <= far <= 1000 m, got [{a}, {b}]"
            ));
        }
        check_range("max_tilt_deg", self.max_tilt_deg, 0.0, 89.0)?;
        check_range("max_roll_deg", self.max_roll_deg, 0.0, 180.0)?;
        for (n, v) in [
            ("led_radiance", self.led_radiance),
            ("board_albedo", self.board_albedo),
            ("board_texture", self.board_texture),
            ("wall_albedo", self.wall_albedo),
            ("wall_texture", self.wall_texture),
        ] {
            check_range(n, v, 0.0, 1000.0)?;
        }
        check_positive("wall_distance_m", self.wall_distance_m, 1000.0)?;
        check_range("psf_sigma_px", self.psf_sigma_px, 0.0, 100.0)?;
        check_range("margin_px", self.margin_px, -10_000.0, 10_000.0)?;
        check_range("min_led_spacing_px", self.min_led_spacing_px, 0.0, 10_000.0)?;
        check_range("motion_step_us", self.motion_step_us, 1.0, 1e6)?;
        check_range("motion_step_px", self.motion_step_px, 0.0, 1e4)
    }
}

impl Default for BoardSweepConfig {
    fn default() -> Self {
        BoardSweepConfig {
            poses: 12,
            hold_s: 0.5,
            move_s: 0.3,
            lead_in_s: 0.05,
            distance_m: None,
            max_tilt_deg: 40.0,
            max_roll_deg: 25.0,
            led_radiance: 40.0,
            board_albedo: 0.3,
            board_texture: 0.05,
            wall_albedo: 0.5,
            wall_texture: 0.1,
            wall_distance_m: 2.5,
            psf_sigma_px: 0.6,
            spot: SpotModel::Gaussian,
            margin_px: 4.0,
            min_led_spacing_px: 6.0,
            motion_step_us: 2000.0,
            motion_step_px: 0.5,
        }
    }
}

/// How an LED's spot is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SpotModel {
    /// A Gaussian in the distorted image whose variance combines the lens PSF
    /// ([`BoardSweepConfig::psf_sigma_px`]) and the disc's image (`σ² + ρ²/4`), cut at 1 % of
    /// its peak.
    Gaussian,
    /// The LED's disc convolved with a Gaussian PSF of `psf_sigma_px[camera]` (so each camera
    /// blurs differently), drawn in the undistorted image plane so the lens distortion shapes
    /// the spot, with a saturating radiance `s·(1 − e^{−I/s})`, `s = saturation` (in units of
    /// a white surface), and no cut of its faint halo.
    DiscPsf {
        /// PSF 1σ of the left and right lens, pixels.
        psf_sigma_px: [f64; 2],
        /// Largest intensity an LED pixel reaches.
        saturation: f64,
    },
}

/// `P(ρ, d)`: the fraction of a unit-radiance disc of radius `ρ` convolved with a unit 2-D
/// Gaussian seen at distance `d` from its centre (all in units of the Gaussian's σ),
/// `∫₀^ρ r e^{−(r²+d²)/2} I₀(r d) dr`, tabulated on a grid and interpolated bilinearly.
struct DiscProfile {
    table: Vec<f32>,
}

impl DiscProfile {
    const STEP: f64 = 0.05;
    const RHO_N: usize = 161; // ρ/σ up to 8
    const D_N: usize = 321; // d/σ up to 16

    /// The one table, made on first use.
    fn shared() -> &'static DiscProfile {
        static TABLE: std::sync::OnceLock<DiscProfile> = std::sync::OnceLock::new();
        TABLE.get_or_init(DiscProfile::new)
    }

    fn new() -> Self {
        let mut table = Vec::with_capacity(Self::RHO_N * Self::D_N);
        for i in 0..Self::RHO_N {
            let rho = i as f64 * Self::STEP;
            for j in 0..Self::D_N {
                table.push(Self::integral(rho, j as f64 * Self::STEP) as f32);
            }
        }
        DiscProfile { table }
    }

    /// The integral by the midpoint rule over 64 rings (`I₀` exponentially scaled).
    fn integral(rho: f64, d: f64) -> f64 {
        if rho <= 0.0 {
            return 0.0;
        }
        let n = 64;
        let h = rho / n as f64;
        (0..n)
            .map(|k| {
                let r = (k as f64 + 0.5) * h;
                r * libm::exp(-(r - d) * (r - d) / 2.0) * bessel_i0_scaled(r * d) * h
            })
            .sum()
    }

    fn at(&self, rho: f64, d: f64) -> f64 {
        let fi = (rho / Self::STEP).clamp(0.0, (Self::RHO_N - 1) as f64 - 1e-9);
        let fj = d / Self::STEP;
        if fj >= (Self::D_N - 1) as f64 {
            return 0.0;
        }
        let (i, j) = (fi as usize, fj as usize);
        let (a, b) = (fi - i as f64, fj - j as f64);
        let g = |i: usize, j: usize| self.table[i * Self::D_N + j] as f64;
        (1.0 - a) * ((1.0 - b) * g(i, j) + b * g(i, j + 1))
            + a * ((1.0 - b) * g(i + 1, j) + b * g(i + 1, j + 1))
    }
}

/// `e^{−x} I₀(x)` for `x ≥ 0` (Abramowitz & Stegun 9.8.1-9.8.2, relative error < 2e-7).
fn bessel_i0_scaled(x: f64) -> f64 {
    if x < 3.75 {
        let t = (x / 3.75).powi(2);
        let i0 = 1.0
            + t * (3.515_622_9
                + t * (3.089_942_4
                    + t * (1.206_749_2 + t * (0.265_973_2 + t * (0.036_076_8 + t * 0.004_581_3)))));
        i0 * libm::exp(-x)
    } else {
        let t = 3.75 / x;
        (0.398_942_28
            + t * (0.013_285_92
                + t * (0.002_253_19
                    + t * (-0.001_575_65
                        + t * (0.009_162_81
                            + t * (-0.020_577_06
                                + t * (0.026_355_37 + t * (-0.016_476_33 + t * 0.003_923_77))))))))
            / x.sqrt()
    }
}

/// A board pose: `X_left = R X_board + T`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation board → left camera.
    pub r: Rotation3<f64>,
    /// Board origin (LED (0, 0)) in the left camera frame.
    pub t: Vector3<f64>,
}

/// Where a time falls on a [`Timeline`].
#[derive(Clone, Copy, Debug)]
enum Place {
    /// Holding pose `k` (the lead-in holds pose 0).
    Hold(usize),
    /// At the last pose, held to the end.
    Last,
    /// Moving from pose `k` to `k + 1`, this many µs into its period.
    Move(usize, f64),
}

/// The timeline: hold intervals and the poses.
#[derive(Clone, Debug)]
pub struct Timeline {
    poses: Vec<Pose>,
    lead_in_us: f64,
    hold_us: f64,
    move_us: f64,
}

impl Timeline {
    fn period(&self) -> f64 {
        self.hold_us + self.move_us
    }

    /// Total simulated time, µs.
    pub fn duration_us(&self) -> f64 {
        self.lead_in_us
            + self.poses.len() as f64 * self.hold_us
            + (self.poses.len() - 1) as f64 * self.move_us
    }

    /// Hold intervals `[start, end]`, µs.
    pub fn holds(&self) -> Vec<(f64, f64, Pose)> {
        self.poses
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let s = self.lead_in_us + i as f64 * self.period();
                (s, s + self.hold_us, *p)
            })
            .collect()
    }

    /// Where `t_us` falls: before the first hold ends, at the last pose, holding pose `k`, or
    /// moving from pose `k`, `within` µs into its period.
    fn place(&self, t_us: f64) -> Place {
        let local = t_us - self.lead_in_us;
        if local <= 0.0 {
            return Place::Hold(0);
        }
        let k = (local / self.period()).floor() as usize;
        if k >= self.poses.len() - 1 {
            return Place::Last;
        }
        let within = local - k as f64 * self.period();
        if within <= self.hold_us {
            Place::Hold(k)
        } else {
            Place::Move(k, within)
        }
    }

    /// The end of the hold (or lead-in) at `t_us`, µs: infinite for the last pose, `t_us` while
    /// the board moves.
    fn still_until(&self, t_us: f64) -> f64 {
        match self.place(t_us) {
            Place::Hold(k) => self.lead_in_us + k as f64 * self.period() + self.hold_us,
            Place::Last => f64::INFINITY,
            Place::Move(..) => t_us,
        }
    }

    /// The pose at `t_us`, and whether the board is moving.
    pub fn pose_at(&self, t_us: f64) -> (Pose, bool) {
        let (k, within) = match self.place(t_us) {
            Place::Hold(k) => return (self.poses[k], false),
            Place::Last => return (self.poses[self.poses.len() - 1], false),
            Place::Move(k, within) => (k, within),
        };
        let s = ((within - self.hold_us) / self.move_us).clamp(0.0, 1.0);
        // Minimum-jerk profile: zero velocity and acceleration at both ends.
        let e = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
        let (a, b) = (self.poses[k], self.poses[k + 1]);
        let qa = UnitQuaternion::from_rotation_matrix(&a.r);
        let qb = UnitQuaternion::from_rotation_matrix(&b.r);
        let q = qa.slerp(&qb, e);
        (
            Pose {
                r: q.to_rotation_matrix(),
                t: a.t + (b.t - a.t) * e,
            },
            true,
        )
    }
}

fn default_distance(rig: &Rig, board: &Board) -> (f64, f64) {
    let span = ((board.cols - 1) as f64).max((board.rows - 1) as f64) * board.spacing_m;
    let f = rig.left.intrinsics.fx.min(rig.right.intrinsics.fx);
    let w = rig.left.width.min(rig.right.width) as f64;
    (f * span / (0.6 * w), f * span / (0.25 * w))
}

/// Projected LED positions of `pose` in one camera (`to_cam` maps left-frame points).
fn project_leds(
    board: &Board,
    pose: &Pose,
    cam: &CameraModel,
    to_cam: &dyn Fn(Vector3<f64>) -> Vector3<f64>,
) -> Vec<Option<(Vector2<f64>, f64)>> {
    board
        .leds()
        .map(|(_, _, p, _)| {
            let pc = to_cam(pose.r * p + pose.t);
            cam.project(&pc).map(|uv| (uv, pc.z))
        })
        .collect()
}

fn pose_fits(rig: &Rig, board: &Board, pose: &Pose, margin: f64, min_spacing: f64) -> bool {
    let to_left = |p: Vector3<f64>| p;
    let to_right = |p: Vector3<f64>| rig.left_to_right(&p);
    for (cam, f) in [
        (&rig.left, &to_left as &dyn Fn(_) -> _),
        (&rig.right, &to_right),
    ] {
        let projected = project_leds(board, pose, cam, f);
        let cols = board.cols as usize;
        for (k, led) in projected.iter().enumerate() {
            let Some((uv, z)) = *led else { return false };
            // The right and lower neighbours.
            for n in [k + 1, k + cols] {
                let same_row = n != k + 1 || (k + 1) % cols != 0;
                if let Some(Some((nv, _))) = projected.get(n)
                    && same_row
                    && (nv - uv).norm() < min_spacing
                {
                    return false;
                }
            }
            if z < 0.05
                || uv.x < margin
                || uv.y < margin
                || uv.x > cam.width as f64 - 1.0 - margin
                || uv.y > cam.height as f64 - 1.0 - margin
            {
                return false;
            }
        }
        // The board must face the camera by less than 70 degrees.
        let normal = pose.r * Vector3::z();
        let view = (pose.r * board.centre() + pose.t).normalize();
        if normal.dot(&view).abs() < (20f64).to_radians().sin() {
            return false;
        }
    }
    true
}

/// Draws `config.poses` poses with every LED inside both images.
pub fn sample_poses(
    rig: &Rig,
    board: &Board,
    config: &BoardSweepConfig,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Pose>, SimError> {
    let (z0, z1) = config
        .distance_m
        .unwrap_or_else(|| default_distance(rig, board));
    let mut poses = Vec::with_capacity(config.poses);
    while poses.len() < config.poses {
        let mut found = None;
        for _ in 0..5000 {
            let z = rng.random_range(z0..=z1);
            let u = rng.random_range(0.2..0.8) * rig.left.width as f64;
            let v = rng.random_range(0.2..0.8) * rig.left.height as f64;
            let tilt = config.max_tilt_deg.to_radians();
            let roll = config.max_roll_deg.to_radians();
            let r = Rotation3::from_euler_angles(
                rng.random_range(-tilt..=tilt),
                rng.random_range(-tilt..=tilt),
                if roll > 0.0 {
                    rng.random_range(-roll..=roll)
                } else {
                    0.0
                },
            );
            let centre = rig.left.ray(u, v) * z;
            let pose = Pose {
                t: centre - r * board.centre(),
                r,
            };
            if pose_fits(
                rig,
                board,
                &pose,
                config.margin_px,
                config.min_led_spacing_px,
            ) {
                found = Some(pose);
                break;
            }
        }
        match found {
            Some(p) => poses.push(p),
            None => {
                return Err(SimError::Placement(format!(
                    "cannot place the {}x{} board with every LED {} px inside both images at {z0:.2}-{z1:.2} m; \
                     widen --distance or reduce the tilt",
                    board.rows, board.cols, config.margin_px
                )));
            }
        }
    }
    Ok(poses)
}

/// Per-camera rendering state.
struct View {
    sensor: Sensor,
    /// Static background (wall) intensity per pixel.
    wall: Vec<f32>,
    /// Current base intensity (board or wall) per pixel.
    base: Vec<f32>,
    /// The rectangle `[x0, y0, x1, y1]` (inclusive) the board covered at the last base
    /// update, with a margin.
    region: Option<[u32; 4]>,
    /// The board's outline (sample points, image pixels; `None` where not projected) at the
    /// last base update, and scratch for the next.
    outline: Vec<Option<Vector2<f64>>>,
    next_outline: Vec<Option<Vector2<f64>>>,
    /// LED spots: per LED, the pixels it lights and their weights.
    spots: Vec<Vec<(u32, f32)>>,
    /// Pixels lit by any LED at the last key time.
    lit: Vec<u32>,
    in_lit: Vec<bool>,
    /// Scratch for the next `lit`, kept to reuse its memory.
    next_lit: Vec<u32>,
    acc: Vec<f32>,
    /// 0 left, 1 right.
    camera: usize,
    /// Whether [`gaussian_spot`] takes its fast path ([`Solve::Fast`]).
    fast_spots: bool,
    /// Left frame → this camera.
    r: Rotation3<f64>,
    t: Vector3<f64>,
}

fn board_contains(board: &Board, b: &Vector3<f64>) -> bool {
    let m = board.spacing_m;
    let (w, h) = (
        (board.cols - 1) as f64 * board.spacing_m,
        (board.rows - 1) as f64 * board.spacing_m,
    );
    b.x >= -m && b.x <= w + m && b.y >= -m && b.y <= h + m
}

impl View {
    fn new(
        sensor: Sensor,
        camera: usize,
        r: Rotation3<f64>,
        t: Vector3<f64>,
        wall_tex: &Texture,
        config: &BoardSweepConfig,
    ) -> Self {
        let n = sensor.len();
        let mut wall = Vec::with_capacity(n);
        for ray in &sensor.rays {
            let (x, y) = (
                ray[0] * config.wall_distance_m,
                ray[1] * config.wall_distance_m,
            );
            wall.push(
                (config.wall_albedo * (1.0 + config.wall_texture * wall_tex.at(x, y))) as f32,
            );
        }
        View {
            base: wall.clone(),
            wall,
            region: None,
            outline: Vec::new(),
            next_outline: Vec::new(),
            spots: Vec::new(),
            lit: Vec::new(),
            in_lit: vec![false; n],
            next_lit: Vec::new(),
            acc: vec![0.0; n],
            camera,
            fast_spots: false,
            sensor,
            r,
            t,
        }
    }

    /// Board pose in this camera: `X_cam = R X_board + T`.
    fn pose_in_cam(&self, pose: &Pose) -> (Rotation3<f64>, Vector3<f64>) {
        (self.r * pose.r, self.r * pose.t + self.t)
    }

    /// Recomputes the base intensity where the board is or was, returns the changed pixels.
    fn update_base(
        &mut self,
        board: &Board,
        pose: &Pose,
        tex: &Raster,
        config: &BoardSweepConfig,
        changed: &mut Vec<u32>,
    ) {
        let (r, t) = self.pose_in_cam(pose);
        let cam = self.sensor.model;
        // Bounding box of the board's outline (with its margin) in the image.
        self.project_outline(board, pose);
        std::mem::swap(&mut self.outline, &mut self.next_outline);
        let mut lo = Vector2::new(f64::MAX, f64::MAX);
        let mut hi = Vector2::new(f64::MIN, f64::MIN);
        for uv in self.outline.iter().flatten() {
            lo = lo.inf(uv);
            hi = hi.sup(uv);
        }
        let (x0, y0) = (
            (lo.x - 2.0).floor().max(0.0) as u32,
            (lo.y - 2.0).floor().max(0.0) as u32,
        );
        let x1 = (hi.x + 2.0).ceil().min(cam.width as f64 - 1.0).max(0.0) as u32;
        let y1 = (hi.y + 2.0).ceil().min(cam.height as f64 - 1.0).max(0.0) as u32;
        let n = r * Vector3::z();
        let nt = n.dot(&t);
        let rt = r.inverse();
        let next_region = [x0, y0, x1, y1];
        let inside =
            |r: &[u32; 4], x: u32, y: u32| x >= r[0] && x <= r[2] && y >= r[1] && y <= r[3];
        let width = cam.width as u32;
        // Pixels leaving the region fall back to the wall (in the old region's row order).
        if let Some(old) = self.region {
            for y in old[1]..=old[3] {
                for x in old[0]..=old[2] {
                    if inside(&next_region, x, y) {
                        continue;
                    }
                    let i = (y * width + x) as usize;
                    if self.base[i] != self.wall[i] {
                        self.base[i] = self.wall[i];
                        changed.push(i as u32);
                    }
                }
            }
        }
        for y in y0..=y1 {
            for x in x0..=x1 {
                let idx = y * width + x;
                let i = idx as usize;
                let ray = Vector3::from(self.sensor.rays[i]);
                let denom = n.dot(&ray);
                let mut v = self.wall[i];
                if denom.abs() > 1e-9 {
                    let lambda = nt / denom;
                    if lambda > 0.0 {
                        let b = rt * (ray * lambda - t);
                        if board_contains(board, &b) {
                            v = (config.board_albedo
                                * (1.0 + config.board_texture * tex.at(b.x, b.y)))
                                as f32;
                        }
                    }
                }
                if self.base[i] != v {
                    self.base[i] = v;
                    changed.push(idx);
                }
            }
        }
        self.region = Some(next_region);
    }

    /// Projects the board's outline (with its margin) at `pose` into `next_outline`: 8 steps a
    /// side.
    fn project_outline(&mut self, board: &Board, pose: &Pose) {
        let (r, t) = self.pose_in_cam(pose);
        let cam = self.sensor.model;
        let m = board.spacing_m;
        let (w, h) = ((board.cols - 1) as f64 * m, (board.rows - 1) as f64 * m);
        self.next_outline.clear();
        let steps = 8;
        for i in 0..=steps {
            for (bx, by) in [
                (-m + (w + 2.0 * m) * i as f64 / steps as f64, -m),
                (-m + (w + 2.0 * m) * i as f64 / steps as f64, h + m),
                (-m, -m + (h + 2.0 * m) * i as f64 / steps as f64),
                (w + m, -m + (h + 2.0 * m) * i as f64 / steps as f64),
            ] {
                self.next_outline
                    .push(cam.project(&(r * Vector3::new(bx, by, 0.0) + t)));
            }
        }
    }

    /// Whether the board's outline at `pose` lies within `px` pixels of where it was at the
    /// last base update (every point projected both times).
    fn outline_within(&mut self, board: &Board, pose: &Pose, px: f64) -> bool {
        self.project_outline(board, pose);
        self.outline.len() == self.next_outline.len()
            && self
                .outline
                .iter()
                .zip(&self.next_outline)
                .all(|(a, b)| match (a, b) {
                    (Some(a), Some(b)) => (a - b).norm_squared() < px * px,
                    (None, None) => true,
                    _ => false,
                })
    }

    /// Recomputes the LED spots for `pose`: of the LEDs that are `on`, or of all (`None`). An
    /// LED's spot weighs only while it is on, so a moving board need not redraw the others
    /// (their pixels, those it lit, return to the board).
    fn update_spots(
        &mut self,
        board: &Board,
        pose: &Pose,
        config: &BoardSweepConfig,
        profile: Option<&'static DiscProfile>,
        on: Option<&[bool]>,
    ) {
        let cam = self.sensor.model;
        let (r, t) = self.pose_in_cam(pose);
        // The spots' lists are reused (a moving board redraws them at every LED edge).
        let mut spots = std::mem::take(&mut self.spots);
        spots.resize_with(board.leds().count(), Vec::new);
        for (k, ((_, _, p, _), spot)) in board.leds().zip(spots.iter_mut()).enumerate() {
            if on.is_some_and(|on| !on[k]) {
                continue;
            }
            let pc = r * p + t;
            spot.clear();
            let spot = &mut *spot;
            if let Some(uv) = cam.project(&pc) {
                let rho = cam.intrinsics.fx * board.led_radius_m / pc.z;
                match config.spot {
                    SpotModel::Gaussian => {
                        gaussian_spot(&cam, uv, rho, config, self.fast_spots, spot);
                    }
                    SpotModel::DiscPsf {
                        psf_sigma_px,
                        saturation,
                    } => {
                        let profile = profile.unwrap_or_else(DiscProfile::shared);
                        let sigma = psf_sigma_px[self.camera.min(1)];
                        let centre = (pc.x / pc.z, pc.y / pc.z);
                        let spot_in = DiscSpot {
                            uv,
                            centre,
                            rho,
                            sigma,
                            radiance: config.led_radiance,
                            saturation,
                        };
                        spot_in.draw(&cam, &self.sensor.rays, profile, spot);
                    }
                }
            }
        }
        self.spots = spots;
    }

    /// Sets every lit or previously lit pixel's intensity at `t_us` for the LED states `on`.
    fn apply_leds(&mut self, t_us: f64, on: &[bool], extra: &[u32]) {
        let mut touched = std::mem::take(&mut self.lit);
        for &idx in &touched {
            self.in_lit[idx as usize] = false;
        }
        let mut next_lit = std::mem::take(&mut self.next_lit);
        next_lit.clear();
        for (spot, &is_on) in self.spots.iter().zip(on) {
            for &(idx, w) in spot {
                if is_on {
                    self.acc[idx as usize] += w;
                }
                if !self.in_lit[idx as usize] {
                    self.in_lit[idx as usize] = true;
                    next_lit.push(idx);
                }
            }
        }
        // Previously lit pixels, newly lit ones, and pixels whose base changed.
        touched.extend_from_slice(&next_lit);
        touched.extend_from_slice(extra);
        for &idx in &touched {
            let i = idx as usize;
            let v = self.base[i] + self.acc[i];
            self.sensor.set_intensity(i, t_us, v as f64);
        }
        for &idx in &next_lit {
            self.acc[idx as usize] = 0.0;
        }
        touched.clear();
        self.next_lit = touched;
        self.lit = next_lit;
    }
}

/// [`SpotModel::Gaussian`]'s spot: pixels and intensities. `fast`: the Gaussian taken as the
/// product of its row's and its column's factors, by [`super::fastmath::exp`] (a few exponentials
/// a spot instead of one a pixel; the weights within a few ulp of the plain ones, rounded to the
/// same `f32` but for about one in 10⁸).
fn gaussian_spot(
    cam: &CameraModel,
    uv: Vector2<f64>,
    rho: f64,
    config: &BoardSweepConfig,
    fast: bool,
    spot: &mut Vec<(u32, f32)>,
) {
    /// The widest spot (pixels across) whose column factors the fast path keeps.
    const MAX_SPAN: usize = 64;
    let var = config.psf_sigma_px.powi(2) + rho * rho / 4.0;
    let peak = config.led_radiance * rho * rho / (2.0 * var);
    let reach = (3.0 * var.sqrt()).ceil() as i64 + 1;
    let (cx, cy) = (uv.x.round() as i64, uv.y.round() as i64);
    // Beyond this squared distance the weight is below 1 % of the peak (with a margin far
    // above the rounding of the test below): the exponential need not be taken.
    let cut = 2.0 * var * std::f64::consts::LN_10 * 2.0 * (1.0 + 1e-9);
    let (x0, x1) = ((cx - reach).max(0), (cx + reach).min(cam.width as i64 - 1));
    let fast = fast && x1 >= x0 && ((x1 - x0) as usize) < MAX_SPAN;
    let mut column = [0.0f64; MAX_SPAN];
    if fast {
        for x in x0..=x1 {
            column[(x - x0) as usize] =
                super::fastmath::exp(-(x as f64 - uv.x).powi(2) / (2.0 * var));
        }
    }
    for y in (cy - reach).max(0)..=(cy + reach).min(cam.height as i64 - 1) {
        let dy2 = (y as f64 - uv.y).powi(2);
        if dy2 > cut {
            continue;
        }
        let row = if fast {
            super::fastmath::exp(-dy2 / (2.0 * var))
        } else {
            0.0
        };
        for x in x0..=x1 {
            let d2 = (x as f64 - uv.x).powi(2) + dy2;
            if d2 > cut {
                continue;
            }
            let w = if fast {
                peak * (column[(x - x0) as usize] * row)
            } else {
                peak * libm::exp(-d2 / (2.0 * var))
            };
            // Contributions below 1 % of the spot's peak change no pixel's log
            // intensity by more than a fraction of a threshold.
            if w > 1e-2 * peak {
                spot.push(((y * cam.width as i64 + x) as u32, w as f32));
            }
        }
    }
}

/// One LED's [`SpotModel::DiscPsf`] spot.
struct DiscSpot {
    /// Its centre's (distorted) projection, pixels.
    uv: Vector2<f64>,
    /// Its centre in normalised undistorted coordinates.
    centre: (f64, f64),
    /// Disc radius, (undistorted) pixels.
    rho: f64,
    /// PSF 1σ, pixels.
    sigma: f64,
    radiance: f64,
    saturation: f64,
}

impl DiscSpot {
    /// Intensity contributions below this (in units of a white surface) are left out: they
    /// change a pixel's log intensity by far less than a threshold.
    const FLOOR: f64 = 1e-3;

    /// The pixels it lights: each pixel's ray (its undistorted position) is compared with the
    /// disc's centre, so the lens distortion warps the spot as it warps the board.
    fn draw(
        &self,
        cam: &CameraModel,
        rays: &[[f64; 3]],
        profile: &DiscProfile,
        spot: &mut Vec<(u32, f32)>,
    ) {
        let i = cam.intrinsics;
        let s = self.sigma.max(1e-3);
        let rho = self.rho / s;
        // Far enough for the halo to fall below the floor, with room for the distortion's
        // stretching (at most 2x over the sensor).
        let reach = ((self.rho + 6.0 * s) * 2.0).ceil() as i64 + 1;
        let (cx, cy) = (self.uv.x.round() as i64, self.uv.y.round() as i64);
        let w = cam.width as i64;
        for y in (cy - reach).max(0)..=(cy + reach).min(cam.height as i64 - 1) {
            for x in (cx - reach).max(0)..=(cx + reach).min(w - 1) {
                let idx = (y * w + x) as usize;
                let ray = rays[idx];
                let dx = i.fx * (ray[0] - self.centre.0);
                let dy = i.fy * (ray[1] - self.centre.1);
                let d = (dx * dx + dy * dy).sqrt() / s;
                let lin = self.radiance * profile.at(rho, d);
                let v = self.saturation * (1.0 - libm::exp(-lin / self.saturation));
                if v > Self::FLOOR {
                    spot.push((idx as u32, v as f32));
                }
            }
        }
    }
}

/// LED on/off state at time `t_us` for frequency `hz` and duty `duty`. At an edge the new
/// state counts: a tiny phase bias keeps an edge time that rounds to just below the edge
/// (`1999.9999999999998`) from reading the old state.
#[inline]
pub fn led_on(t_us: f64, hz: f64, duty: f64) -> bool {
    let phase = (t_us * 1e-6 * hz + 1e-9).fract();
    phase < duty
}

/// The next LED edge strictly after `t_us` for frequency `hz` and duty `duty`.
fn next_edge(t_us: f64, hz: f64, duty: f64) -> f64 {
    let period = 1e6 / hz;
    let k = (t_us / period).floor();
    let candidates = [
        k * period + duty * period,
        (k + 1.0) * period,
        (k + 1.0) * period + duty * period,
    ];
    candidates
        .into_iter()
        .filter(|&c| c > t_us + 1e-6)
        .fold(f64::INFINITY, f64::min)
}

/// How [`simulate_with`] solves the pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Solve {
    /// [`Solve::Replay`] with the pixels' exponentials and logarithms taken by
    /// [`super::fastmath`] (division-free, within a few ulp of `libm`'s) instead of `libm`,
    /// an input's later events found by [`super::pixel::Pixel::advance_recurrent`]'s
    /// recurrence, and whole periods of a still board replayed for the array once nearly all
    /// its pixels repeat (the `period` module): the fastest. Event times move by about
    /// `1e-13` µs, which changes an event's microsecond only when it falls that close to a
    /// rounding boundary, but a few pixels' trajectories amplify an ulp (a crossing near the
    /// input's asymptote): in the tests' sweeps without noise and jitter 0.55-0.9 % of the
    /// events, those of 2-8 pixels a camera, move by a microsecond, and with jitter the random
    /// numbers go to other events. The tests check the agreement with [`Solve::Exact`].
    #[default]
    Fast,
    /// While the board holds still, a pixel whose state repeats from one period of the LED
    /// pattern to the next replays its cached events ([`super::replay`]); otherwise exact.
    /// The same events as [`Solve::Exact`].
    Replay,
    /// Every pixel solved in closed form at every call (the plain simulator, the reference the
    /// replay is tested against).
    Exact,
}

/// The period of the whole LED pattern and the sensor's flushes, µs, when the LEDs' periods
/// are whole microseconds and their common multiple with the flush period is at most a second
/// (the inputs of a still board then repeat with it); `None` otherwise.
fn pattern_period_us(freqs: &[f64], flush_us: u64) -> Option<f64> {
    fn gcd(a: u64, b: u64) -> u64 {
        if b == 0 { a } else { gcd(b, a % b) }
    }
    let mut lcm = flush_us;
    for &hz in freqs {
        let p = 1e6 / hz;
        if !(p.is_finite() && p >= 1.0 && (p - p.round()).abs() < 1e-9) {
            return None;
        }
        let p = p.round() as u64;
        lcm = lcm / gcd(lcm, p) * p;
        if lcm > 1_000_000 {
            return None;
        }
    }
    Some(lcm as f64)
}

/// The sensors are flushed every this many µs.
const FLUSH_US: f64 = 1000.0;

/// Runs the sweep, handing each camera's events to `sink(camera_index, events)` as they are
/// produced (in time order per camera). Returns the truth.
pub fn simulate(
    rig: &Rig,
    board: &Board,
    config: &BoardSweepConfig,
    params: &super::PixelParams,
    seed: u64,
    sink: &mut super::EventSink<'_>,
) -> Result<BoardTruth, SimError> {
    simulate_with(rig, board, config, params, seed, Solve::default(), sink)
}

/// [`simulate`], solving the pixels as `solve` says.
pub fn simulate_with(
    rig: &Rig,
    board: &Board,
    config: &BoardSweepConfig,
    params: &super::PixelParams,
    seed: u64,
    solve: Solve,
    sink: &mut super::EventSink<'_>,
) -> Result<BoardTruth, SimError> {
    let whole_periods = solve == Solve::Fast;
    run(rig, board, config, params, seed, solve, whole_periods, sink).map(|(truth, _)| truth)
}

/// [`simulate_with`], replaying whole periods of a still board (the `period` module) if
/// `whole_periods` (and the solver is not exact); also returns how many periods each sensor
/// replayed.
#[allow(clippy::too_many_arguments)]
fn run(
    rig: &Rig,
    board: &Board,
    config: &BoardSweepConfig,
    params: &super::PixelParams,
    seed: u64,
    solve: Solve,
    whole_periods: bool,
    sink: &mut super::EventSink<'_>,
) -> Result<(BoardTruth, [u64; 2]), SimError> {
    params.validate().map_err(SimError::Config)?;
    board.validate().map_err(SimError::Config)?;
    config.validate().map_err(SimError::Config)?;
    if let SpotModel::DiscPsf {
        psf_sigma_px,
        saturation,
    } = config.spot
    {
        if !psf_sigma_px.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(SimError::Config(format!(
                "spot PSF sigma must be positive, got {psf_sigma_px:?}"
            )));
        }
        if !(saturation.is_finite() && saturation > 0.0) {
            return Err(SimError::Config(format!(
                "spot saturation must be positive, got {saturation}"
            )));
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses = sample_poses(rig, board, config, &mut rng)?;
    let timeline = Timeline {
        poses,
        lead_in_us: config.lead_in_s * 1e6,
        hold_us: config.hold_s * 1e6,
        move_us: config.move_s * 1e6,
    };
    // The board's texture, sampled once over the board (a moving board is redrawn often).
    let board_tex = {
        let m = board.spacing_m;
        let (w, h) = ((board.cols - 1) as f64 * m, (board.rows - 1) as f64 * m);
        Texture::new(seed ^ 0xB0A2D, 0.02, 2).raster((-m, -m), (w + m, h + m))
    };
    let wall_tex = Texture::new(seed ^ 0x3A11, 0.15, 3);
    let stereo = Stereo::new(rig, params, seed, config.wall_albedo);
    // The disc profile's table is made only when a disc spot is drawn.
    let profile = matches!(config.spot, SpotModel::DiscPsf { .. }).then(DiscProfile::shared);
    let mut views: Vec<View> = stereo
        .sensors
        .into_iter()
        .zip([
            (Rotation3::identity(), Vector3::zeros()),
            (rig.extrinsics.r, rig.extrinsics.t),
        ])
        .enumerate()
        .map(|(k, (s, (r, t)))| View::new(s, k, r, t, &wall_tex, config))
        .collect();
    // Start: wall everywhere, then the board at pose 0.
    let end = timeline.duration_us();
    let (p0, _) = timeline.pose_at(0.0);
    let mut changed = Vec::new();
    let mut out = Vec::new();
    for v in views.iter_mut() {
        v.sensor.set_fast_math(solve == Solve::Fast);
        v.fast_spots = solve == Solve::Fast;
        v.update_base(board, &p0, &board_tex, config, &mut changed);
        v.update_spots(board, &p0, config, profile, None);
        // The initial picture is where the sensor starts: set it without events.
        for i in 0..v.sensor.len() {
            v.sensor.reset_intensity(i, v.base[i] as f64, 0.0);
        }
        changed.clear();
    }
    let freqs: Vec<f64> = board.leds().map(|(_, _, _, hz)| hz).collect();
    let mut distinct: Vec<f64> = freqs.clone();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup();
    let period = pattern_period_us(&distinct, FLUSH_US as u64);
    // Whole periods of a still board are replayed once both sensors' pixels nearly all repeat
    // from one period to the next.
    let whole_periods = period.filter(|_| whole_periods && solve != Solve::Exact);
    if solve != Solve::Exact {
        for v in views.iter_mut() {
            v.sensor.set_replay_period(period);
            v.sensor.set_period_replay(whole_periods.is_some());
        }
    }
    let mut replaying = false;
    let mut t = 0.0;
    let mut next_motion = 0.0;
    let mut next_flush = FLUSH_US;
    let mut on = vec![false; freqs.len()];
    // Whether some LED's spot was left at an earlier pose (off while the board moved).
    let mut spots_stale = false;
    while t < end {
        let (pose, moving) = timeline.pose_at(t);
        let motion_due = t >= next_motion;
        // The move's last step (the board holds at the next) always redraws the board.
        let last_step = motion_due && !timeline.pose_at(t + config.motion_step_us).1;
        if let Some(p) = whole_periods
            && !moving
            && (t / p).round() * p == t
        {
            // A boundary of the pattern: replay the next period if it is still and the last
            // one repeated in both sensors.
            let fits = t + p <= timeline.still_until(t).min(end);
            if replaying && !fits {
                for v in views.iter_mut() {
                    v.sensor.end_period_replay(t);
                }
                replaying = false;
            }
            if !replaying && fits {
                // Every sensor sees the boundary (no short-circuit).
                let repeated = views
                    .iter_mut()
                    .fold(true, |all, v| v.sensor.period_boundary(t) & all);
                replaying = repeated;
            }
            if replaying {
                for v in views.iter_mut() {
                    v.sensor.replay_period(t);
                }
            }
        }
        for v in views.iter_mut().filter(|_| !replaying) {
            // A moving board's inputs do not repeat: solve exactly without the caches.
            v.sensor.pause_replay(moving);
            changed.clear();
            if moving
                && motion_due
                && (last_step
                    || config.motion_step_px <= 0.0
                    || !v.outline_within(board, &pose, config.motion_step_px))
            {
                v.update_base(board, &pose, &board_tex, config, &mut changed);
            }
            for (o, &hz) in on.iter_mut().zip(&freqs) {
                *o = led_on(t, hz, board.duty);
            }
            if moving {
                v.update_spots(board, &pose, config, profile, Some(&on));
            } else if spots_stale {
                // The hold's first edge: every spot at the pose held.
                v.update_spots(board, &pose, config, profile, None);
            }
            v.apply_leds(t, &on, &changed);
        }
        if !replaying {
            spots_stale = moving;
        }
        if motion_due {
            next_motion = t + config.motion_step_us;
        }
        let mut next = distinct
            .iter()
            .map(|&hz| next_edge(t, hz, board.duty))
            .fold(f64::INFINITY, f64::min);
        if moving || timeline.pose_at(next).1 {
            next = next.min(next_motion);
        }
        while next_flush <= next.min(end) {
            for (k, v) in views.iter_mut().enumerate() {
                v.sensor.flush(next_flush, &mut out);
                sink(k, &out)?;
            }
            next_flush += FLUSH_US;
        }
        t = next;
    }
    for (k, v) in views.iter_mut().enumerate() {
        if replaying {
            v.sensor.end_period_replay(t);
        }
        v.sensor.flush(end, &mut out);
        sink(k, &out)?;
    }
    let holds = timeline
        .holds()
        .into_iter()
        .map(|(s, e, p)| BoardHold {
            start_us: s.round() as i64,
            end_us: e.round() as i64,
            board_in_left: TransformFile::new(&p.r, &p.t),
        })
        .collect();
    let replayed = [0, 1].map(|k| views[k].sensor.periods_replayed());
    let truth = BoardTruth {
        rig: rig.to_file(),
        board: *board,
        seed,
        holds,
    };
    Ok((truth, replayed))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Event, catalog};
    use rand::SeedableRng;

    /// The pixels alone: no noise, no jitter.
    fn quiet() -> crate::sim::PixelParams {
        crate::sim::PixelParams {
            noise_hz: 0.0,
            jitter_us: 0.0,
            ..crate::sim::PixelParams::default()
        }
    }

    fn sweep(solve: Solve, seed: u64, rig: &str, spot: SpotModel) -> [Vec<Event>; 2] {
        sweep_with(solve, seed, rig, spot, &crate::sim::PixelParams::default())
    }

    fn sweep_with(
        solve: Solve,
        seed: u64,
        rig: &str,
        spot: SpotModel,
        params: &crate::sim::PixelParams,
    ) -> [Vec<Event>; 2] {
        two_poses(solve, seed, rig, spot, params, 0.15, solve == Solve::Fast).0
    }

    /// A stereo sweep of two poses held `hold_s` on the rig `rig`, solved as `solve`, whole
    /// periods replayed if `whole_periods`: its events and the periods each sensor replayed.
    fn two_poses(
        solve: Solve,
        seed: u64,
        rig: &str,
        spot: SpotModel,
        params: &crate::sim::PixelParams,
        hold_s: f64,
        whole_periods: bool,
    ) -> ([Vec<Event>; 2], [u64; 2]) {
        let rig = catalog::load_rig(rig).expect("rig");
        let board = catalog::load_board("led-board-5x5-marker").expect("board");
        let config = BoardSweepConfig {
            poses: 2,
            hold_s,
            move_s: 0.05,
            lead_in_s: 0.01,
            spot,
            ..BoardSweepConfig::default()
        };
        let mut ev = [Vec::new(), Vec::new()];
        let mut sink = |k: usize, e: &[Event]| {
            ev[k].extend_from_slice(e);
            Ok(())
        };
        let (_, replayed) = run(
            &rig,
            &board,
            &config,
            params,
            seed,
            solve,
            whole_periods,
            &mut sink,
        )
        .expect("sim");
        (ev, replayed)
    }

    /// A stereo sweep with holds long enough to replay whole periods (0.4 s), solved fast with
    /// the period replay on or off.
    fn long_holds(
        seed: u64,
        spot: SpotModel,
        params: &crate::sim::PixelParams,
        on: bool,
    ) -> ([Vec<Event>; 2], [u64; 2]) {
        two_poses(Solve::Fast, seed, "paper", spot, params, 0.4, on)
    }

    /// Replaying whole periods of the still board changes no pixel's events: without noise
    /// and jitter the events are those the calls make (but for a rounding flip in 10⁵), and
    /// with them every pixel makes as many events as before (the jitter drawn for other
    /// events); most of each hold is replayed.
    #[test]
    fn the_period_replay_makes_the_calls_events() {
        let disc = SpotModel::DiscPsf {
            psf_sigma_px: [0.6, 0.9],
            saturation: 20.0,
        };
        let quiet = quiet();
        for (seed, spot) in [(4, SpotModel::Gaussian), (5, disc)] {
            let (calls, none) = long_holds(seed, spot, &quiet, false);
            let (periods, replayed) = long_holds(seed, spot, &quiet, true);
            assert_eq!(none, [0, 0]);
            // 0.81 s of holds: 405 periods of 2 ms, of which the replay must take most.
            assert!(replayed.iter().all(|&n| n >= 250), "{replayed:?}");
            for k in 0..2 {
                let n = calls[k].len();
                assert!(n > 500_000, "{n}");
                assert!(periods[k].windows(2).all(|w| w[0].t_us <= w[1].t_us));
                let (diff, _) = difference(&calls[k], &periods[k]);
                assert!(
                    diff * 100_000 <= n,
                    "seed {seed} camera {k}: {diff} of {n} differ"
                );
            }
            let (calls, _) = long_holds(seed, spot, &crate::sim::PixelParams::default(), false);
            let (periods, _) = long_holds(seed, spot, &crate::sim::PixelParams::default(), true);
            for k in 0..2 {
                let count = |ev: &[Event]| {
                    let mut c = std::collections::HashMap::new();
                    for e in ev {
                        *c.entry((e.x, e.y, e.polarity)).or_insert(0i64) += 1;
                    }
                    c
                };
                let (a, b) = (count(&calls[k]), count(&periods[k]));
                // The random numbers go to other events, so only counts can agree (an event
                // jittered past the sweep's end is lost).
                let off: i64 = a
                    .iter()
                    .map(|(key, &n)| (n - b.get(key).copied().unwrap_or(0)).abs())
                    .sum();
                let n = calls[k].len() as i64;
                assert!(
                    off * 100_000 <= n,
                    "seed {seed} camera {k}: {off} of {n} events moved"
                );
            }
        }
    }

    /// The replay of still boards' pixels changes no event of a stereo sweep (holds, a move,
    /// noise, jitter): the fast and the exact simulator agree event for event.
    #[test]
    fn the_replayed_sweep_equals_the_exact_one() {
        let disc = SpotModel::DiscPsf {
            psf_sigma_px: [0.5, 0.8],
            saturation: 20.0,
        };
        for (seed, rig, spot) in [
            (1, "paper", SpotModel::Gaussian),
            (2, "paper", SpotModel::Gaussian),
            (3, "dvs128-4mm", disc),
        ] {
            let exact = sweep(Solve::Exact, seed, rig, spot);
            let fast = sweep(Solve::Replay, seed, rig, spot);
            for k in 0..2 {
                assert!(exact[k].len() > 100_000, "{}", exact[k].len());
                assert_eq!(exact[k].len(), fast[k].len(), "seed {seed} camera {k}");
                let differ = exact[k].iter().zip(&fast[k]).position(|(a, b)| a != b);
                assert_eq!(differ, None, "seed {seed} camera {k}");
            }
        }
    }

    /// Events of `a` not in `b` plus events of `b` not in `a` (as multisets), and the pixels
    /// whose event counts differ.
    fn difference(a: &[Event], b: &[Event]) -> (usize, usize) {
        let key = |e: &Event| (e.y, e.x, e.t_us, e.polarity);
        let mut sa: Vec<_> = a.iter().map(key).collect();
        let mut sb: Vec<_> = b.iter().map(key).collect();
        sa.sort_unstable();
        sb.sort_unstable();
        let (mut i, mut j, mut diff) = (0, 0, 0);
        while i < sa.len() && j < sb.len() {
            match sa[i].cmp(&sb[j]) {
                std::cmp::Ordering::Equal => (i, j) = (i + 1, j + 1),
                std::cmp::Ordering::Less => (i, diff) = (i + 1, diff + 1),
                std::cmp::Ordering::Greater => (j, diff) = (j + 1, diff + 1),
            }
        }
        diff += sa.len() - i + sb.len() - j;
        let mut counts = std::collections::HashMap::new();
        for e in &sa {
            *counts.entry((e.0, e.1)).or_insert(0i64) += 1;
        }
        for e in &sb {
            *counts.entry((e.0, e.1)).or_insert(0i64) -= 1;
        }
        (diff, counts.values().filter(|&&c| c != 0).count())
    }

    /// The fast solver (replay and [`super::super::fastmath`]) against the exact one on the
    /// stereo sweeps of the replay's test. Without noise and jitter (the pixels alone) at
    /// least 99 % of the events are the exact solver's, the counts agree within 0.02 %, and at
    /// most one in 200 of the pixels that fire make other counts: measured 0.55-0.9 % of the
    /// events differ (a few pixels' trajectories, sensitive to an ulp, shifted by 1 µs), in 2-8
    /// pixels of 4,700-8,200, their counts by 0.014 % at most. With noise and jitter, whose
    /// random numbers go to other events after the first difference, the counts agree within
    /// 0.05 %.
    #[test]
    fn the_fast_sweep_agrees_with_the_exact_one() {
        let disc = SpotModel::DiscPsf {
            psf_sigma_px: [0.5, 0.8],
            saturation: 20.0,
        };
        let quiet = quiet();
        for (seed, rig, spot) in [
            (1, "paper", SpotModel::Gaussian),
            (2, "paper", SpotModel::Gaussian),
            (3, "dvs128-4mm", disc),
        ] {
            let exact = sweep_with(Solve::Exact, seed, rig, spot, &quiet);
            let fast = sweep_with(Solve::Fast, seed, rig, spot, &quiet);
            for k in 0..2 {
                let n = exact[k].len();
                assert!(n > 100_000, "{n}");
                assert!(exact[k].windows(2).all(|w| w[0].t_us <= w[1].t_us));
                assert!(fast[k].windows(2).all(|w| w[0].t_us <= w[1].t_us));
                let (diff, pixels) = difference(&exact[k], &fast[k]);
                assert!(
                    diff * 100 <= n,
                    "seed {seed} camera {k}: {diff} of {n} differ"
                );
                // A few pixels' trajectories amplify the rounding (a crossing near the input's
                // asymptote): at most one in 200 of the pixels that fire (2-8 of 4,700-8,200).
                let firing = pixel_counts(&exact[k]).iter().filter(|&&c| c > 0).count();
                assert!(
                    pixels * 200 <= firing,
                    "seed {seed} camera {k}: {pixels} of {firing} pixels differ"
                );
                assert!(
                    n.abs_diff(fast[k].len()) * 5000 <= n,
                    "seed {seed} camera {k}: {n} vs {}",
                    fast[k].len()
                );
            }
            let exact = sweep(Solve::Exact, seed, rig, spot);
            let fast = sweep(Solve::Fast, seed, rig, spot);
            for k in 0..2 {
                let n = exact[k].len();
                assert!(
                    n.abs_diff(fast[k].len()) * 2000 <= n,
                    "seed {seed} camera {k}: {n} vs {}",
                    fast[k].len()
                );
            }
        }
    }

    /// Per camera, the events' LED spot centroids: for every 10 ms of the sweep and every LED,
    /// the mean position of the events within 2.5 px of the LED's projection at the interval's
    /// middle (`None` with fewer than 20 events), and the number of such events.
    fn spot_centroids(
        rig: &Rig,
        board: &Board,
        timeline: &Timeline,
        events: &[Vec<Event>; 2],
    ) -> [Vec<(Option<Vector2<f64>>, usize)>; 2] {
        let bin_us = 10_000i64;
        let bins = (timeline.duration_us() as i64 / bin_us + 1) as usize;
        let leds = board.leds().count();
        let to_left = |p: Vector3<f64>| p;
        let to_right = |p: Vector3<f64>| rig.left_to_right(&p);
        let mut out = [Vec::new(), Vec::new()];
        for k in 0..2 {
            let (cam, f) = if k == 0 {
                (&rig.left, &to_left as &dyn Fn(_) -> _)
            } else {
                (&rig.right, &to_right as &dyn Fn(_) -> _)
            };
            let centres: Vec<Vec<_>> = (0..bins)
                .map(|b| {
                    let (pose, _) = timeline.pose_at((b as f64 + 0.5) * bin_us as f64);
                    project_leds(board, &pose, cam, f)
                })
                .collect();
            let mut sums = vec![(Vector2::zeros(), 0usize); bins * leds];
            for e in &events[k] {
                let b = (e.t_us / bin_us) as usize;
                let p = Vector2::new(e.x as f64, e.y as f64);
                for (j, c) in centres[b.min(bins - 1)].iter().enumerate() {
                    if let Some((uv, _)) = c
                        && (p - uv).norm() < 2.5
                    {
                        let s = &mut sums[b.min(bins - 1) * leds + j];
                        s.0 += p;
                        s.1 += 1;
                    }
                }
            }
            out[k] = sums
                .into_iter()
                .map(|(sum, n)| ((n >= 20).then(|| sum / n as f64), n))
                .collect();
        }
        out
    }

    /// Per-pixel event counts of a 128 x 128 camera.
    fn pixel_counts(events: &[Event]) -> Vec<i64> {
        let mut counts = vec![0i64; 128 * 128];
        for e in events {
            counts[e.y as usize * 128 + e.x as usize] += 1;
        }
        counts
    }

    /// The summed absolute difference of two cameras' per-pixel counts over the pixels `keep`
    /// marks, and the first camera's events there.
    fn count_difference(a: &[Event], b: &[Event], keep: &[bool]) -> (u64, u64) {
        let (ca, cb) = (pixel_counts(a), pixel_counts(b));
        let mut diff = 0;
        let mut n = 0;
        for ((x, y), k) in ca.iter().zip(&cb).zip(keep) {
            if *k {
                diff += x.abs_diff(*y);
                n += *x as u64;
            }
        }
        (diff, n)
    }

    /// The default sweep (the fast solver, and the board redrawn during its moves only once
    /// its outline has moved [`BoardSweepConfig::motion_step_px`]) keeps the plain reference's
    /// statistics (the exact solver, the board redrawn at every motion step) over stereo sweeps
    /// of three poses (0.9 s, 70 % of it moving). With the default noise and jitter: per camera
    /// the event counts agree within 0.5 %, the pixels' counts differ by at most 1 % of the
    /// events in all (summed absolute differences: the jitter's random stream shifts at the
    /// first difference), and the LED spots' event centroids, every 10 ms during holds and
    /// moves alike, agree within 0.02 px at the median and 0.2 px at worst. Without noise and
    /// jitter, on the pixels no LED's spot reaches (the board's and the wall's, whose events
    /// the redraws make), the counts agree within 1 % and differ pixel by pixel by at most 2 %
    /// of those events. Measured over these seeds: counts within 0.01 %, pixel differences
    /// 0.2-0.4 %, centroids 0 px at the median and below 0.1 px at worst; on the board and wall
    /// counts within 0.4 % and pixel differences 0.04-0.4 % (with the board redrawn only once
    /// its outline has moved 3 px: counts 1-3 % apart, pixel differences 1.6-3.3 %, and the
    /// check fails).
    #[test]
    fn the_default_sweep_keeps_the_reference_statistics() {
        let rig = catalog::load_rig("paper").expect("rig");
        let board = catalog::load_board("led-board-5x5-marker").expect("board");
        let params = crate::sim::PixelParams::default();
        let quiet = crate::sim::PixelParams {
            noise_hz: 0.0,
            jitter_us: 0.0,
            ..params
        };
        let config = BoardSweepConfig {
            poses: 3,
            hold_s: 0.1,
            move_s: 0.3,
            lead_in_s: 0.01,
            ..BoardSweepConfig::default()
        };
        let reference = BoardSweepConfig {
            motion_step_px: 0.0,
            ..config.clone()
        };
        for seed in [11, 12] {
            let run = |solve: Solve, config: &BoardSweepConfig, params| {
                let mut ev = [Vec::new(), Vec::new()];
                simulate_with(&rig, &board, config, params, seed, solve, &mut |k, e| {
                    ev[k].extend_from_slice(e);
                    Ok(())
                })
                .expect("sim");
                ev
            };
            let exact = run(Solve::Exact, &reference, &params);
            let fast = run(Solve::Fast, &config, &params);
            let exact_quiet = run(Solve::Exact, &reference, &quiet);
            let fast_quiet = run(Solve::Fast, &config, &quiet);
            let poses = sample_poses(&rig, &board, &config, &mut ChaCha8Rng::seed_from_u64(seed))
                .expect("poses");
            let timeline = Timeline {
                poses,
                lead_in_us: config.lead_in_s * 1e6,
                hold_us: config.hold_s * 1e6,
                move_us: config.move_s * 1e6,
            };
            for k in 0..2 {
                let (cam, to_cam): (_, &dyn Fn(Vector3<f64>) -> Vector3<f64>) = if k == 0 {
                    (&rig.left, &|p| p)
                } else {
                    (&rig.right, &|p| rig.left_to_right(&p))
                };
                // The pixels an LED's spot never reaches: farther than 4 px from every LED at
                // every millisecond.
                let mut background = vec![true; 128 * 128];
                for ms in 0..=(timeline.duration_us() / 1000.0) as usize {
                    let (pose, _) = timeline.pose_at(ms as f64 * 1000.0);
                    for (uv, _) in project_leds(&board, &pose, cam, to_cam)
                        .into_iter()
                        .flatten()
                    {
                        let span = |c: f64| {
                            (c - 4.0).floor().max(0.0) as usize
                                ..=((c + 4.0).ceil() as usize).min(127)
                        };
                        for y in span(uv.y) {
                            for x in span(uv.x) {
                                background[y * 128 + x] = false;
                            }
                        }
                    }
                }
                let all = vec![true; 128 * 128];
                let n = exact[k].len();
                assert!(n > 500_000, "{n}");
                let dn = n.abs_diff(fast[k].len()) as f64 / n as f64;
                let (diff, _) = count_difference(&exact[k], &fast[k], &all);
                let pixels = diff as f64 / n as f64;
                assert!(dn <= 0.005, "seed {seed} camera {k}: counts differ by {dn}");
                assert!(
                    pixels <= 0.01,
                    "seed {seed} camera {k}: pixels differ by {pixels}"
                );
                let (diff, nb) = count_difference(&exact_quiet[k], &fast_quiet[k], &background);
                let (_, nbf) = count_difference(&fast_quiet[k], &exact_quiet[k], &background);
                assert!(nb > 2000, "{nb}");
                let (dnb, pixels) = (nb.abs_diff(nbf) as f64 / nb as f64, diff as f64 / nb as f64);
                assert!(
                    dnb <= 0.01,
                    "seed {seed} camera {k}: board and wall {nb} vs {nbf}"
                );
                assert!(
                    pixels <= 0.02,
                    "seed {seed} camera {k}: board and wall pixels differ by {pixels}"
                );
            }
            let (ce, cf) = (
                spot_centroids(&rig, &board, &timeline, &exact),
                spot_centroids(&rig, &board, &timeline, &fast),
            );
            for k in 0..2 {
                let mut d: Vec<f64> = ce[k]
                    .iter()
                    .zip(&cf[k])
                    .filter_map(|((a, _), (b, _))| Some((a.as_ref()? - b.as_ref()?).norm()))
                    .collect();
                assert!(d.len() > 1000, "{}", d.len());
                d.sort_by(f64::total_cmp);
                let (median, worst) = (d[d.len() / 2], d[d.len() - 1]);
                assert!(median <= 0.02, "seed {seed} camera {k}: median {median} px");
                assert!(worst <= 0.2, "seed {seed} camera {k}: worst {worst} px");
            }
        }
    }

    #[test]
    fn the_pattern_period_is_the_common_multiple() {
        assert_eq!(pattern_period_us(&[500.0, 1000.0], 1000), Some(2000.0));
        assert_eq!(pattern_period_us(&[400.0], 1000), Some(5000.0));
        assert_eq!(pattern_period_us(&[300.0], 1000), None);
        assert_eq!(pattern_period_us(&[0.7], 1000), None);
    }

    /// Regression: edge times computed as `k·period` can land a hair below the edge, where the
    /// LED read the old state and skipped a whole half period.
    #[test]
    fn r_led_state_at_edges_is_the_new_state() {
        for hz in [1000.0, 500.0, 400.0, 300.0, 1234.5] {
            let mut t = 0.0;
            for k in 0..2000 {
                let on = led_on(t, hz, 0.5);
                assert_eq!(on, k % 2 == 0, "{hz} Hz, edge {k} at {t}");
                t = next_edge(t, hz, 0.5);
            }
        }
    }
}
