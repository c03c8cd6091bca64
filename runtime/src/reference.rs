//! The paper-literal tracker bank of the reference predictor ([`crate::Predictor::reference`]):
//! the same trackers and life cycle as [`crate::bank::TrackerBank`], computed the plain way,
//! so that the fast bank can be compared with it end to end.
//!
//! Per event, immediately (no blocks):
//! - every tracker's activities (eq. 3) are decayed to the event's time exactly,
//!   `A ← A exp(−Δt/τ)` with `Δt` the true time since the previous decay and `exp` from std
//!   (no shared reference time, no growth series, no fast `exp`);
//! - eq. 1's argmax over all live trackers in `f64` ([`crate::lanes::best_plain`]: `sqrt` and
//!   `exp` from std, no `f32` keys), ties to the oldest tracker as in the fast bank;
//! - the chosen tracker's eqs. 2-3 ([`Tracker::update`], weight 1 since the activities are as
//!   of the event's time) with the score `1/(√(2π) σ) exp(−z²/2)` from std `exp` (no table),
//!   then `1/σ` set exactly from the new variance (no Newton step);
//! - an unexplained event goes to the seeding cells, each holding its sums as of its own last
//!   event and decayed exactly (`exp` from std) when touched (no shared reference time, no
//!   growth factors).
//!
//! The life cycle (spawn, replace the weakest when full, kill, merge) follows the same rules
//! as the fast bank (they are evade's choice, not an optimisation), except that the fast
//! bank's `no_room` shortcut (skip pooling until the next maintenance once every tracker
//! counts) is not taken: here a full bank is checked at every seed. What is shared with the
//! fast bank: the [`Tracker`] type, its eq. 2 arithmetic ([`Tracker::update`]), eq. 4's
//! sectors, the predictive step ([`Tracker::advance`]) and section V-A's activity test
//! ([`Tracker::is_active`], evaluated on activities decayed exactly to the time asked).
//!
//! It is slow (every tracker decayed per event) and allocates only at construction. The
//! reference predictor's disparity refinement is `crate::sae::refine_plain`.

use crate::bank::retire;
use crate::config::TrackerConfig;
use crate::lanes::best_plain;
use crate::tracker::{MAX_TRACKERS, Tracker};

/// A seeding cell of the plain bank: its unexplained events' decayed count and sums, as of
/// its own last event `t_us`.
#[derive(Clone, Copy, Debug, Default)]
struct PlainCell {
    count: f64,
    sum_u: f64,
    sum_v: f64,
    sum_uu: f64,
    t_us: i64,
}

impl PlainCell {
    /// Decays the cell's sums exactly to `t_us` (not backwards).
    fn decay_to(&mut self, t_us: i64, seed_tau_us: f64) {
        if t_us > self.t_us {
            let f = (-((t_us - self.t_us) as f64) / seed_tau_us).exp();
            self.count *= f;
            self.sum_u *= f;
            self.sum_v *= f;
            self.sum_uu *= f;
        }
        self.t_us = self.t_us.max(t_us);
    }
}

/// The plain seeding cells (the rules of [`crate::seeding`], exact decays).
#[derive(Clone, Debug)]
struct PlainSeeds {
    cells: Vec<PlainCell>,
    cols: usize,
    rows: usize,
    cell_px: f64,
    seed_events: f64,
    seed_tau_us: f64,
}

impl PlainSeeds {
    fn new(c: &TrackerConfig, width: u16, height: u16) -> Self {
        let cols = (width as f64 / c.seed_cell_px).ceil().max(1.0) as usize;
        let rows = (height as f64 / c.seed_cell_px).ceil().max(1.0) as usize;
        PlainSeeds {
            cells: vec![PlainCell::default(); cols * rows],
            cols,
            rows,
            cell_px: c.seed_cell_px,
            seed_events: c.seed_events,
            seed_tau_us: c.seed_tau_us,
        }
    }

    /// Counts an unexplained event in its cell (`floor(u / cell)`, the column clamped to the
    /// grid, a row below it dropped); the cell's `(column, row)` if it now holds half a seed.
    fn add(&mut self, u: f64, v: f64, t_us: i64) -> Option<(usize, usize)> {
        let cx = ((u.max(0.0) / self.cell_px).floor() as usize).min(self.cols - 1);
        let cy = (v.max(0.0) / self.cell_px).floor() as usize;
        if cy >= self.rows {
            return None;
        }
        let cell = &mut self.cells[cy * self.cols + cx];
        cell.decay_to(t_us, self.seed_tau_us);
        cell.count += 1.0;
        cell.sum_u += u;
        cell.sum_v += v;
        cell.sum_uu += u * u + v * v;
        (cell.count >= 0.5 * self.seed_events).then_some((cx, cy))
    }

    /// The 3x3 neighbourhood of `(cx, cy)`, clipped to the grid: cell indices and how many.
    fn neighbourhood(&self, (cx, cy): (usize, usize)) -> ([usize; 9], usize) {
        let (mut out, mut n) = ([0; 9], 0);
        for ny in cy.saturating_sub(1)..=(cy + 1).min(self.rows - 1) {
            for nx in cx.saturating_sub(1)..=(cx + 1).min(self.cols - 1) {
                out[n] = ny * self.cols + nx;
                n += 1;
            }
        }
        (out, n)
    }

    /// The neighbourhood's centroid and RMS spread if it holds `seed_events` at `t_us`
    /// (every cell decayed exactly to `t_us`).
    fn pool(&mut self, at: (usize, usize), t_us: i64) -> Option<((f64, f64), f64)> {
        let (mut n, mut su, mut sv, mut suu) = (0.0, 0.0, 0.0, 0.0);
        let (cells, k) = self.neighbourhood(at);
        for &i in &cells[..k] {
            let cell = &mut self.cells[i];
            cell.decay_to(t_us, self.seed_tau_us);
            n += cell.count;
            su += cell.sum_u;
            sv += cell.sum_v;
            suu += cell.sum_uu;
        }
        if n < self.seed_events {
            return None;
        }
        let (mu, mv) = (su / n, sv / n);
        let spread = (suu / n - mu * mu - mv * mv).max(0.0).sqrt();
        Some(((mu, mv), spread))
    }

    fn clear(&mut self, at: (usize, usize)) {
        let (cells, k) = self.neighbourhood(at);
        for &i in &cells[..k] {
            self.cells[i] = PlainCell::default();
        }
    }
}

/// The trackers of one camera, computed the paper-literal way (see the module docs).
#[derive(Clone, Debug)]
pub(crate) struct PlainBank {
    config: TrackerConfig,
    width: f64,
    height: f64,
    trackers: Vec<Tracker>,
    seeds: PlainSeeds,
    next_id: u32,
    /// The residual within which an event scores at least `min_score` of the peak.
    z_max: f64,
}

impl PlainBank {
    /// A bank for a `width` x `height` (rectified) image.
    pub(crate) fn new(config: &TrackerConfig, width: u16, height: u16) -> Self {
        PlainBank {
            config: config.clone(),
            width: width as f64,
            height: height as f64,
            trackers: Vec::with_capacity(config.max_trackers.min(MAX_TRACKERS)),
            seeds: PlainSeeds::new(config, width, height),
            next_id: 1,
            z_max: (-2.0 * config.min_score.clamp(1e-9, 1.0).ln()).sqrt(),
        }
    }

    /// The live trackers, oldest first.
    pub(crate) fn trackers(&self) -> &[Tracker] {
        &self.trackers
    }

    /// Eq. 3 without an event: every tracker's activities decayed exactly to `t_us`.
    pub(crate) fn decay_to(&mut self, t_us: i64) {
        for tr in &mut self.trackers {
            tr.decay_exact(t_us, self.config.tau_us);
        }
    }

    /// One event at rectified `(u, v)` and `t_us`: eq. 1's argmax over all trackers, eqs. 2-3
    /// on the chosen one, or seeding.
    pub(crate) fn push(&mut self, u: f64, v: f64, t_us: i64) {
        self.decay_to(t_us);
        let c = &self.config;
        match best_plain(&self.trackers, u, v, self.z_max) {
            Some(i) => {
                let tr = &mut self.trackers[i];
                let (dx, dy) = (u - tr.x, v - tr.y);
                let d = (dx * dx + dy * dy).sqrt();
                let sigma = tr.variance().sqrt().max(c.sigma_floor_px);
                let z = (d - tr.radius) / sigma;
                let p = (-0.5 * z * z).exp() / ((2.0 * std::f64::consts::PI).sqrt() * sigma);
                tr.update(u, v, d, p, 1.0, 1.0 / c.sigma_floor_px, c);
                tr.settle_spread(c.sigma_floor_px);
            }
            None => self.seed(u, v, t_us),
        }
    }

    /// An unexplained event: its seeding cell, and a tracker when the neighbourhood is full
    /// (replacing the least active tracker of a full bank if that one does not count).
    fn seed(&mut self, u: f64, v: f64, t_us: i64) {
        let Some(at) = self.seeds.add(u, v, t_us) else {
            return;
        };
        let Some((centre, spread)) = self.seeds.pool(at, t_us) else {
            return;
        };
        let c = &self.config;
        if self.trackers.len() >= c.max_trackers.min(MAX_TRACKERS) {
            // Activities are all as of `t_us` (decayed at this event).
            let weakest = (0..self.trackers.len()).min_by(|&a, &b| {
                let (p, q) = (&self.trackers[a], &self.trackers[b]);
                p.activity_at(t_us, c.tau_us)
                    .total_cmp(&q.activity_at(t_us, c.tau_us))
            });
            match weakest {
                Some(i) if !self.trackers[i].is_active(t_us, c) => {
                    self.trackers.remove(i);
                }
                _ => return,
            }
        }
        self.seeds.clear(at);
        let r = spread.max(c.seed_radius_px);
        let tr = Tracker::spawn(self.next_id, centre, r, t_us, t_us, c.sigma_floor_px);
        self.next_id = self.next_id.wrapping_add(1);
        self.trackers.push(tr);
    }

    /// The life cycle at `t_us` (every millisecond): activities decayed exactly, the
    /// predictive step, `1/σ` set, inactive and outside trackers killed, overlapping ones
    /// merged.
    pub(crate) fn maintain(&mut self, t_us: i64) {
        self.decay_to(t_us);
        let c = &self.config;
        let (w, h) = (self.width, self.height);
        for tr in &mut self.trackers {
            tr.advance(t_us, c.velocity_tau_us);
            tr.settle_spread(c.sigma_floor_px);
        }
        retire(&mut self.trackers, t_us, c, (w, h));
    }

    /// The trackers that count at `t_us` (section V-A), their activities decayed exactly to
    /// `t_us` first, into `out`.
    pub(crate) fn active_into(&mut self, t_us: i64, out: &mut Vec<Tracker>) {
        self.decay_to(t_us);
        let c = &self.config;
        for t in &mut self.trackers {
            if t.recount(t_us, c) {
                out.push(*t);
            }
        }
    }

    /// [`crate::bank::TrackerBank::vouched_for`] (after [`PlainBank::active_into`] at
    /// the same time, which decayed the activities to it).
    pub(crate) fn vouched_for(
        &self,
        t_us: i64,
        partnered: &dyn Fn(&Tracker) -> bool,
        out: &mut Vec<Tracker>,
    ) {
        crate::bank::vouched_for(&self.trackers, t_us, &self.config, partnered, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bank::TrackerBank;

    /// A circle of radius 4 px moving at 30 px/s with sparse noise, fed to both banks: one
    /// active tracker each, in the same place (the fast bank's approximations are far below
    /// the trackers' own noise), and the plain activity equals the directly decayed sum of
    /// its scores.
    #[test]
    fn the_plain_bank_follows_a_circle_as_the_fast_one_does() {
        let c = TrackerConfig::default();
        let mut fast = TrackerBank::new(&c, 128, 128);
        let mut plain = PlainBank::new(&c, 128, 128);
        let mut a = 0.0f64;
        for m in 0..300i64 {
            let cx = 40.0 + 0.03 * m as f64;
            for k in 0..40i64 {
                a += 2.399_963;
                let t = m * 1000 + k * 25;
                let (u, v) = if k == 39 {
                    ((m * 37 % 128) as f64, (m * 91 % 128) as f64)
                } else {
                    (cx + 4.0 * a.cos(), 64.0 + 4.0 * a.sin())
                };
                fast.push(u, v, t);
                plain.push(u, v, t);
            }
            fast.maintain(m * 1000 + 999);
            plain.maintain(m * 1000 + 999);
        }
        let t = 300_000;
        let f: Vec<_> = fast.active(t).copied().collect();
        let mut p = Vec::new();
        plain.active_into(t, &mut p);
        assert_eq!((f.len(), p.len()), (1, 1), "{f:?} {p:?}");
        let (f, p) = (f[0], p[0]);
        assert!(
            (f.x - p.x).abs() < 0.05 && (f.y - p.y).abs() < 0.05,
            "{f:?} {p:?}"
        );
        assert!((f.radius - p.radius).abs() < 0.05, "{f:?} {p:?}");
        let (af, ap) = (f.activity_at(t, c.tau_us), p.activity_at(t, c.tau_us));
        assert!((af - ap).abs() < 0.02 * ap, "{af} {ap}");
        assert!(p.x > 48.0, "the circle moved: {p:?}");
    }

    #[test]
    fn plain_seeding_counts_decay_exactly() {
        // 8 px cells, 5 ms: the events below sit in cell (2, 1), never half a seed.
        let c = TrackerConfig {
            seed_cell_px: 8.0,
            seed_tau_us: 5_000.0,
            ..TrackerConfig::default()
        };
        let mut seeds = PlainSeeds::new(&c, 128, 128);
        let times = [1_000i64, 3_000, 9_000, 30_000];
        for &t in &times {
            assert!(seeds.add(20.0, 12.0, t).is_none());
        }
        let end = 31_000;
        seeds.cells[seeds.cols + 2].decay_to(end, c.seed_tau_us);
        let direct: f64 = times
            .iter()
            .map(|&s| (-((end - s) as f64) / c.seed_tau_us).exp())
            .sum();
        let got = seeds.cells[seeds.cols + 2].count;
        assert!((got - direct).abs() <= 1e-12 * direct, "{got} {direct}");
    }
}
