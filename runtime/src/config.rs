//! Every parameter of the predictor in one struct, with the paper's values as defaults where
//! it gives them (and documented choices where it does not), loadable from YAML.

use serde::{Deserialize, Serialize};

/// Circle trackers (paper section V-A, eqs. 1-4) and their life cycle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// Position smoothing `alpha_p` (eq. 2). The paper's 0.01 lags a 10 cm ball at 4-6 m by
    /// 1.5 px at a DVS128's 2-4 k events/s for it (a 33 ms time constant); evade's default is
    /// 0.05 (jAER's cluster trackers' mixing factor), with the trackers also moving by their
    /// estimated image velocity.
    pub alpha_p: f64,
    /// Radius smoothing `alpha_r`.
    pub alpha_r: f64,
    /// Radius-variance smoothing `alpha_sigma`.
    pub alpha_sigma: f64,
    /// Activity decay time constant `tau` (eq. 3), µs. The paper does not give it; with its
    /// activity threshold of 15, 100 ms lets a ball at 5 m (2-4 k events/s) count.
    pub tau_us: f64,
    /// Number of directional activities `k` (eq. 4).
    pub sectors: usize,
    /// A tracker counts only with activity above this (the paper: 15).
    pub min_activity: f64,
    /// ... and uniformity `gamma` above this (the paper: 0.7).
    pub min_uniformity: f64,
    /// Below this radius the uniformity is not required (0: always required), px.
    pub uniformity_min_radius_px: f64,
    /// Allowed radius interval, px.
    pub radius_px: (f64, f64),
    /// Allowed radius standard deviation interval, px.
    pub sigma_px: (f64, f64),
    /// Allowed variance-to-mean ratio of the radius, px.
    pub variance_to_mean: (f64, f64),
    /// An event updates its best tracker only if the score (eq. 1, scaled so its peak is 1)
    /// reaches this (`delta_p` of Fig. 6).
    pub min_score: f64,
    /// The radius score's σ never falls below this, px (events are on a pixel grid).
    pub sigma_floor_px: f64,
    /// Most trackers per camera.
    pub max_trackers: usize,
    /// Spawning: unexplained events are counted in cells of this size, px.
    pub seed_cell_px: f64,
    /// A cell with this many unexplained events within `seed_tau_us` spawns a tracker.
    pub seed_events: f64,
    /// Decay time of the unexplained-event counts, µs: short, so a moving object's trail
    /// does not inflate the spawned tracker's radius.
    pub seed_tau_us: f64,
    /// Initial radius of a spawned tracker, px.
    pub seed_radius_px: f64,
    /// Time constant of a tracker's image velocity estimate, µs (0: trackers do not move
    /// between events).
    pub velocity_tau_us: f64,
    /// Trackers whose activity falls below this die.
    pub kill_activity: f64,
    /// Two trackers closer than this fraction of the larger radius (plus 1 px) merge (1: one
    /// centre inside the other's circle).
    pub merge_fraction: f64,
    /// Only trackers at least this old merge, µs (a newly spawned tracker first gathers
    /// activity, so that one spawned on an object's new position can win over a stale one).
    pub merge_min_age_us: i64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            alpha_p: 0.05,
            alpha_r: 0.002,
            alpha_sigma: 0.005,
            tau_us: 100_000.0,
            sectors: 8,
            min_activity: 15.0,
            min_uniformity: 0.7,
            uniformity_min_radius_px: 0.0,
            radius_px: (0.3, 40.0),
            sigma_px: (0.0, 20.0),
            variance_to_mean: (0.0, 4.0),
            min_score: 0.05,
            sigma_floor_px: 0.5,
            max_trackers: 8,
            seed_cell_px: 8.0,
            seed_events: 8.0,
            seed_tau_us: 5_000.0,
            seed_radius_px: 1.5,
            velocity_tau_us: 20_000.0,
            kill_activity: 0.5,
            merge_fraction: 1.0,
            merge_min_age_us: 10_000,
        }
    }
}

/// Stereo matching of active trackers (section V-B).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StereoConfig {
    /// Rows of matched trackers differ by at most this, px (rectified).
    pub max_row_difference_px: f64,
    /// Radii differ by at most this factor.
    pub max_radius_ratio: f64,
    /// Largest disparity considered, px.
    pub max_disparity_px: f64,
}

impl Default for StereoConfig {
    fn default() -> Self {
        StereoConfig {
            max_row_difference_px: 3.0,
            max_radius_ratio: 2.0,
            max_disparity_px: 60.0,
        }
    }
}

/// Sub-pixel disparity by SAE correlation (section V-C, eqs. 5-7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DisparityConfig {
    /// `Delta T` of eq. 7, µs (the paper: 50 ms).
    pub delta_t_us: f64,
    /// The correlated window reaches this many tracker radii (plus 2 px) around the tracker.
    pub window_radii: f64,
    /// Search this many pixels either side of the trackers' disparity.
    pub search_px: f64,
    /// A refined disparity further than this from the matched trackers' own disparity is
    /// refused, px: the refinement sharpens the trackers' match (section V-B), it does not
    /// replace it. Where the two disagree, the correlation has locked onto something else
    /// than the tracked object's outline (an oblique edge seen with a vertical offset between
    /// the rows, the aperture problem), and its disparity is not the object's.
    pub max_refinement_px: f64,
    /// Refuse a refinement whose surfaces match best at a vertical offset beyond this, px
    /// (estimated from the scores one row up, on the row and one row down; 0: no check): the
    /// rows are not aligned there, and an oblique edge's shift along the row then measures
    /// the misalignment, not the disparity.
    pub max_row_offset_px: f64,
    /// Coarse step, px (the paper: 1).
    pub coarse_step_px: f64,
    /// Fine step, px (the paper: 0.1).
    pub fine_step_px: f64,
    /// The image position is the centre of mass of the left window's events of the last
    /// this many µs (shorter than `delta_t_us`, so a moving ball's trail does not drag it
    /// back).
    pub centroid_dt_us: f64,
    /// One stereo measurement at most every this many µs.
    pub interval_us: i64,
}

impl Default for DisparityConfig {
    fn default() -> Self {
        DisparityConfig {
            delta_t_us: 50_000.0,
            window_radii: 2.0,
            search_px: 3.0,
            max_refinement_px: 1.5,
            max_row_offset_px: 0.75,
            coarse_step_px: 1.0,
            fine_step_px: 0.1,
            centroid_dt_us: 10_000.0,
            interval_us: 2_000,
        }
    }
}

/// The mixed-state EKF (section V-D, eqs. 9-12).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EkfConfig {
    /// Measurement noise of the disparity, px (1σ). The SAE matching's errors are about
    /// 0.2 px, but correlated over tens of milliseconds; a white-noise model needs more.
    pub sigma_d_px: f64,
    /// Measurement noise of the image position, px (1σ): the recent-event centroid's errors
    /// are 0.3-0.7 px and correlated in time as well.
    pub sigma_uv_px: f64,
    /// Unmodelled acceleration across the optical axis (spin, wind), m/s² (1σ, white): a
    /// thrown ball's sideways accelerations are small next to gravity, which is modelled.
    pub accel_noise_mps2: f64,
    /// Unmodelled acceleration along the optical axis, m/s²: air drag decelerates a ball
    /// along its flight, which for a ball thrown at the vehicle is nearly the optical axis (a
    /// 10 cm ball at 10 m/s: about 4 m/s²).
    pub accel_noise_z_mps2: f64,
    /// Measurements for the least-squares initialisation (the paper: 4).
    pub init_measurements: usize,
    /// The initialisation's prior on the velocity, m/s (1σ per axis, zero mean): a thrown
    /// object's velocity. A few measurements over a few milliseconds say almost nothing about
    /// the velocity along the optical axis (σ of hundreds of m/s at 5 m); the prior keeps the
    /// first state and its covariance honest instead of starting from a least-squares slope
    /// dominated by noise.
    pub velocity_prior_mps: f64,
    /// The initialisation's consensus gate: a collected measurement whose disparity is this
    /// far (χ², 1 dof) from the median of the collected ones is an outlier and is dropped
    /// before the filter starts.
    pub init_gate_chi2: f64,
    /// Updates over which the disparity innovations' mean is taken for the consistency test
    /// of the decision ([`crate::ekf::Ekf::innovation_bias`]).
    pub bias_window: usize,
    /// The first measurements must span at least this, µs.
    pub init_span_us: i64,
    /// Validation gate on the normalised innovation (χ², 3 dof); 14.16 is the 3σ-equivalent
    /// 99.73 % gate.
    pub gate_chi2: f64,
    /// This many rejected measurements in a row reset the track.
    pub max_rejections: usize,
    /// Integration step of the discretised dynamics, µs.
    pub max_step_us: f64,
}

impl Default for EkfConfig {
    fn default() -> Self {
        EkfConfig {
            sigma_d_px: 0.5,
            sigma_uv_px: 1.0,
            accel_noise_mps2: 0.5,
            accel_noise_z_mps2: 4.0,
            init_measurements: 4,
            velocity_prior_mps: 15.0,
            init_gate_chi2: 9.0,
            bias_window: 20,
            init_span_us: 4_000,
            gate_chi2: 14.16,
            max_rejections: 6,
            max_step_us: 1_000.0,
        }
    }
}

/// The maneuver decision (sections V-E and V-F, eqs. 13-19).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DecisionConfig {
    /// Confidence level of the decision, in (0.5, 1): the critical point's ellipse of eq. 17
    /// is scaled to hold this probability (`k = sqrt(-2 ln(1 - c))`: 3.03 at the default 99 %,
    /// 3.44 at the paper's 99.73 %), and the ball's arrival must be in the future with it (the
    /// one-sided normal quantile: 2.33 at 99 %); see [`crate::decision`]. The paper's 99.73 %
    /// costs 0.03 s of median margin on the simulated throws (0.29 s against 0.32 s).
    pub confidence: f64,
    /// `sigma_lambda` of eqs. 18-19: predictions whose largest covariance eigenvalue exceeds
    /// this are not trusted, m². `None`: `(r_safe / k)^2`, i.e. a prediction is trusted once
    /// its confidence ellipse is no wider than the safety sphere.
    pub max_eigenvalue_m2: Option<f64>,
    /// A warning needs this many consecutive collision decisions (1: the first one warns).
    pub consecutive: usize,
    /// ... and a track confirmed by at least this many accepted updates since its
    /// initialisation (right after the least-squares start, the filter's covariance does not
    /// yet reflect the measurements' correlated errors).
    pub min_track_updates: u64,
    /// Safety radius override, metres (`None`: from the calibration).
    pub safety_radius_m: Option<f64>,
    /// Ignore predictions whose critical time is further ahead than this, s.
    pub horizon_s: f64,
    /// Plausibility: a state faster than this cannot be a thrown object and never warns, m/s.
    pub max_speed_mps: f64,
    /// Plausibility: a state whose disparity is below this is beyond the rig's measurable
    /// range (`Z > f b / min_disparity_px`) and never warns, px. States nearer than the
    /// stereo search reaches (`stereo.max_disparity_px`) never warn either, nor do states
    /// moving away from the cameras (`Zdot >= 0`: coming from behind them).
    pub min_disparity_px: f64,
}

impl Default for DecisionConfig {
    fn default() -> Self {
        DecisionConfig {
            confidence: 0.99,
            max_eigenvalue_m2: None,
            consecutive: 3,
            min_track_updates: 20,
            safety_radius_m: None,
            horizon_s: 2.0,
            max_speed_mps: 40.0,
            min_disparity_px: 1.0,
        }
    }
}

/// Event filtering before the trackers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilterConfig {
    /// Background-activity filter: an event needs a neighbour within this many µs (0: off).
    pub background_window_us: i64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            background_window_us: 10_000,
        }
    }
}

/// The whole predictor.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictorConfig {
    /// Event filtering.
    pub filter: FilterConfig,
    /// Trackers.
    pub tracker: TrackerConfig,
    /// Stereo matching.
    pub stereo: StereoConfig,
    /// Disparity refinement.
    pub disparity: DisparityConfig,
    /// The EKF.
    pub ekf: EkfConfig,
    /// The decision.
    pub decision: DecisionConfig,
}

impl PredictorConfig {
    /// Parses YAML (missing keys keep their defaults; unknown keys are errors).
    pub fn from_yaml(text: &str) -> Result<Self, String> {
        let c: PredictorConfig = serde_yaml::from_str(text).map_err(|e| e.to_string())?;
        c.validate()?;
        Ok(c)
    }

    /// Checks ranges: positive smoothing factors below 1, positive times, ordered intervals.
    pub fn validate(&self) -> Result<(), String> {
        let t = &self.tracker;
        for (k, v) in [
            ("tracker.alpha_p", t.alpha_p),
            ("tracker.alpha_r", t.alpha_r),
            ("tracker.alpha_sigma", t.alpha_sigma),
        ] {
            if !(v > 0.0 && v < 1.0) {
                return Err(format!("{k}: must be in (0, 1), got {v}"));
            }
        }
        let positive = [
            ("tracker.tau_us", t.tau_us),
            ("tracker.seed_cell_px", t.seed_cell_px),
            ("tracker.seed_tau_us", t.seed_tau_us),
            ("tracker.seed_radius_px", t.seed_radius_px),
            ("tracker.sigma_floor_px", t.sigma_floor_px),
            ("disparity.delta_t_us", self.disparity.delta_t_us),
            ("disparity.fine_step_px", self.disparity.fine_step_px),
            ("disparity.centroid_dt_us", self.disparity.centroid_dt_us),
            ("disparity.coarse_step_px", self.disparity.coarse_step_px),
            (
                "disparity.max_refinement_px",
                self.disparity.max_refinement_px,
            ),
            ("ekf.sigma_d_px", self.ekf.sigma_d_px),
            ("ekf.sigma_uv_px", self.ekf.sigma_uv_px),
            ("ekf.gate_chi2", self.ekf.gate_chi2),
            ("ekf.max_step_us", self.ekf.max_step_us),
            ("decision.max_speed_mps", self.decision.max_speed_mps),
            ("decision.min_disparity_px", self.decision.min_disparity_px),
            ("ekf.velocity_prior_mps", self.ekf.velocity_prior_mps),
            ("ekf.init_gate_chi2", self.ekf.init_gate_chi2),
            ("decision.horizon_s", self.decision.horizon_s),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{k}: must be positive, got {v}"));
            }
        }
        if t.sectors < 2 || t.sectors > 32 {
            return Err(format!("tracker.sectors: must be 2-32, got {}", t.sectors));
        }
        if t.max_trackers == 0 || t.max_trackers > 64 {
            return Err(format!(
                "tracker.max_trackers: must be 1-64, got {}",
                t.max_trackers
            ));
        }
        for (k, (a, b)) in [
            ("tracker.radius_px", t.radius_px),
            ("tracker.sigma_px", t.sigma_px),
            ("tracker.variance_to_mean", t.variance_to_mean),
        ] {
            if !(a.is_finite() && b.is_finite() && a <= b) {
                return Err(format!(
                    "{k}: want [low, high] with low <= high, got [{a}, {b}]"
                ));
            }
        }
        let c = self.decision.confidence;
        if !(c > 0.5 && c < 1.0) {
            return Err(format!("decision.confidence: must be in (0.5, 1), got {c}"));
        }
        if self.ekf.bias_window < 2 {
            return Err("ekf.bias_window: at least 2".into());
        }
        if self.ekf.init_measurements < 2 {
            return Err("ekf.init_measurements: at least 2".into());
        }
        if self.disparity.interval_us <= 0 {
            return Err("disparity.interval_us: must be positive".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_and_yaml_overrides_some() {
        let c = PredictorConfig::default();
        assert_eq!(
            (c.tracker.alpha_p, c.tracker.alpha_r, c.tracker.alpha_sigma),
            (0.05, 0.002, 0.005)
        );
        assert_eq!(
            (c.tracker.min_activity, c.tracker.min_uniformity),
            (15.0, 0.7)
        );
        assert_eq!(c.disparity.delta_t_us, 50_000.0);
        assert_eq!(
            (c.disparity.coarse_step_px, c.disparity.fine_step_px),
            (1.0, 0.1)
        );
        assert_eq!(c.ekf.init_measurements, 4);
        assert_eq!(c.decision.confidence, 0.99);
        let y = PredictorConfig::from_yaml(
            "ekf:\n  sigma_d_px: 0.2\ndecision:\n  confidence: 0.9973\n",
        )
        .expect("parses");
        assert_eq!(y.ekf.sigma_d_px, 0.2);
        assert_eq!(y.ekf.sigma_uv_px, 1.0);
        assert_eq!(y.decision.confidence, 0.9973);
        assert!(
            PredictorConfig::from_yaml("decision:\n  confidence: 1.0\n")
                .expect_err("rejected")
                .contains("confidence")
        );
        assert!(
            PredictorConfig::from_yaml("ekf:\n  sigma_dd: 1\n")
                .expect_err("rejected")
                .contains("sigma_dd")
        );
        assert!(
            PredictorConfig::from_yaml("tracker:\n  alpha_p: 1.5\n")
                .expect_err("rejected")
                .contains("alpha_p")
        );
    }
}
