//! The mixed-state EKF of section V-D: state `[d, Zdot, x, Xdot, y, Ydot]` (eq. 9) with the
//! disparity and the image position (relative to the rectified principal point) in pixels and
//! the velocity in metres per second in the rectified left camera frame, the ballistic dynamics
//! of eq. 8 through the pinhole model of eq. 10 (eq. 11, with gravity a full vector in the
//! rectified frame instead of the paper's `[0, 0, g]`), discretised with Euler steps of at most
//! `max_step_us` and their closed-form Jacobian, measurements `[d, x, y]` (eq. 12).
//!
//! - Initialisation: linear least squares on the first `init_measurements` measurements
//!   (the paper: four), fitting `P(t) = P0 + V t + g t^2 / 2` to their triangulated points,
//!   made robust in two ways:
//!   - consensus: before the fit, each collected disparity is compared with the median of the
//!     collected ones (normalised by its own and the median's variance, χ² 1 dof against
//!     `init_gate_chi2`); the worst outlier is dropped and another measurement collected
//!     instead, so wrong SAE matches cannot start the track;
//!   - a prior: the fitted velocity is fused (as information) with a zero-mean prior of
//!     `velocity_prior_mps` per axis, a thrown object's velocity. Over a few milliseconds the
//!     slope along the optical axis is known to hundreds of m/s; with the prior the first
//!     state is near rest along it, with a covariance that still contains the truth, and the
//!     filter learns the velocity from the measurements that follow. The position at the last
//!     measurement is the line's value there with the fused velocity, and its covariance (with
//!     the position-velocity cross terms) follows from the fit.
//! - Measurement errors that persist: beside eq. 9's six states the filter carries three
//!   more, the persistent parts `b = [b_d, b_x, b_y]` of the measurement errors, each a
//!   first-order Gauss-Markov process (`ḃ = −b/τ + w`, stationary σ `bias_d_px`,
//!   `bias_uv_radii` of the last measured image radius; discretised exactly, `b ← e^{−Δt/τ} b`, variance added `σ²(1 − e^{−2Δt/τ})`),
//!   and the measurement model is eq. 12 of the state a lag earlier plus them:
//!   `z = H x(t − ℓ) + b + v ≈ H x − ℓ H ẋ + b + v` (`ℓ` = `lag_d_us`, `lag_uv_us` per row; `v`
//!   white, `sigma_d_px`, `sigma_uv_px`). With both at 0 it is the paper's filter. The
//!   initialisation's estimate contains the persistent error of its measurements, so the
//!   first state starts correlated with `b` (`cov(x, b) = −σ_b²` on the measured rows).
//! - Each update is gated by the normalised innovation squared (χ², 3 dof, `gate_chi2`); a
//!   rejected measurement leaves the prediction as it is.
//! - Joseph-form covariance update, symmetrised, checked positive definite by Cholesky.
//! - Divergence (too many rejections in a row, a non-positive disparity, a non-finite state,
//!   a covariance that is not positive definite) resets the track: it reinitialises from new
//!   measurements.

use nalgebra::{Matrix3, Matrix6, SMatrix, SVector, Vector3, Vector6};

use crate::config::EkfConfig;

/// State indices of eq. 9, `x = [d, Ż, x_com, Ẋ, y_com, Ẏ]ᵀ`: the disparity.
pub const D: usize = 0;
/// `Zdot`.
pub const VZ: usize = 1;
/// `x` (column relative to the principal point).
pub const X: usize = 2;
/// `Xdot`.
pub const VX: usize = 3;
/// `y` (row relative to the principal point).
pub const Y: usize = 4;
/// `Ydot`.
pub const VY: usize = 5;
/// The persistent errors of the measured disparity, column and row (private states).
const BD: usize = 6;
const BX: usize = 7;
const BY: usize = 8;
/// Eq. 9's states and the three persistent measurement errors.
const N: usize = 9;
type State = SVector<f64, N>;
type Cov = SMatrix<f64, N, N>;

/// A measurement at a time, eq. 12: `z = h(x) = [x₁, x₃, x₅]ᵀ = [d, x, y]ᵀ`; `x`, `y`
/// relative to the principal point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    /// Time, µs.
    pub t_us: i64,
    /// Disparity, px.
    pub d: f64,
    /// Column relative to the principal point, px.
    pub x: f64,
    /// Row relative to the principal point, px.
    pub y: f64,
    /// The measured object's image radius, px: the persistent part of the position's error
    /// is a fraction of it (`bias_uv_radii`).
    pub radius_px: f64,
}

/// What an update did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Update {
    /// Collecting measurements for the initialisation.
    Collecting(usize),
    /// The filter was initialised from the collected measurements.
    Initialised,
    /// The measurement was accepted (normalised innovation squared given).
    Accepted(f64),
    /// The measurement failed the gate; the prediction stands.
    Rejected(f64),
    /// The filter diverged and was reset (why).
    Reset(&'static str),
}

/// The filter.
#[derive(Clone, Debug)]
pub struct Ekf {
    config: EkfConfig,
    f_px: f64,
    b_m: f64,
    g: Vector3<f64>,
    x: State,
    p: Cov,
    t_us: i64,
    /// The last measurement's image radius, px (sets the position's persistent error).
    radius_px: f64,
    initialised: bool,
    pending: Vec<Measurement>,
    rejections: usize,
    /// Exponentially weighted mean of the normalised disparity innovations (see
    /// [`Ekf::innovation_bias`]) and the number of updates in it.
    bias_d: f64,
    bias_n: u64,
}

type H = SMatrix<f64, 3, N>;

/// The rows of eq. 9's state that are measured (eq. 12), in measurement order, and the
/// persistent error state of each.
const MEASURED: [(usize, usize); 3] = [(D, BD), (X, BX), (Y, BY)];

impl Ekf {
    /// A filter for a rectified pair with focal length `f_px`, baseline `b_m` and gravity `g`
    /// (m/s², rectified left frame).
    pub fn new(config: &EkfConfig, f_px: f64, b_m: f64, g: Vector3<f64>) -> Self {
        Ekf {
            config: config.clone(),
            f_px,
            b_m,
            g,
            x: State::zeros(),
            p: Cov::identity(),
            t_us: 0,
            radius_px: 0.0,
            initialised: false,
            pending: Vec::with_capacity(config.init_measurements),
            rejections: 0,
            bias_d: 0.0,
            bias_n: 0,
        }
    }

    /// Whether the filter has a state.
    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// The state of eq. 9 and its time.
    pub fn state(&self) -> (Vector6<f64>, i64) {
        (self.x.fixed_rows::<6>(0).into_owned(), self.t_us)
    }

    /// The covariance of eq. 9's state.
    pub fn covariance(&self) -> Matrix6<f64> {
        self.p.fixed_view::<6, 6>(0, 0).into_owned()
    }

    /// The exponentially weighted mean (over about `bias_window` updates) of the accepted
    /// disparity innovations, each divided by its predicted standard deviation, and its own
    /// standard deviation if the filter is consistent (white unit innovations:
    /// `sqrt(a / (2 - a))`, `a = 1 / bias_window`). A model that fits gives innovations of
    /// zero mean; a disparity that drifts in a way the ballistic model cannot follow (an
    /// object whose apparent depth changes though it does not approach) gives a run of
    /// innovations of one sign. `None` until the mean has seen `bias_window` updates.
    pub fn innovation_bias(&self) -> Option<(f64, f64)> {
        let w = self.config.bias_window;
        let a = 1.0 / w as f64;
        (self.initialised && self.bias_n >= w as u64).then(|| (self.bias_d, (a / (2.0 - a)).sqrt()))
    }

    /// Drops the track.
    pub fn reset(&mut self) {
        self.initialised = false;
        self.pending.clear();
        self.rejections = 0;
    }

    /// Continuous dynamics, eq. 11 with gravity a vector `g`: `ẋ = q(x)` with
    /// `ḋ = −d² Ż/(f b)`, `ẍ_com = (Ẋ/b − Ż x_com/(f b)) d`, `ẏ_com = (Ẏ/b − Ż y_com/(f b)) d`,
    /// `Z̈ = g_z`, `Ẍ = g_x`, `Ÿ = g_y`.
    fn q(&self, s: &State) -> Vector6<f64> {
        let fb = self.f_px * self.b_m;
        let (d, vz, x, vx, y, vy) = (s[D], s[VZ], s[X], s[VX], s[Y], s[VY]);
        Vector6::new(
            -d * d * vz / fb,
            self.g.z,
            (vx / self.b_m - vz * x / fb) * d,
            self.g.x,
            (vy / self.b_m - vz * y / fb) * d,
            self.g.y,
        )
    }

    /// The Jacobian of eq. 11.
    fn jacobian(&self, s: &State) -> Matrix6<f64> {
        let fb = self.f_px * self.b_m;
        let b = self.b_m;
        let (d, vz, x, vx, y, vy) = (s[D], s[VZ], s[X], s[VX], s[Y], s[VY]);
        let mut a = Matrix6::zeros();
        a[(D, D)] = -2.0 * d * vz / fb;
        a[(D, VZ)] = -d * d / fb;
        a[(X, D)] = vx / b - vz * x / fb;
        a[(X, VZ)] = -x * d / fb;
        a[(X, X)] = -vz * d / fb;
        a[(X, VX)] = d / b;
        a[(Y, D)] = vy / b - vz * y / fb;
        a[(Y, VZ)] = -y * d / fb;
        a[(Y, Y)] = -vz * d / fb;
        a[(Y, VY)] = d / b;
        a
    }

    /// Propagates state and covariance to `t_us` (Euler steps of at most `max_step_us`).
    pub fn predict(&mut self, t_us: i64) {
        if !self.initialised || t_us <= self.t_us {
            return;
        }
        let total = (t_us - self.t_us) as f64 * 1e-6;
        let n = ((total * 1e6 / self.config.max_step_us).ceil() as usize).max(1);
        let dt = total / n as f64;
        let qa = self.config.accel_noise_mps2.powi(2) * dt;
        let qz = self.config.accel_noise_z_mps2.powi(2) * dt;
        let c = &self.config;
        let decay = [
            (BD, c.bias_d_px, c.bias_tau_d_us),
            (BX, c.bias_uv_radii * self.radius_px, c.bias_tau_uv_us),
            (BY, c.bias_uv_radii * self.radius_px, c.bias_tau_uv_us),
        ]
        .map(|(i, sigma, tau_us)| {
            let phi = (-dt * 1e6 / tau_us).exp();
            (i, phi, sigma * sigma * (1.0 - phi * phi))
        });
        for _ in 0..n {
            let mut f = Cov::identity();
            f.fixed_view_mut::<6, 6>(0, 0)
                .copy_from(&(Matrix6::identity() + self.jacobian(&self.x) * dt));
            for (i, phi, _) in decay {
                f[(i, i)] = phi;
            }
            let dx = self.q(&self.x) * dt;
            let mut eq9 = self.x.fixed_rows_mut::<6>(0);
            eq9 += dx;
            for (i, phi, _) in decay {
                self.x[i] *= phi;
            }
            self.p = f * self.p * f.transpose();
            self.p[(VZ, VZ)] += qz;
            self.p[(VX, VX)] += qa;
            self.p[(VY, VY)] += qa;
            for (i, _, added) in decay {
                self.p[(i, i)] += added;
            }
        }
        self.t_us = t_us;
    }

    fn r(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(
            self.config.sigma_d_px.powi(2),
            self.config.sigma_uv_px.powi(2),
            self.config.sigma_uv_px.powi(2),
        ))
    }

    /// Feeds a measurement (time-ordered).
    pub fn update(&mut self, m: Measurement) -> Update {
        if !(m.d > 0.0
            && m.d.is_finite()
            && m.x.is_finite()
            && m.y.is_finite()
            && m.radius_px >= 0.0
            && m.radius_px.is_finite())
        {
            return Update::Rejected(f64::INFINITY);
        }
        if !self.initialised {
            self.pending.push(m);
            if self.pending.len() < self.config.init_measurements {
                return Update::Collecting(self.pending.len());
            }
            if let Some(i) = self.init_outlier() {
                // The newest measurement disagreeing with the older ones is either a wrong
                // match or a sign that the disparity has moved on since they were taken (the
                // consensus assumes it did not): the oldest goes, so the window slides; a
                // wrong newest measurement is then an older one and goes at the next check.
                let i = if i + 1 == self.pending.len() { 0 } else { i };
                self.pending.remove(i);
                return Update::Collecting(self.pending.len());
            }
            let span = m.t_us - self.pending[0].t_us;
            if span < self.config.init_span_us {
                self.pending.remove(0);
                return Update::Collecting(self.pending.len());
            }
            return match self.initialise() {
                Ok(()) => Update::Initialised,
                Err(why) => {
                    self.pending.remove(0);
                    Update::Reset(why)
                }
            };
        }
        if m.t_us < self.t_us {
            return Update::Rejected(f64::INFINITY);
        }
        self.predict(m.t_us);
        self.radius_px = m.radius_px;
        let (zhat, hm) = self.measurement_model();
        let z = Vector3::new(m.d, m.x, m.y);
        let nu = z - zhat;
        let s = hm * self.p * hm.transpose() + self.r();
        let Some(chol) = s.cholesky() else {
            self.reset();
            return Update::Reset("innovation covariance not positive definite");
        };
        let nis = nu.dot(&chol.solve(&nu));
        if nis.is_nan() || nis > self.config.gate_chi2 {
            self.rejections += 1;
            if self.rejections > self.config.max_rejections {
                self.reset();
                return Update::Reset("too many measurements outside the gate");
            }
            return Update::Rejected(nis);
        }
        self.rejections = 0;
        let a = 1.0 / self.config.bias_window as f64;
        self.bias_d += a * (nu[0] / s[(0, 0)].sqrt() - self.bias_d);
        self.bias_n += 1;
        // K = P H^T S^-1, through the Cholesky factor.
        let pht = self.p * hm.transpose();
        let k = chol.solve(&pht.transpose()).transpose();
        self.x += k * nu;
        let ikh = Cov::identity() - k * hm;
        self.p = ikh * self.p * ikh.transpose() + k * self.r() * k.transpose();
        self.p = (self.p + self.p.transpose()) * 0.5;
        if self.x[D] <= 0.0 || !self.x.iter().all(|v| v.is_finite()) {
            self.reset();
            return Update::Reset("non-positive disparity or non-finite state");
        }
        if self.covariance().cholesky().is_none() {
            self.reset();
            return Update::Reset("covariance not positive definite");
        }
        Update::Accepted(nis)
    }

    /// The predicted measurement and its Jacobian: eq. 12 of the state `lag` earlier, to first
    /// order, plus the persistent errors, `ẑᵢ = xᵢ − ℓᵢ ẋᵢ + bᵢ` for the measured rows `i` (see
    /// the module docs).
    fn measurement_model(&self) -> (Vector3<f64>, H) {
        let rate = self.q(&self.x);
        let a = self.jacobian(&self.x);
        let lags = [
            self.config.lag_d_us,
            self.config.lag_uv_us,
            self.config.lag_uv_us,
        ]
        .map(|l| l * 1e-6);
        let mut zhat = Vector3::zeros();
        let mut hm = H::zeros();
        for (row, ((i, b), lag)) in MEASURED.into_iter().zip(lags).enumerate() {
            zhat[row] = self.x[i] - lag * rate[i] + self.x[b];
            for j in 0..6 {
                hm[(row, j)] = -lag * a[(i, j)];
            }
            hm[(row, i)] += 1.0;
            hm[(row, b)] = 1.0;
        }
        (zhat, hm)
    }

    /// The collected measurement whose disparity lies furthest outside the consensus gate
    /// around the median of the collected disparities, if any (needs three measurements).
    /// Over the few milliseconds of an initialisation a ball's disparity changes by a fraction
    /// of `sigma_d_px` (0.3 px in 2 ms at 1 m and 10 m/s on the paper's rig), so the median
    /// is the consensus and a measurement further from it than the gate (χ², 1 dof, of one
    /// measurement's noise plus the median's, `pi / (2 n)` of it) is an outlier.
    fn init_outlier(&self) -> Option<usize> {
        let n = self.pending.len();
        if n < 3 {
            return None;
        }
        // The median without allocating: the element with as many others below as above.
        let d_at = |i: usize| self.pending[i].d;
        let median = (0..n)
            .map(d_at)
            .find(|&d| {
                let below = self.pending.iter().filter(|m| m.d < d).count();
                let above = self.pending.iter().filter(|m| m.d > d).count();
                below <= n / 2 && above <= n / 2
            })
            .unwrap_or(self.pending[0].d);
        // A measurement's whole error, white and persistent: over an initialisation's few
        // milliseconds the persistent part is only partly common to the measurements.
        let sigma2 = self.config.sigma_d_px.powi(2) + self.config.bias_d_px.powi(2);
        let var = sigma2 * (1.0 + std::f64::consts::PI / (2.0 * n as f64));
        let mut worst: Option<(usize, f64)> = None;
        for i in 0..n {
            let chi2 = (d_at(i) - median).powi(2) / var;
            if chi2 > self.config.init_gate_chi2 && worst.is_none_or(|(_, w)| chi2 > w) {
                worst = Some((i, chi2));
            }
        }
        worst.map(|(i, _)| i)
    }

    /// Least squares on the pending measurements: their triangulated points (eq. 10) fitted by
    /// `P(t) = P0 + V (t - t_last) + g (t - t_last)^2 / 2`, the velocity fused with the prior.
    fn initialise(&mut self) -> Result<(), &'static str> {
        let (f, b) = (self.f_px, self.b_m);
        let last = *self.pending.last().ok_or("no measurements")?;
        let n = self.pending.len() as f64;
        // Without collecting: the initialisation runs inside the per-event path.
        let t_of = |m: &Measurement| (m.t_us - last.t_us) as f64 * 1e-6;
        let g = self.g;
        let p_of = |m: &Measurement| {
            let (z, t) = (f * b / m.d, t_of(m));
            Vector3::new(m.x * z / f, m.y * z / f, z) - g * (0.5 * t * t)
        };
        let tm = self.pending.iter().map(t_of).sum::<f64>() / n;
        let stt: f64 = self.pending.iter().map(|m| (t_of(m) - tm).powi(2)).sum();
        if stt <= 0.0 {
            return Err("measurements at one time");
        }
        let p_mean = self
            .pending
            .iter()
            .map(p_of)
            .fold(Vector3::zeros(), |a, p| a + p)
            / n;
        if p_mean.z <= 0.0 {
            return Err("the fitted position is behind the camera");
        }
        let mut v_ls = Vector3::zeros();
        for m in &self.pending {
            v_ls += (p_of(m) - p_mean) * (t_of(m) - tm) / stt;
        }
        // One measurement's 3D noise (eq. 10, first order) at the mean depth.
        let (sd, suv) = (self.config.sigma_d_px, self.config.sigma_uv_px);
        let zm = p_mean.z;
        let var_z = (zm * zm / (f * b) * sd).powi(2);
        let var_xy =
            (zm / f * suv).powi(2) + (p_mean.x.abs().max(p_mean.y.abs()) / zm).powi(2) * var_z;
        let var_meas = Vector3::new(var_xy, var_xy, var_z);
        // The slope's variance, fused with the prior as information.
        let var_prior = self.config.velocity_prior_mps.powi(2);
        let var_v = var_meas.map(|v| 1.0 / (stt / v + 1.0 / var_prior));
        let v = Vector3::from_fn(|i, _| var_v[i] * stt / var_meas[i] * v_ls[i]);
        // At t = 0 (the last measurement): the line through the mean with the fused slope.
        let p0 = p_mean - v * tm;
        if p0.z <= 0.0 {
            return Err("the fitted position is behind the camera");
        }
        let var_p0 = Vector3::from_fn(|i, _| var_meas[i] / n + tm * tm * var_v[i]);
        let cov_pv = var_v * (-tm);
        let z = p0.z;
        let d = f * b / z;
        let x = f * p0.x / z;
        let y = f * p0.y / z;
        self.x = State::zeros();
        self.x
            .fixed_rows_mut::<6>(0)
            .copy_from(&Vector6::new(d, v.z, x, v.x, y, v.y));
        // Eq. 10 to first order: d = f b / Z, x = f X / Z, y = f Y / Z.
        let mut p = Cov::zeros();
        p[(D, D)] = (d / z).powi(2) * var_p0.z;
        p[(D, VZ)] = -(d / z) * cov_pv.z;
        p[(X, X)] = (f / z).powi(2) * var_p0.x + (x / z).powi(2) * var_p0.z;
        p[(X, VX)] = (f / z) * cov_pv.x;
        p[(Y, Y)] = (f / z).powi(2) * var_p0.y + (y / z).powi(2) * var_p0.z;
        p[(Y, VY)] = (f / z) * cov_pv.y;
        p[(VZ, VZ)] = var_v.z;
        p[(VX, VX)] = var_v.x;
        p[(VY, VY)] = var_v.y;
        for (i, j) in [(VZ, D), (VX, X), (VY, Y)] {
            p[(i, j)] = p[(j, i)];
        }
        // The measurements' persistent error is in the fitted position too: the state starts
        // off by the (unknown) current `b`, whose prior is zero with the stationary variance.
        self.radius_px = last.radius_px;
        let (sb_d, sb_uv) = (
            self.config.bias_d_px,
            self.config.bias_uv_radii * last.radius_px,
        );
        for ((i, b), sigma) in MEASURED.into_iter().zip([sb_d, sb_uv, sb_uv]) {
            let var = sigma * sigma;
            p[(i, i)] += var;
            p[(b, b)] = var;
            p[(i, b)] = -var;
            p[(b, i)] = -var;
        }
        self.p = p;
        self.t_us = last.t_us;
        self.initialised = true;
        self.pending.clear();
        self.rejections = 0;
        self.bias_d = 0.0;
        self.bias_n = 0;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    const F: f64 = 129.0;
    const B: f64 = 0.12;
    /// The measured object's image radius in the synthetic measurements, px.
    const RADIUS_PX: f64 = 1.5;

    /// The measurement of a ballistic point at `t` s, with noise from `noise`.
    fn measure(
        p0: Vector3<f64>,
        v: Vector3<f64>,
        g: Vector3<f64>,
        t: f64,
        noise: [f64; 3],
    ) -> Measurement {
        let p = p0 + v * t + g * (0.5 * t * t);
        Measurement {
            t_us: (t * 1e6).round() as i64,
            d: F * B / p.z + noise[0],
            x: F * p.x / p.z + noise[1],
            y: F * p.y / p.z + noise[2],
            radius_px: RADIUS_PX,
        }
    }

    /// The filter for measurements with white noise only, of `sigma_d` and `sigma_uv` px (as
    /// the tests that use it make them): no persistent errors, no lags.
    fn white_noise(sigma_d: f64, sigma_uv: f64) -> EkfConfig {
        EkfConfig {
            sigma_d_px: sigma_d,
            sigma_uv_px: sigma_uv,
            bias_d_px: 0.0,
            bias_uv_radii: 0.0,
            lag_d_us: 0.0,
            lag_uv_us: 0.0,
            ..EkfConfig::default()
        }
    }

    /// The filter's NEES (eq. 9's 6 dof) against the ballistic truth `p0 + v t + g t²/2` at
    /// `t` s.
    fn nees(ekf: &Ekf, p0: Vector3<f64>, v: Vector3<f64>, g: Vector3<f64>, t: f64) -> f64 {
        let (x, _) = ekf.state();
        let truth = measure(p0, v, g, t, [0.0; 3]);
        let vt = v + g * t;
        let e = Vector6::new(
            x[D] - truth.d,
            x[VZ] - vt.z,
            x[X] - truth.x,
            x[VX] - vt.x,
            x[Y] - truth.y,
            x[VY] - vt.y,
        );
        e.dot(&ekf.covariance().cholesky().expect("pd").solve(&e))
    }

    /// A unit normal sample (Irwin-Hall: twelve uniforms, minus six).
    fn gauss(rng: &mut StdRng) -> f64 {
        (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0
    }

    #[test]
    fn dynamics_follow_the_ballistic_truth_without_noise() {
        let g = Vector3::new(0.0, 9.81, 0.0);
        let (p0, v) = (
            Vector3::new(0.3, -0.4, 6.0),
            Vector3::new(-0.5, -1.0, -10.0),
        );
        // The dynamics alone: no prior pulling the fitted velocity.
        let c = EkfConfig {
            max_step_us: 100.0,
            velocity_prior_mps: 1e9,
            ..EkfConfig::default()
        };
        let mut ekf = Ekf::new(&c, F, B, g);
        for k in 0..4 {
            ekf.update(measure(p0, v, g, k as f64 * 0.002, [0.0; 3]));
        }
        assert!(ekf.is_initialised());
        ekf.predict(300_000);
        let (s, _) = ekf.state();
        let want = measure(p0, v, g, 0.3, [0.0; 3]);
        assert!(
            (s[D] - want.d).abs() < 0.02 * want.d,
            "{} vs {}",
            s[D],
            want.d
        );
        assert!(
            (s[X] - want.x).abs() < 0.3 && (s[Y] - want.y).abs() < 0.3,
            "{s:?} vs {want:?}"
        );
        assert!((s[VZ] - v.z).abs() < 1e-6 && (s[VY] - (v.y + 9.81 * 0.3)).abs() < 1e-6);
    }

    #[test]
    fn noisy_measurements_converge_and_the_gate_rejects_outliers() {
        let g = Vector3::new(0.0, 9.81, 0.0);
        let (p0, v) = (
            Vector3::new(-0.2, -0.3, 6.0),
            Vector3::new(0.3, -1.5, -10.0),
        );
        let c = white_noise(0.2, 0.4);
        let mut ekf = Ekf::new(&c, F, B, g);
        let mut s = StdRng::seed_from_u64(3);
        let mut rejected = 0;
        for k in 0..200 {
            let t = k as f64 * 0.002;
            let mut m = measure(
                p0,
                v,
                g,
                t,
                [
                    0.2 * gauss(&mut s),
                    0.4 * gauss(&mut s),
                    0.4 * gauss(&mut s),
                ],
            );
            if k == 120 {
                m.d += 5.0; // a corrupt measurement
            }
            if let Update::Rejected(_) = ekf.update(m) {
                rejected += 1;
                assert!(k == 120 || rejected < 4, "rejected good measurement {k}");
            }
        }
        assert!(rejected >= 1, "the corrupt measurement passed the gate");
        let (st, t_us) = ekf.state();
        let t = t_us as f64 * 1e-6;
        let z_true = p0.z + v.z * t;
        let z = F * B / st[D];
        assert!((z - z_true).abs() < 0.1, "Z {z} vs {z_true}");
        assert!((st[VZ] - v.z).abs() < 1.0, "Zdot {}", st[VZ]);
        // The covariance stays symmetric positive definite.
        let p = ekf.covariance();
        assert!((p - p.transpose()).abs().max() < 1e-12);
        assert!(p.cholesky().is_some());
    }

    #[test]
    fn a_jump_resets_the_track() {
        let g = Vector3::zeros();
        let c = EkfConfig::default();
        let mut ekf = Ekf::new(&c, F, B, g);
        let (p0, v) = (Vector3::new(0.0, 0.0, 5.0), Vector3::new(0.0, 0.0, -8.0));
        for k in 0..20 {
            ekf.update(measure(p0, v, g, k as f64 * 0.002, [0.0; 3]));
        }
        assert!(ekf.is_initialised());
        // Another object far away: every measurement fails the gate until the track resets.
        let mut reset = false;
        for k in 20..40 {
            let m = measure(
                Vector3::new(1.0, 0.5, 2.0),
                Vector3::zeros(),
                g,
                k as f64 * 0.002,
                [0.0; 3],
            );
            if let Update::Reset(_) = ekf.update(m) {
                reset = true;
                break;
            }
        }
        assert!(reset && !ekf.is_initialised());
    }

    #[test]
    fn outlier_disparities_do_not_start_the_track() {
        // The case: an object at a constant depth (d = 2 px) moving sideways, two
        // wrong SAE matches (5.4 and 12.5 px) among the first measurements.
        let g = Vector3::new(0.0, 9.81, 0.0);
        let c = EkfConfig::default();
        let mut ekf = Ekf::new(&c, F, B, g);
        let ds = [2.0, 5.4, 2.1, 12.5, 1.9, 2.0, 2.05, 1.95];
        let mut dropped = 0;
        for (k, &d) in ds.iter().enumerate() {
            let m = Measurement {
                t_us: 2_000 * k as i64,
                d,
                x: 10.0 + 0.2 * k as f64,
                y: -5.0,
                radius_px: RADIUS_PX,
            };
            match ekf.update(m) {
                Update::Collecting(n) if k >= c.init_measurements - 1 && n < k + 1 => dropped += 1,
                _ => {}
            }
            if ekf.is_initialised() {
                break;
            }
        }
        assert!(ekf.is_initialised() && dropped >= 2, "dropped {dropped}");
        let (x, _) = ekf.state();
        let p = ekf.covariance();
        // Started from the consistent measurements: d near 2, at rest along the axis within
        // its (honest) uncertainty, and nothing near the -406 m/s of a start on the outliers.
        assert!((x[D] - 2.0).abs() < 0.3, "{x:?}");
        assert!(
            x[VZ].abs() <= 3.0 * p[(VZ, VZ)].sqrt() && x[VZ].abs() < 10.0,
            "{x:?}"
        );
    }

    /// Mean NEES (6 dof) over `runs` synthetic throws at updates `at`, for filter `c` fed
    /// measurements of a ballistic truth taken `lag` earlier, plus persistent errors (first
    /// order Gauss-Markov, `sigma_b` and `tau_us` per row) and white noise `sigma_w`.
    fn mean_nees(c: &EkfConfig, runs: u64, at: &[usize]) -> Vec<f64> {
        let g = Vector3::new(0.0, 9.81, 0.0);
        let (lag_d, lag_uv) = (0.003, 0.0033);
        let sigma_w = [0.1, 0.2, 0.2];
        let sigma_b = [0.15, 0.45, 0.45];
        let tau = [0.03, 0.1, 0.1];
        let dt = 0.002;
        let last = *at.iter().max().expect("updates");
        let mut sums = vec![0.0; at.len()];
        for seed in 0..runs {
            let mut rng = StdRng::seed_from_u64(seed);
            let p0 = Vector3::new(
                0.6 * (rng.random::<f64>() - 0.5),
                -0.4 + 0.4 * rng.random::<f64>(),
                5.0 + 2.0 * rng.random::<f64>(),
            );
            let v = Vector3::new(
                -0.5 + rng.random::<f64>(),
                -1.5,
                -9.0 - 2.0 * rng.random::<f64>(),
            );
            let mut b: [f64; 3] = std::array::from_fn(|i| sigma_b[i] * gauss(&mut rng));
            let mut ekf = Ekf::new(c, F, B, g);
            let mut updates = 0;
            let mut k = 0;
            while updates <= last && k < 2_000 {
                let t = k as f64 * dt;
                for i in 0..3 {
                    let phi = (-dt / tau[i]).exp();
                    b[i] = phi * b[i] + sigma_b[i] * (1.0 - phi * phi).sqrt() * gauss(&mut rng);
                }
                let (md, muv) = (
                    measure(p0, v, g, t - lag_d, [0.0; 3]),
                    measure(p0, v, g, t - lag_uv, [0.0; 3]),
                );
                let m = Measurement {
                    t_us: (t * 1e6).round() as i64,
                    d: md.d + b[0] + sigma_w[0] * gauss(&mut rng),
                    x: muv.x + b[1] + sigma_w[1] * gauss(&mut rng),
                    y: muv.y + b[2] + sigma_w[2] * gauss(&mut rng),
                    radius_px: RADIUS_PX,
                };
                k += 1;
                match ekf.update(m) {
                    Update::Accepted(_) => updates += 1,
                    Update::Initialised => updates = 0,
                    _ => continue,
                }
                let Some(slot) = at.iter().position(|&a| a == updates) else {
                    continue;
                };
                sums[slot] += nees(&ekf, p0, v, g, t);
            }
            assert!(updates > last, "seed {seed}: {updates} updates");
        }
        sums.iter().map(|s| s / runs as f64).collect()
    }

    #[test]
    fn persistent_errors_and_lags_are_estimated_consistently() {
        // The filter that models the measurements' persistent errors and lags: its mean NEES
        // over 200 throws stays inside the two-sided 95 % band of χ²(6 · 200) / 200
        // ([5.53, 6.50]) at the first update, after 30 and after 80; the same measurements
        // through a white-noise filter with the same total noise (0.18 px, 0.49 px: the
        // position's persistent 0.45 px is 0.3 of the 1.5 px radius) leave the
        // band as the updates accumulate (the error the white model averages away persists).
        let modelled = EkfConfig {
            sigma_d_px: 0.1,
            sigma_uv_px: 0.2,
            bias_d_px: 0.15,
            bias_uv_radii: 0.3,
            bias_tau_d_us: 30_000.0,
            bias_tau_uv_us: 100_000.0,
            lag_d_us: 3_000.0,
            lag_uv_us: 3_300.0,
            accel_noise_mps2: 0.01,
            accel_noise_z_mps2: 0.01,
            ..EkfConfig::default()
        };
        let white = EkfConfig {
            sigma_d_px: 0.1f64.hypot(0.15),
            sigma_uv_px: 0.2f64.hypot(0.45),
            bias_d_px: 0.0,
            bias_uv_radii: 0.0,
            lag_d_us: 0.0,
            lag_uv_us: 0.0,
            ..modelled.clone()
        };
        let at = [1, 30, 80];
        let (lo, hi) = (5.53, 6.50);
        let good = mean_nees(&modelled, 200, &at);
        assert!(
            good.iter().all(|n| (lo..=hi).contains(n)),
            "modelled: {good:?}"
        );
        let bad = mean_nees(&white, 200, &at);
        assert!(bad[2] > hi, "white: {bad:?}");
    }

    #[test]
    fn the_first_state_contains_the_truth_within_its_covariance() {
        // A throw at 10 m/s from 6 m: after the four-measurement start, the truth lies within
        // the covariance (NEES of 6 dof below its 99.9 % bound of 22.46) for every seed.
        let g = Vector3::new(0.0, 9.81, 0.0);
        let c = white_noise(0.2, 0.4);
        let (p0, v) = (
            Vector3::new(0.3, -0.2, 6.0),
            Vector3::new(-0.4, -1.0, -10.0),
        );
        let mut worst: f64 = 0.0;
        for seed in 1..50u64 {
            let mut s = StdRng::seed_from_u64(seed);
            let mut ekf = Ekf::new(&c, F, B, g);
            let mut k = 0;
            while !ekf.is_initialised() {
                let noise = [
                    0.2 * gauss(&mut s),
                    0.4 * gauss(&mut s),
                    0.4 * gauss(&mut s),
                ];
                ekf.update(measure(p0, v, g, k as f64 * 0.002, noise));
                k += 1;
            }
            let (_, t_us) = ekf.state();
            worst = worst.max(nees(&ekf, p0, v, g, t_us as f64 * 1e-6));
        }
        assert!(worst < 22.46, "worst NEES {worst}");
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let ekf = Ekf::new(&EkfConfig::default(), F, B, Vector3::new(0.1, 9.8, 0.2));
        let mut s = State::zeros();
        s.fixed_rows_mut::<6>(0)
            .copy_from(&Vector6::new(4.0, -9.0, 10.0, 0.4, -7.0, -1.2));
        let a = ekf.jacobian(&s);
        for j in 0..6 {
            let mut e = State::zeros();
            e[j] = 1e-6;
            let num = (ekf.q(&(s + e)) - ekf.q(&(s - e))) / 2e-6;
            for i in 0..6 {
                assert!(
                    (num[i] - a[(i, j)]).abs() < 1e-6,
                    "({i},{j}): {} vs {}",
                    num[i],
                    a[(i, j)]
                );
            }
        }
    }
}
