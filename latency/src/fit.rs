//! Fitting `Y = N(μ, σ) + U(0, Δt)` to latency samples.
//!
//! - [`method_of_moments`]: the paper's appendix, `μ = E[Y] − Δt/2`, `σ² = Var[Y] − Δt²/12`.
//!   With `σ ≪ Δt` its `σ²` estimate is often negative (for the BlueFOX row, about half the
//!   time at n = 1000); then `sigma` is `None`, never NaN and never silently clamped.
//! - [`mle`]: maximum likelihood on the exact density, by Newton's method on `(μ, ln σ)` (and
//!   `ln Δt` when the period is estimated) with a backtracking line search, started from the
//!   moments. The known-period case uses the closed-form Hessian below; the three-parameter
//!   case a finite-difference Hessian of the analytic gradient.
//! - [`bootstrap`]: parametric-bootstrap 95 % intervals and a Kolmogorov-Smirnov
//!   goodness-of-fit p-value that refits every replicate (a plug-in KS p-value is not valid for
//!   fitted parameters).

// Small dense linear algebra reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::model::{GaussUniform, phi, phi_diff};
use nalgebra::{DMatrix, DVector};

/// [`evade_rigs::quantile_sorted`] of a slice known not to be empty (NaN if it is).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    evade_rigs::quantile_sorted(sorted, q).unwrap_or(f64::NAN)
}

/// How the frame period `Δt` is known.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Period {
    /// Given (ms); 0 for an asynchronous sensor (then the model is a plain Gaussian).
    Known(f64),
    /// Estimated jointly with `μ` and `σ`.
    Estimate,
}

/// Why a fit failed.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum FitError {
    /// Too few samples for the parameters.
    #[error("need at least {need} samples to fit, got {got}")]
    TooFew {
        /// Required.
        need: usize,
        /// Given.
        got: usize,
    },
    /// A sample or parameter is not a finite number.
    #[error("{0}")]
    NotFinite(String),
    /// The optimiser did not converge.
    #[error("maximum likelihood did not converge: {0}")]
    NoConvergence(String),
}

/// The paper's method-of-moments estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Moments {
    /// `E[Y] − Δt/2`.
    pub mu: f64,
    /// `√(Var[Y] − Δt²/12)`, or `None` when that variance is not positive.
    pub sigma: Option<f64>,
    /// `Var[Y] − Δt²/12` itself (may be negative).
    pub sigma2: f64,
}

/// Sample mean and unbiased variance.
fn mean_var(y: &[f64]) -> (f64, f64) {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, var)
}

/// The method of moments for a known `dt` (ms).
pub fn method_of_moments(y: &[f64], dt: f64) -> Moments {
    let (mean, var) = mean_var(y);
    let sigma2 = var - dt * dt / 12.0;
    Moments {
        mu: mean - dt / 2.0,
        sigma: (sigma2 > 0.0).then(|| sigma2.sqrt()),
        sigma2,
    }
}

/// A maximum-likelihood fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fit {
    /// The fitted model.
    pub model: GaussUniform,
    /// Whether `dt` was estimated (else it was given).
    pub dt_estimated: bool,
    /// Log-likelihood at the optimum.
    pub log_likelihood: f64,
    /// Newton iterations used.
    pub iterations: usize,
    /// Standard errors from the observed information (`−H⁻¹` at the optimum) of `μ`, `ln σ`
    /// and, when estimated, `ln Δt`.
    pub se: [f64; 3],
}

/// Smallest σ the fit allows, ms (the likelihood degenerates as σ → 0).
pub const SIGMA_FLOOR_MS: f64 = 1e-3;

fn check(y: &[f64], need: usize) -> Result<(), FitError> {
    if y.len() < need {
        return Err(FitError::TooFew { need, got: y.len() });
    }
    if let Some(v) = y.iter().find(|v| !v.is_finite()) {
        return Err(FitError::NotFinite(format!("sample {v} is not finite")));
    }
    Ok(())
}

/// Log-likelihood, gradient and Hessian in `(μ, s = ln σ)` for a known `dt > 0`.
fn derivs2(y: &[f64], mu: f64, sigma: f64, dt: f64) -> (f64, [f64; 2], [[f64; 2]; 2]) {
    let (mut ll, mut gm, mut gs) = (0.0, 0.0, 0.0);
    let (mut hmm, mut hms, mut hss) = (0.0, 0.0, 0.0);
    let s2 = sigma * sigma;
    for &v in y {
        let a = (v - mu) / sigma;
        let b = a - dt / sigma;
        let d = phi_diff(a, b).max(1e-300);
        let (pa, pb) = (phi(a), phi(b));
        // Derivatives of D = Φ(a) − Φ(b) in μ and σ.
        let d_mu = -(pa - pb) / sigma;
        let d_sig = -(a * pa - b * pb) / sigma;
        let d_mumu = (-a * pa + b * pb) / s2;
        let d_musig = (pa * (1.0 - a * a) - pb * (1.0 - b * b)) / s2;
        let d_sigsig = (a * pa * (2.0 - a * a) - b * pb * (2.0 - b * b)) / s2;
        ll += d.ln();
        let (l_mu, l_sig) = (d_mu / d, d_sig / d);
        gm += l_mu;
        gs += l_sig;
        hmm += d_mumu / d - l_mu * l_mu;
        hms += d_musig / d - l_mu * l_sig;
        hss += d_sigsig / d - l_sig * l_sig;
    }
    ll -= y.len() as f64 * dt.ln();
    // To s = ln σ: ∂/∂s = σ ∂/∂σ, ∂²/∂s² = σ² ∂²/∂σ² + σ ∂/∂σ.
    let g = [gm, sigma * gs];
    let h = [[hmm, sigma * hms], [sigma * hms, s2 * hss + sigma * gs]];
    (ll, g, h)
}

/// Log-likelihood and gradient in `(μ, ln σ, ln dt)`.
fn grad3(y: &[f64], mu: f64, sigma: f64, dt: f64) -> (f64, [f64; 3]) {
    let (mut ll, mut gm, mut gs, mut gd) = (0.0, 0.0, 0.0, 0.0);
    for &v in y {
        let a = (v - mu) / sigma;
        let b = a - dt / sigma;
        let d = phi_diff(a, b).max(1e-300);
        let (pa, pb) = (phi(a), phi(b));
        ll += d.ln();
        gm += -(pa - pb) / sigma / d;
        gs += -(a * pa - b * pb) / sigma / d;
        gd += pb / sigma / d;
    }
    let n = y.len() as f64;
    ll -= n * dt.ln();
    gd -= n / dt;
    (ll, [gm, sigma * gs, dt * gd])
}

fn log_lik(y: &[f64], m: &GaussUniform) -> f64 {
    y.iter().map(|&v| m.pdf(v).max(1e-300).ln()).sum()
}

/// Solves `H δ = −g` for a 2x2 or 3x3 symmetric `H` (nalgebra's LU with partial pivoting);
/// `None` if singular or not a maximisation direction.
fn newton_step<const N: usize>(g: &[f64; N], h: &[[f64; N]; N]) -> Option<[f64; N]> {
    let g = DVector::from_row_slice(g);
    let x = matrix(h).lu().solve(&-&g)?;
    // An ascent direction: g·δ > 0.
    (x.iter().all(|v| v.is_finite()) && g.dot(&x) > 0.0).then(|| array(&x))
}

/// `h` as a nalgebra matrix (`h[r][c]` is row `r`, column `c`).
fn matrix<const N: usize>(h: &[[f64; N]; N]) -> DMatrix<f64> {
    DMatrix::from_fn(N, N, |r, c| h[r][c])
}

fn array<const N: usize>(v: &DVector<f64>) -> [f64; N] {
    std::array::from_fn(|i| v[i])
}

/// Maximum likelihood. `dt = 0` (known) gives the Gaussian closed form.
pub fn mle(y: &[f64], period: Period) -> Result<Fit, FitError> {
    match period {
        Period::Known(dt) if !(dt.is_finite() && dt >= 0.0) => {
            Err(FitError::NotFinite(format!("frame period {dt} ms")))
        }
        Period::Known(0.0) => {
            check(y, 2)?;
            let n = y.len() as f64;
            let mean = y.iter().sum::<f64>() / n;
            let sd = (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
            let model = GaussUniform {
                mu: mean,
                sigma: sd.max(SIGMA_FLOOR_MS),
                dt: 0.0,
            };
            Ok(Fit {
                log_likelihood: log_lik(y, &model),
                se: [model.sigma / n.sqrt(), 1.0 / (2.0 * n).sqrt(), 0.0],
                model,
                dt_estimated: false,
                iterations: 0,
            })
        }
        Period::Known(dt) => {
            check(y, 3)?;
            fit_known(y, dt)
        }
        Period::Estimate => {
            check(y, 10)?;
            fit_estimated(y)
        }
    }
}

fn start_sigma(y: &[f64], dt: f64) -> (f64, f64) {
    let m = method_of_moments(y, dt);
    let (_, var) = mean_var(y);
    let sigma = m
        .sigma
        .unwrap_or(0.0)
        .max(0.05 * var.sqrt())
        .max(10.0 * SIGMA_FLOOR_MS);
    (m.mu, sigma)
}

fn fit_known(y: &[f64], dt: f64) -> Result<Fit, FitError> {
    let (mut mu, sigma0) = start_sigma(y, dt);
    let mut s = sigma0.ln();
    let (mut ll, mut g, mut h) = derivs2(y, mu, s.exp(), dt);
    for it in 0..200 {
        let newton = newton_step(&g, &h);
        // Converged when the Newton decrement g·δ (twice the predicted gain) is negligible:
        // below the rounding of a sum of n log-densities, else large n stalls in the line
        // search.
        if let Some(d) = newton
            && g[0] * d[0] + g[1] * d[1] < 1e-12 * (y.len() as f64).max(1.0)
        {
            return Ok(done_known(mu, s.exp(), dt, ll, &h, it));
        }
        let step = newton.unwrap_or_else(|| {
            // Not concave here: a scaled gradient step.
            let norm = (g[0] * g[0] + g[1] * g[1]).sqrt().max(1e-300);
            [g[0] / norm * 0.1, g[1] / norm * 0.1]
        });
        let mut t = 1.0;
        let mut accepted = false;
        for _ in 0..60 {
            let (nm, ns) = (mu + t * step[0], (s + t * step[1]).max(SIGMA_FLOOR_MS.ln()));
            let (nll, ng, nh) = derivs2(y, nm, ns.exp(), dt);
            if nll.is_finite() && nll > ll {
                mu = nm;
                s = ns;
                ll = nll;
                g = ng;
                h = nh;
                accepted = true;
                break;
            }
            t *= 0.5;
        }
        if !accepted {
            // No ascent along the step: converged to numerical precision.
            return Ok(done_known(mu, s.exp(), dt, ll, &h, it + 1));
        }
    }
    Err(FitError::NoConvergence(format!(
        "μ {mu:.4}, σ {:.4} after 200 iterations",
        s.exp()
    )))
}

/// A known-`dt` fit at `(μ, σ)`, its standard errors from `h`, the Hessian [`derivs2`] gave
/// there (the same pass that tested convergence: not computed again).
fn done_known(mu: f64, sigma: f64, dt: f64, ll: f64, h: &[[f64; 2]; 2], it: usize) -> Fit {
    let d = inverse_diag(h);
    Fit {
        model: GaussUniform { mu, sigma, dt },
        dt_estimated: false,
        log_likelihood: ll,
        iterations: it,
        se: [d[0], d[1], 0.0],
    }
}

/// A fit with `dt` estimated, its standard errors from the finite-difference Hessian.
fn done_estimated(y: &[f64], mu: f64, sigma: f64, dt: f64, ll: f64, it: usize) -> Fit {
    let p = [mu, sigma.ln(), dt.ln()];
    let se = inverse_diag(&hessian3(y, &p));
    Fit {
        model: GaussUniform { mu, sigma, dt },
        dt_estimated: true,
        log_likelihood: ll,
        iterations: it,
        se,
    }
}

/// Square roots of the diagonal of `−H⁻¹`, from nalgebra's Cholesky factor of `−H`; NaN where
/// `H` is not negative definite.
fn inverse_diag<const N: usize>(h: &[[f64; N]; N]) -> [f64; N] {
    match (-matrix(h)).cholesky() {
        Some(c) => array(&c.inverse().diagonal().map(f64::sqrt)),
        None => [f64::NAN; N],
    }
}

/// Finite-difference Hessian of the analytic gradient in `(μ, ln σ, ln Δt)`, symmetrised.
/// Written here because no dependency differentiates numerically (nalgebra does not); tested
/// against the analytic Hessian of [`derivs2`] in `hessian3_matches_the_analytic_hessian`.
fn hessian3(y: &[f64], p: &[f64; 3]) -> [[f64; 3]; 3] {
    let eval = |p: &[f64; 3]| grad3(y, p[0], p[1].exp(), p[2].exp()).1;
    let mut h = [[0.0; 3]; 3];
    for k in 0..3 {
        let e = 1e-5 * (1.0 + p[k].abs());
        let (mut up, mut dn) = (*p, *p);
        up[k] += e;
        dn[k] -= e;
        let (gu, gd) = (eval(&up), eval(&dn));
        for r in 0..3 {
            h[r][k] = (gu[r] - gd[r]) / (2.0 * e);
        }
    }
    for r in 0..3 {
        for c in r + 1..3 {
            let m = (h[r][c] + h[c][r]) / 2.0;
            h[r][c] = m;
            h[c][r] = m;
        }
    }
    h
}

/// Three parameters by profile likelihood: `ℓ(Δt) = max over μ, σ`, maximised over `Δt` by a
/// coarse scan and golden-section refinement (robust where the likelihood is sharp in `Δt`,
/// as it is when `σ ≪ Δt`).
fn fit_estimated(y: &[f64]) -> Result<Fit, FitError> {
    let (lo_y, hi_y) = y
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let range = hi_y - lo_y;
    if range <= 0.0 {
        return Err(FitError::NoConvergence("all samples are equal".into()));
    }
    let profile = |dt: f64| fit_known(y, dt).map_or(f64::NEG_INFINITY, |f| f.log_likelihood);
    // Coarse scan over (0, range]: the period cannot exceed the spread of the samples.
    let grid: Vec<f64> = (1..=40).map(|k| range * k as f64 / 40.0).collect();
    let vals: Vec<f64> = grid.iter().map(|&d| profile(d)).collect();
    let best = (0..grid.len())
        .max_by(|&i, &j| vals[i].total_cmp(&vals[j]))
        .ok_or_else(|| FitError::NoConvergence("empty scan".into()))?;
    let (mut a, mut b) = (
        if best == 0 {
            range * 1e-3
        } else {
            grid[best - 1]
        },
        grid[(best + 1).min(grid.len() - 1)],
    );
    let gr = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - gr * (b - a), a + gr * (b - a));
    let (mut fc, mut fd) = (profile(c), profile(d));
    let mut it = 0;
    while (b - a) > 1e-7 * (1.0 + b.abs()) && it < 200 {
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - gr * (b - a);
            fc = profile(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + gr * (b - a);
            fd = profile(d);
        }
        it += 1;
    }
    let dt = (a + b) / 2.0;
    let f = fit_known(y, dt)?;
    Ok(done_estimated(
        y,
        f.model.mu,
        f.model.sigma,
        dt,
        f.log_likelihood,
        f.iterations + it,
    ))
}

/// The Kolmogorov-Smirnov statistic of `y` against `model` (`y` need not be sorted).
pub fn ks_statistic(y: &[f64], model: &GaussUniform) -> f64 {
    let mut s = y.to_vec();
    ks_statistic_sorting(&mut s, model)
}

/// [`ks_statistic`] sorting `y` in place instead of a copy.
fn ks_statistic_sorting(s: &mut [f64], model: &GaussUniform) -> f64 {
    s.sort_unstable_by(f64::total_cmp);
    let n = s.len() as f64;
    s.iter()
        .enumerate()
        .map(|(i, &v)| {
            let f = model.cdf(v);
            ((i + 1) as f64 / n - f).max(f - i as f64 / n)
        })
        .fold(0.0, f64::max)
}

/// Parametric-bootstrap results.
#[derive(Clone, Debug, PartialEq)]
pub struct Bootstrap {
    /// 95 % interval for μ.
    pub mu_ci95: (f64, f64),
    /// 95 % interval for σ.
    pub sigma_ci95: (f64, f64),
    /// 95 % interval for Δt, when it was estimated.
    pub dt_ci95: Option<(f64, f64)>,
    /// KS statistic of the data against the fit.
    pub ks: f64,
    /// Bootstrap p-value of that statistic (each replicate refitted).
    pub p_value: f64,
    /// Replicates used.
    pub replicates: usize,
}

/// Simulates `replicates` samples of `y.len()` from `fit`, refits each the same way, and
/// returns studentised-bootstrap 95 % intervals (`t* = (θ* − θ̂)/se*` with `se` from the
/// observed information; σ and Δt on the log scale) and the KS goodness-of-fit p-value.
/// Plain percentile intervals cover the truth only about 90 % of the time when `σ ≪ Δt`.
pub fn bootstrap(
    y: &[f64],
    fit: &Fit,
    period: Period,
    replicates: usize,
    seed: u64,
) -> Result<Bootstrap, FitError> {
    bootstrap_at(y, fit, period, replicates, 0.95, seed)
}

/// [`bootstrap`] with intervals at confidence `level` (e.g. 0.99) instead of 0.95; the
/// `*_ci95` fields then hold those intervals.
pub fn bootstrap_at(
    y: &[f64],
    fit: &Fit,
    period: Period,
    replicates: usize,
    level: f64,
    seed: u64,
) -> Result<Bootstrap, FitError> {
    bootstrap_with(y, fit, period, replicates, level, seed, &|| {})
}

/// One bootstrap replicate: the refit's studentised statistics `t*` and whether its KS
/// statistic reached the data's; `None` when the refit failed.
type Replicate = Option<([f64; 3], bool)>;

/// [`bootstrap_at`], the replicates spread over rayon's threads, calling `progress` after
/// each. Replicate `r` draws from its own generator (`seed`, stream `r`) and the results are
/// combined in replicate order, so the result depends on the seed only, never on the number
/// of threads; the time is proportional to `replicates`.
pub fn bootstrap_with(
    y: &[f64],
    fit: &Fit,
    period: Period,
    replicates: usize,
    level: f64,
    seed: u64,
    progress: &(dyn Fn() + Sync),
) -> Result<Bootstrap, FitError> {
    let (q_lo, q_hi) = ((1.0 - level) / 2.0, (1.0 + level) / 2.0);
    let ks = ks_statistic(y, &fit.model);
    // Studentised bootstrap: t* = (θ* − θ̂)/se*, on μ, ln σ and ln Δt.
    let m = fit.model;
    let est = [m.mu, m.sigma.ln(), m.dt.max(1e-300).ln()];
    let params = if fit.dt_estimated { 3 } else { 2 };
    let one = |sample: &mut Vec<f64>, r: usize| -> Replicate {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(r as u64);
        fit.model.sample_into(&mut rng, y.len(), sample);
        let f = mle(sample, period).ok()?;
        let p = [f.model.mu, f.model.sigma.ln(), f.model.dt.max(1e-300).ln()];
        if (0..params).any(|k| !(f.se[k].is_finite() && f.se[k] > 0.0)) {
            return None;
        }
        let mut t = [0.0; 3];
        for k in 0..params {
            t[k] = (p[k] - est[k]) / f.se[k];
        }
        // The sample is not needed after this: sorted in place, not copied.
        Some((t, ks_statistic_sorting(sample, &f.model) >= ks))
    };
    let results: Vec<Replicate> = (0..replicates)
        .into_par_iter()
        .map_init(
            || Vec::with_capacity(y.len()),
            |sample, r| {
                let out = one(sample, r);
                progress();
                out
            },
        )
        .collect();
    let mut ts: [Vec<f64>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    let mut ks_exceed = 0usize;
    let mut ok = 0usize;
    for (t, exceeded) in results.into_iter().flatten() {
        ok += 1;
        for k in 0..params {
            ts[k].push(t[k]);
        }
        if exceeded {
            ks_exceed += 1;
        }
    }
    if ok < replicates / 2 || ok == 0 {
        return Err(FitError::NoConvergence(format!(
            "only {ok} of {replicates} bootstrap refits converged"
        )));
    }
    let interval = |k: usize, ts: &mut Vec<f64>| -> (f64, f64) {
        ts.sort_by(f64::total_cmp);
        let se = fit.se[k];
        if !(se.is_finite() && se > 0.0) {
            return (f64::NAN, f64::NAN);
        }
        (
            est[k] - quantile(ts, q_hi) * se,
            est[k] - quantile(ts, q_lo) * se,
        )
    };
    let [t_mu, t_s, t_d] = &mut ts;
    let mu_ci95 = interval(0, t_mu);
    let (slo, shi) = interval(1, t_s);
    let dt_ci95 = fit.dt_estimated.then(|| {
        let (a, b) = interval(2, t_d);
        (a.exp(), b.exp())
    });
    Ok(Bootstrap {
        mu_ci95,
        sigma_ci95: (slo.exp(), shi.exp()),
        dt_ci95,
        ks,
        p_value: (1 + ks_exceed) as f64 / (1 + ok) as f64,
        replicates: ok,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draw(m: GaussUniform, n: usize, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut v = Vec::new();
        m.sample_into(&mut rng, n, &mut v);
        v
    }

    #[test]
    fn moments_by_hand() {
        // Mean 2, unbiased variance 2.5 for 0..=4; dt = 3: μ = 0.5, σ² = 2.5 − 0.75.
        let m = method_of_moments(&[0.0, 1.0, 2.0, 3.0, 4.0], 3.0);
        assert!((m.mu - 0.5).abs() < 1e-12);
        assert!((m.sigma2 - 1.75).abs() < 1e-12);
        assert!((m.sigma.expect("positive") - 1.75f64.sqrt()).abs() < 1e-12);
        let neg = method_of_moments(&[0.0, 1.0, 2.0], 10.0);
        assert_eq!(neg.sigma, None);
        assert!(neg.sigma2 < 0.0);
    }

    /// 300 draws of the model `N(14.5 ms, 0.7 ms) + U(0, 25 ms)` for the derivative tests.
    fn derivative_sample(seed: u64) -> Vec<f64> {
        draw(
            GaussUniform {
                mu: 14.5,
                sigma: 0.7,
                dt: 25.0,
            },
            300,
            seed,
        )
    }

    #[test]
    fn gradient_and_hessian_match_finite_differences() {
        let y = derivative_sample(1);
        let (mu, sigma, dt) = (14.3, 0.9, 25.0);
        let (ll, g, h) = derivs2(&y, mu, sigma, dt);
        let m = GaussUniform { mu, sigma, dt };
        assert!((ll - log_lik(&y, &m)).abs() < 1e-8 * ll.abs());
        let e = 1e-6;
        let f = |mu: f64, s: f64| derivs2(&y, mu, s.exp(), dt);
        let s = sigma.ln();
        let gm = (f(mu + e, s).0 - f(mu - e, s).0) / (2.0 * e);
        let gs = (f(mu, s + e).0 - f(mu, s - e).0) / (2.0 * e);
        assert!(
            (gm - g[0]).abs() < 1e-4 * (1.0 + g[0].abs()),
            "{gm} {}",
            g[0]
        );
        assert!(
            (gs - g[1]).abs() < 1e-4 * (1.0 + g[1].abs()),
            "{gs} {}",
            g[1]
        );
        let hmm = (f(mu + e, s).1[0] - f(mu - e, s).1[0]) / (2.0 * e);
        let hss = (f(mu, s + e).1[1] - f(mu, s - e).1[1]) / (2.0 * e);
        let hms = (f(mu, s + e).1[0] - f(mu, s - e).1[0]) / (2.0 * e);
        assert!((hmm - h[0][0]).abs() < 1e-3 * (1.0 + h[0][0].abs()));
        assert!((hss - h[1][1]).abs() < 1e-3 * (1.0 + h[1][1].abs()));
        assert!((hms - h[0][1]).abs() < 1e-3 * (1.0 + h[0][1].abs()));
        let (_, g3) = grad3(&y, mu, sigma, dt);
        assert!((g3[0] - g[0]).abs() < 1e-9 && (g3[1] - g[1]).abs() < 1e-9);
        let gd = (grad3(&y, mu, sigma, (dt.ln() + e).exp()).0
            - grad3(&y, mu, sigma, (dt.ln() - e).exp()).0)
            / (2.0 * e);
        assert!((gd - g3[2]).abs() < 1e-4 * (1.0 + g3[2].abs()));
    }

    #[test]
    fn hessian3_matches_the_analytic_hessian() {
        let y = derivative_sample(2);
        let (mu, sigma, dt) = (14.4, 0.8, 25.0);
        let (_, _, h2) = derivs2(&y, mu, sigma, dt);
        let h3 = hessian3(&y, &[mu, sigma.ln(), dt.ln()]);
        for r in 0..2 {
            for c in 0..2 {
                let tol = 1e-4 * (1.0 + h2[r][c].abs());
                assert!((h3[r][c] - h2[r][c]).abs() < tol, "{r}{c}: {h3:?} {h2:?}");
            }
        }
    }

    /// By hand: `−H = [[2, −1], [−1, 3]]`, `(−H)⁻¹ = [[3, 1], [1, 2]] / 5`.
    #[test]
    fn newton_step_and_standard_errors_by_hand() {
        let h = [[-2.0, 1.0], [1.0, -3.0]];
        let d = newton_step(&[1.0, 1.0], &h).expect("ascent");
        assert!(
            (d[0] - 0.8).abs() < 1e-15 && (d[1] - 0.6).abs() < 1e-15,
            "{d:?}"
        );
        let se = inverse_diag(&h);
        assert!((se[0] - 0.6f64.sqrt()).abs() < 1e-15 && (se[1] - 0.4f64.sqrt()).abs() < 1e-15);
        // Not a maximum: no Newton step uphill, no standard errors.
        let up = [[2.0, -1.0], [-1.0, 3.0]];
        assert_eq!(newton_step(&[1.0, 1.0], &up), None);
        assert!(inverse_diag(&up).iter().all(|v| v.is_nan()));
        assert_eq!(newton_step(&[1.0, 1.0], &[[1.0, 2.0], [2.0, 4.0]]), None);
    }

    #[test]
    fn recovers_known_models() {
        for (m, tol_mu, tol_sigma) in [
            (
                GaussUniform {
                    mu: 14.5,
                    sigma: 0.5,
                    dt: 25.0,
                },
                0.05,
                0.05,
            ),
            (
                GaussUniform {
                    mu: 28.0,
                    sigma: 2.7,
                    dt: 33.3,
                },
                0.1,
                0.1,
            ),
            (
                GaussUniform {
                    mu: 2.8,
                    sigma: 0.3,
                    dt: 0.0,
                },
                0.01,
                0.01,
            ),
        ] {
            let y = draw(m, 20_000, 7);
            let f = mle(&y, Period::Known(m.dt)).expect("fit");
            assert!((f.model.mu - m.mu).abs() < tol_mu, "{m:?} -> {:?}", f.model);
            assert!(
                (f.model.sigma - m.sigma).abs() < tol_sigma,
                "{m:?} -> {:?}",
                f.model
            );
            if m.dt > 0.0 {
                let e = mle(&y, Period::Estimate).expect("fit dt");
                // SD(Δt̂) ≈ 0.71 ms at n = 1000 for the Xtion row, so about 0.16 ms here.
                assert!((e.model.dt - m.dt).abs() < 0.5, "{:?}", e.model);
                assert!((e.model.mu - m.mu).abs() < 0.3, "{:?}", e.model);
                assert!(e.log_likelihood >= f.log_likelihood - 1e-6);
            }
        }
    }

    #[test]
    fn rejects_bad_input() {
        assert_eq!(
            mle(&[1.0], Period::Known(25.0)),
            Err(FitError::TooFew { need: 3, got: 1 })
        );
        assert!(matches!(
            mle(&[1.0, f64::NAN, 2.0], Period::Known(25.0)),
            Err(FitError::NotFinite(_))
        ));
        assert!(matches!(
            mle(&[1.0, 2.0, 3.0], Period::Known(-1.0)),
            Err(FitError::NotFinite(_))
        ));
    }

    #[test]
    fn bootstrap_interval_contains_truth_and_gof_accepts_the_true_model() {
        let m = GaussUniform {
            mu: 14.5,
            sigma: 0.5,
            dt: 25.0,
        };
        let y = draw(m, 1000, 3);
        let f = mle(&y, Period::Known(25.0)).expect("fit");
        let b = bootstrap(&y, &f, Period::Known(25.0), 200, 9).expect("bootstrap");
        assert!(b.mu_ci95.0 < m.mu && m.mu < b.mu_ci95.1, "{b:?}");
        assert!(
            b.sigma_ci95.0 < m.sigma && m.sigma < b.sigma_ci95.1,
            "{b:?}"
        );
        assert!(b.p_value > 0.01, "{b:?}");
        // A plain Gaussian fitted to uniform-dominated data is rejected.
        let g = mle(&y, Period::Known(0.0)).expect("gauss");
        let bg = bootstrap(&y, &g, Period::Known(0.0), 100, 9).expect("bootstrap");
        assert!(bg.p_value < 0.02, "{bg:?}");
    }

    #[test]
    fn bootstrap_is_the_same_whatever_the_thread_count() {
        let m = GaussUniform {
            mu: 14.5,
            sigma: 0.5,
            dt: 25.0,
        };
        let y = draw(m, 500, 4);
        let f = mle(&y, Period::Known(25.0)).expect("fit");
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            let count = std::sync::atomic::AtomicUsize::new(0);
            let b = pool.install(|| {
                bootstrap_with(&y, &f, Period::Known(25.0), 60, 0.95, 11, &|| {
                    count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                })
            });
            assert_eq!(count.into_inner(), 60, "one progress call a replicate");
            b.expect("bootstrap")
        };
        let one = run(1);
        assert_eq!(one, run(3));
        assert_eq!(one, run(2));
        // Another seed gives other replicates.
        let other = bootstrap(&y, &f, Period::Known(25.0), 60, 12).expect("bootstrap");
        assert_ne!(one.mu_ci95, other.mu_ci95);
    }
}

#[cfg(test)]
mod hessian_reuse {
    use super::*;

    /// Reusing the convergence pass's Hessian for the standard errors gives what computing
    /// it again at the optimum gives, bit for bit.
    #[test]
    fn the_known_period_fit_reuses_its_hessian_exactly() {
        let m = GaussUniform {
            mu: 3.0,
            sigma: 0.5,
            dt: 25.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut y = Vec::new();
        m.sample_into(&mut rng, 5000, &mut y);
        let f = mle(&y, Period::Known(25.0)).expect("fit");
        let (_, _, h) = derivs2(&y, f.model.mu, f.model.sigma, 25.0);
        let d = inverse_diag(&h);
        assert_eq!(f.se, [d[0], d[1], 0.0]);
    }
}
