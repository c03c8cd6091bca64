//! The LED-board sweep: a static stereo rig watches an LED board held still at N poses with
//! smooth moves in between. LEDs are small bright discs blurred by the lens (a Gaussian spot
//! whose width combines the lens PSF and the disc's image), blinking as square waves at
//! their configured frequencies; board and background are faintly textured.

use nalgebra::{Rotation3, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::sensor::Sensor;
use super::texture::Texture;
use super::truth::{BoardHold, BoardTruth};
use super::{SimError, Stereo};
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
    /// Lens blur, 1σ in pixels.
    pub psf_sigma_px: f64,
    /// Keep every LED at least this far inside both images, pixels.
    pub margin_px: f64,
    /// Keep neighbouring LEDs at least this far apart in both images, pixels (closer, their
    /// blurred spots merge and no detector can separate them).
    pub min_led_spacing_px: f64,
    /// Step of the board texture while moving, µs.
    pub motion_step_us: f64,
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
        check_range("margin_px", self.margin_px, 0.0, 10_000.0)?;
        check_range("min_led_spacing_px", self.min_led_spacing_px, 0.0, 10_000.0)?;
        check_range("motion_step_us", self.motion_step_us, 1.0, 1e6)
    }
}

/// `v` (named `n`) must be finite and in `[lo, hi]`.
fn check_range(n: &str, v: f64, lo: f64, hi: f64) -> Result<(), String> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(format!(
            "{n} must be a finite number in [{lo}, {hi}], got {v}"
        ))
    }
}

/// `v` (named `n`) must be finite, above 0 and at most `hi`.
fn check_positive(n: &str, v: f64, hi: f64) -> Result<(), String> {
    if v.is_finite() && v > 0.0 && v <= hi {
        Ok(())
    } else {
        Err(format!("{n} must be positive and at most {hi}, got {v}"))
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
            margin_px: 4.0,
            min_led_spacing_px: 6.0,
            motion_step_us: 2000.0,
        }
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

    /// The pose at `t_us`, and whether the board is moving.
    pub fn pose_at(&self, t_us: f64) -> (Pose, bool) {
        let local = t_us - self.lead_in_us;
        if local <= 0.0 {
            return (self.poses[0], false);
        }
        let k = (local / self.period()).floor() as usize;
        if k >= self.poses.len() - 1 {
            return (self.poses[self.poses.len() - 1], false);
        }
        let within = local - k as f64 * self.period();
        if within <= self.hold_us {
            return (self.poses[k], false);
        }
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
    /// Pixels the board covered at the last base update, with a margin.
    region: Vec<u32>,
    in_region: Vec<bool>,
    /// LED spots: per LED, the pixels it lights and their weights.
    spots: Vec<Vec<(u32, f32)>>,
    /// Pixels lit by any LED at the last key time.
    lit: Vec<u32>,
    in_lit: Vec<bool>,
    acc: Vec<f32>,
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
            region: Vec::new(),
            in_region: vec![false; n],
            spots: Vec::new(),
            lit: Vec::new(),
            in_lit: vec![false; n],
            acc: vec![0.0; n],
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
        tex: &Texture,
        config: &BoardSweepConfig,
        changed: &mut Vec<u32>,
    ) {
        let (r, t) = self.pose_in_cam(pose);
        let cam = self.sensor.model;
        // Bounding box of the board's outline (with its margin) in the image.
        let m = board.spacing_m;
        let (w, h) = ((board.cols - 1) as f64 * m, (board.rows - 1) as f64 * m);
        let mut lo = Vector2::new(f64::MAX, f64::MAX);
        let mut hi = Vector2::new(f64::MIN, f64::MIN);
        let steps = 8;
        for i in 0..=steps {
            for (bx, by) in [
                (-m + (w + 2.0 * m) * i as f64 / steps as f64, -m),
                (-m + (w + 2.0 * m) * i as f64 / steps as f64, h + m),
                (-m, -m + (h + 2.0 * m) * i as f64 / steps as f64),
                (w + m, -m + (h + 2.0 * m) * i as f64 / steps as f64),
            ] {
                if let Some(uv) = cam.project(&(r * Vector3::new(bx, by, 0.0) + t)) {
                    lo = lo.inf(&uv);
                    hi = hi.sup(&uv);
                }
            }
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
        let mut next_region = Vec::new();
        for y in y0..=y1 {
            for x in x0..=x1 {
                next_region.push(y * cam.width as u32 + x);
            }
        }
        // Pixels leaving the region fall back to the wall.
        for &idx in &self.region {
            self.in_region[idx as usize] = false;
        }
        for &idx in &next_region {
            self.in_region[idx as usize] = true;
        }
        for &idx in &self.region {
            if !self.in_region[idx as usize] {
                let i = idx as usize;
                if self.base[i] != self.wall[i] {
                    self.base[i] = self.wall[i];
                    changed.push(idx);
                }
            }
        }
        for &idx in &next_region {
            let i = idx as usize;
            let ray = Vector3::from(self.sensor.rays[i]);
            let denom = n.dot(&ray);
            let mut v = self.wall[i];
            if denom.abs() > 1e-9 {
                let lambda = nt / denom;
                if lambda > 0.0 {
                    let b = rt * (ray * lambda - t);
                    if board_contains(board, &b) {
                        v = (config.board_albedo * (1.0 + config.board_texture * tex.at(b.x, b.y)))
                            as f32;
                    }
                }
            }
            if self.base[i] != v {
                self.base[i] = v;
                changed.push(idx);
            }
        }
        self.region = next_region;
    }

    /// Recomputes the LED spots for `pose`.
    fn update_spots(&mut self, board: &Board, pose: &Pose, config: &BoardSweepConfig) {
        let cam = self.sensor.model;
        let (r, t) = self.pose_in_cam(pose);
        self.spots.clear();
        for (_, _, p, _) in board.leds() {
            let pc = r * p + t;
            let mut spot = Vec::new();
            if let Some(uv) = cam.project(&pc) {
                let rho = cam.intrinsics.fx * board.led_radius_m / pc.z;
                let var = config.psf_sigma_px.powi(2) + rho * rho / 4.0;
                let peak = config.led_radiance * rho * rho / (2.0 * var);
                let reach = (3.0 * var.sqrt()).ceil() as i64 + 1;
                let (cx, cy) = (uv.x.round() as i64, uv.y.round() as i64);
                for y in (cy - reach).max(0)..=(cy + reach).min(cam.height as i64 - 1) {
                    for x in (cx - reach).max(0)..=(cx + reach).min(cam.width as i64 - 1) {
                        let d2 = (x as f64 - uv.x).powi(2) + (y as f64 - uv.y).powi(2);
                        let w = peak * (-d2 / (2.0 * var)).exp();
                        // Contributions below 1 % of the spot's peak change no pixel's log
                        // intensity by more than a fraction of a threshold.
                        if w > 1e-2 * peak {
                            spot.push(((y * cam.width as i64 + x) as u32, w as f32));
                        }
                    }
                }
            }
            self.spots.push(spot);
        }
    }

    /// Sets every lit or previously lit pixel's intensity at `t_us` for the LED states `on`.
    fn apply_leds(&mut self, t_us: f64, on: &[bool], extra: &[u32]) {
        let mut touched = std::mem::take(&mut self.lit);
        for &idx in &touched {
            self.in_lit[idx as usize] = false;
        }
        let mut next_lit = Vec::with_capacity(touched.len());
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
        self.lit = next_lit;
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
    params.validate().map_err(SimError::Config)?;
    board.validate().map_err(SimError::Config)?;
    config.validate().map_err(SimError::Config)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses = sample_poses(rig, board, config, &mut rng)?;
    let timeline = Timeline {
        poses,
        lead_in_us: config.lead_in_s * 1e6,
        hold_us: config.hold_s * 1e6,
        move_us: config.move_s * 1e6,
    };
    let board_tex = Texture::new(seed ^ 0xB0A2D, 0.02, 2);
    let wall_tex = Texture::new(seed ^ 0x3A11, 0.15, 3);
    let stereo = Stereo::new(rig, params, seed, config.wall_albedo);
    let mut views: Vec<View> = stereo
        .sensors
        .into_iter()
        .zip([
            (Rotation3::identity(), Vector3::zeros()),
            (rig.extrinsics.r, rig.extrinsics.t),
        ])
        .map(|(s, (r, t))| View::new(s, r, t, &wall_tex, config))
        .collect();
    // Start: wall everywhere, then the board at pose 0.
    let end = timeline.duration_us();
    let (p0, _) = timeline.pose_at(0.0);
    let mut changed = Vec::new();
    let mut out = Vec::new();
    for v in views.iter_mut() {
        v.update_base(board, &p0, &board_tex, config, &mut changed);
        v.update_spots(board, &p0, config);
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
    let mut t = 0.0;
    let mut next_motion = 0.0;
    let mut next_flush = 1000.0;
    let mut on = vec![false; freqs.len()];
    while t < end {
        let (pose, moving) = timeline.pose_at(t);
        let motion_due = t >= next_motion;
        for v in views.iter_mut() {
            changed.clear();
            if moving && motion_due {
                v.update_base(board, &pose, &board_tex, config, &mut changed);
            }
            if moving {
                v.update_spots(board, &pose, config);
            }
            for (o, &hz) in on.iter_mut().zip(&freqs) {
                *o = led_on(t, hz, board.duty);
            }
            v.apply_leds(t, &on, &changed);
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
            next_flush += 1000.0;
        }
        t = next;
    }
    for (k, v) in views.iter_mut().enumerate() {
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
    Ok(BoardTruth {
        rig: rig.to_file(),
        board: *board,
        seed,
        holds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
