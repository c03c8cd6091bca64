//! One event-based circle tracker (paper section V-A, eqs. 1-4), in rectified image
//! coordinates: its score of an event (eq. 1), its IIR update (eq. 2), its activities (eq. 3)
//! and their uniformity (eq. 4). The bank that holds a camera's trackers, assigns events to
//! them and runs their life cycle is [`crate::bank`]; spawning is [`crate::seeding`]; the
//! vectorised choice of a tracker for each event is [`crate::lanes`].
//!
//! Eq. 4 as printed, `γ = (1/A) Σⱼ aⱼ / k`, is identically `1/k` because the directional
//! activities sum to `A`; evade reads it as the share of the activity that is spread evenly,
//! `γ = Σⱼ min(aⱼ, A/k) / A`: 1 for events all around the circle, `1/k` for events in one
//! sector only. Nothing here allocates.

use crate::config::TrackerConfig;
use crate::decay::exp_neg;

/// Most trackers a bank holds: the limit of `tracker.max_trackers`, of the lanes' slot bits
/// and of the stereo matcher's bit sets.
pub const MAX_TRACKERS: usize = 64;
/// Most sectors `k` of eq. 4.
pub(crate) const MAX_SECTORS: usize = 32;
const INV_SQRT_2PI: f64 = 0.398_942_280_401_432_7;

/// The radius spread `σ_r² ` of eq. 2 and its cached reciprocal `1/σ`, `σ = max(√σ_r²,
/// σ_floor)`: the one place the reciprocal is written, so the two never disagree by more
/// than a Newton step.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Spread {
    variance: f64,
    /// `1 / σ`. [`Spread::track`] takes one Newton step of the inverse square root from the
    /// last value (the variance moves by a few per cent at most per event, so the step leaves
    /// an error below 1e-4, and no square root or division is on the per-event path);
    /// [`Spread::set`] sets it exactly (at spawn and at each maintenance).
    inv_sigma: f64,
}

impl Spread {
    /// Variance `variance`, floored at `floor` for `1/σ`.
    fn exact(variance: f64, floor: f64) -> Self {
        Spread {
            variance,
            inv_sigma: 1.0 / variance.sqrt().max(floor),
        }
    }

    /// Sets `1/σ` exactly from the variance.
    fn set(&mut self, floor: f64) {
        *self = Spread::exact(self.variance, floor);
    }

    /// Moves the variance to `variance` and `1/σ` by one Newton step,
    /// `y ← y (3 − σ_r² y²) / 2`, capped at `max_inv_sigma = 1 / σ_floor`.
    #[inline(always)]
    fn track(&mut self, variance: f64, max_inv_sigma: f64) {
        self.variance = variance;
        let y = self.inv_sigma;
        self.inv_sigma = (y * (1.5 - 0.5 * variance * y * y)).min(max_inv_sigma);
    }
}

/// One circle tracker.
///
/// Its activities are stored as of a reference time that only its bank sets (all trackers of
/// a bank share the bank's, see `TrackerBank`); [`Tracker::activity_at`] decays
/// them to any later time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracker {
    /// Identifier, unique within its bank (increasing with age).
    pub id: u32,
    /// Centre column `μ_p`, rectified px.
    pub x: f64,
    /// Centre row, rectified px.
    pub y: f64,
    /// Mean radius `μ_r`, px.
    pub radius: f64,
    spread: Spread,
    activity: f64,
    sectors: [f64; MAX_SECTORS],
    /// The time the stored activities are as of: the bank's reference time.
    ref_us: i64,
    /// Spawn time, µs.
    pub born_us: i64,
    /// Image velocity, px/µs.
    pub vx: f64,
    /// Image velocity (rows), px/µs.
    pub vy: f64,
    moved_from: (f64, f64, i64),
    /// Events assigned.
    pub events: u64,
    /// It counted (section V-A) when last asked ([`Tracker::recount`]): it then keeps
    /// counting down to the looser `keep_uniformity`.
    counted: bool,
}

impl Tracker {
    /// A tracker at `(x, y)` with `radius` and spread `radius / 2` (floored at `sigma_floor`
    /// for `1/σ`), born at `born_us`, without activity, its activities as of `ref_us` (the
    /// bank's reference time).
    pub(crate) fn spawn(
        id: u32,
        (x, y): (f64, f64),
        radius: f64,
        born_us: i64,
        ref_us: i64,
        sigma_floor: f64,
    ) -> Self {
        Tracker {
            id,
            x,
            y,
            radius,
            spread: Spread::exact((0.5 * radius).powi(2), sigma_floor),
            activity: 0.0,
            sectors: [0.0; MAX_SECTORS],
            ref_us,
            born_us,
            vx: 0.0,
            vy: 0.0,
            moved_from: (x, y, born_us),
            events: 0,
            counted: false,
        }
    }

    /// A tracker for tests: spread `max(radius / 2, 0.5)`, born and referenced at `t_us`.
    #[cfg(test)]
    pub(crate) fn new(id: u32, x: f64, y: f64, radius: f64, t_us: i64) -> Self {
        let mut t = Tracker::spawn(id, (x, y), radius, t_us, t_us, 0.5);
        t.spread = Spread::exact((0.5 * radius).powi(2).max(0.25), 0.5);
        t
    }

    /// The radius variance `σ_r²` of eq. 2, px².
    pub fn variance(&self) -> f64 {
        self.spread.variance
    }

    /// `1/σ` as the scores use it, `σ = max(√σ_r², σ_floor)` (to a Newton step between
    /// maintenances).
    pub(crate) fn inv_sigma(&self) -> f64 {
        self.spread.inv_sigma
    }

    /// The time the stored activities are as of, µs.
    #[cfg(test)]
    pub(crate) fn ref_us(&self) -> i64 {
        self.ref_us
    }

    /// The stored activity `A` (as of the reference time; tests).
    #[cfg(test)]
    pub(crate) fn set_activity(&mut self, a: f64) {
        self.activity = a;
    }

    /// The stored activity, as of the bank's reference time: trackers of one bank order by
    /// it as by their decayed activities.
    pub(crate) fn stored_activity(&self) -> f64 {
        self.activity
    }

    /// Estimates the image velocity from the centre's motion since the last call and moves
    /// the centre on by it (a predictive step, as jAER's cluster trackers do, so the IIR
    /// filter of eq. 2 does not lag a moving object).
    pub(crate) fn advance(&mut self, t_us: i64, tau_us: f64) {
        let (px, py, pt) = self.moved_from;
        let dt = (t_us - pt) as f64;
        if dt <= 0.0 || tau_us <= 0.0 {
            return;
        }
        let beta = dt / (tau_us + dt);
        self.vx += beta * ((self.x - px) / dt - self.vx);
        self.vy += beta * ((self.y - py) / dt - self.vy);
        self.x += self.vx * dt;
        self.y += self.vy * dt;
        self.moved_from = (self.x, self.y, t_us);
    }

    /// The circle's outer edge, `μ_r + σ` (σ as the scores use it, floored): where most of its
    /// events lie within. Two trackers whose outer circles overlap merge.
    pub(crate) fn outer_radius(&self) -> f64 {
        self.radius + 1.0 / self.spread.inv_sigma
    }

    /// Takes `other`'s events as its own (a merge of two trackers on one object): the centre
    /// moves to the activity-weighted mean of the two centres (each centre is the mean of its
    /// events, eq. 2, so this is the mean of all of them), the radius to the RMS distance of
    /// both trackers' events from it, `r² = Σ wᵢ ρᵢ² / Σ wᵢ` with `ρᵢ² = rᵢ² + ‖cᵢ − c‖²`,
    /// the radius variance the weighted mean `Σ wᵢ σᵢ² / Σ wᵢ`, and the activities (eq. 3)
    /// and sectors add (an approximation: each tracker's sectors are about its own centre).
    /// The weights `wᵢ` are the activities at `t_us`; with no activity on either, nothing
    /// changes.
    pub(crate) fn absorb(&mut self, other: &Tracker, t_us: i64, tau_us: f64, sigma_floor: f64) {
        let (wa, wb) = (
            self.activity_at(t_us, tau_us),
            other.activity_at(t_us, tau_us),
        );
        let w = wa + wb;
        if w.is_nan() || w <= 0.0 {
            return;
        }
        let (x, y) = (
            (wa * self.x + wb * other.x) / w,
            (wa * self.y + wb * other.y) / w,
        );
        // Each tracker's events' RMS distance from the new centre (its ring's offset added in
        // quadrature), and their weighted RMS the radius.
        let rho2 = |t: &Tracker| t.radius.powi(2) + (t.x - x).powi(2) + (t.y - y).powi(2);
        let radius = ((wa * rho2(self) + wb * rho2(other)) / w).sqrt();
        // The spread of each ring about its own radius, weighted; the law of total variance
        // (adding each ring's offset from the new radius) was tried and gave the fast
        // predictor disparity outliers beyond 4 σ on simulated throws (`measurements.rs`).
        let variance = (wa * self.spread.variance + wb * other.spread.variance) / w;
        self.vx = (wa * self.vx + wb * other.vx) / w;
        self.vy = (wa * self.vy + wb * other.vy) / w;
        // `other`'s stored activities as of this tracker's reference time.
        let f = ((other.ref_us - self.ref_us) as f64 / tau_us).exp();
        self.activity += f * other.activity;
        for (a, b) in self.sectors.iter_mut().zip(&other.sectors) {
            *a += f * b;
        }
        (self.x, self.y, self.radius) = (x, y, radius);
        self.moved_from = (x, y, t_us);
        self.spread = Spread::exact(variance, sigma_floor);
        self.events += other.events;
        self.counted |= other.counted;
    }

    /// Whether it counts at `t_us` ([`Tracker::is_active`]), remembered for the next time
    /// (the bank asks at each measurement step).
    pub(crate) fn recount(&mut self, t_us: i64, c: &TrackerConfig) -> bool {
        self.counted = self.is_active(t_us, c);
        self.counted
    }

    /// It counted when last asked ([`Tracker::recount`]).
    pub(crate) fn counted(&self) -> bool {
        self.counted
    }

    /// Whether it would count at `t_us` if it had counted before (`keep_uniformity`) with
    /// activity above `vouch_min_activity` instead of `min_activity`: a tracker not counting
    /// yet, which a counting stereo partner may vouch for at this measurement step
    /// (`crate::bank::vouched_for`).
    pub(crate) fn would_keep_counting(&self, t_us: i64, c: &TrackerConfig) -> bool {
        !self.counted
            && Tracker {
                counted: true,
                ..*self
            }
            .passes(t_us, c, c.vouch_min_activity)
    }

    /// Sets `1/σ` exactly (maintenance).
    pub(crate) fn settle_spread(&mut self, sigma_floor: f64) {
        self.spread.set(sigma_floor);
    }

    /// Eq. 3's decay without an event, `A(t) = A(t_ref) exp(−(t − t_ref)/τ)` (and the same for
    /// each `aⱼ`): decays the stored activities to `t_us` and makes it the reference time
    /// (only the bank calls it, for all its trackers at once).
    pub(crate) fn rebase(&mut self, t_us: i64, inv_tau_us: f64) {
        if t_us > self.ref_us {
            let f = exp_neg((t_us - self.ref_us) as f64 * inv_tau_us);
            self.activity *= f;
            for a in &mut self.sectors {
                *a *= f;
            }
            self.ref_us = t_us;
        }
    }

    /// Eq. 3's decay computed exactly, for the reference bank ([`crate::reference`]):
    /// `A ← A exp(−(t − t_ref)/τ)` and the same for each `aⱼ`, with `exp` from std, then `t`
    /// is the time the activities are as of (not backwards).
    pub(crate) fn decay_exact(&mut self, t_us: i64, tau_us: f64) {
        if t_us > self.ref_us {
            let f = (-((t_us - self.ref_us) as f64) / tau_us).exp();
            self.activity *= f;
            for a in &mut self.sectors {
                *a *= f;
            }
            self.ref_us = t_us;
        }
    }

    /// Activity `A` (eq. 3) decayed to `t_us`, `A(t_ref) exp(−(t − t_ref)/τ)` (not after the
    /// last event: an older time gives the activity at the reference time).
    pub fn activity_at(&self, t_us: i64, tau_us: f64) -> f64 {
        self.activity * exp_neg((t_us - self.ref_us) as f64 / tau_us)
    }

    /// Eq. 4 (read as in the module docs): the uniformity `γ = Σⱼ min(aⱼ, A/k) / A` over `k`
    /// sectors (a ratio, the same at any time).
    pub fn uniformity(&self, k: usize) -> f64 {
        if self.activity <= 0.0 {
            return 0.0;
        }
        let share = self.activity / k as f64;
        self.sectors[..k].iter().map(|a| a.min(share)).sum::<f64>() / self.activity
    }

    /// Eq. 1: the Gaussian radius score of an event at `p = (u, v)`,
    /// `pᵢ(p) = 1/(√(2π) σ) · exp(−½ ((dᵢ − μ_r)/σ)²)` with `dᵢ = ‖p − μ_p‖`; 0 beyond
    /// `z_max` standard deviations of the radius.
    #[inline]
    pub fn score(&self, u: f64, v: f64, z_max: f64, gauss: &GaussTable) -> f64 {
        let (z, _) = self.residual(u, v);
        if z.abs() > z_max {
            return 0.0;
        }
        self.peak() * gauss.at(z)
    }

    /// The standardised radius residual `z = (d − μ_r) / σ` of an event at `(u, v)` and its
    /// distance `d = ‖p − μ_p‖` from the centre.
    #[inline]
    pub(crate) fn residual(&self, u: f64, v: f64) -> (f64, f64) {
        let (dx, dy) = (u - self.x, v - self.y);
        let d = (dx * dx + dy * dy).sqrt();
        ((d - self.radius) * self.spread.inv_sigma, d)
    }

    /// Eq. 1's peak, `1 / (√(2π) σ)`.
    #[inline]
    pub(crate) fn peak(&self) -> f64 {
        INV_SQRT_2PI * self.spread.inv_sigma
    }

    /// Sets the radius spread to `sigma` (tests).
    #[cfg(test)]
    pub(crate) fn set_spread(&mut self, sigma: f64, floor: f64) {
        self.spread = Spread::exact(sigma * sigma, floor);
    }

    /// Eq. 2 and eq. 3 for an event at `p = (u, v)`, at distance `d` from the centre, with
    /// score `p` (eq. 1) and activity weight `w` (see [`crate::bank::TrackerBank`]):
    /// `μ_p ← μ_p + α_p (p − μ_p)`, `μ_r ← μ_r + α_r (d − μ_r)`,
    /// `σ_r² ← σ_r² + α_σ ((d − μ_r)² − σ_r²)` (with the new `μ_r`), and
    /// `A ← A + w p`, `aⱼ ← aⱼ + w p` for the event's sector `j`. `max_inv_sigma` is
    /// `1 / σ_floor`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn update(
        &mut self,
        u: f64,
        v: f64,
        d: f64,
        p: f64,
        w: f64,
        max_inv_sigma: f64,
        c: &TrackerConfig,
    ) {
        let (dx, dy) = (u - self.x, v - self.y);
        self.x += c.alpha_p * dx;
        self.y += c.alpha_p * dy;
        self.radius += c.alpha_r * (d - self.radius);
        let variance = self.spread.variance
            + c.alpha_sigma * ((d - self.radius).powi(2) - self.spread.variance);
        self.spread.track(variance, max_inv_sigma);
        self.activity += p * w;
        let j = sector(dx, dy, c.sectors);
        self.sectors[j] += p * w;
        self.events += 1;
    }

    /// Whether the tracker counts (section V-A): activity, uniformity, radius, its spread and
    /// variance-to-mean ratio within their intervals. The uniformity must exceed
    /// `min_uniformity` (the paper's `gamma`) to start counting, and `keep_uniformity` to go
    /// on once it counted when last asked ([`Tracker::recount`]): a hysteresis, so that a
    /// ball's tracker whose uniformity hovers at the threshold (its outline's events lopsided
    /// along its motion) is not dropped and found again from one measurement step to the next.
    pub fn is_active(&self, t_us: i64, c: &TrackerConfig) -> bool {
        self.passes(t_us, c, c.min_activity)
    }

    /// [`Tracker::is_active`] with the activity threshold `min_activity`.
    fn passes(&self, t_us: i64, c: &TrackerConfig, min_activity: f64) -> bool {
        let variance = self.spread.variance;
        let s = variance.sqrt();
        let vm = variance / self.radius.max(1e-9);
        let min_uniformity = if self.counted {
            c.keep_uniformity
        } else {
            c.min_uniformity
        };
        self.activity_at(t_us, c.tau_us) > min_activity
            && (self.radius < c.uniformity_min_radius_px
                || self.uniformity(c.sectors) > min_uniformity)
            && (c.radius_px.0..=c.radius_px.1).contains(&self.radius)
            && (c.sigma_px.0..=c.sigma_px.1).contains(&s)
            && (c.variance_to_mean.0..=c.variance_to_mean.1).contains(&vm)
    }
}

impl Tracker {
    /// What the lane snapshot needs: centre, radius, `1/σ`.
    pub(crate) fn lane_state(&self) -> (f64, f64, f64, f64) {
        (self.x, self.y, self.radius, self.inv_sigma())
    }
}

const GAUSS_STEPS: usize = 1024;
const GAUSS_MAX_Z: f64 = 6.0;

/// `exp(-z^2 / 2)` from a table (linear interpolation, error below 1e-5), 0 from 6 on.
#[derive(Clone, Debug)]
pub struct GaussTable(Box<[f64; GAUSS_STEPS + 2]>);

impl Default for GaussTable {
    fn default() -> Self {
        let mut t = Box::new([0.0; GAUSS_STEPS + 2]);
        for (i, v) in t.iter_mut().enumerate().take(GAUSS_STEPS) {
            let z = i as f64 * GAUSS_MAX_Z / GAUSS_STEPS as f64;
            *v = (-0.5 * z * z).exp();
        }
        GaussTable(t)
    }
}

impl GaussTable {
    /// `exp(-z^2 / 2)`.
    #[inline]
    pub fn at(&self, z: f64) -> f64 {
        // Clamped rather than tested: the last two entries are 0.
        let x = (z.abs() * (GAUSS_STEPS as f64 / GAUSS_MAX_Z)).min(GAUSS_STEPS as f64);
        let i = (x as i32 as usize).min(GAUSS_STEPS);
        let f = x - i as f64;
        self.0[i] + f * (self.0[i + 1] - self.0[i])
    }
}

/// The sector of direction `(dx, dy)` among `k`. Sectors are centred on the pixel grid's
/// directions (0°, 45°, ...), not bounded by them: a small circle's events lie mostly along
/// those directions, and on a boundary they would fall on one side or the other by rounding
/// alone. Eight sectors (the default) are found by comparisons, others with `atan2`.
#[inline]
fn sector(dx: f64, dy: f64, k: usize) -> usize {
    if k == 8 {
        // Without branches (an event's direction is as good as random): the octant from the
        // signs and from whether the direction is within 22.5° of an axis.
        const TAN_22_5: f64 = 0.414_213_562_373_095;
        // Index bits: dx >= 0, dy >= 0, near the x axis, near the y axis.
        const OCTANT: [u8; 16] = [
            5, 7, 3, 1, // diagonal: (-,-), (+,-), (-,+), (+,+)
            4, 0, 4, 0, // near the x axis: left or right
            6, 6, 2, 2, // near the y axis: up or down
            4, 0, 4, 0, // both (only dx = dy = 0): as the x axis
        ];
        let (ax, ay) = (dx.abs(), dy.abs());
        let i = (dx >= 0.0) as usize
            | ((dy >= 0.0) as usize) << 1
            | ((ay <= ax * TAN_22_5) as usize) << 2
            | ((ax <= ay * TAN_22_5) as usize) << 3;
        return OCTANT[i] as usize;
    }
    let turn = (dy.atan2(dx) / std::f64::consts::TAU + 0.5 / k as f64).rem_euclid(1.0);
    ((turn * k as f64) as usize).min(k - 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_uniformity_has_a_hysteresis() {
        let c = TrackerConfig::default();
        assert_eq!((c.min_uniformity, c.keep_uniformity), (0.7, 0.6));
        let mut t = Tracker::new(0, 50.0, 50.0, 3.0, 0);
        // Activity 100 over 8 sectors: `n` sectors at their share 12.5 and the rest in one
        // more give a uniformity of (n + 1) / 8.
        let set = |t: &mut Tracker, n: usize| {
            t.activity = 100.0;
            t.sectors = [0.0; MAX_SECTORS];
            t.sectors[..n].fill(12.5);
            t.sectors[n] = 100.0 - 12.5 * n as f64;
            (n + 1) as f64 / 8.0
        };
        // 0.625 does not start a tracker counting, 0.75 does; it then counts down to 0.6, and
        // once it stopped it needs 0.7 again.
        for (n, counts) in [(4, false), (5, true), (4, true), (3, false), (4, false)] {
            let gamma = set(&mut t, n);
            assert_eq!(t.uniformity(c.sectors), gamma);
            assert_eq!(t.recount(0, &c), counts, "uniformity {gamma}");
            assert_eq!(
                t.is_active(0, &c),
                counts,
                "uniformity {gamma}, asked again"
            );
        }
    }

    #[test]
    fn a_partnered_tracker_is_vouched_for_down_to_the_keep_threshold() {
        let c = TrackerConfig::default();
        let with = |n: usize| {
            let mut t = Tracker::new(0, 50.0, 50.0, 3.0, 0);
            t.activity = 100.0;
            t.sectors[..n].fill(12.5);
            t.sectors[n] = 100.0 - 12.5 * n as f64;
            t
        };
        // Uniformity 0.625: not counting on its own, vouched for when partnered; 0.5 never;
        // 0.75 counts on its own (and is not listed again).
        for (n, partnered, vouched) in [
            (4, true, true),
            (4, false, false),
            (3, true, false),
            (5, true, false),
        ] {
            let mut trackers = [with(n)];
            trackers[0].recount(0, &c);
            let mut out = Vec::new();
            crate::bank::vouched_for(&trackers, 0, &c, &|_| partnered, &mut out);
            assert_eq!(out.len(), usize::from(vouched), "{n} {partnered}");
            // Not remembered: without its partner it does not count at the next step.
            assert_eq!(trackers[0].recount(0, &c), n >= 5, "{n}");
        }
    }

    /// A partner is vouched for down to `vouch_min_activity` (here 5), below `min_activity`
    /// (15); below the floor it is not; and with the floor at `min_activity` (the default)
    /// nothing below it is.
    #[test]
    fn a_partnered_tracker_is_vouched_for_down_to_the_activity_floor() {
        let c = TrackerConfig {
            vouch_min_activity: 5.0,
            ..TrackerConfig::default()
        };
        let with = |a: f64| {
            let mut t = Tracker::new(0, 50.0, 50.0, 3.0, 0);
            t.activity = a;
            t.sectors[..c.sectors].fill(a / c.sectors as f64);
            t
        };
        let floor_at_min = TrackerConfig::default();
        assert_eq!(floor_at_min.vouch_min_activity, floor_at_min.min_activity);
        for (a, vouched, vouched_without_floor) in [
            (20.0, false, false), // counts on its own
            (10.0, true, false),
            (5.5, true, false),
            (4.5, false, false),
        ] {
            for (c, want) in [(&c, vouched), (&floor_at_min, vouched_without_floor)] {
                let mut trackers = [with(a)];
                trackers[0].recount(0, c);
                let mut out = Vec::new();
                crate::bank::vouched_for(&trackers, 0, c, &|_| true, &mut out);
                assert_eq!(out.len(), usize::from(want), "activity {a}, {c:?}");
            }
        }
    }

    #[test]
    fn the_gauss_table_matches_exp() {
        let gauss = GaussTable::default();
        for k in 0..6000 {
            let z = k as f64 * 0.001 - 3.0;
            assert!((gauss.at(z) - (-0.5 * z * z).exp()).abs() < 1e-5, "{z}");
        }
        assert_eq!(gauss.at(7.0), 0.0);
    }

    #[test]
    fn eight_sectors_by_comparison_equal_atan2() {
        let mut rng = StdRng::seed_from_u64(11);
        for _ in 0..10_000 {
            let a = rng.random::<f64>() * std::f64::consts::TAU;
            // Away from the boundaries (rounding decides those).
            let frac = (a / std::f64::consts::TAU * 8.0 + 0.5).fract();
            if !(0.01..0.99).contains(&frac) {
                continue;
            }
            let (dx, dy) = (3.0 * a.cos(), 3.0 * a.sin());
            let turn = (dy.atan2(dx) / std::f64::consts::TAU + 0.5 / 8.0).rem_euclid(1.0);
            assert_eq!(sector(dx, dy, 8), (turn * 8.0) as usize, "angle {a}");
        }
        assert_eq!(sector(1.0, 0.0, 4), 0);
        assert_eq!(sector(0.0, 1.0, 4), 1);
    }
}
