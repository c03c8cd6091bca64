//! Measurement tooling for the filter's consistency (not a check; ignored): on simulated
//! throws of a rig, the EKF's mean NEES and NIS per update counted from the initialisation
//! (as `consistency.rs` has them, the truth interpolated between its 1 ms samples) and how
//! many of the first 40 are outside their 95 % bands, per state of eq. 9 the mean normalised
//! squared error every 4 updates, and the measurements' errors against the truth a lag
//! earlier (`lag_uv_us`, `lag_d_us`) per axis: rms, binned by the measured image radius (with
//! the white part, half the mean squared difference of consecutive errors of a track) and by
//! the true image rate, and half the mean squared difference at 1, 2, 5, 10 and 20
//! measurements apart (the persistent part's decay); split into the measurements collected
//! for an initialisation, the first 5 updates, updates 5-40 and the rest.
//!
//! `EVADE_RIG` (default `paper,dvs128-4mm`), `EVADE_SEEDS` (`first,count`, default `1000,40`:
//! not the consistency test's 901-940), `EVADE_EKF` (YAML overriding `EkfConfig`'s defaults,
//! e.g. `{sigma_uv_px: 0.15}`). Run:
//! `cargo test -p evade-runtime --test nees_measure -- --ignored --nocapture`.

#[allow(dead_code)]
mod measured;
#[path = "../../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

use evade_rigs::catalog;
use evade_rigs::sim::truth::ThrowTruth;
use evade_runtime::EkfConfig;
use evade_runtime::{Ekf, Measurement, PredictorConfig, RectifiedRig, Update};
use nalgebra::{Vector3, Vector6};

fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).powi(3)
}

/// Ball position (rectified frame) and velocity at `t_us`, interpolated.
fn truth_at(
    truth: &ThrowTruth,
    geom: &RectifiedRig,
    t_us: i64,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let tr = &truth.trajectory;
    let i = tr.iter().position(|s| s.t_us >= t_us)?;
    let b = &tr[i];
    let (p, v) = if i == 0 || b.t_us == t_us {
        (Vector3::from(b.p_m), Vector3::from(b.v_mps))
    } else {
        let a = &tr[i - 1];
        let f = (t_us - a.t_us) as f64 / (b.t_us - a.t_us) as f64;
        (
            Vector3::from(a.p_m) * (1.0 - f) + Vector3::from(b.p_m) * f,
            Vector3::from(a.v_mps) * (1.0 - f) + Vector3::from(b.v_mps) * f,
        )
    };
    let r = geom.rect_to_body_rotation();
    let t = geom.rect_to_body(&Vector3::zeros());
    Some((r.transpose() * (p - t), r.transpose() * v))
}

/// True image rates (u, v, d) in px/s at `t_us`.
fn rates(truth: &ThrowTruth, geom: &RectifiedRig, t_us: i64) -> [f64; 3] {
    let (Some((a, _)), Some((b, _))) = (
        truth_at(truth, geom, t_us - 1000),
        truth_at(truth, geom, t_us + 1000),
    ) else {
        return [0.0; 3];
    };
    let (qa, qb) = (
        geom.project(&a).expect("front"),
        geom.project(&b).expect("front"),
    );
    [
        (qb.x - qa.x) / 2e-3,
        (qb.y - qa.y) / 2e-3,
        (qb.z - qa.z) / 2e-3,
    ]
}

#[derive(Default, Clone)]
struct Track {
    nees: Vec<f64>,
    comp: Vec<[f64; 6]>,
    nis: Vec<f64>,
}

/// Per measurement: errors (u, v, d) against the lagged truth, radius, depth, track index.
type MErr = ([f64; 3], f64, f64, usize, usize, f64, [f64; 3]);

fn run(rig: &evade_rigs::Rig, seed: u64, config: &PredictorConfig) -> (Vec<Track>, Vec<MErr>) {
    let (truth, geom, ms) = measured::measured_throw(rig, seed, config);
    let c = geom.centre();
    let (f, b) = (geom.f_px(), geom.baseline_m());
    let mut errs = Vec::new();
    let lag_uv = config.ekf.lag_uv_us.round() as i64;
    let lag_d = config.ekf.lag_d_us.round() as i64;
    let mut track_id = seed as usize * 100;
    let mut ekf = Ekf::new(&config.ekf, f, b, geom.gravity_rect_mps2());
    let mut cur = Track::default();
    let mut tracks = Vec::new();
    let close = |cur: &mut Track, tracks: &mut Vec<Track>| {
        if cur.nees.first().is_some_and(|&n| n <= 22.46) {
            tracks.push(std::mem::take(cur));
        } else if let Some(n) = cur.nees.first() {
            eprintln!(
                "    elsewhere: NEES0 {n:.1} comps {:?}",
                cur.comp[0].map(|c| (c * 10.0).round() / 10.0)
            );
        }
        *cur = Track::default();
    };
    for (t_us, u, v, d, r_px) in ms {
        let collecting = !ekf.is_initialised();
        let up = ekf.update(Measurement {
            t_us,
            d,
            x: u - c.x,
            y: v - c.y,
            radius_px: r_px,
        });
        if collecting {
            if let (Some((puv, _)), Some((pd, _))) = (
                truth_at(&truth, &geom, t_us - lag_uv),
                truth_at(&truth, &geom, t_us - lag_d),
            ) {
                let q = geom.project(&puv).expect("front");
                let qd = geom.project(&pd).expect("front");
                let rate = rates(&truth, &geom, t_us - lag_uv);
                errs.push((
                    [u - q.x, v - q.y, d - qd.z],
                    r_px,
                    puv.z,
                    track_id + 1_000_000,
                    1_000_000,
                    f * truth.ball_radius_m / puv.z,
                    rate,
                ));
            }
        }
        match up {
            Update::Initialised => {
                close(&mut cur, &mut tracks);
                track_id += 1;
            }
            Update::Accepted(e) => cur.nis.push(e),
            Update::Reset(_) => {
                close(&mut cur, &mut tracks);
                continue;
            }
            _ => continue,
        }
        if let (Some((puv, _)), Some((pd, _))) = (
            truth_at(&truth, &geom, t_us - lag_uv),
            truth_at(&truth, &geom, t_us - lag_d),
        ) {
            let q = geom.project(&puv).expect("front");
            let qd = geom.project(&pd).expect("front");
            let k = cur.nees.len();
            let rate = rates(&truth, &geom, t_us - lag_uv);
            errs.push((
                [u - q.x, v - q.y, d - qd.z],
                r_px,
                puv.z,
                track_id,
                k,
                f * truth.ball_radius_m / puv.z,
                rate,
            ));
        }
        let Some((pr, vr)) = truth_at(&truth, &geom, t_us) else {
            break;
        };
        let tx = Vector6::new(
            f * b / pr.z,
            vr.z,
            f * pr.x / pr.z,
            vr.x,
            f * pr.y / pr.z,
            vr.y,
        );
        let (x, _) = ekf.state();
        let e = x - tx;
        let pm = ekf.covariance();
        let Some(chol) = pm.cholesky() else { break };
        cur.nees.push(e.dot(&chol.solve(&e)));
        cur.comp
            .push(std::array::from_fn(|i| e[i] * e[i] / pm[(i, i)]));
    }
    close(&mut cur, &mut tracks);
    (tracks, errs)
}

#[test]
#[ignore = "measurement tooling"]
fn measure() {
    let mut config = PredictorConfig::default();
    if let Ok(y) = std::env::var("EVADE_EKF") {
        config.ekf = serde_yaml::from_str::<EkfConfig>(&y).expect("EVADE_EKF");
    }
    let seeds = std::env::var("EVADE_SEEDS").unwrap_or("1000,40".into());
    let (first, count) = seeds.split_once(',').expect("first,count");
    let (first, count): (u64, u64) = (
        first.parse().expect("first seed"),
        count.parse().expect("seed count"),
    );
    let rigs = std::env::var("EVADE_RIG").unwrap_or("paper,dvs128-4mm".into());
    for rig_name in rigs.split(',') {
        let rig = catalog::load_rig(rig_name).expect("rig");
        let res: Vec<(Vec<Track>, Vec<MErr>)> = std::thread::scope(|s| {
            let ws: Vec<_> = (0..2u64)
                .map(|w| {
                    let (rig, config) = (&rig, &config);
                    s.spawn(move || {
                        (first..first + count)
                            .filter(|i| i % 2 == w)
                            .map(|i| run(rig, i, config))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            ws.into_iter()
                .flat_map(|w| w.join().expect("worker"))
                .collect()
        });
        let mut tracks = Vec::new();
        let mut errs = Vec::new();
        for (t, e) in res {
            tracks.extend(t);
            errs.extend(e);
        }
        let upto = 40;
        let mut outside = 0;
        let mut worst = String::new();
        for (what, dof) in [("NEES", 6.0), ("NIS", 3.0)] {
            let mut line = format!("{rig_name} {what}:");
            for k in 0..upto {
                let vals: Vec<f64> = tracks
                    .iter()
                    .filter_map(|r| if dof == 6.0 { &r.nees } else { &r.nis }.get(k).copied())
                    .collect();
                if vals.len() < 10 {
                    break;
                }
                let n = vals.len() as f64;
                let mean = vals.iter().sum::<f64>() / n;
                let (lo, hi) = (
                    chi2_quantile(dof * n, -1.96) / n,
                    chi2_quantile(dof * n, 1.96) / n,
                );
                line.push_str(&format!(" {mean:.1}"));
                if !(lo..=hi).contains(&mean) {
                    outside += 1;
                    worst.push_str(&format!(" {what}{k}:{mean:.2}"));
                }
            }
            eprintln!("{line}");
        }
        eprintln!(
            "{rig_name}: {} tracks, {outside} of 80 outside:{worst}",
            tracks.len()
        );
        let names = ["d", "vz", "x", "vx", "y", "vy"];
        for (i, nm) in names.iter().enumerate() {
            let mut line = format!("  {nm}:");
            for k in (0..upto).step_by(4) {
                let vals: Vec<f64> = tracks
                    .iter()
                    .filter_map(|r| r.comp.get(k).map(|c| c[i]))
                    .collect();
                if vals.len() < 10 {
                    break;
                }
                line.push_str(&format!(
                    " {:.2}",
                    vals.iter().sum::<f64>() / vals.len() as f64
                ));
            }
            eprintln!("{line}");
        }
        for (label, sel) in [
            ("collecting", 1_000_000usize..1_000_001),
            ("k<5", 0..5),
            ("k5-40", 5..40),
            ("k>=40", 40..100000),
        ] {
            let es: Vec<&MErr> = errs.iter().filter(|e| sel.contains(&e.4)).collect();
            stats(label, &es);
        }
    }
}

fn stats(label: &str, errs: &[&MErr]) {
    let n = errs.len() as f64;
    let rm = errs.iter().map(|e| e.1).sum::<f64>() / n;
    let tr = errs.iter().map(|e| e.5).sum::<f64>() / n;
    let z = errs.iter().map(|e| e.2).sum::<f64>() / n;
    eprintln!("  {label}: n {n} mean r_px {rm:.2} true image radius {tr:.2} depth {z:.2}");
    for k in 0..3 {
        let m = errs.iter().map(|e| e.0[k]).sum::<f64>() / n;
        let s = (errs.iter().map(|e| (e.0[k] - m).powi(2)).sum::<f64>() / n).sqrt();
        let rms = (errs.iter().map(|e| e.0[k].powi(2)).sum::<f64>() / n).sqrt();
        let mut line = format!("   axis {k}: mean {m:.3} sd {s:.3} rms {rms:.3}; by r:");
        for (lo, hi) in [
            (0.0, 1.6),
            (1.6, 1.8),
            (1.8, 2.0),
            (2.0, 2.3),
            (2.3, 2.7),
            (2.7, 3.3),
            (3.3, 4.0),
            (4.0, 100.0),
        ] {
            let v: Vec<&&MErr> = errs.iter().filter(|e| e.1 >= lo && e.1 < hi).collect();
            if v.len() < 5 {
                continue;
            }
            let rr = v.iter().map(|e| e.1).sum::<f64>() / v.len() as f64;
            let ss = (v.iter().map(|e| e.0[k].powi(2)).sum::<f64>() / v.len() as f64).sqrt();
            // white: half the mean squared difference with the next measurement of the track
            let mut acc = 0.0;
            let mut cnt = 0;
            for w in errs.windows(2) {
                if w[0].3 == w[1].3 && w[0].1 >= lo && w[0].1 < hi {
                    acc += (w[1].0[k] - w[0].0[k]).powi(2) / 2.0;
                    cnt += 1;
                }
            }
            line.push_str(&format!(
                " [r{rr:.2} n{} rms{ss:.3} w{:.3}]",
                v.len(),
                (acc / cnt.max(1) as f64).sqrt()
            ));
        }
        eprintln!("{line}");
        let mut line = String::from("     by |rate| px/s:");
        for (lo, hi) in [
            (0.0, 10.0),
            (10.0, 20.0),
            (20.0, 40.0),
            (40.0, 80.0),
            (80.0, 160.0),
            (160.0, 320.0),
            (320.0, 1e9),
        ] {
            let v: Vec<&&MErr> = errs
                .iter()
                .filter(|e| e.6[k].abs() >= lo && e.6[k].abs() < hi)
                .collect();
            if v.len() < 5 {
                continue;
            }
            let rr = v.iter().map(|e| e.6[k].abs()).sum::<f64>() / v.len() as f64;
            let r_px = v.iter().map(|e| e.1).sum::<f64>() / v.len() as f64;
            let ss = (v.iter().map(|e| e.0[k].powi(2)).sum::<f64>() / v.len() as f64).sqrt();
            line.push_str(&format!(
                " [rate{rr:.0} r{r_px:.2} n{} rms{ss:.3}]",
                v.len()
            ));
        }
        eprintln!("{line}");
        let mut line = String::from("     half var of differences at lags 1,2,5,10,20:");
        for lag in [1usize, 2, 5, 10, 20] {
            let mut acc = 0.0;
            let mut cnt = 0;
            for w in errs.windows(lag + 1) {
                if w[0].3 == w[lag].3 {
                    acc += (w[lag].0[k] - w[0].0[k]).powi(2) / 2.0;
                    cnt += 1;
                }
            }
            line.push_str(&format!(" {:.4}", acc / cnt.max(1) as f64));
        }
        line.push_str(&format!(" (ms {:.4})", rms * rms));
        eprintln!("{line}");
    }
}
