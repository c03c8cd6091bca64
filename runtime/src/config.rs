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
    /// ... and uniformity `gamma` above this (the paper: 0.7) to start counting.
    pub min_uniformity: f64,
    /// A tracker that counted at the last measurement step goes on counting while its
    /// uniformity stays above this (at most `min_uniformity`; equal to it: the paper's single
    /// threshold); see `Tracker::is_active`.
    pub keep_uniformity: f64,
    /// A tracker that does not count counts at a measurement step down to `keep_uniformity`
    /// when a counting tracker of the other camera pairs with it (the stereo constraints of
    /// section V-B) at a depth beyond this, m (infinite: never; `bank::vouched_for`). A far
    /// ball's image is a few pixels, and its few events leave one camera's uniformity just
    /// below `min_uniformity` while the other's is above it (measured: 0.60-0.68 against
    /// 0.70-0.78 on a dvs128-4mm throw, whose ball was then measured only from 1.6 m); a near
    /// ball's image is large enough for the paper's test, and its outline's fragments must not
    /// vouch for each other.
    pub vouch_beyond_m: f64,
    /// ... and down to this activity (at most `min_activity`; equal to it by default). A ball
    /// heading at one camera barely moves in its image there: that camera sees only the
    /// image's slow growth, a tenth or less of the other's events (measured on a varied
    /// dvs128-4mm throw: activity 1-12 where the other camera's tracker had 15-33; the pair
    /// was first measured 74 ms before entry, 114-134 ms with this at 5). At 5 (the background
    /// gives a tracker's few square pixels under 2 in `tau_us` at 1 Hz/px), over the eight
    /// settings of `tests/acceptance_settings.rs` (100 throws each), 4 more hits were warned
    /// and 3 more misses (a 4 mm throw passing 1.40 m away, on the true and the calibrated
    /// rig, and a random-rig varied one at 1.21 m: early tracks whose velocity came out twice
    /// too fast), so it stays off.
    pub vouch_min_activity: f64,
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
    /// Most trackers per camera (at most [`crate::tracker::MAX_TRACKERS`]).
    pub max_trackers: usize,
    /// Spawning: unexplained events are counted in cells of this size, px (a neighbourhood,
    /// 3x3 cells, is 12 px across at 4 px). With `seed_tau_us`, it sets how many background
    /// events a neighbourhood holds: `(3 seed_cell_px)² seed_tau_us` times the noise rate
    /// (see there).
    pub seed_cell_px: f64,
    /// A cell with this many unexplained events within `seed_tau_us` spawns a tracker.
    pub seed_events: f64,
    /// Decay time of the unexplained-event counts, µs. A cell spawns when the decayed count
    /// of an object's events, `λ τ` at rate `λ`, reaches `seed_events`: a far ball on a
    /// DVS128 (0.4-1.3 events/ms at 4-6 m on the 4 mm rig) reaches 8 within 20 ms as a rule,
    /// within 5 ms only on a fluctuation. Background noise must not: at 1 Hz per pixel a
    /// neighbourhood of 12 x 12 px (`seed_cell_px` 4) holds 2.9 events over 20 ms, as one of
    /// 24 x 24 px (cells of 8 px) over 5 ms did before; with cells of 8 px and 20 ms it would
    /// hold 12, and the noise's trackers, merged, grow large, uniform and active (`bank.rs`'s
    /// noise test). The smaller cells spawn more trackers on a near ball's parts; they merge
    /// into one (`merge_fraction`). Measured against 8 px and 5 ms (100 throws each, 4 mm rig
    /// / paper's rig / random rigs): hits warned 44 / 47 / 45 of 47 against 26 / 46 / 43,
    /// median margins 0.28 / 0.33 / 0.31 s against 0.20 / 0.32 / 0.28 s, misses warned
    /// unchanged; the real stereo pendulum measured in 94.9 % of its bins (94.5 %); a
    /// 640x480 rig (f = 500 px) 12 of 19 hits warned (16).
    pub seed_tau_us: f64,
    /// Initial radius of a spawned tracker, px.
    pub seed_radius_px: f64,
    /// Time constant of a tracker's image velocity estimate, µs (0: trackers do not move
    /// between events).
    pub velocity_tau_us: f64,
    /// Trackers whose activity falls below this die.
    pub kill_activity: f64,
    /// Two trackers whose centres are closer than this fraction of the sum of their outer
    /// radii, radius plus spread (1: their circles, widened by one σ, overlap), are one object
    /// and merge into one, their union
    /// (both trackers' events on one: see `runtime/src/bank.rs`).
    pub merge_fraction: f64,
    /// Only trackers at least this old merge, µs (0: at once; a merge keeps both trackers'
    /// evidence, so a young tracker loses nothing by merging early).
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
            keep_uniformity: 0.6,
            vouch_beyond_m: 1.5,
            vouch_min_activity: 15.0,
            uniformity_min_radius_px: 0.0,
            radius_px: (0.3, 40.0),
            sigma_px: (0.0, 20.0),
            variance_to_mean: (0.0, 4.0),
            min_score: 0.05,
            sigma_floor_px: 0.5,
            max_trackers: 8,
            seed_cell_px: 4.0,
            seed_events: 8.0,
            seed_tau_us: 20_000.0,
            seed_radius_px: 1.5,
            velocity_tau_us: 20_000.0,
            kill_activity: 0.5,
            merge_fraction: 1.0,
            merge_min_age_us: 0,
        }
    }
}

/// Stereo matching of active trackers (section V-B).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StereoConfig {
    /// Rows of matched trackers differ by at most this, px (rectified); for a pair whose
    /// smaller tracker is larger than `disparity.search_px`, this times their ratio (at most
    /// the ratio of the window's 12 px to `search_px`): a near object's trackers sit anywhere
    /// on its outline, in each camera somewhere else.
    pub max_row_difference_px: f64,
    /// Radii differ by at most this factor.
    pub max_radius_ratio: f64,
    /// Largest disparity considered, px: trackers further apart are not paired, and states
    /// nearer than it never warn (see `decision.min_disparity_px`). `None` (the default): the
    /// disparity of the nearest point in view that is still outside the safety sphere, i.e.
    /// at the safety radius `r` from the left camera on the ray through the rectified image's
    /// farthest corner (half-angle `θ`): `f b / (r cos θ)` (see
    /// [`crate::RectifiedRig::disparity_at_radius`]). So every object the decision can still
    /// warn about is searched, whatever the rig: the paper's rig (f = 129 px, b = 0.12 m,
    /// r = 0.5 m) searches up to 37.8 px (0.41 m on the optical axis), a rig guarding a desk
    /// with r = 0.1 m proportionally nearer. A number sets the range itself.
    pub max_disparity_px: Option<f64>,
}

impl Default for StereoConfig {
    fn default() -> Self {
        StereoConfig {
            max_row_difference_px: 3.0,
            max_radius_ratio: 2.0,
            max_disparity_px: None,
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
    /// Search this many pixels either side of the trackers' disparity; around a left tracker
    /// whose radius is larger, its radius (at most the window's 12 px), and
    /// `max_refinement_px` widens in the same ratio (`sae::search_scale`): a near object's
    /// trackers sit anywhere on its outline, so their disparity is off by up to its image's
    /// radius.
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
    /// Match the right surface at the rows' expected offset between the cameras' cells,
    /// interpolated linearly between rows, rather than on whole rows: where the cameras'
    /// intrinsics differ, their cells sample the rectified plane at rows up to half a pixel
    /// apart (see the `sae` module).
    pub interpolate_rows: bool,
    /// Give the SAE's empty cells (where rectification stretches the image) the events of
    /// their nearest raw pixel (see `cells::hole_fills`).
    pub fill_holes: bool,
    /// Match surfaces resampled from each camera's raw pixels, eq. 7's values interpolated
    /// bilinearly at every rectified cell's raw position as an image is rectified (see the
    /// `resample` module), rather than the cell SAE, where each event sits at the cell nearest
    /// its pixel's rectified position. The cells then lie exactly where they stand, so
    /// `interpolate_rows`, `fill_holes` and the cells' offsets do not apply. Measured beyond
    /// 2 m on 40 simulated throws: the share of disparities more than 0.4 px low fell from
    /// 7.6-16 % to 2.8-7.5 % on dvs128-4mm and from 11-13 % to 3-4 % on random rigs (2-3 % on
    /// the paper's rig either way, whose maps are whole pixels).
    pub resample: bool,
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
            interpolate_rows: true,
            fill_holes: true,
            resample: true,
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
    /// The white part of the disparity's measurement noise, px (1σ).
    ///
    /// The defaults of this and the next six parameters are the measurement errors' statistics
    /// on 40 simulated throws at the paper's rig (seeds 1-40; the consistency test uses
    /// others): after the lags, the disparity's errors have σ 0.165 px, of which 44 % of the
    /// variance is gone from one measurement to the next (2 ms; white) and the rest decays
    /// over about 30 ms (persistent); the image position's have σ 0.54 px, 6 % white, the rest
    /// persisting for 100 ms and more and growing with the ball's image (`bias_uv_radii`). The lags were regressed on the true rates: 3.5 ms
    /// (disparity) and 3.1-4.6 ms (position; a third of `centroid_dt_us` is 3.3 ms). On the
    /// dvs128-4mm rig the disparity's errors are twice as large, which these defaults
    /// understate.
    pub sigma_d_px: f64,
    /// The white part of the image position's measurement noise, px (1σ).
    pub sigma_uv_px: f64,
    /// The part of the disparity's error that persists, px (1σ, stationary): a first-order
    /// Gauss-Markov process of time constant `bias_tau_d_us`, estimated as a state of the
    /// filter beside eq. 9's (0: none). The SAE matching's errors are correlated over tens of
    /// milliseconds, so a white model either claims too much from many measurements or, with
    /// its noise inflated to cover them, too little from each.
    pub bias_d_px: f64,
    /// Time constant of `bias_d_px`, µs.
    pub bias_tau_d_us: f64,
    /// The part of the image position's error that persists, in radii of the measured
    /// object's image (1σ, stationary; see `bias_d_px`): the centroid of a ball's recent
    /// events sits off its centre by a fraction of its image's radius for as long as its
    /// outline's events are lopsided. Measured at 0.2-0.5 radii on the paper's rig, on
    /// dvs128-4mm and on a 640x480 rig with f = 500 px, at every depth, where in pixels the
    /// error grows fourfold from the paper's rig to the 640x480 one and tenfold as the ball
    /// approaches. The default, 0.15, is below that because the far ball, whose measurements
    /// set how early a warning can be, errs less: at 0.3 the filter's image-position variance
    /// was 4-20 times its squared errors on 40 simulated throws per rig (normalised squared
    /// errors 0.05-0.24 on the paper's rig, `runtime/tests/nees_measure.rs`), at 0.15 2-6
    /// times (0.15-0.53); the decision then trusts a track 10-20 ms sooner (median margins
    /// 329 to 349 ms on the paper's rig, 298 to 303 ms on dvs128-4mm, no more misses warned),
    /// and the NEES band test's means outside their band fell from 65 to 44 of 80 (paper) and
    /// from 26 to 11 (dvs128-4mm). Alone it cost the paper's rig 2 of its 38 varied throws
    /// (36 to 34 warned: near, large balls gated out); with `tracker.min_uniformity` at 0.6
    /// it warns 36 again.
    pub bias_uv_radii: f64,
    /// Time constant of `bias_uv_px`, µs.
    pub bias_tau_uv_us: f64,
    /// How far the disparity measurement lags its time stamp, µs: eq. 7 weights the last
    /// `delta_t_us` of events, so a changing disparity is measured as of a little earlier. The
    /// measurement model is `h(x(t − lag))`, to first order `h(x) − lag · dh/dt`.
    pub lag_d_us: f64,
    /// How far the image position lags its time stamp, µs: the centroid's ramp weights over the
    /// last `centroid_dt_us` give the events a mean age of a third of it, for events arriving
    /// evenly.
    pub lag_uv_us: f64,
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
            sigma_d_px: 0.12,
            sigma_uv_px: 0.2,
            bias_d_px: 0.15,
            bias_tau_d_us: 30_000.0,
            bias_uv_radii: 0.15,
            bias_tau_uv_us: 100_000.0,
            lag_d_us: 3_500.0,
            lag_uv_us: 3_333.0,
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
    /// one-sided normal quantile: 2.33 at 99 %); see the `decision` module. The paper's 99.73 %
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

/// Why a predictor configuration was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The YAML did not parse into a configuration (the message names the line and column,
    /// and the unknown or mistyped key).
    #[error("predictor configuration: {0}")]
    Yaml(String),
    /// A value is out of its range.
    #[error("{key}: {reason}")]
    Invalid {
        /// The key, `section.name` as in the YAML file.
        key: String,
        /// What is wrong with its value.
        reason: String,
    },
}

impl ConfigError {
    fn invalid(key: &str, reason: String) -> Self {
        ConfigError::Invalid {
            key: key.to_string(),
            reason,
        }
    }

    /// The same error with `note` appended to its reason.
    fn with_note(self, note: &str) -> Self {
        match self {
            ConfigError::Invalid { key, reason } => ConfigError::Invalid {
                key,
                reason: format!("{reason} ({note})"),
            },
            other => other,
        }
    }

    /// The key at fault, if the error is about one value.
    pub fn key(&self) -> Option<&str> {
        match self {
            ConfigError::Invalid { key, .. } => Some(key),
            ConfigError::Yaml(_) => None,
        }
    }
}

impl PredictorConfig {
    /// Parses YAML (missing keys keep their defaults; unknown keys are errors).
    pub fn from_yaml(text: &str) -> Result<Self, ConfigError> {
        let c: PredictorConfig =
            serde_yaml::from_str(text).map_err(|e| ConfigError::Yaml(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Checks every value for range and finiteness (each section with its own function), so
    /// that a configuration that loads cannot crash, hang or allocate without bound, and
    /// cannot silently disable the predictor (a NaN threshold that no value passes).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.filter.validate()?;
        self.tracker.validate()?;
        self.stereo.validate()?;
        self.disparity.validate()?;
        self.ekf.validate()?;
        self.decision.validate()
    }
}

/// A value `v` of key `k` must be finite and in `[lo, hi]` (`(lo, hi]` when `open_low`).
fn in_range(k: &str, v: f64, lo: f64, hi: f64, open_low: bool) -> Result<(), ConfigError> {
    let low_ok = if open_low { v > lo } else { v >= lo };
    if v.is_finite() && low_ok && v <= hi {
        return Ok(());
    }
    let low = if open_low { "(" } else { "[" };
    Err(ConfigError::invalid(
        k,
        format!("must be a finite number in {low}{lo}, {hi}], got {v}"),
    ))
}

/// `v` in `(0, hi]`.
fn positive(k: &str, v: f64, hi: f64) -> Result<(), ConfigError> {
    in_range(k, v, 0.0, hi, true)
}

/// `v` in `[0, hi]`.
fn non_negative(k: &str, v: f64, hi: f64) -> Result<(), ConfigError> {
    in_range(k, v, 0.0, hi, false)
}

/// An integer `v` in `[lo, hi]`.
fn count(
    k: &str,
    v: impl TryInto<i128> + Copy + std::fmt::Display,
    lo: i128,
    hi: i128,
) -> Result<(), ConfigError> {
    if v.try_into().is_ok_and(|v| (lo..=hi).contains(&v)) {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            k,
            format!("must be an integer in [{lo}, {hi}], got {v}"),
        ))
    }
}

/// An interval `[low, high]` with `0 <= low <= high <= hi`, finite.
fn interval(k: &str, (a, b): (f64, f64), hi: f64) -> Result<(), ConfigError> {
    if a.is_finite() && b.is_finite() && 0.0 <= a && a <= b && b <= hi {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            k,
            format!("want [low, high] with 0 <= low <= high <= {hi}, got [{a}, {b}]"),
        ))
    }
}

/// Times up to 1000 s, µs.
const MAX_TIME_US: f64 = 1e9;
/// Image distances up to 10 000 px.
const MAX_PX: f64 = 1e4;
/// The coarse search and the fine steps between two coarse ones each take at most this many
/// correlations, so one measurement's cost is bounded.
const MAX_STEPS: f64 = 1000.0;

impl FilterConfig {
    /// Range checks of [`FilterConfig`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        count(
            "filter.background_window_us",
            self.background_window_us,
            0,
            MAX_TIME_US as i128,
        )
    }
}

impl TrackerConfig {
    /// Range checks of [`TrackerConfig`]: smoothing factors in (0, 1), positive times and
    /// sizes, ordered non-negative intervals, and seed cells of at least a pixel (the seed
    /// grid is the image divided by them).
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (k, v) in [
            ("tracker.alpha_p", self.alpha_p),
            ("tracker.alpha_r", self.alpha_r),
            ("tracker.alpha_sigma", self.alpha_sigma),
        ] {
            if !(v > 0.0 && v < 1.0) {
                return Err(ConfigError::invalid(
                    k,
                    format!("must be in (0, 1), got {v}"),
                ));
            }
        }
        positive("tracker.tau_us", self.tau_us, MAX_TIME_US)?;
        count("tracker.sectors", self.sectors, 2, 32)?;
        non_negative("tracker.min_activity", self.min_activity, 1e9)?;
        non_negative("tracker.min_uniformity", self.min_uniformity, 1.0)?;
        non_negative(
            "tracker.keep_uniformity",
            self.keep_uniformity,
            self.min_uniformity,
        )?;
        non_negative(
            "tracker.vouch_min_activity",
            self.vouch_min_activity,
            self.min_activity,
        )?;
        // Infinite (never) is allowed; NaN and negative depths are not.
        if self.vouch_beyond_m.is_nan() || self.vouch_beyond_m < 0.0 {
            return Err(ConfigError::invalid(
                "tracker.vouch_beyond_m",
                format!("must be >= 0 m (.inf: never), got {}", self.vouch_beyond_m),
            ));
        }
        non_negative(
            "tracker.uniformity_min_radius_px",
            self.uniformity_min_radius_px,
            MAX_PX,
        )?;
        interval("tracker.radius_px", self.radius_px, MAX_PX)?;
        if self.radius_px.1 <= 0.0 {
            return Err(ConfigError::invalid(
                "tracker.radius_px",
                "the upper radius must be positive".into(),
            ));
        }
        interval("tracker.sigma_px", self.sigma_px, MAX_PX)?;
        interval("tracker.variance_to_mean", self.variance_to_mean, 1e6)?;
        non_negative("tracker.min_score", self.min_score, 1.0)?;
        positive("tracker.sigma_floor_px", self.sigma_floor_px, MAX_PX)?;
        count(
            "tracker.max_trackers",
            self.max_trackers,
            1,
            crate::tracker::MAX_TRACKERS as i128,
        )?;
        in_range(
            "tracker.seed_cell_px",
            self.seed_cell_px,
            1.0,
            MAX_PX,
            false,
        )?;
        positive("tracker.seed_events", self.seed_events, 1e9)?;
        positive("tracker.seed_tau_us", self.seed_tau_us, MAX_TIME_US)?;
        positive("tracker.seed_radius_px", self.seed_radius_px, MAX_PX)?;
        non_negative("tracker.velocity_tau_us", self.velocity_tau_us, MAX_TIME_US)?;
        non_negative("tracker.kill_activity", self.kill_activity, 1e9)?;
        non_negative("tracker.merge_fraction", self.merge_fraction, 100.0)?;
        count(
            "tracker.merge_min_age_us",
            self.merge_min_age_us,
            0,
            MAX_TIME_US as i128,
        )
    }
}

impl StereoConfig {
    /// Range checks of [`StereoConfig`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        non_negative(
            "stereo.max_row_difference_px",
            self.max_row_difference_px,
            MAX_PX,
        )?;
        in_range(
            "stereo.max_radius_ratio",
            self.max_radius_ratio,
            1.0,
            1e6,
            false,
        )?;
        match self.max_disparity_px {
            Some(d) => positive("stereo.max_disparity_px", d, MAX_PX),
            None => Ok(()),
        }
    }
}

impl DisparityConfig {
    /// Range checks of [`DisparityConfig`]: the search of eq. 7 takes at most 1000 coarse
    /// and 1000 fine steps, so one measurement's time and memory are bounded (the coarse
    /// steps counted over the widest search, which a large tracker's widens to 12 px,
    /// `sae::search_scale`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("disparity.delta_t_us", self.delta_t_us, MAX_TIME_US)?;
        positive("disparity.window_radii", self.window_radii, 100.0)?;
        positive("disparity.search_px", self.search_px, 512.0)?;
        positive("disparity.coarse_step_px", self.coarse_step_px, 64.0)?;
        positive(
            "disparity.fine_step_px",
            self.fine_step_px,
            self.coarse_step_px,
        )
        .map_err(|e| e.with_note("at most disparity.coarse_step_px"))?;
        let widest = self.search_px.max(crate::sae::MAX_SEARCH_PX);
        if widest / self.coarse_step_px > MAX_STEPS {
            return Err(ConfigError::invalid(
                "disparity.coarse_step_px",
                format!(
                    "{} px makes {:.0} steps over the widest search, {widest} px (search_px {}, \
                     widened to {} px for large trackers; at most {MAX_STEPS})",
                    self.coarse_step_px,
                    widest / self.coarse_step_px,
                    self.search_px,
                    crate::sae::MAX_SEARCH_PX,
                ),
            ));
        }
        if self.coarse_step_px / self.fine_step_px > MAX_STEPS {
            return Err(ConfigError::invalid(
                "disparity.fine_step_px",
                format!(
                    "{} px makes {:.0} steps per coarse step (at most {MAX_STEPS})",
                    self.fine_step_px,
                    self.coarse_step_px / self.fine_step_px
                ),
            ));
        }
        positive("disparity.centroid_dt_us", self.centroid_dt_us, MAX_TIME_US)?;
        positive(
            "disparity.max_refinement_px",
            self.max_refinement_px,
            MAX_PX,
        )?;
        // 0 is valid: it switches the row check off (as documented on the field).
        non_negative(
            "disparity.max_row_offset_px",
            self.max_row_offset_px,
            MAX_PX,
        )?;
        count(
            "disparity.interval_us",
            self.interval_us,
            1,
            MAX_TIME_US as i128,
        )
    }
}

impl EkfConfig {
    /// Range checks of [`EkfConfig`]: at most 1000 initial measurements, integration steps
    /// of at least 10 µs (a second's prediction takes at most 100 000 of them).
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("ekf.sigma_d_px", self.sigma_d_px, MAX_PX)?;
        positive("ekf.sigma_uv_px", self.sigma_uv_px, MAX_PX)?;
        non_negative("ekf.bias_d_px", self.bias_d_px, MAX_PX)?;
        non_negative("ekf.bias_uv_radii", self.bias_uv_radii, 100.0)?;
        positive("ekf.bias_tau_d_us", self.bias_tau_d_us, 1e8)?;
        positive("ekf.bias_tau_uv_us", self.bias_tau_uv_us, 1e8)?;
        non_negative("ekf.lag_d_us", self.lag_d_us, 1e6)?;
        non_negative("ekf.lag_uv_us", self.lag_uv_us, 1e6)?;
        non_negative("ekf.accel_noise_mps2", self.accel_noise_mps2, 1e4)?;
        non_negative("ekf.accel_noise_z_mps2", self.accel_noise_z_mps2, 1e4)?;
        count("ekf.init_measurements", self.init_measurements, 2, 1000)?;
        positive("ekf.velocity_prior_mps", self.velocity_prior_mps, 1e4)?;
        positive("ekf.init_gate_chi2", self.init_gate_chi2, 1e6)?;
        count("ekf.bias_window", self.bias_window, 2, 1_000_000)?;
        count(
            "ekf.init_span_us",
            self.init_span_us,
            0,
            MAX_TIME_US as i128,
        )?;
        positive("ekf.gate_chi2", self.gate_chi2, 1e6)?;
        count("ekf.max_rejections", self.max_rejections, 1, 1_000_000)?;
        in_range("ekf.max_step_us", self.max_step_us, 10.0, 1e6, false)
    }
}

impl DecisionConfig {
    /// Range checks of [`DecisionConfig`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = self.confidence;
        if !(c > 0.5 && c < 1.0) {
            return Err(ConfigError::invalid(
                "decision.confidence",
                format!("must be in (0.5, 1), got {c}"),
            ));
        }
        positive("decision.max_speed_mps", self.max_speed_mps, 1e4)?;
        positive("decision.min_disparity_px", self.min_disparity_px, MAX_PX)?;
        if let Some(v) = self.max_eigenvalue_m2 {
            positive("decision.max_eigenvalue_m2", v, 1e12)?;
        }
        count("decision.consecutive", self.consecutive, 1, 1_000_000)?;
        count(
            "decision.min_track_updates",
            self.min_track_updates,
            0,
            1_000_000_000,
        )?;
        if let Some(r) = self.safety_radius_m {
            positive("decision.safety_radius_m", r, 1e4)?;
        }
        positive("decision.horizon_s", self.horizon_s, 1e4)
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
            c.tracker.min_activity, 15.0,
            "the paper's activity threshold"
        );
        assert_eq!(c.tracker.min_uniformity, 0.7, "the paper's gamma");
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
        assert_eq!(y.ekf.sigma_uv_px, EkfConfig::default().sigma_uv_px);
        assert_eq!(y.decision.confidence, 0.9973);
        assert!(
            PredictorConfig::from_yaml("decision:\n  confidence: 1.0\n")
                .expect_err("rejected")
                .to_string()
                .contains("confidence")
        );
        assert!(
            PredictorConfig::from_yaml("ekf:\n  sigma_dd: 1\n")
                .expect_err("rejected")
                .to_string()
                .contains("sigma_dd")
        );
        assert!(
            PredictorConfig::from_yaml("tracker:\n  alpha_p: 1.5\n")
                .expect_err("rejected")
                .to_string()
                .contains("alpha_p")
        );
    }

    /// Issue 18 item 7: values that used to load and then crashed, hung, allocated without
    /// bound or silently disabled the predictor are errors naming the key.
    #[test]
    fn bad_values_are_rejected_at_load_naming_the_key() {
        let cases = [
            (
                "ekf:\n  init_measurements: 18446744073709551615\n",
                "ekf.init_measurements",
            ),
            ("tracker:\n  seed_cell_px: 1e-9\n", "tracker.seed_cell_px"),
            ("disparity:\n  search_px: 1e9\n", "disparity.search_px"),
            (
                "disparity:\n  coarse_step_px: 1e-9\n",
                "disparity.coarse_step_px",
            ),
            (
                "disparity:\n  fine_step_px: 1e-9\n",
                "disparity.fine_step_px",
            ),
            ("disparity:\n  fine_step_px: 2\n", "disparity.fine_step_px"),
            ("ekf:\n  max_step_us: 1e-300\n", "ekf.max_step_us"),
            (
                "stereo:\n  max_disparity_px: .nan\n",
                "stereo.max_disparity_px",
            ),
            (
                "stereo:\n  max_disparity_px: -3\n",
                "stereo.max_disparity_px",
            ),
            ("tracker:\n  min_activity: .nan\n", "tracker.min_activity"),
            (
                "tracker:\n  vouch_beyond_m: .nan\n",
                "tracker.vouch_beyond_m",
            ),
            ("tracker:\n  vouch_beyond_m: -1\n", "tracker.vouch_beyond_m"),
            (
                "tracker:\n  vouch_min_activity: 20\n",
                "tracker.vouch_min_activity",
            ),
            (
                "tracker:\n  vouch_min_activity: .nan\n",
                "tracker.vouch_min_activity",
            ),
            (
                "tracker:\n  keep_uniformity: 0.9\n",
                "tracker.keep_uniformity",
            ),
            ("tracker:\n  min_activity: -1\n", "tracker.min_activity"),
            ("tracker:\n  radius_px: [-10, -5]\n", "tracker.radius_px"),
            ("tracker:\n  radius_px: [0, 0]\n", "tracker.radius_px"),
            (
                "tracker:\n  min_uniformity: .nan\n",
                "tracker.min_uniformity",
            ),
            ("tracker:\n  kill_activity: .inf\n", "tracker.kill_activity"),
            (
                "tracker:\n  merge_min_age_us: -1\n",
                "tracker.merge_min_age_us",
            ),
            (
                "decision:\n  max_eigenvalue_m2: -1\n",
                "decision.max_eigenvalue_m2",
            ),
            (
                "decision:\n  max_eigenvalue_m2: .nan\n",
                "decision.max_eigenvalue_m2",
            ),
            (
                "decision:\n  safety_radius_m: 0\n",
                "decision.safety_radius_m",
            ),
            ("decision:\n  consecutive: 0\n", "decision.consecutive"),
            (
                "filter:\n  background_window_us: -5\n",
                "filter.background_window_us",
            ),
            ("ekf:\n  max_rejections: 0\n", "ekf.max_rejections"),
            ("ekf:\n  gate_chi2: .inf\n", "ekf.gate_chi2"),
            ("ekf:\n  accel_noise_mps2: -1\n", "ekf.accel_noise_mps2"),
            ("decision:\n  confidence: .nan\n", "decision.confidence"),
            ("decision:\n  max_speed_mps: 0\n", "decision.max_speed_mps"),
            (
                "decision:\n  min_disparity_px: .nan\n",
                "decision.min_disparity_px",
            ),
            ("ekf:\n  velocity_prior_mps: -1\n", "ekf.velocity_prior_mps"),
            ("ekf:\n  init_gate_chi2: .inf\n", "ekf.init_gate_chi2"),
            ("ekf:\n  bias_window: 1\n", "ekf.bias_window"),
            ("ekf:\n  bias_d_px: .nan\n", "ekf.bias_d_px"),
            ("ekf:\n  bias_uv_radii: -0.1\n", "ekf.bias_uv_radii"),
            ("ekf:\n  bias_tau_d_us: 0\n", "ekf.bias_tau_d_us"),
            ("ekf:\n  bias_tau_uv_us: .inf\n", "ekf.bias_tau_uv_us"),
            ("ekf:\n  lag_d_us: -1\n", "ekf.lag_d_us"),
            ("ekf:\n  lag_uv_us: 1e9\n", "ekf.lag_uv_us"),
            (
                "disparity:\n  max_refinement_px: .nan\n",
                "disparity.max_refinement_px",
            ),
            (
                "disparity:\n  max_row_offset_px: -1\n",
                "disparity.max_row_offset_px",
            ),
        ];
        for (yaml, key) in cases {
            let err = PredictorConfig::from_yaml(yaml).expect_err(yaml);
            // The key at fault, or (for a step too fine for its coarse step) the key it is
            // checked against, named in the message; every value error names a key.
            assert!(err.key().is_some(), "{yaml:?}: {err}");
            assert!(err.to_string().contains(key), "{yaml:?}: {err}");
        }
    }

    #[test]
    fn limits_admit_the_defaults_and_the_edges() {
        PredictorConfig::default().validate().expect("defaults");
        for yaml in [
            "tracker:\n  seed_cell_px: 1\n",
            "disparity:\n  search_px: 50\n  coarse_step_px: 0.1\n  fine_step_px: 0.001\n",
            "ekf:\n  max_step_us: 10\n  init_measurements: 1000\n",
            "decision:\n  max_eigenvalue_m2: 0.01\n",
            "tracker:\n  radius_px: [0, 5]\n  velocity_tau_us: 0\n",
        ] {
            PredictorConfig::from_yaml(yaml).expect(yaml);
        }
    }

    /// A coarse step too fine for the widest search (12 px, a large tracker's) is refused,
    /// naming the key, although fine enough for `search_px` alone.
    #[test]
    fn the_coarse_steps_are_counted_over_the_widest_search() {
        let err = PredictorConfig::from_yaml(
            "disparity:\n  coarse_step_px: 0.01\n  fine_step_px: 0.001\n",
        )
        .expect_err("1200 steps over 12 px");
        assert_eq!(err.key(), Some("disparity.coarse_step_px"), "{err}");
        PredictorConfig::from_yaml("disparity:\n  coarse_step_px: 0.012\n  fine_step_px: 0.001\n")
            .expect("1000 steps");
    }

    /// Regression: `max_row_offset_px: 0` is documented as switching the row check off, but
    /// the range check refused it.
    #[test]
    fn a_zero_row_offset_switches_the_row_check_off_and_loads() {
        let c = PredictorConfig::from_yaml("disparity:\n  max_row_offset_px: 0\n").expect("loads");
        assert_eq!(c.disparity.max_row_offset_px, 0.0);
    }
}
