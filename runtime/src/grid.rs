//! Which trackers an event can belong to, without scoring every tracker: the image is cut
//! into square cells, and each cell holds a bit mask of the trackers whose scoring annulus
//! (eq. 1's support, out to `z_max` standard deviations) may reach into it. A tracker is
//! registered over its annulus' bounding box plus a margin, and registered anew only when
//! its box leaves the cells it holds; an event scores just the trackers of its own cell.

/// Cell side, px.
const CELL_PX: f64 = 4.0;
/// Slack added around a tracker's box when it is registered, px: a tracker drifting less
/// than this does not need new cells.
const MARGIN_PX: f64 = 2.0;

/// The region a tracker is registered over: its cell range and, in pixels, the box those
/// cells cover (open towards a side where the range stops at the image border).
#[derive(Clone, Copy, Debug)]
struct Held {
    cells: (usize, usize, usize, usize),
    px: (f64, f64, f64, f64),
}

/// The cell masks of one tracker bank (at most 64 trackers).
#[derive(Clone, Debug)]
pub(crate) struct Grid {
    cols: usize,
    rows: usize,
    masks: Vec<u64>,
    held: Vec<Option<Held>>,
}

impl Grid {
    /// A grid over a `width` x `height` image.
    pub(crate) fn new(width: f64, height: f64) -> Self {
        let cols = (width / CELL_PX).ceil().max(1.0) as usize;
        let rows = (height / CELL_PX).ceil().max(1.0) as usize;
        Grid {
            cols,
            rows,
            masks: vec![0; cols * rows],
            held: vec![None; 64],
        }
    }

    /// The trackers whose annulus may contain `(u, v)`; `None` outside the grid (then every
    /// tracker must be scored).
    #[inline]
    pub(crate) fn candidates(&self, u: f64, v: f64) -> Option<u64> {
        if u.is_nan() || v.is_nan() || u < 0.0 || v < 0.0 {
            return None;
        }
        // Through i32 (one conversion instruction; `u`, `v` are non-negative here).
        let (cx, cy) = ((u / CELL_PX) as i32 as usize, (v / CELL_PX) as i32 as usize);
        (cx < self.cols && cy < self.rows).then(|| self.masks[cy * self.cols + cx])
    }

    /// Makes sure tracker `slot`, centred at `(x, y)` with annulus outer radius `outer`, is
    /// registered over every cell its annulus reaches.
    #[inline]
    pub(crate) fn cover(&mut self, slot: usize, x: f64, y: f64, outer: f64) {
        if let Some(h) = self.held[slot] {
            let (x0, x1, y0, y1) = h.px;
            if x - outer >= x0 && x + outer <= x1 && y - outer >= y0 && y + outer <= y1 {
                return;
            }
        }
        self.release(slot);
        self.hold(slot, x, y, outer);
    }

    /// Forgets every registration (before the bank's slots are renumbered).
    pub(crate) fn clear(&mut self) {
        self.masks.fill(0);
        self.held.fill(None);
    }

    fn release(&mut self, slot: usize) {
        if let Some(h) = self.held[slot].take() {
            let (cx0, cx1, cy0, cy1) = h.cells;
            let bit = !(1u64 << slot);
            for cy in cy0..=cy1 {
                for m in &mut self.masks[cy * self.cols + cx0..=cy * self.cols + cx1] {
                    *m &= bit;
                }
            }
        }
    }

    fn hold(&mut self, slot: usize, x: f64, y: f64, outer: f64) {
        // A non-finite tracker holds no cells (and is found by no event).
        if !(x.is_finite() && y.is_finite() && outer.is_finite()) {
            return;
        }
        let reach = outer + MARGIN_PX;
        let cell = |p: f64, n: usize| ((p / CELL_PX).floor().max(0.0) as usize).min(n - 1);
        let (cx0, cx1) = (cell(x - reach, self.cols), cell(x + reach, self.cols));
        let (cy0, cy1) = (cell(y - reach, self.rows), cell(y + reach, self.rows));
        let lo = |c: usize| {
            if c == 0 {
                f64::NEG_INFINITY
            } else {
                c as f64 * CELL_PX
            }
        };
        let hi = |c: usize, n: usize| {
            if c + 1 == n {
                f64::INFINITY
            } else {
                (c + 1) as f64 * CELL_PX
            }
        };
        let px = (lo(cx0), hi(cx1, self.cols), lo(cy0), hi(cy1, self.rows));
        let bit = 1u64 << slot;
        for cy in cy0..=cy1 {
            for m in &mut self.masks[cy * self.cols + cx0..=cy * self.cols + cx1] {
                *m |= bit;
            }
        }
        self.held[slot] = Some(Held {
            cells: (cx0, cx1, cy0, cy1),
            px,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_event_finds_every_tracker_whose_annulus_reaches_it() {
        let mut g = Grid::new(128.0, 100.0);
        let trackers = [(10.0, 10.0, 5.0), (12.0, 11.0, 3.0), (127.0, 99.0, 6.0)];
        for (i, &(x, y, r)) in trackers.iter().enumerate() {
            g.cover(i, x, y, r);
        }
        // Drift a tracker a little (no new cells) and a lot (new cells).
        g.cover(0, 11.0, 10.5, 5.0);
        g.cover(1, 40.0, 30.0, 3.0);
        let now = [(11.0, 10.5, 5.0), (40.0, 30.0, 3.0), (127.0, 99.0, 6.0)];
        for u in 0..512 {
            for v in 0..400 {
                let (u, v) = (u as f64 * 0.25, v as f64 * 0.25);
                let m = g.candidates(u, v).expect("inside");
                for (i, &(x, y, r)) in now.iter().enumerate() {
                    let inside: bool = (u - x).powi(2) + (v - y).powi(2) <= r * r;
                    assert!(!inside || m & (1 << i) != 0, "({u}, {v}) misses {i}");
                }
                // Slot 1 has left its old place.
                if (u - 12.0).abs() < 1.0 && (v - 11.0).abs() < 1.0 {
                    assert_eq!(m & 2, 0);
                }
            }
        }
        assert_eq!(g.candidates(-0.1, 5.0), None);
        assert_eq!(g.candidates(5.0, 100.0), None);
        g.clear();
        assert_eq!(g.candidates(11.0, 10.0), Some(0));
    }
}
