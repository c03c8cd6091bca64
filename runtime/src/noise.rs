//! A background-activity filter (as jAER's and libcaer's): an event passes only if one of its
//! eight neighbours fired within `window_us` before it. A thrown ball's events are correlated
//! in space and time; sensor noise (leak and shot events, 0.1-5 Hz per pixel) is not.

/// Per-camera filter state on the raw pixel grid.
///
/// Each pixel keeps the time its most recent *neighbour* fired: an event reads its own pixel
/// (one load, no maximum over eight) and stamps its eight neighbours (eight stores in three
/// runs of the 3x3 window, one bounds test each). As times only grow, a pixel's stamp is the
/// newest of its neighbours' times. The map has a one-pixel border, so every pixel has eight
/// neighbours in the map.
#[derive(Clone, Debug)]
pub struct NoiseFilter {
    width: usize,
    height: usize,
    window_us: i64,
    /// `(width + 2) x (height + 2)`, row-major, pixel `(x, y)` at `(y + 1) * stride + x + 1`.
    neighbour_us: Vec<i64>,
}

impl NoiseFilter {
    /// A filter for a `width` x `height` sensor; `window_us` 0 passes everything.
    pub fn new(width: u16, height: u16, window_us: i64) -> Self {
        NoiseFilter {
            width: width as usize,
            height: height as usize,
            window_us,
            neighbour_us: vec![i64::MIN / 2; (width as usize + 2) * (height as usize + 2)],
        }
    }

    /// Records the event at `(x, y, t_us)` and says whether it passes. Times must not go
    /// backwards (the camera path drops such events first): the stamps are the latest
    /// neighbour's time, the newest only in time order.
    #[inline(always)]
    pub fn pass(&mut self, x: u16, y: u16, t_us: i64) -> bool {
        if self.window_us <= 0 {
            return true;
        }
        let (x, y) = (x as usize, y as usize);
        if x >= self.width || y >= self.height {
            return false;
        }
        // The 3x3 window around the pixel: three rows of three, `stride` apart.
        let stride = self.width + 2;
        let corner = y * stride + x;
        let Some(win) = self.neighbour_us.get_mut(corner..corner + 2 * stride + 3) else {
            return false;
        };
        let support = match win.get_mut(stride..).and_then(|m| m.first_chunk_mut::<3>()) {
            Some([west, own, east]) => {
                *west = t_us;
                *east = t_us;
                *own >= t_us - self.window_us
            }
            None => return false,
        };
        if let Some(above) = win.first_chunk_mut::<3>() {
            *above = [t_us; 3];
        }
        if let Some(below) = win.last_chunk_mut::<3>() {
            *below = [t_us; 3];
        }
        support
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    #[test]
    fn isolated_events_fail_and_neighbours_pass() {
        let mut f = NoiseFilter::new(8, 8, 5_000);
        assert!(!f.pass(3, 3, 1_000), "nothing around yet");
        assert!(f.pass(4, 3, 2_000), "(3,3) fired 1 ms before");
        assert!(!f.pass(3, 3, 7_500), "(4,3) fired 5.5 ms before: too old");
        assert!(!f.pass(5, 5, 7_600), "no neighbour at all");
        // Corners do not index out of bounds; outside the sensor nothing passes.
        assert!(!f.pass(0, 0, 100_000));
        assert!(f.pass(1, 1, 100_001));
        assert!(!f.pass(7, 7, 200_000));
        assert!(!f.pass(8, 0, 200_001));
        let mut off = NoiseFilter::new(8, 8, 0);
        assert!(off.pass(5, 5, 0));
    }

    #[test]
    fn matches_a_search_of_all_earlier_events() {
        let (w, h, window) = (12u16, 9u16, 3_000i64);
        let mut f = NoiseFilter::new(w, h, window);
        let mut seen: Vec<(u16, u16, i64)> = Vec::new();
        let mut rng = StdRng::seed_from_u64(11);
        let mut t = 0i64;
        for _ in 0..5_000 {
            let (x, y) = (rng.random_range(0..=w), rng.random_range(0..=h));
            t += rng.random_range(0..400i64);
            let inside = x < w && y < h;
            let expected = inside
                && seen.iter().any(|&(a, b, u)| {
                    (a, b) != (x, y) && a.abs_diff(x) <= 1 && b.abs_diff(y) <= 1 && u >= t - window
                });
            assert_eq!(f.pass(x, y, t), expected, "({x}, {y}) at {t}");
            if inside {
                seen.push((x, y, t));
            }
        }
    }
}
