//! A camera's tracker bank: which tracker each event belongs to (the highest score of eq. 1,
//! chosen by [`crate::lanes`]), the chosen tracker's update (eqs. 2-3, [`crate::tracker`]),
//! unexplained events to the seeding cells ([`crate::seeding`]), and the trackers' life
//! cycle. The paper leaves the life cycle to its reference \[22\]; evade's choice:
//! - **Spawning** from unexplained events, see [`crate::seeding`].
//! - **Merging**: two trackers whose circles overlap (centres closer than `merge_fraction` of
//!   the sum of their outer radii, radius plus spread: `Tracker::outer_radius`) are one
//!   object, and become one: their union (the activity-weighted mean centre, the RMS
//!   distance of both trackers' events from it as radius, activities added;
//!   `Tracker::absorb`). A near ball's image, several pixels across, makes
//!   events inside its disc too, and the seeding spawns trackers on parts of it; keeping only
//!   the more active one (as before) left the others' events unexplained, and new fragments
//!   spawned from them.
//! - **Killing**: a tracker whose decayed activity falls below `kill_activity`, or whose centre
//!   leaves the image, is removed; when the bank is full, a new object's tracker replaces the
//!   least active tracker if that one does not count (background noise keeps weak trackers
//!   alive, and they must not keep a ball out).
//!
//! Invariants the bank keeps: every tracker's activities are stored as of the bank's one
//! reference time (trackers are only made by [`Tracker::spawn`] with the bank's reference, and
//! only the bank moves it, for all at once); at most `max_trackers` (at most
//! [`MAX_TRACKERS`]) trackers; the trackers are stored in the order they spawned (nothing
//! reorders them), so the lowest slot is the oldest tracker, which wins eq. 1's ties (see
//! [`crate::lanes`]). The per-event path allocates nothing.

use crate::config::TrackerConfig;
use crate::lanes::{Lanes, best_plain};
use crate::seeding::{HalfFull, Seeds};
use crate::tracker::{GaussTable, MAX_TRACKERS, Tracker};

/// Events whose time is at most this fraction of `tau` after the reference time are
/// weighted by the series of [`growth`]; later ones first move the reference.
const GROWTH_RANGE: f64 = 0.0625;

/// `exp(x)` (the activity weight of eq. 3 relative to the reference time) for `0 <= x < GROWTH_RANGE`, to fifth order (the next term is below 1e-10).
#[inline(always)]
fn growth(x: f64) -> f64 {
    let x2 = x * x;
    (1.0 + x) + x2 * (0.5 + x * (1.0 / 6.0)) + x2 * x2 * (1.0 / 24.0 + x * (1.0 / 120.0))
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

/// A block's activity weights (see [`TrackerBank::weights`]).
#[derive(Clone, Copy, Debug)]
struct Weights {
    /// `exp((t − t_ref) / τ)` per event.
    w: [f64; BLOCK],
    /// Whether the event is within `GROWTH_RANGE τ` of the reference.
    in_range: [bool; BLOCK],
}

/// The trackers of one camera.
#[derive(Clone, Debug)]
pub struct TrackerBank {
    config: TrackerConfig,
    width: f64,
    height: f64,
    trackers: Vec<Tracker>,
    seeds: Seeds,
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
    /// `1 / tau_us` (a multiplication per event, not a division).
    inv_tau_us: f64,
    /// The time all trackers' stored activities are as of.
    ref_us: i64,
    /// `1 / sigma_floor_px`.
    max_inv_sigma: f64,
}

impl TrackerBank {
    /// A bank for a `width` x `height` (rectified) image.
    pub fn new(config: &TrackerConfig, width: u16, height: u16) -> Self {
        let z_max = (-2.0 * config.min_score.clamp(1e-9, 1.0).ln()).sqrt();
        TrackerBank {
            config: config.clone(),
            width: width as f64,
            height: height as f64,
            trackers: Vec::with_capacity(config.max_trackers.min(MAX_TRACKERS)),
            seeds: Seeds::new(config, width, height),
            next_id: 1,
            z_max,
            gauss: GaussTable::default(),
            no_room: false,
            lanes: Lanes::new(z_max, config.sigma_floor_px),
            inv_tau_us: 1.0 / config.tau_us,
            ref_us: 0,
            max_inv_sigma: 1.0 / config.sigma_floor_px,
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
        let w = match self.weight(t_us) {
            Some(w) => w,
            None => {
                self.rebase(t_us);
                self.weight(t_us).unwrap_or(1.0)
            }
        };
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
    #[cfg(test)]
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
            // `j` indexes the block's columns, the slots and the weights alike.
            #[allow(clippy::needless_range_loop)]
            for j in start..n {
                let (u, v, t_us, w) = (block.u[j], block.v[j], block.t_us[j], weights.w[j]);
                if !weights.in_range[j] {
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

    /// Each event's activity weight `exp((t − t_ref) / τ)` (events before the reference
    /// weigh 1), and whether its time is within `GROWTH_RANGE τ` of the reference (beyond, the
    /// weight is that of the range's end and is not to be used).
    #[inline(always)]
    // One index over the block's arrays of the same width: the form the compiler vectorises.
    #[allow(clippy::needless_range_loop)]
    fn weights(&self, t_us: &[i64; BLOCK]) -> Weights {
        let mut w = Weights {
            w: [0.0; BLOCK],
            in_range: [false; BLOCK],
        };
        for l in 0..BLOCK {
            let x = self.growth_exponent(t_us[l]);
            w.in_range[l] = x < GROWTH_RANGE;
            w.w[l] = growth(x.min(GROWTH_RANGE));
        }
        w
    }

    /// `(t − t_ref) / τ`, at least 0.
    #[inline(always)]
    fn growth_exponent(&self, t_us: i64) -> f64 {
        (t_us.wrapping_sub(self.ref_us) as f64 * self.inv_tau_us).max(0.0)
    }

    /// One event's activity weight (see [`TrackerBank::weights`]); `None` beyond the range.
    #[inline(always)]
    fn weight(&self, t_us: i64) -> Option<f64> {
        let x = self.growth_exponent(t_us);
        (x < GROWTH_RANGE).then(|| growth(x))
    }

    /// With no tracker there is nothing to decay: makes `t_us` the reference time (the
    /// trackers spawned next take it).
    #[inline(always)]
    fn restart_reference(&mut self, t_us: i64) {
        if self.trackers.is_empty() {
            self.ref_us = t_us;
        }
    }

    /// Makes `t_us` the reference time, decaying all activities to it (not backwards): the
    /// one place the reference moves with trackers alive.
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
        if self.feed(slot as usize, u, v, w) {
            return false;
        }
        // Unexplained by the block's snapshot: a tracker that an earlier event of the block
        // has moved may explain it now, as it would event by event (without this, a moving
        // ball's leading events seed stray trackers and its track is lost on noisy throws:
        // `runtime/tests/reference.rs`). Eq. 1's argmax over the trackers as they are.
        if let Some(i) = best_plain(&self.trackers, u, v, self.z_max)
            && self.feed(i, u, v, w)
        {
            return false;
        }
        self.seed(u, v, t_us)
    }

    /// Eqs. 2-3 for the tracker in `slot` and an event at `(u, v)` with activity weight `w`,
    /// if there is such a tracker and the event's residual is within `z_max` of it; whether
    /// it took the event.
    #[inline(always)]
    fn feed(&mut self, slot: usize, u: f64, v: f64, w: f64) -> bool {
        let Some(tr) = self.trackers.get_mut(slot) else {
            return false;
        };
        let (z, d) = tr.residual(u, v);
        if z.abs() > self.z_max {
            return false;
        }
        let p = tr.peak() * self.gauss.at(z);
        tr.update(u, v, d, p, w, self.max_inv_sigma, &self.config);
        true
    }

    /// Counts an unexplained event in its seeding cell and spawns a tracker when the cell's
    /// neighbourhood is full; `true` when one spawned.
    #[inline(always)]
    fn seed(&mut self, u: f64, v: f64, t_us: i64) -> bool {
        match self.seeds.add(u, v, t_us) {
            Some(at) if !self.no_room => self.pool_and_spawn(&at, t_us),
            _ => false,
        }
    }

    /// The rest of [`TrackerBank::seed`] once a cell holds half a seed: pools the cell's
    /// neighbourhood and spawns a tracker if it is full; `true` when one spawned. (Apart from
    /// the per-event path, which keeps the common case, a cell update, inline.)
    #[inline(never)]
    fn pool_and_spawn(&mut self, at: &HalfFull, t_us: i64) -> bool {
        let c = &self.config;
        let Some(pool) = self.seeds.pool(at) else {
            return false;
        };
        // A full bank makes room by dropping its least active tracker, if that one does not
        // count anyway (background noise keeps a few weak trackers alive).
        if self.trackers.len() >= c.max_trackers.min(MAX_TRACKERS) {
            // All activities are kept as of the bank's reference time: the stored values
            // order as the decayed ones do.
            let weakest = (0..self.trackers.len()).min_by(|&a, &b| {
                self.trackers[a]
                    .stored_activity()
                    .total_cmp(&self.trackers[b].stored_activity())
            });
            match weakest {
                Some(i) if !self.trackers[i].is_active(t_us, c) => {
                    // In order: the slots stay in order of age (eq. 1's tie rule).
                    self.trackers.remove(i);
                }
                _ => {
                    // Every tracker counts: no room until the next maintenance.
                    self.no_room = true;
                    return false;
                }
            }
        }
        self.seeds.clear(at);
        let (centre, spread) = pool.centroid_and_spread();
        let r = spread.max(c.seed_radius_px);
        // Without activity yet, as of the bank's reference time like the others.
        let tr = Tracker::spawn(self.next_id, centre, r, t_us, self.ref_us, c.sigma_floor_px);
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
            tr.settle_spread(c.sigma_floor_px);
        }
        self.rebase(t_us);
        retire(&mut self.trackers, t_us, &self.config, (w, h));
    }

    /// The trackers that count at `t_us` (section V-A's conditions, with the uniformity's
    /// hysteresis: [`Tracker::recount`]).
    pub fn active(&mut self, t_us: i64) -> impl Iterator<Item = &Tracker> {
        let c = &self.config;
        for t in &mut self.trackers {
            t.recount(t_us, c);
        }
        self.trackers.iter().filter(|t| t.counted())
    }

    /// The trackers not counting at `t_us` that would count at `keep_uniformity` and whose
    /// stereo partner counts (`partnered`), appended to `out` (see [`vouched_for`]).
    pub(crate) fn vouched_for(
        &self,
        t_us: i64,
        partnered: &dyn Fn(&Tracker) -> bool,
        out: &mut Vec<Tracker>,
    ) {
        vouched_for(&self.trackers, t_us, &self.config, partnered, out);
    }
}

/// The trackers that do not count but would count down to `keep_uniformity` and that
/// `partnered` accepts, appended to `out` (shared by the fast bank and the reference bank):
/// a counting tracker of the other camera vouches for its far stereo partner at this
/// measurement step. The vouching is not remembered (the partner does not count at the next
/// step unless vouched for again or above `min_uniformity` itself): remembered, a noise
/// tracker vouched for once went on counting and later paired with something else.
pub(crate) fn vouched_for(
    trackers: &[Tracker],
    t_us: i64,
    c: &TrackerConfig,
    partnered: &dyn Fn(&Tracker) -> bool,
    out: &mut Vec<Tracker>,
) {
    for t in trackers.iter() {
        if t.would_keep_counting(t_us, c) && partnered(t) {
            out.push(*t);
        }
    }
}

/// The life cycle's kills and merges at `t_us` (shared by the fast bank and the reference
/// bank): trackers whose activity fell below `kill_activity` (once older than `tau`) and those
/// outside the `(w, h)` image die, and overlapping ones merge ([`merge_overlapping`]).
pub(crate) fn retire(
    trackers: &mut Vec<Tracker>,
    t_us: i64,
    c: &TrackerConfig,
    (w, h): (f64, f64),
) {
    trackers.retain(|tr| {
        tr.activity_at(t_us, c.tau_us) >= c.kill_activity || t_us - tr.born_us < c.tau_us as i64
    });
    trackers.retain(|tr| tr.x >= -1.0 && tr.y >= -1.0 && tr.x <= w && tr.y <= h);
    merge_overlapping(trackers, t_us, c);
}

/// The life cycle's merge (at each maintenance, see the module docs): each tracker, oldest
/// first, meets the younger ones; two closer than `merge_fraction` of the sum of their outer
/// radii (`Tracker::outer_radius`), both at least `merge_min_age_us` old, become one: the
/// more active at `t_us`, in its slot, takes the other's events (`Tracker::absorb`). The
/// survivors keep their order of age.
fn merge_overlapping(trackers: &mut Vec<Tracker>, t_us: i64, c: &TrackerConfig) {
    // Each tracker, oldest first, meets the younger ones; of two that overlap, the more
    // active one stays (and meets the rest). The survivors keep their order of age.
    let n = trackers.len().min(MAX_TRACKERS);
    let mut gone = 0u64;
    for i in 0..n {
        if gone >> i & 1 == 1 {
            continue;
        }
        let mut h = i;
        for j in i + 1..n {
            if gone >> j & 1 == 1 {
                continue;
            }
            let (a, b) = (&trackers[h], &trackers[j]);
            let dist = ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt();
            let old_enough =
                t_us - a.born_us >= c.merge_min_age_us && t_us - b.born_us >= c.merge_min_age_us;
            if old_enough && dist < c.merge_fraction * (a.outer_radius() + b.outer_radius()) {
                let (ai, bj) = (a.activity_at(t_us, c.tau_us), b.activity_at(t_us, c.tau_us));
                let (keep, drop) = if bj > ai { (j, h) } else { (h, j) };
                let other = trackers[drop];
                trackers[keep].absorb(&other, t_us, c.tau_us, c.sigma_floor_px);
                gone |= 1 << drop;
                h = keep;
            }
        }
    }
    let mut k = 0;
    trackers.retain(|_| {
        k += 1;
        gone >> (k - 1) & 1 == 0
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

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
        let mut rng = StdRng::seed_from_u64(7);
        for k in 0..16_384i64 {
            let (x, y): (u32, u32) = (rng.random_range(0..128), rng.random_range(0..128));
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
        // The IIR filter of eq. 2 lags by 1 / (alpha_p rate) (0.5 ms at 40 events/ms with the
        // default alpha_p 0.05, i.e. 0.015 px at 30 px/s).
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
        assert_eq!(tr.ref_us(), end + 1_000);
        assert!((tr.activity_at(end + 2_000, c.tau_us) - a).abs() <= 2e-8 * a);
        assert!((tr.uniformity(c.sectors) - g).abs() <= 1e-12);
    }

    #[test]
    fn newton_steps_keep_the_inverse_spread_exact() {
        let c = TrackerConfig::default();
        let mut bank = TrackerBank::new(&c, 128, 128);
        bank.trackers.push(Tracker::new(1, 60.0, 60.0, 6.0, 0));
        let mut rng = StdRng::seed_from_u64(3);
        let mut worst = 0.0f64;
        let mut above_floor = 0u32;
        for k in 0..20_000i64 {
            // Radii spread by up to +-1.5 px, then (after 10 000 events) by +-0.2 px: the
            // variance falls below the floor and the floor takes over.
            let spread = if k < 10_000 { 1.5 } else { 0.2 };
            let r = 6.0 + spread * (2.0 * rng.random::<f64>() - 1.0);
            let a = k as f64 * 2.4;
            bank.push(60.0 + r * a.cos(), 60.0 + r * a.sin(), k * 20);
            let tr = &bank.trackers()[0];
            let exact = 1.0 / tr.variance().sqrt().max(c.sigma_floor_px);
            above_floor += (tr.variance().sqrt() > 1.2 * c.sigma_floor_px) as u32;
            worst = worst.max((tr.inv_sigma() - exact).abs() / exact);
        }
        assert_eq!(bank.trackers()[0].events, 20_000);
        assert!(
            above_floor > 5_000,
            "the Newton steps were exercised: {above_floor}"
        );
        assert!(worst < 1e-4, "worst relative error {worst}");
        let tr = &bank.trackers()[0];
        assert_eq!(
            tr.inv_sigma(),
            1.0 / c.sigma_floor_px,
            "at the floor: {tr:?}"
        );
    }

    #[test]
    fn block_weights_are_the_exponential_within_the_range_only() {
        let c = TrackerConfig::default();
        let mut bank = TrackerBank::new(&c, 128, 128);
        bank.ref_us = 1_000_000;
        let mut t = [0i64; BLOCK];
        for (l, t) in t.iter_mut().enumerate() {
            *t = 1_000_000 + (l as i64 - 2) * 500;
        }
        let w = bank.weights(&t);
        #[allow(clippy::needless_range_loop)]
        for l in 0..BLOCK {
            let x = ((t[l] - bank.ref_us) as f64 / c.tau_us).max(0.0);
            if x < GROWTH_RANGE {
                assert!(
                    w.in_range[l] && (w.w[l] - x.exp()).abs() <= 1e-10,
                    "{l}: {} vs {}",
                    w.w[l],
                    x.exp()
                );
            } else {
                assert!(!w.in_range[l], "{l}: {}", w.w[l]);
                assert_eq!(bank.weight(t[l]), None);
            }
        }
        // Before the reference: weight 1; within range up to 6.25 ms at tau 100 ms.
        assert_eq!(w.w[0], 1.0);
        assert!(w.in_range[14] && !w.in_range[15]);
        assert_eq!(bank.weight(t[14]), Some(w.w[14]));
    }

    #[test]
    fn overlapping_trackers_merge_into_their_union() {
        let c = TrackerConfig {
            merge_min_age_us: 10_000,
            ..TrackerConfig::default()
        };
        let mut bank = TrackerBank::new(&c, 128, 128);
        // Two trackers 5.5 px apart (radii 2 and 4, spreads 1 and 2: their outer circles of
        // 3 and 6 px overlap), the second three times as active.
        bank.trackers.push(Tracker::new(1, 20.0, 20.0, 2.0, 0));
        bank.trackers.push(Tracker::new(2, 25.5, 20.0, 4.0, 0));
        bank.trackers[0].set_activity(1.0);
        bank.trackers[1].set_activity(3.0);
        bank.trackers[0].set_spread(1.0, c.sigma_floor_px);
        bank.trackers[1].set_spread(2.0, c.sigma_floor_px);
        bank.maintain(1);
        assert_eq!(bank.trackers().len(), 2, "too young to merge");
        bank.maintain(c.merge_min_age_us);
        let [m] = bank.trackers() else {
            panic!("{:?}", bank.trackers())
        };
        assert_eq!(m.id, 2, "the more active one's slot");
        // By hand: centre (1·20 + 3·25.5) / 4 = 24.125; ρ² = 2² + 4.125² = 21.015625 and
        // 4² + 1.375² = 17.890625, so r² = (21.015625 + 3·17.890625) / 4 = 18.671875;
        // σ² = (1 + 3·4) / 4 = 3.25; the activities add.
        let f = (-(c.merge_min_age_us as f64) / c.tau_us).exp();
        assert!(
            (m.x - 24.125).abs() < 1e-12 && (m.y - 20.0).abs() < 1e-12,
            "{m:?}"
        );
        assert!((m.radius - 18.671875f64.sqrt()).abs() < 1e-12, "{m:?}");
        assert!((m.variance() - 3.25).abs() < 1e-12, "{m:?}");
        let a = m.activity_at(c.merge_min_age_us, c.tau_us);
        assert!((a - 4.0 * f).abs() < 1e-9, "{a}");
        // Apart by more than the sum of their outer radii (9 px), two trackers stay two; just
        // within it, they merge.
        for (x, n) in [(29.1, 2), (28.9, 1)] {
            let mut apart = TrackerBank::new(&c, 128, 128);
            apart.trackers.push(Tracker::new(1, 20.0, 20.0, 2.0, 0));
            apart.trackers.push(Tracker::new(2, x, 20.0, 4.0, 0));
            apart.trackers[0].set_spread(1.0, c.sigma_floor_px);
            apart.trackers[1].set_spread(2.0, c.sigma_floor_px);
            apart.maintain(c.merge_min_age_us);
            assert_eq!(apart.trackers().len(), n, "{x}");
        }
    }

    #[test]
    fn two_halves_of_a_ring_merge_into_the_ring() {
        // The seeding spawned a tracker on each half of a ring of radius 6 about (60, 60);
        // each follows its half's events (eq. 2), and their union is the ring.
        let c = TrackerConfig::default();
        let mut bank = TrackerBank::new(&c, 128, 128);
        let (cx, cy, r) = (60.0, 60.0, 6.0);
        // A half ring's centroid is 2r/π from the centre, its RMS distance from it
        // r √(1 − 4/π²).
        let off = 2.0 * r / std::f64::consts::PI;
        let spread = r * (1.0 - 4.0 / std::f64::consts::PI.powi(2)).sqrt();
        bank.trackers.push(Tracker::new(1, cx - off, cy, spread, 0));
        bank.trackers.push(Tracker::new(2, cx + off, cy, spread, 0));
        bank.trackers[0].set_activity(2.0);
        bank.trackers[1].set_activity(2.0);
        bank.maintain(1);
        let [m] = bank.trackers() else {
            panic!("{:?}", bank.trackers())
        };
        assert!((m.x - cx).abs() < 1e-9 && (m.y - cy).abs() < 1e-9, "{m:?}");
        assert!((m.radius - r).abs() < 1e-9, "{m:?}");
    }

    #[test]
    fn trackers_stay_in_order_of_age_through_merges() {
        let c = TrackerConfig::default();
        let mut bank = TrackerBank::new(&c, 128, 128);
        // 1, 3 and 5 overlap (5 the most active), 2 and 4 stand alone.
        for (id, x) in [(1, 20.0), (2, 60.0), (3, 21.0), (4, 100.0), (5, 20.5)] {
            bank.trackers.push(Tracker::new(id, x, 20.0, 4.0, 0));
        }
        for (i, a) in [1.0, 2.0, 3.0, 2.0, 9.0].into_iter().enumerate() {
            bank.trackers[i].set_activity(a);
        }
        bank.maintain(c.merge_min_age_us);
        let ids: Vec<u32> = bank.trackers().iter().map(|t| t.id).collect();
        assert_eq!(ids, [2, 4, 5]);
    }
}
