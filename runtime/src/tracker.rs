//! Event-based circle trackers (paper section V-A, eqs. 1-4), one bank per camera, working in
//! rectified image coordinates.
//!
//! Each event is scored against every tracker with the Gaussian radius score of eq. 1; the best
//! tracker, if its score is high enough, is moved by the IIR filters of eq. 2 and gains
//! activity (eq. 3) in total and in the sector of the circle the event fell in. The paper leaves
//! the life cycle to its reference \[22\]; evade's choice:
//! - **Spawning** from unexplained events: events no tracker claims are counted, with the same
//!   exponential decay of time constant `seed_tau_us`, in cells of `seed_cell_px`; when a
//!   cell's 3x3 neighbourhood collects `seed_events`, a tracker spawns at their centroid with
//!   their RMS spread as radius. Background noise (0.1-1 Hz per pixel) never fills a
//!   neighbourhood within a few milliseconds; a ball in flight does.
//! - **Merging**: two trackers whose centres are closer than `merge_fraction` of the larger
//!   radius (plus 1 px) are one object; the more active one stays.
//! - **Killing**: a tracker whose decayed activity falls below `kill_activity`, or whose centre
//!   leaves the image, is removed; when the bank is full, a new object's tracker replaces the
//!   least active tracker if that one does not count (background noise keeps weak trackers
//!   alive, and they must not keep a ball out).
//!
//! Eq. 4 as printed, `gamma = (1/A) sum_j a_j / k`, is identically `1/k` because the
//! directional activities sum to `A`; evade reads it as the share of the activity that is
//! spread evenly, `gamma = sum_j min(a_j, A/k) / A`: 1 for events all around the circle, `1/k`
//! for events in one sector only. The per-event path allocates nothing.

use crate::config::TrackerConfig;
use crate::decay::exp_neg;
use crate::lanes::Lanes;

const MAX_SECTORS: usize = 32;
const INV_SQRT_2PI: f64 = 0.398_942_280_401_432_7;

/// One circle tracker.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracker {
    /// Identifier, unique within its bank.
    pub id: u32,
    /// Centre, rectified px.
    pub x: f64,
    /// Centre row, rectified px.
    pub y: f64,
    /// Mean radius `mu_r`, px.
    pub radius: f64,
    /// Radius variance `sigma_r^2`, px².
    pub variance: f64,
    /// `1 / sigma` with `sigma = max(sqrt(variance), sigma_floor)`, kept with the variance:
    /// each update takes one Newton step of the inverse square root from the last value
    /// (the variance moves by a few per cent at most per event, so the step leaves an error
    /// below 1e-4, and no square root or division is on the per-event path); set exactly at
    /// each maintenance.
    inv_sigma: f64,
    activity: f64,
    sectors: [f64; MAX_SECTORS],
    /// The time the stored activities are as of: the bank's reference time (see
    /// [`TrackerBank::push_columns`]).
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
}

impl Tracker {
    /// A tracker at `(x, y)` with `radius`, born at `t_us`, without activity.
    pub fn new(id: u32, x: f64, y: f64, radius: f64, t_us: i64) -> Self {
        Tracker {
            id,
            x,
            y,
            radius,
            variance: (0.5 * radius).powi(2).max(0.25),
            inv_sigma: 1.0 / (0.5 * radius).max(0.5),
            activity: 0.0,
            sectors: [0.0; MAX_SECTORS],
            ref_us: t_us,
            born_us: t_us,
            vx: 0.0,
            vy: 0.0,
            moved_from: (x, y, t_us),
            events: 0,
        }
    }

    /// Estimates the image velocity from the centre's motion since the last call and moves
    /// the centre on by it (a predictive step, as jAER's cluster trackers do, so the IIR
    /// filter of eq. 2 does not lag a moving object).
    fn advance(&mut self, t_us: i64, tau_us: f64) {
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

    /// Decays the stored activities to `t_us` and makes it the reference time.
    fn rebase(&mut self, t_us: i64, inv_tau_us: f64) {
        if t_us > self.ref_us {
            let f = exp_neg((t_us - self.ref_us) as f64 * inv_tau_us);
            self.activity *= f;
            for a in &mut self.sectors {
                *a *= f;
            }
            self.ref_us = t_us;
        }
    }

    /// Activity `A` (eq. 3) decayed to `t_us` (not after the last event: an older time gives
    /// the activity at the reference time).
    pub fn activity_at(&self, t_us: i64, tau_us: f64) -> f64 {
        self.activity * exp_neg((t_us - self.ref_us) as f64 / tau_us)
    }

    /// Uniformity `gamma` (eq. 4, read as in the module docs) over `k` sectors (a ratio, the
    /// same at any time).
    pub fn uniformity(&self, k: usize) -> f64 {
        if self.activity <= 0.0 {
            return 0.0;
        }
        let share = self.activity / k as f64;
        self.sectors[..k].iter().map(|a| a.min(share)).sum::<f64>() / self.activity
    }

    /// Eq. 1: the Gaussian radius score of an event at `(u, v)` (0 beyond `z_max` standard
    /// deviations of the radius, tested on squared distances first).
    #[inline]
    pub fn score(&self, u: f64, v: f64, z_max: f64, gauss: &GaussTable) -> f64 {
        self.scored(u, v, z_max, gauss).0
    }

    /// The standardised radius residual `z = (d - mu_r) / sigma` of an event at `(u, v)` and
    /// its distance `d` from the centre.
    #[inline]
    fn residual(&self, u: f64, v: f64) -> (f64, f64) {
        let (dx, dy) = (u - self.x, v - self.y);
        let d = (dx * dx + dy * dy).sqrt();
        ((d - self.radius) * self.inv_sigma, d)
    }

    /// [`Tracker::score`] and the event's distance from the centre (0 when the score is 0).
    #[inline]
    fn scored(&self, u: f64, v: f64, z_max: f64, gauss: &GaussTable) -> (f64, f64) {
        let (z, d) = self.residual(u, v);
        if z.abs() > z_max {
            return (0.0, 0.0);
        }
        (self.peak() * gauss.at(z), d)
    }

    /// Eq. 1's peak, `1 / (sqrt(2 pi) sigma)`.
    #[inline]
    fn peak(&self) -> f64 {
        INV_SQRT_2PI * self.inv_sigma
    }

    /// What the lane snapshot needs: centre, radius, `1/sigma`.
    pub(crate) fn lane_state(&self) -> (f64, f64, f64, f64) {
        (self.x, self.y, self.radius, self.inv_sigma)
    }

    /// Sets the radius spread to `sigma` (tests).
    #[cfg(test)]
    pub(crate) fn set_spread(&mut self, sigma: f64, floor: f64) {
        self.variance = sigma * sigma;
        self.set_sigma(floor);
    }

    fn set_sigma(&mut self, floor: f64) {
        self.inv_sigma = 1.0 / self.variance.sqrt().max(floor);
    }

    /// Eq. 2 and eq. 3 for an event at `(u, v)`, at distance `d` from the centre, with score
    /// `p` and activity weight `w` (see [`TrackerBank::push_columns`]);
    /// `max_inv_sigma` is `1 / sigma_floor`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn update(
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
        self.variance += c.alpha_sigma * ((d - self.radius).powi(2) - self.variance);
        // Newton's step for 1/sqrt(variance), `y (3 - variance y^2) / 2`, then the floor.
        let y = self.inv_sigma;
        self.inv_sigma = (y * (1.5 - 0.5 * self.variance * y * y)).min(max_inv_sigma);
        self.activity += p * w;
        let j = sector(dx, dy, c.sectors);
        self.sectors[j] += p * w;
        self.events += 1;
    }

    /// Whether the tracker counts (section V-A): activity, uniformity, radius, its spread and
    /// variance-to-mean ratio within their intervals.
    pub fn is_active(&self, t_us: i64, c: &TrackerConfig) -> bool {
        let s = self.variance.sqrt();
        let vm = self.variance / self.radius.max(1e-9);
        self.activity_at(t_us, c.tau_us) > c.min_activity
            && (self.radius < c.uniformity_min_radius_px
                || self.uniformity(c.sectors) > c.min_uniformity)
            && (c.radius_px.0..=c.radius_px.1).contains(&self.radius)
            && (c.sigma_px.0..=c.sigma_px.1).contains(&s)
            && (c.variance_to_mean.0..=c.variance_to_mean.1).contains(&vm)
    }
}

/// Events whose time is at most this fraction of `tau` after the reference time are
/// weighted by the series of [`growth`]; later ones first move the reference.
const GROWTH_RANGE: f64 = 0.0625;

/// `exp(x)` for `0 <= x < GROWTH_RANGE`, to fifth order (the next term is below 1e-10).
#[inline(always)]
fn growth(x: f64) -> f64 {
    let x2 = x * x;
    (1.0 + x) + x2 * (0.5 + x * (1.0 / 6.0)) + x2 * x2 * (1.0 / 24.0 + x * (1.0 / 120.0))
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

/// Most events [`TrackerBank::push_block`] assigns at once.
pub const BLOCK: usize = 32;

/// An event for [`TrackerBank::push_block`]: rectified position and time.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BlockEvent {
    /// Column, rectified px.
    pub u: f64,
    /// Row, rectified px.
    pub v: f64,
    /// Time, µs.
    pub t_us: i64,
}

/// Up to [`BLOCK`] events in columns, the form their assignment is vectorised in (see
/// [`TrackerBank::push_columns`]).
#[derive(Clone, Copy, Debug)]
pub struct Block {
    /// Columns, rectified px.
    pub u: [f64; BLOCK],
    /// Rows, rectified px.
    pub v: [f64; BLOCK],
    /// Times, µs.
    pub t_us: [i64; BLOCK],
}

impl Default for Block {
    fn default() -> Self {
        Block {
            u: [0.0; BLOCK],
            v: [0.0; BLOCK],
            t_us: [0; BLOCK],
        }
    }
}

impl Block {
    /// Sets entry `l` (below [`BLOCK`]) to `e`.
    #[inline(always)]
    pub fn set(&mut self, l: usize, e: &BlockEvent) {
        self.u[l] = e.u;
        self.v[l] = e.v;
        self.t_us[l] = e.t_us;
    }
}

/// A seeding cell's unexplained events, each weighted by its growth factor (see
/// [`TrackerBank::seed_growth`]): their count and the sums for their centroid and spread.
#[derive(Clone, Copy, Debug, Default)]
struct SeedCell {
    count: f64,
    sum_u: f64,
    sum_v: f64,
    sum_uu: f64,
}

/// The seeding cells' reference time moves when an event comes this many `seed_tau` after it
/// (growth factors up to `e^16`, 9e6).
const SEED_GROWTH_MAX: f64 = 16.0;

/// The trackers of one camera.
#[derive(Clone, Debug)]
pub struct TrackerBank {
    config: TrackerConfig,
    width: f64,
    height: f64,
    trackers: Vec<Tracker>,
    cells: Vec<SeedCell>,
    cols: usize,
    next_id: u32,
    /// The score relative to its peak `1/(sqrt(2 pi) s)` must reach delta_p: beyond this
    /// many standard deviations it cannot.
    z_max: f64,
    gauss: GaussTable,
    /// The bank is full of trackers that count (found by a seed, cleared by `maintain`): seeds
    /// skip pooling their neighbourhood until then, as nothing could spawn.
    no_room: bool,
    /// The trackers' snapshot that assigns a block's events.
    lanes: Lanes,
    /// `1 / tau_us`, `1 / seed_tau_us` and `1 / seed_cell_px` (multiplications per event, not
    /// divisions).
    inv_tau_us: f64,
    inv_seed_tau_us: f64,
    inv_seed_cell_px: f64,
    /// The time all trackers' stored activities are as of.
    ref_us: i64,
    /// `1 / sigma_floor_px`.
    max_inv_sigma: f64,
    /// The time the seeding cells' sums are as of (`None` before the first unexplained event).
    seed_ref_us: Option<i64>,
}

impl TrackerBank {
    /// A bank for a `width` x `height` (rectified) image.
    pub fn new(config: &TrackerConfig, width: u16, height: u16) -> Self {
        let cols = (width as f64 / config.seed_cell_px).ceil().max(1.0) as usize;
        let rows = (height as f64 / config.seed_cell_px).ceil().max(1.0) as usize;
        let z_max = (-2.0 * config.min_score.clamp(1e-9, 1.0).ln()).sqrt();
        TrackerBank {
            config: config.clone(),
            width: width as f64,
            height: height as f64,
            trackers: Vec::with_capacity(config.max_trackers),
            cells: vec![SeedCell::default(); cols * rows],
            cols,
            next_id: 1,
            z_max,
            gauss: GaussTable::default(),
            no_room: false,
            lanes: Lanes::new(z_max, config.sigma_floor_px),
            inv_tau_us: 1.0 / config.tau_us,
            inv_seed_tau_us: 1.0 / config.seed_tau_us,
            inv_seed_cell_px: 1.0 / config.seed_cell_px,
            ref_us: 0,
            max_inv_sigma: 1.0 / config.sigma_floor_px,
            seed_ref_us: None,
        }
    }

    /// The live trackers.
    pub fn trackers(&self) -> &[Tracker] {
        &self.trackers
    }

    /// Feeds one event at rectified `(u, v)` and time `t_us`: the same as a
    /// [`TrackerBank::push_block`] of that event, without a block's fixed cost.
    pub fn push(&mut self, u: f64, v: f64, t_us: i64) {
        self.restart_reference(t_us);
        let mut w = self.weight(t_us);
        if w.is_nan() {
            self.rebase(t_us);
            w = self.weight(t_us);
        }
        self.lanes.load(&self.trackers);
        let slot = self.lanes.assign_one(u, v);
        self.apply(slot, u, v, t_us, w);
    }

    /// Feeds a run of events, in order.
    ///
    /// An event belongs to the tracker of the highest score (eq. 1) if that score, relative
    /// to its peak, reaches `min_score`, i.e. if its residual is within `z_max`; it then
    /// moves that tracker (eqs. 2-3). Otherwise it is unexplained and feeds the seeding
    /// cells.
    ///
    /// The events are taken [`BLOCK`] at a time: a block's events are first assigned to
    /// their trackers, all against the trackers as they are at the block's start
    /// (independent computations, vectorised over the block's events; see `lanes`), then applied
    /// one by one, each against the state its predecessors left: its residual is taken
    /// afresh, and an event no longer within `z_max` of its tracker is unexplained. When an
    /// unexplained event spawns a tracker, the rest of the block is assigned again. The
    /// result differs from assigning each event after its predecessor's update only where
    /// an event's best tracker changes within a block's span (32 events, microseconds at a
    /// DVS128's peak rates), and the per-event chain of dependent loads, square roots and
    /// unpredictable branches leaves the critical path.
    pub fn push_block(&mut self, events: &[BlockEvent]) {
        let mut block = Block::default();
        for chunk in events.chunks(BLOCK) {
            for (l, e) in chunk.iter().enumerate() {
                block.set(l, e);
            }
            self.push_columns(&block, chunk.len());
        }
    }

    /// [`TrackerBank::push_block`] for the first `n` events of `block` (at most [`BLOCK`]).
    ///
    /// Activities (eq. 3) decay with `tau`; rather than decaying every activity at every
    /// event, all trackers keep theirs as of one reference time `ref`, and an event at `t`
    /// adds its score weighted by `exp((t - ref) / tau)`. The weights depend on the event
    /// only, so a block's are computed together (vectorised). An event beyond
    /// `GROWTH_RANGE tau` of the reference first makes its time the reference, decaying
    /// all activities to it; maintenance does so every millisecond.
    #[inline(always)]
    pub fn push_columns(&mut self, block: &Block, n: usize) {
        let n = n.min(BLOCK);
        if n > 0 {
            self.restart_reference(block.t_us[0]);
        }
        let mut start = 0;
        while start < n {
            self.lanes.load(&self.trackers);
            let slots = self.lanes.assign(&block.u, &block.v);
            let weights = self.weights(&block.t_us);
            let mut done = n;
            for j in start..n {
                let (u, v, t_us, w) = (block.u[j], block.v[j], block.t_us[j], weights[j]);
                if w.is_nan() {
                    // Far from the reference: move it, and take this event again.
                    self.rebase(t_us);
                    done = j;
                    break;
                }
                if self.apply(slots[j], u, v, t_us, w) {
                    done = j + 1;
                    break;
                }
            }
            start = done;
        }
    }

    /// Each event's activity weight `exp((t - ref) / tau)`, NaN beyond `GROWTH_RANGE tau`
    /// (events before the reference weigh 1).
    #[inline(always)]
    // One index over the block's arrays of the same width: the form the compiler vectorises.
    #[allow(clippy::needless_range_loop)]
    fn weights(&self, t_us: &[i64; BLOCK]) -> [f64; BLOCK] {
        let mut w = [0.0; BLOCK];
        for l in 0..BLOCK {
            w[l] = self.weight(t_us[l]);
        }
        w
    }

    /// One event's activity weight (see [`TrackerBank::weights`]).
    #[inline(always)]
    fn weight(&self, t_us: i64) -> f64 {
        let x = (t_us.wrapping_sub(self.ref_us) as f64 * self.inv_tau_us).max(0.0);
        if x < GROWTH_RANGE {
            growth(x)
        } else {
            f64::NAN
        }
    }

    /// With no tracker there is nothing to decay: makes `t_us` the reference time.
    #[inline(always)]
    fn restart_reference(&mut self, t_us: i64) {
        if self.trackers.is_empty() {
            self.ref_us = t_us;
        }
    }

    /// Makes `t_us` the reference time, decaying all activities to it (not backwards).
    fn rebase(&mut self, t_us: i64) {
        if t_us > self.ref_us {
            for tr in &mut self.trackers {
                tr.rebase(t_us, self.inv_tau_us);
            }
            self.ref_us = t_us;
        }
    }

    /// Applies an event at `(u, v, t_us)` with activity weight `w` assigned to `slot`
    /// (eqs. 2-3), or seeds with it if it is unexplained; `true` when a tracker spawned (the
    /// slots changed).
    #[inline(always)]
    fn apply(&mut self, slot: u32, u: f64, v: f64, t_us: i64, w: f64) -> bool {
        // No tracker (`u32::MAX`) is no index.
        if let Some(tr) = self.trackers.get_mut(slot as usize) {
            let (z, d) = tr.residual(u, v);
            if z.abs() <= self.z_max {
                let p = tr.peak() * self.gauss.at(z);
                tr.update(u, v, d, p, w, self.max_inv_sigma, &self.config);
                return false;
            }
        }
        self.seed(u, v, t_us)
    }

    /// Counts an unexplained event in its seeding cell and spawns a tracker when the cell's
    /// neighbourhood is full; `true` when one spawned.
    #[inline(always)]
    fn seed(&mut self, u: f64, v: f64, t_us: i64) -> bool {
        // Truncation equals floor for the non-negative coordinates that matter; negative ones
        // (just outside the image) land in the border cells.
        let cx = ((u.max(0.0) * self.inv_seed_cell_px) as i32 as usize).min(self.cols - 1);
        let cy = (v.max(0.0) * self.inv_seed_cell_px) as i32 as usize;
        let at = cy * self.cols + cx;
        if at >= self.cells.len() {
            return false;
        }
        let g = self.seed_growth(t_us);
        let half = 0.5 * self.config.seed_events * g;
        let cell = &mut self.cells[at];
        cell.count += g;
        cell.sum_u += g * u;
        cell.sum_v += g * v;
        cell.sum_uu += g * (u * u + v * v);
        if cell.count < half || self.no_room {
            return false;
        }
        self.pool_and_spawn(cx, cy, t_us, g)
    }

    /// The growth factor `exp((t - ref) / seed_tau)` of an unexplained event at `t_us`
    /// (1 before the reference). The cells keep their sums as of one reference time, each
    /// event weighted by its growth factor, so that the counts decay with `seed_tau`
    /// (`sum_i exp(-(t - t_i) / seed_tau)` is the stored count divided by the factor at `t`)
    /// without a decay per cell and event; an event beyond `SEED_GROWTH_MAX seed_tau` of the
    /// reference first makes its time the reference, decaying all cells to it.
    #[inline(always)]
    fn seed_growth(&mut self, t_us: i64) -> f64 {
        let ref_us = *self.seed_ref_us.get_or_insert(t_us);
        let x = (t_us.wrapping_sub(ref_us) as f64 * self.inv_seed_tau_us).max(0.0);
        if x <= SEED_GROWTH_MAX {
            return 1.0 / exp_neg(x);
        }
        let f = exp_neg(x);
        for cell in &mut self.cells {
            cell.count *= f;
            cell.sum_u *= f;
            cell.sum_v *= f;
            cell.sum_uu *= f;
        }
        self.seed_ref_us = Some(t_us);
        1.0
    }

    /// The rest of [`TrackerBank::seed`] once a cell holds half a seed: pools the cell's
    /// neighbourhood and spawns a tracker if it is full; `true` when one spawned. (Apart from
    /// the per-event path, which keeps the common case, a cell update, inline.)
    /// `g` is the event's growth factor.
    #[inline(never)]
    fn pool_and_spawn(&mut self, cx: usize, cy: usize, t_us: i64, g: f64) -> bool {
        let c = &self.config;
        // Pool the 3x3 neighbourhood, so an object on a cell border spawns one tracker.
        let rows = self.cells.len() / self.cols;
        let mut pool = SeedCell::default();
        for ny in cy.saturating_sub(1)..=(cy + 1).min(rows - 1) {
            for nx in cx.saturating_sub(1)..=(cx + 1).min(self.cols - 1) {
                let n = &self.cells[ny * self.cols + nx];
                pool.count += n.count;
                pool.sum_u += n.sum_u;
                pool.sum_v += n.sum_v;
                pool.sum_uu += n.sum_uu;
            }
        }
        if pool.count < c.seed_events * g {
            return false;
        }
        // A full bank makes room by dropping its least active tracker, if that one does not
        // count anyway (background noise keeps a few weak trackers alive).
        if self.trackers.len() >= c.max_trackers {
            // All activities are kept as of the bank's reference time: the stored values
            // order as the decayed ones do.
            let weakest = (0..self.trackers.len()).min_by(|&a, &b| {
                self.trackers[a]
                    .activity
                    .total_cmp(&self.trackers[b].activity)
            });
            match weakest {
                Some(i) if !self.trackers[i].is_active(t_us, c) => {
                    self.trackers.swap_remove(i);
                }
                _ => {
                    // Every tracker counts: no room until the next maintenance.
                    self.no_room = true;
                    return false;
                }
            }
        }
        for ny in cy.saturating_sub(1)..=(cy + 1).min(rows - 1) {
            for nx in cx.saturating_sub(1)..=(cx + 1).min(self.cols - 1) {
                self.cells[ny * self.cols + nx] = SeedCell::default();
            }
        }
        let (mu, mv) = (pool.sum_u / pool.count, pool.sum_v / pool.count);
        let spread = (pool.sum_uu / pool.count - mu * mu - mv * mv)
            .max(0.0)
            .sqrt();
        let r = spread.max(c.seed_radius_px);
        let mut tr = Tracker::new(self.next_id, mu, mv, r, t_us);
        // Without activity yet, as of the bank's reference time like the others.
        tr.ref_us = self.ref_us;
        tr.variance = (0.5 * r).powi(2);
        tr.set_sigma(c.sigma_floor_px);
        self.next_id = self.next_id.wrapping_add(1);
        self.trackers.push(tr);
        true
    }

    /// Kills inactive trackers and those outside the image, and merges overlapping ones
    /// (call every millisecond or so, not per event).
    pub fn maintain(&mut self, t_us: i64) {
        let c = &self.config;
        let (w, h) = (self.width, self.height);
        self.no_room = false;
        for tr in &mut self.trackers {
            tr.advance(t_us, c.velocity_tau_us);
            tr.set_sigma(c.sigma_floor_px);
        }
        self.rebase(t_us);
        let c = &self.config;
        self.trackers.retain(|tr| {
            tr.activity_at(t_us, c.tau_us) >= c.kill_activity || t_us - tr.born_us < c.tau_us as i64
        });
        self.trackers
            .retain(|tr| tr.x >= -1.0 && tr.y >= -1.0 && tr.x <= w && tr.y <= h);
        let mut i = 0;
        while i < self.trackers.len() {
            let mut j = i + 1;
            while j < self.trackers.len() {
                let (a, b) = (&self.trackers[i], &self.trackers[j]);
                let dist = ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt();
                let old_enough = t_us - a.born_us >= c.merge_min_age_us
                    && t_us - b.born_us >= c.merge_min_age_us;
                if old_enough && dist < c.merge_fraction * a.radius.max(b.radius) + 1.0 {
                    let (ai, bj) = (a.activity_at(t_us, c.tau_us), b.activity_at(t_us, c.tau_us));
                    if bj > ai {
                        self.trackers.swap(i, j);
                    }
                    self.trackers.swap_remove(j);
                } else {
                    j += 1;
                }
            }
            i += 1;
        }
    }

    /// The trackers that count at `t_us` (section V-A's conditions).
    pub fn active(&self, t_us: i64) -> impl Iterator<Item = &Tracker> {
        self.trackers
            .iter()
            .filter(move |t| t.is_active(t_us, &self.config))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Events on a circle of radius `r` around `(cx, cy)`, `n` per ms for `ms` ms, with the
    /// angle stepping by a golden-ratio fraction so the circle fills evenly.
    fn circle(bank: &mut TrackerBank, cx: f64, cy: f64, r: f64, n: usize, ms: i64, t0: i64) {
        let mut a = 0.0f64;
        for m in 0..ms {
            for k in 0..n {
                a += 2.399_963;
                let t = t0 + m * 1000 + (k * 1000 / n) as i64;
                bank.push(cx + r * a.cos(), cy + r * a.sin(), t);
            }
            bank.maintain(t0 + m * 1000);
        }
    }

    #[test]
    fn a_circle_spawns_one_active_tracker_on_it() {
        let c = TrackerConfig::default();
        let mut bank = TrackerBank::new(&c, 128, 128);
        circle(&mut bank, 60.3, 40.7, 4.0, 30, 200, 0);
        let t = 200_000;
        let active: Vec<_> = bank.active(t).collect();
        assert_eq!(active.len(), 1, "{:?}", bank.trackers());
        let tr = active[0];
        assert!(
            (tr.x - 60.3).abs() < 0.3 && (tr.y - 40.7).abs() < 0.3,
            "{tr:?}"
        );
        assert!((tr.radius - 4.0).abs() < 0.5, "{tr:?}");
        assert!(tr.uniformity(c.sectors) > 0.9);
        assert!(tr.activity_at(t, c.tau_us) > c.min_activity);
    }

    #[test]
    fn an_arc_is_not_uniform_and_noise_spawns_nothing() {
        let c = TrackerConfig::default();
        let mut bank = TrackerBank::new(&c, 128, 128);
        // Events on a quarter of a circle only.
        for k in 0..6000 {
            let a = (k % 100) as f64 / 100.0 * std::f64::consts::FRAC_PI_2;
            bank.push(50.0 + 5.0 * a.cos(), 50.0 + 5.0 * a.sin(), k * 33);
            if k % 30 == 0 {
                bank.maintain(k * 33);
            }
        }
        assert!(
            bank.active(200_000).next().is_none(),
            "{:?}",
            bank.trackers()
        );
        // Uniform noise at 1 Hz per pixel for a second: no tracker.
        let mut noise = TrackerBank::new(&c, 128, 128);
        let mut s: u64 = 7;
        for k in 0..16_384i64 {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            let (x, y) = ((s >> 33) % 128, (s >> 17) % 128);
            noise.push(x as f64, y as f64, k * 61);
            if k % 16 == 0 {
                noise.maintain(k * 61);
                assert!(
                    noise.active(k * 61).next().is_none(),
                    "{:?}",
                    noise.trackers()
                );
            }
        }
        // Noise may spawn short-lived trackers, never an active one.
        for k in 1..16 {
            assert!(
                noise.active(k * 61_000).next().is_none(),
                "{:?}",
                noise.trackers()
            );
        }
    }

    #[test]
    fn a_moving_circle_is_followed_and_a_dead_one_killed() {
        let c = TrackerConfig::default();
        let mut bank = TrackerBank::new(&c, 128, 128);
        let mut a = 0.0f64;
        // 30 px/s to the right for 0.5 s, 40 events per ms.
        for m in 0..500i64 {
            let cx = 30.0 + 0.03 * m as f64;
            for k in 0..40 {
                a += 2.399_963;
                bank.push(cx + 3.0 * a.cos(), 64.0 + 3.0 * a.sin(), m * 1000 + k * 25);
            }
            bank.maintain(m * 1000);
        }
        let tr = bank.active(500_000).next().copied().expect("tracked");
        // IIR lag at 40 events/ms with alpha_p 0.01: 2.5 ms, i.e. 0.075 px.
        assert!((tr.x - 45.0).abs() < 0.5, "{tr:?}");
        // Silence: the tracker dies.
        for m in 0..(10.0 * c.tau_us / 1000.0) as i64 {
            bank.maintain(500_000 + m * 1000);
        }
        assert!(bank.trackers().is_empty());
    }

    #[test]
    fn blocks_follow_circles_as_single_events_do() {
        let c = TrackerConfig::default();
        let mut single = TrackerBank::new(&c, 128, 128);
        let mut blocks = single.clone();
        let mut buf = Vec::new();
        let mut a = 0.0f64;
        // Two circles, one moving at 40 px/s, their events interleaved, and sparse noise.
        for m in 0..400i64 {
            let cx = 30.0 + 0.04 * m as f64;
            for k in 0..48i64 {
                a += 2.399_963;
                let t = m * 1000 + k * 20;
                let (u, v) = if k % 3 == 0 {
                    (90.0 + 5.0 * a.cos(), 40.0 + 5.0 * a.sin())
                } else if k == 47 {
                    ((m * 37 % 128) as f64, (m * 91 % 128) as f64)
                } else {
                    (cx + 3.0 * a.cos(), 70.0 + 3.0 * a.sin())
                };
                single.push(u, v, t);
                buf.push(BlockEvent { u, v, t_us: t });
            }
            blocks.push_block(&buf);
            buf.clear();
            single.maintain(m * 1000 + 999);
            blocks.maintain(m * 1000 + 999);
        }
        let t = 400_000;
        let (s, b): (Vec<_>, Vec<_>) = (single.active(t).collect(), blocks.active(t).collect());
        assert_eq!(s.len(), 2, "{s:?}");
        assert_eq!(b.len(), 2, "{b:?}");
        for tr in &s {
            let twin = b
                .iter()
                .min_by(|p, q| {
                    let d = |o: &&Tracker| (o.x - tr.x).powi(2) + (o.y - tr.y).powi(2);
                    d(p).total_cmp(&d(q))
                })
                .expect("two");
            assert!(
                (twin.x - tr.x).abs() < 0.05 && (twin.y - tr.y).abs() < 0.05,
                "{tr:?} {twin:?}"
            );
            assert!((twin.radius - tr.radius).abs() < 0.05, "{tr:?} {twin:?}");
            let (p, q) = (tr.activity_at(t, c.tau_us), twin.activity_at(t, c.tau_us));
            assert!((p - q).abs() < 0.02 * p, "{p} {q}");
        }
    }

    #[test]
    fn lazily_decayed_activity_equals_the_direct_sum() {
        let c = TrackerConfig::default();
        let inv_tau = 1.0 / c.tau_us;
        let mut bank = TrackerBank::new(&c, 128, 128);
        bank.trackers.push(Tracker::new(1, 50.0, 50.0, 4.0, 0));
        // Close events, a gap far beyond the series' range (the reference moves), close
        // events again, and a maintenance among them.
        let times: Vec<i64> = (0..200)
            .map(|k| k * 37)
            .chain((0..50).map(|k| 900_000 + k * 5))
            .chain((0..50).map(|k| 910_000 + k * 300))
            .collect();
        let mut want = 0.0;
        for (k, &t) in times.iter().enumerate() {
            let a = k as f64 * 2.4;
            let (u, v) = (50.0 + 4.0 * a.cos(), 50.0 + 4.0 * a.sin());
            if t == 915_000 {
                bank.maintain(t);
            }
            let p = bank.trackers()[0].score(u, v, bank.z_max, &bank.gauss);
            assert!(p > 0.0, "event {k} is the tracker's");
            bank.push(u, v, t);
            want = want * (-((t - times[k.saturating_sub(1)]) as f64) * inv_tau).exp() + p;
        }
        assert_eq!(bank.trackers().len(), 1);
        let tr = bank.trackers()[0];
        assert_eq!(tr.events, times.len() as u64);
        let end = *times.last().expect("events");
        for later in [0, 1_000, 50_000] {
            let got = tr.activity_at(end + later, c.tau_us);
            let direct = want * (-(later as f64) * inv_tau).exp();
            assert!(
                (got - direct).abs() <= 1e-9 * direct,
                "{later}: {got} vs {direct}"
            );
        }
        // Moving the reference changes nothing that can be observed (to the 1e-8 of
        // `exp_neg`).
        let (a, g) = (
            tr.activity_at(end + 2_000, c.tau_us),
            tr.uniformity(c.sectors),
        );
        bank.rebase(end + 1_000);
        let tr = bank.trackers()[0];
        assert_eq!(tr.ref_us, end + 1_000);
        assert!((tr.activity_at(end + 2_000, c.tau_us) - a).abs() <= 2e-8 * a);
        assert!((tr.uniformity(c.sectors) - g).abs() <= 1e-12);
    }

    #[test]
    fn newton_steps_keep_the_inverse_spread_exact() {
        let c = TrackerConfig::default();
        let mut bank = TrackerBank::new(&c, 128, 128);
        bank.trackers.push(Tracker::new(1, 60.0, 60.0, 6.0, 0));
        let mut s: u64 = 3;
        let mut worst = 0.0f64;
        let mut above_floor = 0u32;
        for k in 0..20_000i64 {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            // Radii spread by up to +-1.5 px, then (after 10 000 events) by +-0.2 px: the
            // variance falls below the floor and the floor takes over.
            let spread = if k < 10_000 { 1.5 } else { 0.2 };
            let r = 6.0 + spread * (2.0 * ((s >> 11) as f64 / (1u64 << 53) as f64) - 1.0);
            let a = k as f64 * 2.4;
            bank.push(60.0 + r * a.cos(), 60.0 + r * a.sin(), k * 20);
            let tr = &bank.trackers()[0];
            let exact = 1.0 / tr.variance.sqrt().max(c.sigma_floor_px);
            above_floor += (tr.variance.sqrt() > 1.2 * c.sigma_floor_px) as u32;
            worst = worst.max((tr.inv_sigma - exact).abs() / exact);
        }
        assert_eq!(bank.trackers()[0].events, 20_000);
        assert!(
            above_floor > 5_000,
            "the Newton steps were exercised: {above_floor}"
        );
        assert!(worst < 1e-4, "worst relative error {worst}");
        let tr = &bank.trackers()[0];
        assert_eq!(tr.inv_sigma, 1.0 / c.sigma_floor_px, "at the floor: {tr:?}");
    }

    #[test]
    fn seeding_counts_decay_as_the_direct_sum() {
        let c = TrackerConfig::default();
        let mut bank = TrackerBank::new(&c, 128, 128);
        let inv_tau = 1.0 / c.seed_tau_us;
        // One event per 4 ms in one cell (never half a seed, so nothing pools or spawns),
        // with a gap beyond the growth range (the reference moves) in between.
        let times: Vec<i64> = (0..40)
            .map(|k| 7_000 + k * 4_000)
            .chain((0..40).map(|k| 400_000 + k * 4_000))
            .collect();
        let count_at = |bank: &TrackerBank, t: i64| {
            let r = bank.seed_ref_us.expect("seeded");
            bank.cells[bank.cols + 2].count * exp_neg((t - r) as f64 * inv_tau)
        };
        for (k, &t) in times.iter().enumerate() {
            bank.push(20.0 + (k % 3) as f64, 12.0, t);
            let direct: f64 = times[..=k]
                .iter()
                .map(|&s| (-((t - s) as f64) * inv_tau).exp())
                .sum();
            let got = count_at(&bank, t);
            assert!(
                (got - direct).abs() <= 1e-7 * direct,
                "{t}: {got} vs {direct}"
            );
        }
        assert!(bank.seed_ref_us > Some(7_000), "the reference moved");
        assert!(bank.trackers().is_empty());
    }

    #[test]
    fn block_weights_are_the_exponential_or_nan_beyond_the_range() {
        let c = TrackerConfig::default();
        let mut bank = TrackerBank::new(&c, 128, 128);
        bank.ref_us = 1_000_000;
        let mut t = [0i64; BLOCK];
        for (l, t) in t.iter_mut().enumerate() {
            *t = 1_000_000 + (l as i64 - 2) * 500;
        }
        let w = bank.weights(&t);
        for l in 0..BLOCK {
            let x = ((t[l] - bank.ref_us) as f64 / c.tau_us).max(0.0);
            if x < GROWTH_RANGE {
                assert!(
                    (w[l] - x.exp()).abs() <= 1e-10,
                    "{l}: {} vs {}",
                    w[l],
                    x.exp()
                );
            } else {
                assert!(w[l].is_nan(), "{l}: {}", w[l]);
            }
        }
        // Before the reference: weight 1; within range up to 6.25 ms at tau 100 ms.
        assert_eq!(w[0], 1.0);
        assert!(w[14].is_finite() && w[15].is_nan());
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
        let mut s: u64 = 11;
        for _ in 0..10_000 {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            let a = (s >> 11) as f64 / (1u64 << 53) as f64 * std::f64::consts::TAU;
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

    #[test]
    fn overlapping_trackers_merge() {
        let c = TrackerConfig::default();
        let mut bank = TrackerBank::new(&c, 128, 128);
        bank.trackers.push(Tracker::new(1, 20.0, 20.0, 4.0, 0));
        bank.trackers.push(Tracker::new(2, 21.0, 20.5, 4.0, 0));
        bank.trackers[1].activity = 5.0;
        bank.trackers[0].activity = 1.0;
        bank.maintain(1);
        assert_eq!(bank.trackers().len(), 2, "too young to merge");
        bank.maintain(c.merge_min_age_us);
        assert_eq!(bank.trackers().len(), 1);
        assert_eq!(bank.trackers()[0].id, 2);
    }
}
