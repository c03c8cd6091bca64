//! The event pipeline: raw events of both cameras in, measurements, states and warnings out.
//!
//! Per event (no allocation): the background-activity filter, the rectification table, the
//! camera's SAE, its tracker bank.
//! Every millisecond of stream time the banks are maintained (spawn, merge, kill); every
//! `disparity.interval_us` the active trackers are matched, the chosen pair's disparity
//! refined on the SAEs, and the measurement fed to the EKF, whose state is propagated to the
//! critical time and judged (eqs. 13-19).

use std::time::Instant;

use evade_rigs::Event;
use nalgebra::Vector3;

use crate::camera::{CameraPath, Fate};
use crate::config::{ConfigError, PredictorConfig};
use crate::decision::{Decision, decide, kinematics_from_state};
use crate::ekf::{D, Ekf, Measurement, Update, X, Y};
use crate::geometry::{RectifiedRig, Side};
use crate::resample::Region;
use crate::sae::{Around, Refined, Refiner};
use crate::stereo::{Match, match_trackers};
use crate::tracker::Tracker;

/// What the predictor reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Output {
    /// A stereo measurement: rectified left image position and disparity.
    Measurement {
        /// Time, µs.
        t_us: i64,
        /// Column, rectified px.
        u_px: f64,
        /// Row, rectified px.
        v_px: f64,
        /// Disparity, px.
        d_px: f64,
        /// The measured object's image radius (the left tracker's), px.
        r_px: f64,
    },
    /// The EKF's estimate after an update, in the body frame.
    State {
        /// Time, µs.
        t_us: i64,
        /// Position, m.
        p_m: [f64; 3],
        /// Velocity, m/s.
        v_mps: [f64; 3],
    },
    /// A predicted collision (eq. 18 or 19).
    Warning {
        /// Time of the state that predicts it, µs.
        t_us: i64,
        /// Predicted time of the closest approach, µs.
        t_crit_us: i64,
        /// Predicted closest distance, m.
        miss_distance_m: f64,
        /// The predicted closest point (the miss vector), body frame, m.
        miss_vector_m: [f64; 3],
        /// `|r_conf|` (eq. 17).
        confidence_norm: f64,
        /// `max(Λ)`: the largest eigenvalue of the critical point's covariance (eq. 16), m².
        max_eigenvalue_m2: f64,
    },
}

/// Counters of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stats {
    /// Events per camera (indexed by [`Side::index`]).
    pub events: [u64; 2],
    /// Events dropped because their time went backwards, per camera ([`Side::index`]).
    pub backwards: [u64; 2],
    /// Events outside the rectified image.
    pub outside: u64,
    /// Events the background-activity filter removed.
    pub filtered: u64,
    /// Stereo measurements.
    pub measurements: u64,
    /// Refined disparities refused for straying from the trackers' disparity.
    pub refused: u64,
    /// Accepted EKF updates.
    pub accepted: u64,
    /// Measurements outside the gate.
    pub rejected: u64,
    /// Track resets.
    pub resets: u64,
    /// Warnings.
    pub warnings: u64,
    /// Judged states that could not be a thrown object (too fast, outside the measurable
    /// depth range, or moving away from the cameras), which never warn.
    pub implausible: u64,
    /// Measurement steps timed, and their total and largest duration, ns (from the event that
    /// completes a measurement to its decision).
    pub ticks: u64,
    /// Total duration of the measurement steps, ns.
    pub tick_ns_total: u64,
    /// Longest measurement step, ns.
    pub tick_ns_max: u64,
}

/// Why a predictor could not be made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PredictorError {
    /// The configuration is refused.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The rig's safety radius (`safety_radius_m`, used when `decision.safety_radius_m` is not
    /// set) is not a positive number.
    #[error("the rig's safety_radius_m must be a positive number, got {0}")]
    SafetyRadius(f64),
    /// The default of `stereo.max_disparity_px` (the disparity at the safety radius) is not a
    /// positive number.
    #[error(
        "stereo.max_disparity_px: the default from the rig and the safety radius is {0}, not a positive number; set it"
    )]
    MaxDisparity(f64),
}

/// The collision predictor.
#[derive(Debug)]
pub struct Predictor {
    geom: RectifiedRig,
    config: PredictorConfig,
    cams: [CameraPath; 2],
    refiner: Refiner,
    /// The reference predictor ([`Predictor::reference`]): plain banks and refinement.
    reference: bool,
    ekf: Ekf,
    next_maintain_us: i64,
    next_measure_us: i64,
    active: [Vec<Tracker>; 2],
    matches: Vec<Match>,
    candidates: crate::stereo::Candidates,
    g_body: Vector3<f64>,
    r_safe: f64,
    /// `stereo.max_disparity_px`, or its default for the rig and `r_safe`.
    max_disparity_px: f64,
    stats: Stats,
    last_decision: Option<Decision>,
    /// Consecutive collision decisions so far.
    streak: usize,
    /// Accepted updates since the track's initialisation.
    track_updates: u64,
}

impl Predictor {
    /// A predictor for a rectified rig.
    pub fn new(geom: RectifiedRig, config: &PredictorConfig) -> Result<Self, PredictorError> {
        Self::build(geom, config, false)
    }

    /// The reference predictor: the same interface and pipeline, with each camera's trackers
    /// computed the paper-literal way: per event and at once (no blocks), eq. 1's argmax
    /// over all live trackers in `f64` with `exp` and `sqrt` from std (no `f32` lanes), eqs.
    /// 2-3 with `1/σ` exact, and every exponential decay (eq. 3's activities, the seeding
    /// counts) computed exactly from the true elapsed time (no lazy reference times, no fast
    /// `exp`); and the disparity of eqs. 6-7 summed directly over the SAEs (no buffers,
    /// skipped columns or quadratic shortcut). The front (filter, rectification table, SAE of
    /// eq. 5), stereo matching, the EKF (eqs. 9-12) and the decision (eqs. 13-19) are
    /// shared. Slow: for tests that compare the fast predictor with it
    /// (`runtime/tests/reference.rs`).
    pub fn reference(geom: RectifiedRig, config: &PredictorConfig) -> Result<Self, PredictorError> {
        Self::build(geom, config, true)
    }

    fn build(
        geom: RectifiedRig,
        config: &PredictorConfig,
        reference: bool,
    ) -> Result<Self, PredictorError> {
        config.validate()?;
        let rig = geom.rig();
        let r_safe = config
            .decision
            .safety_radius_m
            .unwrap_or(rig.safety_radius_m);
        if !(r_safe.is_finite() && r_safe > 0.0) {
            return Err(PredictorError::SafetyRadius(r_safe));
        }
        let max_disparity_px = match config.stereo.max_disparity_px {
            Some(d) => d,
            None => geom.disparity_at_radius(r_safe),
        };
        if !(max_disparity_px.is_finite() && max_disparity_px > 0.0) {
            return Err(PredictorError::MaxDisparity(max_disparity_px));
        }
        let g_body = rig.body_in_left.0.inverse() * rig.gravity_left_mps2;
        let ekf = Ekf::new(
            &config.ekf,
            geom.f_px(),
            geom.baseline_m(),
            geom.gravity_rect_mps2(),
        );
        let n = config.tracker.max_trackers;
        Ok(Predictor {
            cams: Side::BOTH.map(|side| CameraPath::new(&geom, side, config, reference)),
            refiner: Refiner::new(&config.disparity),
            reference,
            ekf,
            next_maintain_us: i64::MIN,
            next_measure_us: i64::MIN,
            active: [Vec::with_capacity(n), Vec::with_capacity(n)],
            matches: Vec::with_capacity(n),
            candidates: Vec::with_capacity(n * n),
            g_body,
            r_safe,
            max_disparity_px,
            stats: Stats::default(),
            last_decision: None,
            streak: 0,
            track_updates: 0,
            geom,
            config: config.clone(),
        })
    }

    /// Counters so far.
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// The safety radius in use, m.
    pub fn safety_radius_m(&self) -> f64 {
        self.r_safe
    }

    /// The stereo search's reach in use, px: `stereo.max_disparity_px`, or by default the
    /// disparity at the safety radius ([`RectifiedRig::disparity_at_radius`]).
    pub fn max_disparity_px(&self) -> f64 {
        self.max_disparity_px
    }

    /// The most recent decision.
    pub fn last_decision(&self) -> Option<&Decision> {
        self.last_decision.as_ref()
    }

    /// The trackers of the `side` camera.
    pub fn trackers(&self, side: Side) -> &[Tracker] {
        self.cams[side.index()].bank.trackers()
    }

    /// Feeds one event of the `side` camera; events must come in time order across both
    /// cameras (a camera's event older than its previous one is dropped and counted).
    pub fn push(&mut self, side: Side, e: &Event, out: &mut dyn FnMut(Output)) {
        let k = side.index();
        self.stats.events[k] += 1;
        match self.cams[k].accept(e) {
            Fate::Backwards => {
                self.stats.backwards[k] += 1;
                return;
            }
            Fate::Filtered => {
                self.stats.filtered += 1;
                return;
            }
            Fate::Outside => {
                self.stats.outside += 1;
                return;
            }
            Fate::Kept(b) => self.cams[k].bank.push(b.u, b.v, b.t_us),
        }
        self.tick(e.t_us, out);
    }

    /// The time of the next maintenance or measurement: events before it touch only their
    /// own camera.
    fn next_tick_us(&self) -> i64 {
        self.next_maintain_us.min(self.next_measure_us)
    }

    /// Runs the maintenance and the measurement that are due at `t_us`.
    fn tick(&mut self, t_us: i64, out: &mut dyn FnMut(Output)) {
        if t_us >= self.next_maintain_us {
            self.next_maintain_us = t_us + 1000;
            for c in &mut self.cams {
                c.bank.maintain(t_us);
            }
        }
        if t_us >= self.next_measure_us {
            self.next_measure_us = t_us + self.config.disparity.interval_us;
            let started = Instant::now();
            self.measure(t_us, out);
            let ns = started.elapsed().as_nanos() as u64;
            self.stats.ticks += 1;
            self.stats.tick_ns_total += ns;
            self.stats.tick_ns_max = self.stats.tick_ns_max.max(ns);
        }
    }

    /// Feeds a batch of the `side` camera's events: the same as [`Predictor::push`] for each,
    /// with the events between ticks taken in one tight loop.
    pub fn push_all(&mut self, side: Side, events: &[Event], out: &mut dyn FnMut(Output)) {
        let k = side.index();
        let mut rest = events;
        while !rest.is_empty() {
            let until = self.next_tick_us();
            let taken = self.cams[k].run(rest, until, &mut self.stats);
            rest = &rest[taken..];
            if let Some((e, later)) = rest.split_first() {
                self.push(side, e, out);
                rest = later;
            }
        }
    }

    /// Feeds both cameras' time-ordered events, merged by time (left first on ties): the same
    /// as [`Predictor::push`] for each event in merged order. Between ticks the cameras share
    /// nothing, so each camera's events up to the next tick are taken in one tight loop, and
    /// only the event that reaches the tick goes through [`Predictor::push`].
    pub fn push_streams(&mut self, left: &[Event], right: &[Event], out: &mut dyn FnMut(Output)) {
        let (mut i, mut j) = (0, 0);
        loop {
            let until = self.next_tick_us();
            let [l, r] = &mut self.cams;
            i += l.run(&left[i..], until, &mut self.stats);
            j += r.run(&right[j..], until, &mut self.stats);
            let take_left = match (left.get(i), right.get(j)) {
                (Some(a), Some(b)) => a.t_us <= b.t_us,
                (Some(_), None) => true,
                (None, Some(_)) => false,
                (None, None) => return,
            };
            if take_left {
                self.push(Side::Left, &left[i], out);
                i += 1;
            } else {
                self.push(Side::Right, &right[j], out);
                j += 1;
            }
        }
    }

    fn choose(&self, t_us: i64) -> Option<Match> {
        if self.ekf.is_initialised() {
            // The pair nearest the track's prediction (first order: the state as it is), of
            // every pair the stereo constraints admit: the one-to-one assignment of the
            // matches pairs trackers by their rows and radii alone, and may have given the
            // tracked object's right tracker to another left one (a tracker on the
            // background of similar size, at a disparity far from the track's).
            let (x, _) = self.ekf.state();
            let c = self.geom.centre();
            let (pd, px, py) = (x[D], x[X] + c.x, x[Y] + c.y);
            let offset = self.geom.principal_offset_px();
            let cost =
                |l: &Tracker, d: f64| (d - pd).powi(2) + (l.x - px).powi(2) + (l.y - py).powi(2);
            return self
                .candidates
                .iter()
                .map(|&(_, i, j)| {
                    let (l, r) = (&self.active[0][i], &self.active[1][j]);
                    (cost(l, (l.x - r.x) - offset), i, j)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map(|(_, i, j)| {
                    let (l, r) = (self.active[0][i], self.active[1][j]);
                    Match {
                        left: l,
                        right: r,
                        disparity: (l.x - r.x) - offset,
                    }
                });
        }
        let best = {
            let tau = self.config.tracker.tau_us;
            self.matches.iter().max_by(|a, b| {
                (a.left.activity_at(t_us, tau) + a.right.activity_at(t_us, tau))
                    .total_cmp(&(b.left.activity_at(t_us, tau) + b.right.activity_at(t_us, tau)))
            })
        };
        best.copied()
    }

    fn measure(&mut self, t_us: i64, out: &mut dyn FnMut(Output)) {
        for k in 0..2 {
            let mut list = std::mem::take(&mut self.active[k]);
            list.clear();
            self.cams[k].bank.active_into(t_us, &mut list);
            self.active[k] = list;
        }
        let offset = self.geom.principal_offset_px();
        let beyond_m = self.config.tracker.vouch_beyond_m;
        if beyond_m.is_finite() {
            // A tracker that counts vouches for its far stereo partner: the partner counts
            // down to `keep_uniformity` at this step (a far ball's few events leave one
            // camera's tracker just below the paper's 0.7 while the other's is above it). The
            // left trackers vouched for take part in vouching for the right ones.
            let (s, d) = (&self.config.stereo, &self.config.disparity);
            let far_d = self.geom.f_px() * self.geom.baseline_m() / beyond_m.max(1e-9);
            let max_d = self.max_disparity_px.min(far_d);
            for k in 0..2 {
                let mut list = std::mem::take(&mut self.active[k]);
                let other = &self.active[1 - k];
                let partnered = |t: &Tracker| {
                    other.iter().any(|o| {
                        let (l, r) = if k == 0 { (t, o) } else { (o, t) };
                        crate::stereo::pairable(l, r, offset, s, d, max_d)
                    })
                };
                if !other.is_empty() {
                    self.cams[k].bank.vouched_for(t_us, &partnered, &mut list);
                }
                self.active[k] = list;
            }
        }
        match_trackers(
            &self.active[0],
            &self.active[1],
            offset,
            &self.config.stereo,
            &self.config.disparity,
            self.max_disparity_px,
            &mut self.candidates,
            &mut self.matches,
        );
        let Some(m) = self.choose(t_us) else {
            self.ekf.predict(t_us);
            return;
        };
        // Where the tracker's surroundings lie in each camera's cells (see `cells`; resampled
        // surfaces' cells lie exactly where they stand).
        let reach = self.refiner.reach(m.left.radius);
        let [_, lv] = self.cams[0].cell_offset(m.left.x, m.left.y, reach);
        let [_, rv] = self.cams[1].cell_offset(m.left.x - m.disparity, m.left.y, reach);
        let at = Around {
            u: m.left.x,
            v: m.left.y,
            radius: m.left.radius,
            disparity: m.disparity,
            row_offset_px: lv - rv,
        };
        // The resampled surfaces over what the refinement reads: the left window, and the
        // right one across this tracker's search (`search_scale` caps it at the window's
        // reach).
        let dt = self.config.disparity.delta_t_us;
        let search = (crate::sae::search_scale(&self.config.disparity, m.left.radius)
            * self.config.disparity.search_px)
            .ceil() as i64
            + 2;
        let (pad, rows) = (reach + 1, reach + 2);
        self.cams[0].resample(Region::around(at.u, at.v, pad, rows), t_us, dt);
        let right = Region::around(at.u - at.disparity, at.v, pad + search, rows);
        self.cams[1].resample(right, t_us, dt);
        let (l, r) = (self.cams[0].surface(), self.cams[1].surface());
        let refined = if self.reference {
            crate::sae::refine_plain(l, r, &at, t_us, &self.config.disparity)
        } else {
            self.refiner.refine(l, r, &at, t_us)
        };
        let Some(cells) = refined else {
            return;
        };
        // Eq. 6 matched cells: from cell to rectified coordinates (see `cells`).
        let [lu, lv] = self.cams[0].cell_offset(cells.u, cells.v, reach);
        let [ru, _] = self.cams[1].cell_offset(cells.u - cells.d, cells.v, reach);
        let mut r = Refined {
            u: cells.u + lu,
            v: cells.v + lv,
            d: cells.d + lu - ru,
            ..cells
        };
        // Resampled surfaces: the position from the raw pixels at their own rectified
        // positions (an interpolated cell's weight is not its pixels').
        if let Some([u, v]) = self.cams[0].raw_centroid(
            at.u,
            at.v,
            reach,
            t_us,
            self.config.disparity.centroid_dt_us,
        ) {
            (r.u, r.v) = (u, v);
        }
        let scale = crate::sae::search_scale(&self.config.disparity, m.left.radius);
        if (r.d - m.disparity).abs() > self.config.disparity.max_refinement_px * scale {
            self.stats.refused += 1;
            return;
        }
        self.stats.measurements += 1;
        out(Output::Measurement {
            t_us,
            u_px: r.u,
            v_px: r.v,
            d_px: r.d,
            r_px: m.left.radius,
        });
        let c = self.geom.centre();
        let update = self.ekf.update(Measurement {
            t_us,
            d: r.d,
            x: r.u - c.x,
            y: r.v - c.y,
            radius_px: m.left.radius,
        });
        match update {
            Update::Accepted(_) => {
                self.stats.accepted += 1;
                self.track_updates += 1;
            }
            Update::Initialised => self.track_updates = 0,
            Update::Rejected(_) => {
                self.stats.rejected += 1;
                return;
            }
            Update::Reset(why) => {
                self.stats.resets += 1;
                self.streak = 0;
                tracing::debug!("track reset at {t_us} µs: {why}");
                return;
            }
            Update::Collecting(_) => return,
        }
        self.judge(t_us, out);
    }

    /// Whether the EKF state `x` (eq. 9) can be a thrown object: no faster than
    /// `max_speed_mps`, its disparity within the rig's measurable range
    /// (`[min_disparity_px, max_disparity_px]`, the latter [`Predictor::max_disparity_px`]), and approaching the cameras
    /// (`Zdot < 0`; a ball moving away came from behind them).
    fn plausible(&self, x: &nalgebra::Vector6<f64>) -> bool {
        let c = &self.config.decision;
        let speed = Vector3::new(x[crate::ekf::VX], x[crate::ekf::VY], x[crate::ekf::VZ]).norm();
        let k = crate::decision::Confidence::new(c.confidence).k_time;
        let consistent = self
            .ekf
            .innovation_bias()
            .is_none_or(|(mean, sd)| mean.abs() <= k * sd);
        consistent
            && speed <= c.max_speed_mps
            && x[D] >= c.min_disparity_px
            && x[D] <= self.max_disparity_px
            && x[crate::ekf::VZ] < 0.0
    }

    fn judge(&mut self, t_us: i64, out: &mut dyn FnMut(Output)) {
        let (x, _) = self.ekf.state();
        let k_rect = kinematics_from_state(
            &x,
            &self.ekf.covariance(),
            self.geom.f_px(),
            self.geom.baseline_m(),
        );
        let r = self.geom.rect_to_body_rotation();
        let t = self.geom.rect_to_body(&Vector3::zeros());
        let k = k_rect.transformed(&r, &t);
        out(Output::State {
            t_us,
            p_m: [k.p.x, k.p.y, k.p.z],
            v_mps: [k.v.x, k.v.y, k.v.z],
        });
        let plausible = self.plausible(&x);
        if !plausible {
            self.stats.implausible += 1;
        }
        let decision =
            decide(&k, &self.g_body, self.r_safe, &self.config.decision).map(|d| Decision {
                collision: d.collision && plausible,
                ..d
            });
        self.last_decision = decision;
        self.streak = if decision.is_some_and(|d| d.collision) {
            self.streak + 1
        } else {
            0
        };
        let confirmed = self.track_updates >= self.config.decision.min_track_updates;
        if let Some(d) =
            decision.filter(|_| confirmed && self.streak >= self.config.decision.consecutive)
        {
            self.stats.warnings += 1;
            out(Output::Warning {
                t_us,
                t_crit_us: t_us + (d.t_crit_s * 1e6).round() as i64,
                miss_distance_m: d.miss_distance_m,
                miss_vector_m: [d.miss_vector_m.x, d.miss_vector_m.y, d.miss_vector_m.z],
                confidence_norm: d.confidence_norm,
                max_eigenvalue_m2: d.max_eigenvalue_m2,
            });
        }
    }
}
