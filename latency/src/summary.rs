//! One fitted direction as `evade latency fit --json` and the reports print it.

use serde::Serialize;

use crate::fit::{FitError, Period, bootstrap_with, method_of_moments, mle};

/// The method-of-moments values printed beside the MLE ones.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MomSummary {
    /// `μ`, ms.
    pub mu_ms: f64,
    /// `σ`, ms; `null` when the variance estimate is not positive.
    pub sigma_ms: Option<f64>,
}

/// Goodness of fit.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GofSummary {
    /// Kolmogorov-Smirnov statistic.
    pub ks: f64,
    /// Parametric-bootstrap p-value.
    pub p_value: f64,
}

/// The fit of one set of samples.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FitSummary {
    /// Samples.
    pub n: usize,
    /// MLE `μ`, ms.
    pub mu_ms: f64,
    /// MLE `σ`, ms.
    pub sigma_ms: f64,
    /// 95 % interval for `μ`.
    pub mu_ci95_ms: [f64; 2],
    /// 95 % interval for `σ`.
    pub sigma_ci95_ms: [f64; 2],
    /// Frame period used or estimated, ms.
    pub dt_ms: f64,
    /// 95 % interval for `Δt` when estimated.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dt_ci95_ms: Option<[f64; 2]>,
    /// Where `dt_ms` comes from: `given`, `estimated`, or `measured` (frame timestamps).
    pub dt_source: String,
    /// Always `mle`.
    pub method: &'static str,
    /// Goodness of fit.
    pub gof: GofSummary,
    /// The paper's method of moments, for comparison.
    pub mom: MomSummary,
    /// Percentiles of the samples: p50, p90, p99 and the maximum, ms.
    pub percentiles_ms: Percentiles,
}

/// Sample percentiles.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest sample.
    pub max: f64,
}

/// Percentiles by [`evade_rigs::quantile_sorted`]; NaN for no samples.
fn percentiles(y: &[f64]) -> Percentiles {
    let mut s = y.to_vec();
    s.sort_by(f64::total_cmp);
    let q = |p: f64| evade_rigs::quantile_sorted(&s, p).unwrap_or(f64::NAN);
    Percentiles {
        p50: q(0.5),
        p90: q(0.9),
        p99: q(0.99),
        max: q(1.0),
    }
}

/// Fits `y` with `period` and bootstraps `replicates` times.
pub fn summarise(
    y: &[f64],
    period: Period,
    dt_source: &str,
    replicates: usize,
    seed: u64,
) -> Result<FitSummary, FitError> {
    summarise_with(y, period, dt_source, replicates, seed, &|| {})
}

/// [`summarise`], calling `progress` after each bootstrap replicate (from rayon's threads).
pub fn summarise_with(
    y: &[f64],
    period: Period,
    dt_source: &str,
    replicates: usize,
    seed: u64,
    progress: &(dyn Fn() + Sync),
) -> Result<FitSummary, FitError> {
    if let (Some(lo), Some(hi)) = (
        y.iter().copied().reduce(f64::min),
        y.iter().copied().reduce(f64::max),
    ) && y.len() > 1
        && hi - lo <= 1e-9 * hi.abs().max(1.0)
    {
        return Err(FitError::NotFinite(format!(
            "all {} samples are {lo} ms: without spread neither sigma nor an interval can be fitted",
            y.len()
        )));
    }
    let f = mle(y, period)?;
    let b = bootstrap_with(y, &f, period, replicates, 0.95, seed, progress)?;
    let mom = method_of_moments(y, f.model.dt);
    let fitted = [
        f.model.mu,
        f.model.sigma,
        b.mu_ci95.0,
        b.mu_ci95.1,
        b.sigma_ci95.0,
        b.sigma_ci95.1,
    ];
    if fitted.iter().any(|v| !v.is_finite()) {
        return Err(FitError::NoConvergence(format!(
            "the fit or its bootstrap gave non-finite values (mu {}, sigma {}, intervals \
             [{}, {}], [{}, {}]): the samples do not fit the model with this frame period",
            fitted[0], fitted[1], fitted[2], fitted[3], fitted[4], fitted[5]
        )));
    }
    Ok(FitSummary {
        n: y.len(),
        mu_ms: f.model.mu,
        sigma_ms: f.model.sigma,
        mu_ci95_ms: [b.mu_ci95.0, b.mu_ci95.1],
        sigma_ci95_ms: [b.sigma_ci95.0, b.sigma_ci95.1],
        dt_ms: f.model.dt,
        dt_ci95_ms: b.dt_ci95.map(|(a, c)| [a, c]),
        dt_source: dt_source.to_string(),
        method: "mle",
        gof: GofSummary {
            ks: b.ks,
            p_value: b.p_value,
        },
        mom: MomSummary {
            mu_ms: mom.mu,
            sigma_ms: mom.sigma,
        },
        percentiles_ms: percentiles(y),
    })
}
