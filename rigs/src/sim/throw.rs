//! The ball throw: a sphere launched from about 6 m at the hovering vehicle, in ballistic
//! flight with optional quadratic drag, against a static textured wall; optionally the vehicle
//! jitters in its hover, which makes the background produce events too.
//!
//! Frames: the world is the body frame at rest (the body frame is the left camera's unless the
//! rig says otherwise); gravity is the rig's, expressed in the body frame.

use nalgebra::{Rotation3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::sensor::Sensor;
use super::texture::Texture;
use super::truth::{BallSample, ThrowTruth};
use super::{PixelParams, SimError, Stereo, check_positive, check_range};
use crate::rig::Rig;

/// Where the throw is aimed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Aim {
    /// Closest approach drawn in `[0, 0.6·r_safe]`: the ball enters the safety sphere.
    Hit,
    /// Closest approach drawn in `[1.8·r_safe, 4·r_safe]`.
    Miss,
    /// This closest approach of the ball's centre to the body origin, metres.
    MissDistance(f64),
}

/// Small sinusoidal motion of a hovering vehicle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoverJitter {
    /// Translation amplitude per axis, metres.
    pub translation_m: f64,
    /// Rotation amplitude per axis, degrees.
    pub rotation_deg: f64,
    /// Frequencies are drawn in this range, Hz.
    pub freq_hz: (f64, f64),
}

impl Default for HoverJitter {
    fn default() -> Self {
        HoverJitter {
            translation_m: 0.005,
            rotation_deg: 0.3,
            freq_hz: (1.0, 4.0),
        }
    }
}

/// How the throw is made and drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct ThrowConfig {
    /// Where it goes.
    pub aim: Aim,
    /// Ball radius, metres.
    pub ball_radius_m: f64,
    /// Ball albedo (the wall's mean is `wall_albedo`).
    pub ball_albedo: f64,
    /// Wall albedo.
    pub wall_albedo: f64,
    /// Wall texture contrast (relative).
    pub wall_texture: f64,
    /// Distance of the wall behind the thrower, metres.
    pub wall_distance_m: f64,
    /// Launch distance range, metres.
    pub launch_distance_m: (f64, f64),
    /// Launch speed range, m/s.
    pub speed_mps: (f64, f64),
    /// Quadratic drag `k` in `a = g − k·|v|·v`, 1/m (a 10 cm, 60 g ball: about 0.04).
    pub drag_per_m: f64,
    /// Seconds before the launch.
    pub lead_in_s: f64,
    /// Seconds simulated after the closest approach.
    pub after_s: f64,
    /// Seconds simulated after the ball enters the safety sphere (nothing later can make a
    /// warning earlier, and the ball then soon fills the view).
    pub after_entry_s: f64,
    /// Hover jitter of the vehicle, if any.
    pub hover_jitter: Option<HoverJitter>,
    /// Lens blur, 1σ in pixels.
    pub psf_sigma_px: f64,
    /// Bounds of the adaptive step near the ball, µs.
    pub step_us: (f64, f64),
    /// Step of the background while the vehicle jitters, µs.
    pub background_step_us: f64,
}

impl ThrowConfig {
    /// Checks every value for range and finiteness (the message names the option), so a
    /// throw cannot succeed on nonsense (a NaN drag gives a NaN closest approach).
    pub fn validate(&self) -> Result<(), String> {
        check_positive("ball radius (m)", self.ball_radius_m, 10.0)?;
        check_range("drag (1/m)", self.drag_per_m, 0.0, 10.0)?;
        let (a, b) = self.speed_mps;
        if !(a.is_finite() && b.is_finite() && a > 0.0 && a <= b && b <= 1000.0) {
            return Err(format!(
                "speed_mps: want 0 < low <= high <= 1000 m/s, got [{a}, {b}]"
            ));
        }
        let (a, b) = self.launch_distance_m;
        if !(a.is_finite() && b.is_finite() && a > 0.0 && a <= b && b <= 1000.0) {
            return Err(format!(
                "launch_distance_m: want 0 < near <= far <= 1000 m, got [{a}, {b}]"
            ));
        }
        if let Aim::MissDistance(d) = self.aim {
            check_range("miss distance (m)", d, 0.0, 1000.0)?;
        }
        for (n, v) in [
            ("ball_albedo", self.ball_albedo),
            ("wall_albedo", self.wall_albedo),
            ("wall_texture", self.wall_texture),
        ] {
            check_range(n, v, 0.0, 1000.0)?;
        }
        check_positive("wall_distance_m", self.wall_distance_m, 1000.0)?;
        check_range("lead_in_s", self.lead_in_s, 0.0, 3600.0)?;
        check_range("after_s", self.after_s, 0.0, 3600.0)?;
        check_range("after_entry_s", self.after_entry_s, 0.0, 3600.0)?;
        check_range("psf_sigma_px", self.psf_sigma_px, 0.0, 100.0)?;
        let (a, b) = self.step_us;
        if !(a.is_finite() && b.is_finite() && a >= 1.0 && a <= b && b <= 1e6) {
            return Err(format!(
                "step_us: want 1 <= low <= high <= 1e6 µs, got [{a}, {b}]"
            ));
        }
        check_range("background_step_us", self.background_step_us, 1.0, 1e6)
    }
}

impl Default for ThrowConfig {
    fn default() -> Self {
        ThrowConfig {
            aim: Aim::Hit,
            ball_radius_m: 0.05,
            ball_albedo: 0.9,
            wall_albedo: 0.4,
            wall_texture: 0.3,
            wall_distance_m: 9.0,
            launch_distance_m: (5.5, 6.5),
            speed_mps: (8.0, 12.0),
            drag_per_m: 0.0,
            lead_in_s: 0.1,
            after_s: 0.05,
            after_entry_s: 0.02,
            hover_jitter: None,
            psf_sigma_px: 0.6,
            step_us: (20.0, 1000.0),
            background_step_us: 5000.0,
        }
    }
}

/// The ball's flight, sampled finely for interpolation.
#[derive(Clone, Debug)]
pub struct Flight {
    /// Launch time, µs.
    pub launch_us: f64,
    /// Sample spacing, µs.
    pub dt_us: f64,
    /// Positions and velocities (body frame) at `launch + k·dt`.
    pub samples: Vec<(Vector3<f64>, Vector3<f64>)>,
}

impl Flight {
    /// Integrates from `p0, v0` (RK4) for `duration_s`.
    pub fn integrate(
        p0: Vector3<f64>,
        v0: Vector3<f64>,
        g: Vector3<f64>,
        k: f64,
        launch_us: f64,
        duration_s: f64,
    ) -> Self {
        let dt = 1e-4;
        let acc = |v: &Vector3<f64>| g - k * v.norm() * v;
        let n = (duration_s / dt).ceil() as usize + 1;
        let mut samples = Vec::with_capacity(n);
        let (mut p, mut v) = (p0, v0);
        samples.push((p, v));
        for _ in 1..n {
            let (k1p, k1v) = (v, acc(&v));
            let (k2p, k2v) = (v + k1v * (dt / 2.0), acc(&(v + k1v * (dt / 2.0))));
            let (k3p, k3v) = (v + k2v * (dt / 2.0), acc(&(v + k2v * (dt / 2.0))));
            let (k4p, k4v) = (v + k3v * dt, acc(&(v + k3v * dt)));
            p += (k1p + 2.0 * k2p + 2.0 * k3p + k4p) * (dt / 6.0);
            v += (k1v + 2.0 * k2v + 2.0 * k3v + k4v) * (dt / 6.0);
            samples.push((p, v));
        }
        Flight {
            launch_us,
            dt_us: dt * 1e6,
            samples,
        }
    }

    /// Flight time covered, µs after launch.
    pub fn span_us(&self) -> f64 {
        (self.samples.len() - 1) as f64 * self.dt_us
    }

    /// Position and velocity at `t_us` (cubic Hermite between samples; held before launch).
    pub fn at(&self, t_us: f64) -> (Vector3<f64>, Vector3<f64>) {
        let s = ((t_us - self.launch_us) / self.dt_us).max(0.0);
        let i = (s.floor() as usize).min(self.samples.len() - 2);
        let u = (s - i as f64).clamp(0.0, 1.0);
        let h = self.dt_us * 1e-6;
        let ((p0, v0), (p1, v1)) = (self.samples[i], self.samples[i + 1]);
        let (u2, u3) = (u * u, u * u * u);
        let p = p0 * (2.0 * u3 - 3.0 * u2 + 1.0)
            + v0 * h * (u3 - 2.0 * u2 + u)
            + p1 * (-2.0 * u3 + 3.0 * u2)
            + v1 * h * (u3 - u2);
        let v = v0 + (v1 - v0) * u;
        (p, v)
    }

    /// Closest approach to the origin: (distance, time µs).
    pub fn closest_approach(&self) -> (f64, f64) {
        let (k, _) =
            self.samples
                .iter()
                .enumerate()
                .fold((0, f64::MAX), |(bk, bd), (k, (p, _))| {
                    if p.norm() < bd {
                        (k, p.norm())
                    } else {
                        (bk, bd)
                    }
                });
        // Refine by ternary search around the best sample.
        let t_of = |k: usize| self.launch_us + k as f64 * self.dt_us;
        let (mut a, mut b) = (
            t_of(k.saturating_sub(1)),
            t_of((k + 1).min(self.samples.len() - 1)),
        );
        for _ in 0..60 {
            let (m1, m2) = (a + (b - a) / 3.0, b - (b - a) / 3.0);
            if self.at(m1).0.norm() < self.at(m2).0.norm() {
                b = m2;
            } else {
                a = m1;
            }
        }
        let t = (a + b) / 2.0;
        (self.at(t).0.norm(), t)
    }

    /// The first time the centre comes within `r` of the origin, µs.
    pub fn first_within(&self, r: f64) -> Option<f64> {
        let k = self.samples.iter().position(|(p, _)| p.norm() <= r)?;
        if k == 0 {
            return Some(self.launch_us);
        }
        let (mut a, mut b) = (
            self.launch_us + (k - 1) as f64 * self.dt_us,
            self.launch_us + k as f64 * self.dt_us,
        );
        for _ in 0..50 {
            let m = (a + b) / 2.0;
            if self.at(m).0.norm() <= r {
                b = m;
            } else {
                a = m;
            }
        }
        Some(b)
    }
}

/// Solves for a launch velocity from `p0` at about `speed` that passes through `target`.
fn aim_through(
    p0: Vector3<f64>,
    target: Vector3<f64>,
    speed: f64,
    g: Vector3<f64>,
    k: f64,
) -> Vector3<f64> {
    let d = target - p0;
    // Ballistic: v0(T) = d/T − g·T/2; find T with |v0| = speed (|v0| falls with T here).
    let v_of = |t: f64| d / t - g * (t / 2.0);
    let (mut lo, mut hi) = (0.05, 3.0);
    for _ in 0..80 {
        let m = (lo + hi) / 2.0;
        if v_of(m).norm() > speed {
            lo = m;
        } else {
            hi = m;
        }
    }
    let t = (lo + hi) / 2.0;
    let mut v0 = v_of(t);
    if k > 0.0 {
        // Shooting with drag: correct v0 by the miss at time t.
        for _ in 0..8 {
            let f = Flight::integrate(p0, v0, g, k, 0.0, t + 0.01);
            let (p, _) = f.at(t * 1e6);
            v0 += (target - p) / t;
        }
    }
    v0
}

/// Per-camera rendering state.
struct View {
    sensor: Sensor,
    /// Unit viewing rays per pixel.
    units: Vec<Vector3<f64>>,
    background: Vec<f32>,
    region: Vec<u32>,
    in_region: Vec<bool>,
    /// Body → this camera at rest: `X_cam = R X_body + T`.
    r: Rotation3<f64>,
    t: Vector3<f64>,
    last_uv: Option<(Vector2<f64>, f64)>,
    last_step_us: f64,
}

/// The vehicle's pose at `t_us`: `X_world = R X_body + T`.
#[derive(Clone, Copy, Debug)]
struct Jitter {
    amp_t: Vector3<f64>,
    amp_r: Vector3<f64>,
    freq: [f64; 6],
    phase: [f64; 6],
}

impl Jitter {
    fn pose(&self, t_us: f64) -> (Rotation3<f64>, Vector3<f64>) {
        let t = t_us * 1e-6;
        let s = |i: usize| libm::sin(2.0 * std::f64::consts::PI * self.freq[i] * t + self.phase[i]);
        let tr = Vector3::new(
            self.amp_t.x * s(0),
            self.amp_t.y * s(1),
            self.amp_t.z * s(2),
        );
        let rot = Rotation3::from_euler_angles(
            self.amp_r.x * s(3),
            self.amp_r.y * s(4),
            self.amp_r.z * s(5),
        );
        (rot, tr)
    }
}

fn wall_at(ray_world: &Vector3<f64>, origin: &Vector3<f64>, tex: &Texture, c: &ThrowConfig) -> f32 {
    let dz = ray_world.z;
    let v = if dz > 1e-6 {
        let l = (c.wall_distance_m - origin.z) / dz;
        let p = origin + ray_world * l;
        c.wall_albedo * (1.0 + c.wall_texture * tex.at(p.x, p.y))
    } else {
        c.wall_albedo
    };
    v.max(0.0) as f32
}

impl View {
    /// Camera pose in the world at `t_us`: `X_cam = R X_world + T`.
    fn cam_from_world(&self, jitter: Option<&Jitter>, t_us: f64) -> (Rotation3<f64>, Vector3<f64>) {
        match jitter {
            None => (self.r, self.t),
            Some(j) => {
                let (rj, tj) = j.pose(t_us);
                // X_body = Rjᵀ (X_world − Tj); X_cam = R X_body + T.
                let r = self.r * rj.inverse();
                (r, self.t - r * tj)
            }
        }
    }

    fn render_background(
        &mut self,
        jitter: Option<&Jitter>,
        t_us: f64,
        tex: &Texture,
        c: &ThrowConfig,
    ) {
        let (r, t) = self.cam_from_world(jitter, t_us);
        let rinv = r.inverse();
        let origin = -(rinv * t);
        for (b, ray) in self.background.iter_mut().zip(&self.sensor.rays) {
            let rw = rinv * Vector3::from(*ray);
            *b = wall_at(&rw, &origin, tex, c);
        }
    }
}

/// Runs a throw, handing each camera's events to `sink(camera_index, events)`. Returns the
/// truth.
pub fn simulate(
    rig: &Rig,
    config: &ThrowConfig,
    params: &PixelParams,
    seed: u64,
    sink: &mut super::EventSink<'_>,
) -> Result<ThrowTruth, SimError> {
    params.validate().map_err(SimError::Config)?;
    config.validate().map_err(SimError::Config)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let r_safe = rig.safety_radius_m;
    let miss = match config.aim {
        Aim::Hit => rng.random_range(0.0..=0.6 * r_safe),
        Aim::Miss => rng.random_range(1.8 * r_safe..=4.0 * r_safe),
        Aim::MissDistance(d) if d >= 0.0 && d.is_finite() => d,
        Aim::MissDistance(d) => {
            return Err(SimError::Config(format!(
                "miss distance must be >= 0, got {d}"
            )));
        }
    };
    let g = rig.body_in_left.0.inverse() * rig.gravity_left_mps2;
    let k = config.drag_per_m;
    let z0 = rng.random_range(config.launch_distance_m.0..=config.launch_distance_m.1);
    let p0 = Vector3::new(
        rng.random_range(-0.5..=0.5),
        rng.random_range(-0.2..=0.4),
        z0,
    );
    let speed = rng.random_range(config.speed_mps.0..=config.speed_mps.1);
    // Miss direction: perpendicular to the approach, at a random angle.
    let approach = (-p0).normalize();
    let a = approach.cross(&Vector3::y()).normalize();
    let b = approach.cross(&a).normalize();
    let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let dir = a * libm::cos(phi) + b * libm::sin(phi);
    let launch_us = config.lead_in_s * 1e6;
    let mut aim_d = miss;
    // Long enough for the slowest throw to pass the vehicle.
    let flight_s = 1.5 * z0 / config.speed_mps.0 + 0.3;
    let mut v0 = aim_through(p0, dir * aim_d, speed, g, k);
    for _ in 0..6 {
        let f = Flight::integrate(p0, v0, g, k, launch_us, flight_s);
        let (d, _) = f.closest_approach();
        if miss < 1e-3 || d < 1e-9 {
            break;
        }
        aim_d *= miss / d;
        v0 = aim_through(p0, dir * aim_d, speed, g, k);
    }
    let flight = Flight::integrate(p0, v0, g, k, launch_us, flight_s);
    let (closest, t_closest) = flight.closest_approach();
    let entry = flight.first_within(r_safe);
    // Stop after the closest approach, shortly after entering the safety sphere, or once the
    // ball is about to fill the view (nothing after that can inform a warning).
    let mut end_us = (t_closest + config.after_s * 1e6).min(launch_us + flight.span_us());
    if let Some(e) = entry {
        end_us = end_us.min(e + config.after_entry_s * 1e6);
    }
    let body_to_left = |p: &Vector3<f64>| rig.body_to_left(p);
    let mut t = launch_us;
    while t < end_us {
        if body_to_left(&flight.at(t).0).z < 0.25 + config.ball_radius_m {
            end_us = t;
            break;
        }
        t += 1000.0;
    }

    let jitter = config.hover_jitter.map(|j| {
        let mut f = [0.0; 6];
        let mut ph = [0.0; 6];
        for i in 0..6 {
            f[i] = rng.random_range(j.freq_hz.0..=j.freq_hz.1.max(j.freq_hz.0));
            ph[i] = rng.random_range(0.0..std::f64::consts::TAU);
        }
        Jitter {
            amp_t: Vector3::repeat(j.translation_m),
            amp_r: Vector3::repeat(j.rotation_deg.to_radians()),
            freq: f,
            phase: ph,
        }
    });
    let tex = Texture::new(seed ^ 0x7A11, 0.25, 4);
    let stereo = Stereo::new(rig, params, seed, config.wall_albedo);
    let (rb, tb) = rig.body_in_left;
    let cams = [
        (rb, tb),
        (
            rig.extrinsics.r * rb,
            rig.extrinsics.r * tb + rig.extrinsics.t,
        ),
    ];
    let mut views: Vec<View> = stereo
        .sensors
        .into_iter()
        .zip(cams)
        .map(|(sensor, (r, t))| {
            let n = sensor.len();
            let units = sensor
                .rays
                .iter()
                .map(|r| Vector3::from(*r).normalize())
                .collect();
            View {
                units,
                background: vec![0.0; n],
                region: Vec::new(),
                in_region: vec![false; n],
                sensor,
                r,
                t,
                last_uv: None,
                last_step_us: 0.0,
            }
        })
        .collect();
    for v in views.iter_mut() {
        v.render_background(jitter.as_ref(), 0.0, &tex, config);
        for i in 0..v.sensor.len() {
            let b = v.background[i] as f64;
            v.sensor.reset_intensity(i, b, 0.0);
        }
    }

    let mut out = Vec::new();
    let mut t = 0.0;
    let mut next_bg = config.background_step_us;
    let mut next_flush = 1000.0;
    let mut next_region = Vec::new();
    let (mut steps, mut region_px) = (0u64, 0u64);
    while t < end_us {
        steps += 1;
        let bg_due = jitter.is_some() && t >= next_bg;
        let (ball_world, _) = flight.at(t);
        let mut dt = config.step_us.1;
        for v in views.iter_mut() {
            if bg_due {
                v.render_background(jitter.as_ref(), t, &tex, config);
            }
            let (r, tr) = v.cam_from_world(jitter.as_ref(), t);
            let c = r * ball_world + tr;
            let cam = v.sensor.model;
            next_region.clear();
            let mut uv_now = None;
            if c.z > config.ball_radius_m + 0.01 && t >= launch_us - 1.0 {
                if let Some(uv) = cam.project(&c) {
                    let rad_px = cam.intrinsics.fx.max(cam.intrinsics.fy) * config.ball_radius_m
                        / (c.z - config.ball_radius_m);
                    let reach = rad_px * 1.3 + 3.0;
                    let (x0, x1) = (
                        (uv.x - reach).floor().max(0.0),
                        (uv.x + reach).ceil().min(cam.width as f64 - 1.0),
                    );
                    let (y0, y1) = (
                        (uv.y - reach).floor().max(0.0),
                        (uv.y + reach).ceil().min(cam.height as f64 - 1.0),
                    );
                    if x0 <= x1 && y0 <= y1 {
                        for y in y0 as u32..=y1 as u32 {
                            for x in x0 as u32..=x1 as u32 {
                                next_region.push(y * cam.width as u32 + x);
                            }
                        }
                    }
                    uv_now = Some((uv, rad_px));
                }
            }
            for &idx in &v.region {
                v.in_region[idx as usize] = false;
            }
            for &idx in &next_region {
                v.in_region[idx as usize] = true;
            }
            let w_scale =
                (1.0 + 4.0 * config.psf_sigma_px * config.psf_sigma_px).sqrt() / cam.intrinsics.fx;
            let c_norm2 = c.norm_squared();
            let width = cam.width as u32;
            // Pixels well inside or well outside the silhouette now and at the last step keep
            // their value: only the band around the moving edge needs the exact coverage.
            let skip = |idx: u32| -> bool {
                let (Some((uv, r)), Some((luv, lr))) = (uv_now, v.last_uv) else {
                    return false;
                };
                if bg_due {
                    return false;
                }
                let p = Vector2::new((idx % width) as f64, (idx / width) as f64);
                let (dn, dp) = ((p - uv).norm() - r, (p - luv).norm() - lr);
                let band = 2.0 + 0.2 * r.max(lr);
                (dn < -band && dp < -band) || (dn > band && dp > band)
            };
            region_px += next_region.len() as u64;
            for &idx in &next_region {
                if skip(idx) {
                    continue;
                }
                let i = idx as usize;
                let s = c.dot(&v.units[i]);
                let mut val = v.background[i] as f64;
                if s > 0.0 {
                    let d = (c_norm2 - s * s).max(0.0).sqrt();
                    let w = s * w_scale;
                    let cov = (0.5 - (d - config.ball_radius_m) / w).clamp(0.0, 1.0);
                    val = cov * config.ball_albedo + (1.0 - cov) * val;
                }
                v.sensor.set_intensity(i, t, val);
            }
            // Pixels the ball left, and the whole background while jittering.
            if bg_due {
                for i in 0..v.sensor.len() {
                    if !v.in_region[i] {
                        let b = v.background[i] as f64;
                        v.sensor.set_intensity(i, t, b);
                    }
                }
            } else {
                for &idx in &v.region {
                    let i = idx as usize;
                    if !v.in_region[i] {
                        let b = v.background[i] as f64;
                        v.sensor.set_intensity(i, t, b);
                    }
                }
            }
            std::mem::swap(&mut v.region, &mut next_region);
            // Adaptive step: the ball's image moves at most ~0.25 px per step.
            if let (Some((uv, rp)), Some((luv, lrp))) = (uv_now, v.last_uv)
                && v.last_step_us > 0.0
            {
                let per_us = ((uv - luv).norm() + (rp - lrp).abs()) / v.last_step_us;
                if per_us > 0.0 {
                    dt = dt.min(0.25 / per_us);
                }
            }
            v.last_uv = uv_now;
        }
        if bg_due {
            next_bg = t + config.background_step_us;
        }
        dt = dt.clamp(config.step_us.0, config.step_us.1);
        if t < launch_us && t + dt > launch_us {
            dt = launch_us - t;
        }
        let next = (t + dt).min(end_us);
        while next_flush <= next {
            for (k, v) in views.iter_mut().enumerate() {
                v.sensor.flush(next_flush, &mut out);
                sink(k, &out)?;
            }
            next_flush += 1000.0;
        }
        for v in views.iter_mut() {
            v.last_step_us = next - t;
        }
        t = next;
    }
    for (k, v) in views.iter_mut().enumerate() {
        v.sensor.flush(end_us, &mut out);
        sink(k, &out)?;
    }
    tracing::debug!(steps, region_px, end_us, "throw simulated");
    let trajectory = (0..)
        .map(|k| launch_us + k as f64 * 1000.0)
        .take_while(|&t| t <= end_us)
        .map(|t| {
            let (p, v) = flight.at(t);
            BallSample {
                t_us: t.round() as i64,
                p_m: [p.x, p.y, p.z],
                v_mps: [v.x, v.y, v.z],
            }
        })
        .collect();
    Ok(ThrowTruth {
        rig: rig.to_file(),
        seed,
        ball_radius_m: config.ball_radius_m,
        launch_us: launch_us.round() as i64,
        launch_speed_mps: v0.norm(),
        aimed_miss_distance_m: miss,
        closest_approach_m: closest,
        closest_approach_us: t_closest.round() as i64,
        enters_safety_sphere: entry.is_some(),
        safety_entry_us: entry.map(|t| t.round() as i64),
        safety_radius_m: r_safe,
        drag_per_m: k,
        trajectory,
    })
}

/// The ranges rigs are drawn from for evaluation on rigs evade was not tuned on: two
/// DVS-sized cameras with their own lenses, a roughly parallel pair.
#[derive(Clone, Debug, PartialEq)]
pub struct RigRanges {
    /// Focal length, px (both axes, each camera drawn separately).
    pub focal_px: (f64, f64),
    /// Radial distortion `k1`.
    pub k1: (f64, f64),
    /// Radial distortion `k2`.
    pub k2: (f64, f64),
    /// Tangential distortion `p1`, `p2`: within ± this.
    pub tangential: f64,
    /// Principal point: the array's centre ± this, px.
    pub principal_px: f64,
    /// Relative rotation of the right camera: up to this angle about a random axis, degrees.
    pub rotation_deg: f64,
    /// Baseline, m.
    pub baseline_m: (f64, f64),
}

impl Default for RigRanges {
    /// The ranges of the collision-predictor issue's independent simulator.
    fn default() -> Self {
        RigRanges {
            focal_px: (110.0, 160.0),
            k1: (-0.35, 0.05),
            k2: (-0.05, 0.15),
            tangential: 0.002,
            principal_px: 6.0,
            rotation_deg: 2.0,
            baseline_m: (0.10, 0.14),
        }
    }
}

/// A rig drawn from `ranges` (seeded): `base`'s sensors, body frame, gravity and safety
/// radius with new lenses and extrinsics.
pub fn random_rig(base: &Rig, ranges: &RigRanges, seed: u64) -> Rig {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5249_4753);
    let mut rig = base.clone();
    rig.name = format!("random-{seed}");
    for cam in [&mut rig.left, &mut rig.right] {
        let f = rng.random_range(ranges.focal_px.0..=ranges.focal_px.1);
        // The two axes of one lens differ by a fraction of a percent.
        let fy = f * (1.0 + rng.random_range(-0.005..=0.005));
        let c = |n: u16| (f64::from(n) - 1.0) / 2.0;
        let pp = ranges.principal_px;
        cam.intrinsics.fx = f;
        cam.intrinsics.fy = fy;
        cam.intrinsics.cx = c(cam.width) + rng.random_range(-pp..=pp);
        cam.intrinsics.cy = c(cam.height) + rng.random_range(-pp..=pp);
        cam.distortion.k1 = rng.random_range(ranges.k1.0..=ranges.k1.1);
        cam.distortion.k2 = rng.random_range(ranges.k2.0..=ranges.k2.1);
        cam.distortion.p1 = rng.random_range(-ranges.tangential..=ranges.tangential);
        cam.distortion.p2 = rng.random_range(-ranges.tangential..=ranges.tangential);
        cam.distortion.k3 = 0.0;
    }
    let axis = loop {
        let a = Vector3::new(
            rng.random_range(-1.0..=1.0),
            rng.random_range(-1.0..=1.0),
            rng.random_range(-1.0..=1.0),
        );
        if a.norm() > 0.1 && a.norm() <= 1.0 {
            break a.normalize();
        }
    };
    let angle = rng.random_range(0.0..=ranges.rotation_deg).to_radians();
    let r = Rotation3::from_scaled_axis(axis * angle);
    let b = rng.random_range(ranges.baseline_m.0..=ranges.baseline_m.1);
    // X_right = R X_left + T with the right camera's centre at +b along the left's x axis.
    rig.extrinsics.r = r;
    rig.extrinsics.t = -(r * Vector3::new(b, 0.0, 0.0));
    rig
}

/// How throws vary beyond their aim: ball size, launch speed and whether the vehicle hovers.
#[derive(Clone, Debug, PartialEq)]
pub struct ThrowVariation {
    /// Ball diameter, m.
    pub diameter_m: (f64, f64),
    /// Launch speed, m/s.
    pub speed_mps: (f64, f64),
    /// Probability that the vehicle hovers (jitters) rather than stands still.
    pub hover_probability: f64,
}

impl Default for ThrowVariation {
    /// Balls of 3-12 cm at 6-15 m/s, the vehicle hovering half the time.
    fn default() -> Self {
        ThrowVariation {
            diameter_m: (0.03, 0.12),
            speed_mps: (6.0, 15.0),
            hover_probability: 0.5,
        }
    }
}

impl ThrowVariation {
    /// `base` with this throw's ball size, speed and hover (seeded).
    pub fn apply(&self, base: &ThrowConfig, seed: u64) -> ThrowConfig {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5448_524F);
        let d = rng.random_range(self.diameter_m.0..=self.diameter_m.1);
        let s = rng.random_range(self.speed_mps.0..=self.speed_mps.1);
        let hover = rng.random_bool(self.hover_probability.clamp(0.0, 1.0));
        ThrowConfig {
            ball_radius_m: d / 2.0,
            speed_mps: (s, s),
            hover_jitter: hover.then(HoverJitter::default).or(base.hover_jitter),
            ..base.clone()
        }
    }
}

#[cfg(test)]
mod variation_tests {
    use super::*;

    #[test]
    fn random_rigs_stay_in_their_ranges_and_rectify_as_a_left_right_pair() {
        let ranges = RigRanges::default();
        for seed in 0..200 {
            let rig = random_rig(&Rig::paper(), &ranges, seed);
            for cam in [&rig.left, &rig.right] {
                let i = cam.intrinsics;
                assert!((109.0..=161.0).contains(&i.fx) && (57.5..=69.5).contains(&i.cx));
                let d = cam.distortion;
                assert!((-0.35..=0.05).contains(&d.k1) && (-0.05..=0.15).contains(&d.k2));
                assert!(d.p1.abs() <= 0.002 && d.p2.abs() <= 0.002);
            }
            let b = rig.extrinsics.baseline_m();
            assert!((0.0999..=0.1401).contains(&b), "{b}");
            assert!(rig.extrinsics.r.angle().to_degrees() <= 2.0 + 1e-9);
            // The right camera's centre is at +b along the left camera's x axis.
            let centre = -(rig.extrinsics.r.inverse() * rig.extrinsics.t);
            assert!((centre - Vector3::new(b, 0.0, 0.0)).norm() < 1e-9);
        }
        assert_ne!(
            random_rig(&Rig::paper(), &ranges, 1),
            random_rig(&Rig::paper(), &ranges, 2)
        );
    }

    #[test]
    fn varied_throws_stay_in_their_ranges() {
        let v = ThrowVariation::default();
        let mut hovering = 0;
        for seed in 0..200 {
            let c = v.apply(&ThrowConfig::default(), seed);
            assert!((0.015..=0.06).contains(&c.ball_radius_m));
            assert!((6.0..=15.0).contains(&c.speed_mps.0) && c.speed_mps.0 == c.speed_mps.1);
            hovering += usize::from(c.hover_jitter.is_some());
        }
        assert!((60..=140).contains(&hovering), "{hovering}");
    }
}
