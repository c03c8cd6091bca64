//! The latency model of Mueggler et al. 2015, section IV: `Y = N(μ, σ) + U(0, Δt)`, a Gaussian
//! sensor-and-transfer delay plus a uniform wait for the next frame (`Δt = 1/frame rate`,
//! `Δt = 0` for an asynchronous DVS).
//!
//! Density `f(y) = [Φ((y − μ)/σ) − Φ((y − μ − Δt)/σ)] / Δt` and distribution function
//! `F(y) = [G(y − μ) − G(y − μ − Δt)] / Δt` with `G(x) = x·Φ(x/σ) + σ·φ(x/σ)`; `φ` and `Φ`
//! are statrs' standard normal, differences taken on the side of the tail to avoid
//! cancellation.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use statrs::distribution::{Continuous, ContinuousCDF, Normal as StdNormal};

/// The standard normal `N(0, 1)` of statrs.
#[inline]
fn standard() -> StdNormal {
    StdNormal::standard()
}

/// Standard normal density `φ(x)` (statrs).
#[inline]
pub fn phi(x: f64) -> f64 {
    standard().pdf(x)
}

/// Standard normal distribution function `Φ(x)` (statrs).
#[inline]
pub fn big_phi(x: f64) -> f64 {
    standard().cdf(x)
}

/// `Φ(a) − Φ(b)` for `a ≥ b`, accurate in both tails: the difference of statrs' survival
/// functions `Q(b) − Q(a)` above zero, of its distribution functions below.
#[inline]
pub fn phi_diff(a: f64, b: f64) -> f64 {
    let n = standard();
    if b > 0.0 {
        n.sf(b) - n.sf(a)
    } else {
        n.cdf(a) - n.cdf(b)
    }
}

/// `Y = N(μ, σ) + U(0, Δt)`, all in milliseconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaussUniform {
    /// Mean of the Gaussian part.
    pub mu: f64,
    /// Standard deviation of the Gaussian part.
    pub sigma: f64,
    /// Width of the uniform part (the frame period); 0 for a plain Gaussian.
    pub dt: f64,
}

impl GaussUniform {
    /// The density at `y` (Eq. of section IV, convolution of the two parts).
    pub fn pdf(&self, y: f64) -> f64 {
        if self.dt <= 0.0 {
            return phi((y - self.mu) / self.sigma) / self.sigma;
        }
        let a = (y - self.mu) / self.sigma;
        let b = (y - self.mu - self.dt) / self.sigma;
        phi_diff(a, b) / self.dt
    }

    /// The distribution function at `y`.
    pub fn cdf(&self, y: f64) -> f64 {
        if self.dt <= 0.0 {
            return big_phi((y - self.mu) / self.sigma);
        }
        let g = |x: f64| x * big_phi(x / self.sigma) + self.sigma * phi(x / self.sigma);
        ((g(y - self.mu) - g(y - self.mu - self.dt)) / self.dt).clamp(0.0, 1.0)
    }

    /// Mean `μ + Δt/2`.
    pub fn mean(&self) -> f64 {
        self.mu + self.dt / 2.0
    }

    /// Variance `σ² + Δt²/12`.
    pub fn variance(&self) -> f64 {
        self.sigma * self.sigma + self.dt * self.dt / 12.0
    }

    /// Draws `n` samples.
    pub fn sample_into(&self, rng: &mut impl Rng, n: usize, out: &mut Vec<f64>) {
        out.clear();
        let normal = Normal::new(self.mu, self.sigma.max(1e-12)).ok();
        for _ in 0..n {
            let g = normal.map_or(self.mu, |d| d.sample(rng));
            let u = if self.dt > 0.0 {
                rng.random::<f64>() * self.dt
            } else {
                0.0
            };
            out.push(g + u);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// statrs' normal against values from the C library's `erfc` (Python's `math.erfc`).
    /// statrs' `erfc` is good to about 1e-10 relative (Φ(1.96) is 1.1e-12 high, Φ(10) − Φ(9)
    /// 5e-11 and Φ(−1) − Φ(−2) 1.1e-10 relative), so the tolerance is 1e-9.
    #[test]
    fn normal_functions_match_hand_values() {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();
        assert!(close(phi(0.0), 0.398_942_280_401_432_7));
        assert!(close(phi(2.0), 0.053_990_966_513_188_06));
        assert!(close(big_phi(1.96), 0.975_002_104_851_779_5));
        // Upper tail: Φ(10) − Φ(9) is 0 when written as a difference of distribution functions.
        assert!(close(phi_diff(10.0, 9.0), 1.128_512_207_423_600_6e-19));
        assert!(close(phi_diff(-1.0, -2.0), 0.135_905_121_983_277_87));
    }

    #[test]
    fn density_integrates_to_one_and_matches_cdf() {
        for m in [
            GaussUniform {
                mu: 14.5,
                sigma: 0.5,
                dt: 25.0,
            },
            GaussUniform {
                mu: 28.0,
                sigma: 2.7,
                dt: 33.3,
            },
            GaussUniform {
                mu: 2.8,
                sigma: 0.3,
                dt: 0.0,
            },
        ] {
            let (lo, hi) = (m.mu - 10.0 * m.sigma, m.mu + m.dt + 10.0 * m.sigma);
            let n = 200_000;
            let h = (hi - lo) / n as f64;
            let mut integral = 0.0;
            for i in 0..n {
                let y = lo + (i as f64 + 0.5) * h;
                integral += m.pdf(y) * h;
                if i % 20_000 == 0 {
                    // F(y) from the midpoint integral so far.
                    assert!((m.cdf(y + h / 2.0) - integral).abs() < 1e-6, "{m:?} at {y}");
                }
            }
            assert!((integral - 1.0).abs() < 1e-6, "{m:?}: {integral}");
        }
    }

    #[test]
    fn sample_moments() {
        let m = GaussUniform {
            mu: 14.5,
            sigma: 0.5,
            dt: 25.0,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut v = Vec::new();
        m.sample_into(&mut rng, 400_000, &mut v);
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / v.len() as f64;
        assert!((mean - m.mean()).abs() < 0.05);
        assert!((var / m.variance() - 1.0).abs() < 0.01);
    }
}
