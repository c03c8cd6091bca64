//! Spawning trackers from unexplained events (the life cycle the paper leaves to its
//! reference \[22\]; evade's choice).
//!
//! Events no tracker claims are counted, with an exponential decay of time constant
//! `seed_tau_us`, in cells of `seed_cell_px`; when a cell's 3x3 neighbourhood collects
//! `seed_events`, a tracker spawns at their centroid with their RMS spread as radius (the
//! bank, [`crate::bank::TrackerBank`], does the spawning). Background noise (0.1-1 Hz per
//! pixel) puts 2.9 events into a neighbourhood on average (12 x 12 px over 20 ms at the
//! defaults, at 1 Hz) and rarely fills one; a ball in flight does.
//!
//! The cells keep their sums as of one reference time `t_ref`, each event weighted by its
//! growth factor `g = exp((t − t_ref) / τ_seed)`, so that the counts decay with `τ_seed`
//! (`Σᵢ exp(−(t − tᵢ)/τ_seed)` is the stored count divided by the factor at `t`) without a
//! decay per cell and event. Nothing here allocates after construction.

use crate::config::TrackerConfig;
use crate::decay::exp_neg;

/// The seeding cells' reference time moves when an event comes this many `seed_tau` after it
/// (growth factors up to `e^16`, 9e6).
const SEED_GROWTH_MAX: f64 = 16.0;

/// A seeding cell's unexplained events, each weighted by its growth factor: their count and
/// the sums for their centroid and spread.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct SeedCell {
    count: f64,
    sum_u: f64,
    sum_v: f64,
    sum_uu: f64,
}

impl SeedCell {
    /// The centroid `(ū, v̄)` of the cell's events and their RMS distance from it.
    pub(crate) fn centroid_and_spread(&self) -> ((f64, f64), f64) {
        let (mu, mv) = (self.sum_u / self.count, self.sum_v / self.count);
        let spread = (self.sum_uu / self.count - mu * mu - mv * mv)
            .max(0.0)
            .sqrt();
        ((mu, mv), spread)
    }
}

/// A cell that holds half a seed or more: where to pool, and the growth factor of the event
/// that filled it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct HalfFull {
    cx: usize,
    cy: usize,
    /// The growth factor of the event.
    pub(crate) g: f64,
}

/// One camera's seeding cells.
#[derive(Clone, Debug)]
pub(crate) struct Seeds {
    cells: Vec<SeedCell>,
    cols: usize,
    rows: usize,
    seed_events: f64,
    /// `1 / seed_tau_us` and `1 / seed_cell_px` (multiplications per event, not divisions).
    inv_seed_tau_us: f64,
    inv_seed_cell_px: f64,
    /// The time the cells' sums are as of (`None` before the first unexplained event).
    ref_us: Option<i64>,
}

impl Seeds {
    /// The cells for a `width` x `height` (rectified) image.
    pub(crate) fn new(config: &TrackerConfig, width: u16, height: u16) -> Self {
        let cols = (width as f64 / config.seed_cell_px).ceil().max(1.0) as usize;
        let rows = (height as f64 / config.seed_cell_px).ceil().max(1.0) as usize;
        Seeds {
            cells: vec![SeedCell::default(); cols * rows],
            cols,
            rows,
            seed_events: config.seed_events,
            inv_seed_tau_us: 1.0 / config.seed_tau_us,
            inv_seed_cell_px: 1.0 / config.seed_cell_px,
            ref_us: None,
        }
    }

    /// Counts an unexplained event at `(u, v, t_us)` in its cell; the cell if it now holds
    /// half a seed or more (then [`Seeds::pool`] says whether its neighbourhood is full).
    #[inline(always)]
    pub(crate) fn add(&mut self, u: f64, v: f64, t_us: i64) -> Option<HalfFull> {
        // Truncation equals floor for the non-negative coordinates that matter; negative ones
        // (just outside the image) land in the border cells.
        let cx = ((u.max(0.0) * self.inv_seed_cell_px) as i32 as usize).min(self.cols - 1);
        let cy = (v.max(0.0) * self.inv_seed_cell_px) as i32 as usize;
        let at = cy * self.cols + cx;
        if at >= self.cells.len() {
            return None;
        }
        let g = self.growth(t_us);
        let half = 0.5 * self.seed_events * g;
        let cell = &mut self.cells[at];
        cell.count += g;
        cell.sum_u += g * u;
        cell.sum_v += g * v;
        cell.sum_uu += g * (u * u + v * v);
        (cell.count >= half).then_some(HalfFull { cx, cy, g })
    }

    /// The growth factor `exp((t − t_ref) / τ_seed)` of an unexplained event at `t_us`
    /// (1 before the reference); an event beyond `SEED_GROWTH_MAX τ_seed` of the reference
    /// first makes its time the reference, decaying all cells to it.
    #[inline(always)]
    fn growth(&mut self, t_us: i64) -> f64 {
        let ref_us = *self.ref_us.get_or_insert(t_us);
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
        self.ref_us = Some(t_us);
        1.0
    }

    /// The 3x3 neighbourhood of `at` (so an object on a cell border spawns one tracker)
    /// pooled, if it holds a seed (`seed_events`, at the growth factor of `at`'s event).
    pub(crate) fn pool(&self, at: &HalfFull) -> Option<SeedCell> {
        let mut pool = SeedCell::default();
        for n in self.neighbourhood(at).map(|i| &self.cells[i]) {
            pool.count += n.count;
            pool.sum_u += n.sum_u;
            pool.sum_v += n.sum_v;
            pool.sum_uu += n.sum_uu;
        }
        (pool.count >= self.seed_events * at.g).then_some(pool)
    }

    /// Empties the neighbourhood of `at` (its events became a tracker).
    pub(crate) fn clear(&mut self, at: &HalfFull) {
        for i in self.neighbourhood(at) {
            self.cells[i] = SeedCell::default();
        }
    }

    /// The cell indices of the 3x3 neighbourhood of `at`, clipped to the grid.
    fn neighbourhood(&self, at: &HalfFull) -> impl Iterator<Item = usize> + use<> {
        let (cx, cy, cols) = (at.cx, at.cy, self.cols);
        let xs = cx.saturating_sub(1)..=(cx + 1).min(cols - 1);
        (cy.saturating_sub(1)..=(cy + 1).min(self.rows - 1))
            .flat_map(move |ny| xs.clone().map(move |nx| ny * cols + nx))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeding_counts_decay_as_the_direct_sum() {
        // 8 px cells, 5 ms: the events below sit in cell (2, 1), never half a seed.
        let c = TrackerConfig {
            seed_cell_px: 8.0,
            seed_tau_us: 5_000.0,
            ..TrackerConfig::default()
        };
        let mut seeds = Seeds::new(&c, 128, 128);
        let inv_tau = 1.0 / c.seed_tau_us;
        // One event per 4 ms in one cell (never half a seed), with a gap beyond the growth
        // range (the reference moves) in between.
        let times: Vec<i64> = (0..40)
            .map(|k| 7_000 + k * 4_000)
            .chain((0..40).map(|k| 400_000 + k * 4_000))
            .collect();
        let count_at = |seeds: &Seeds, t: i64| {
            let r = seeds.ref_us.expect("seeded");
            seeds.cells[seeds.cols + 2].count * exp_neg((t - r) as f64 * inv_tau)
        };
        for (k, &t) in times.iter().enumerate() {
            assert!(seeds.add(20.0 + (k % 3) as f64, 12.0, t).is_none());
            let direct: f64 = times[..=k]
                .iter()
                .map(|&s| (-((t - s) as f64) * inv_tau).exp())
                .sum();
            let got = count_at(&seeds, t);
            assert!(
                (got - direct).abs() <= 1e-7 * direct,
                "{t}: {got} vs {direct}"
            );
        }
        assert!(seeds.ref_us > Some(7_000), "the reference moved");
    }

    #[test]
    fn a_full_neighbourhood_pools_across_cell_borders() {
        let c = TrackerConfig {
            seed_cell_px: 8.0,
            ..TrackerConfig::default()
        };
        let mut seeds = Seeds::new(&c, 128, 128);
        // Events on both sides of the border between cells (1, 1) and (2, 1), at one time.
        let mut half = None;
        let n = c.seed_events as usize;
        for k in 0..n {
            let u = if k % 2 == 0 { 15.0 } else { 17.0 };
            half = seeds.add(u, 12.0, 1_000).or(half);
        }
        let at = half.expect("half a seed");
        let pool = seeds.pool(&at).expect("a full neighbourhood");
        let ((mu, mv), spread) = pool.centroid_and_spread();
        assert!(
            (mu - 16.0).abs() < 1e-9 && (mv - 12.0).abs() < 1e-9,
            "{mu} {mv}"
        );
        assert!((spread - 1.0).abs() < 1e-9, "{spread}");
        seeds.clear(&at);
        assert!(seeds.pool(&at).is_none());
    }
}
