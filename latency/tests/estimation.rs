//! The estimators against the truth: 200 simulated repetitions of the BlueFOX laptop row, and
//! every row of Tables I and II from n = 1000.

use evade_latency::fit::{Period, bootstrap, bootstrap_at, method_of_moments, mle};
use evade_latency::model::GaussUniform;
use evade_latency::paper::TABLES;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

struct Rep {
    mu: f64,
    sigma: f64,
    mom_sigma: Option<f64>,
    mu_covered: bool,
    sigma_covered: bool,
}

fn repetition(truth: GaussUniform, n: usize, seed: u64, boot: usize) -> Rep {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut y = Vec::new();
    truth.sample_into(&mut rng, n, &mut y);
    let period = Period::Known(truth.dt);
    let f = mle(&y, period).expect("fit");
    let b = bootstrap(&y, &f, period, boot, seed ^ 0xB007).expect("bootstrap");
    Rep {
        mu: f.model.mu,
        sigma: f.model.sigma,
        mom_sigma: method_of_moments(&y, truth.dt).sigma,
        mu_covered: b.mu_ci95.0 <= truth.mu && truth.mu <= b.mu_ci95.1,
        sigma_covered: b.sigma_ci95.0 <= truth.sigma && truth.sigma <= b.sigma_ci95.1,
    }
}

#[test]
fn bluefox_laptop_200_repetitions() {
    let truth = GaussUniform {
        mu: 14.5,
        sigma: 0.5,
        dt: 25.0,
    };
    let reps: Vec<Rep> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..2)
            .map(|half| {
                s.spawn(move || {
                    (0..100)
                        .map(|k| repetition(truth, 1000, 2 * k + half, 200))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("thread"))
            .collect()
    });
    let n = reps.len() as f64;
    let sigma_rmse = (reps
        .iter()
        .map(|r| (r.sigma - truth.sigma).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    let mu_bias = reps.iter().map(|r| r.mu - truth.mu).sum::<f64>() / n;
    let mom_negative = reps.iter().filter(|r| r.mom_sigma.is_none()).count();
    let cover_mu = reps.iter().filter(|r| r.mu_covered).count() as f64 / n;
    let cover_sigma = reps.iter().filter(|r| r.sigma_covered).count() as f64 / n;
    eprintln!(
        "MLE sigma RMSE {sigma_rmse:.4} ms, mu bias {mu_bias:.4} ms; MoM sigma unresolved in {mom_negative}/200; \
         95% coverage mu {cover_mu:.3}, sigma {cover_sigma:.3}"
    );
    assert!(sigma_rmse <= 0.1, "sigma RMSE {sigma_rmse}");
    assert!(mu_bias.abs() <= 0.05, "mu bias {mu_bias}");
    assert!((cover_mu - 0.95).abs() <= 0.03, "mu coverage {cover_mu}");
    assert!(
        (cover_sigma - 0.95).abs() <= 0.03,
        "sigma coverage {cover_sigma}"
    );
    // The method of moments cannot resolve this sigma: its variance estimate is often negative.
    assert!(mom_negative > 40, "{mom_negative}");
}

/// Twelve independent 95 % intervals miss the truth about 0.6 times on average, so the test
/// asks all twelve to cover it at 99.9 % (a miss has 1.2 % probability) and at least ten at
/// 95 % (two or more misses: 12 %; three or more: 2 %).
#[test]
fn every_table_row_is_recovered_within_its_interval() {
    let mut covered95 = 0;
    let mut total = 0;
    for (i, row) in TABLES.iter().enumerate() {
        for (j, (dir, d)) in [("on", row.on), ("off", row.off)].into_iter().enumerate() {
            let truth = GaussUniform {
                mu: d.mu_ms,
                sigma: d.sigma_ms,
                dt: row.dt_ms,
            };
            let mut rng = ChaCha8Rng::seed_from_u64(100 + 2 * i as u64 + j as u64);
            let mut y = Vec::new();
            truth.sample_into(&mut rng, 1000, &mut y);
            let period = Period::Known(row.dt_ms);
            let f = mle(&y, period).expect("fit");
            // Printed in full so that a change of solver can be compared figure by figure.
            let e = mle(&y, Period::Estimate);
            eprintln!(
                "{} {} {dir}: known dt: mu {:.9} sigma {:.9} se {:.9?}; estimated dt: {:?}",
                row.sensor,
                row.platform,
                f.model.mu,
                f.model.sigma,
                f.se,
                e.map(|e| (e.model.mu, e.model.sigma, e.model.dt, e.se))
            );
            let wide = bootstrap_at(&y, &f, period, 400, 0.999, 7).expect("bootstrap");
            let b = bootstrap(&y, &f, period, 400, 7).expect("bootstrap");
            let inside = |ci: (f64, f64), v: f64| ci.0 <= v && v <= ci.1;
            assert!(
                inside(wide.mu_ci95, truth.mu) && inside(wide.sigma_ci95, truth.sigma),
                "{} {} {dir}: {truth:?} outside {:?} / {:?}",
                row.sensor,
                row.platform,
                wide.mu_ci95,
                wide.sigma_ci95
            );
            total += 1;
            if inside(b.mu_ci95, truth.mu) && inside(b.sigma_ci95, truth.sigma) {
                covered95 += 1;
            } else {
                eprintln!(
                    "{} {} {dir}: outside the 95 % interval",
                    row.sensor, row.platform
                );
            }
        }
    }
    assert!(
        covered95 >= total - 2,
        "{covered95} of {total} rows inside their 95 % intervals"
    );
}
