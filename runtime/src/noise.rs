//! A background-activity filter (as jAER's and libcaer's): an event passes only if one of its
//! eight neighbours fired within `window_us` before it. A thrown ball's events are correlated
//! in space and time; sensor noise (leak and shot events, 0.1-5 Hz per pixel) is not.

/// Per-camera filter state on the raw pixel grid.
#[derive(Clone, Debug)]
pub struct NoiseFilter {
    width: usize,
    height: usize,
    window_us: i64,
    last: Vec<i64>,
}

impl NoiseFilter {
    /// A filter for a `width` x `height` sensor; `window_us` 0 passes everything.
    pub fn new(width: u16, height: u16, window_us: i64) -> Self {
        NoiseFilter {
            width: width as usize,
            height: height as usize,
            window_us,
            last: vec![i64::MIN / 2; width as usize * height as usize],
        }
    }

    /// Records the event at `(x, y, t_us)` and says whether it passes.
    #[inline]
    pub fn pass(&mut self, x: u16, y: u16, t_us: i64) -> bool {
        if self.window_us <= 0 {
            return true;
        }
        let (x, y) = (x as usize, y as usize);
        if x >= self.width || y >= self.height {
            return false;
        }
        let (x0, x1) = (x.saturating_sub(1), (x + 1).min(self.width - 1));
        let (y0, y1) = (y.saturating_sub(1), (y + 1).min(self.height - 1));
        let since = t_us - self.window_us;
        let here = y * self.width + x;
        // The pixel's own previous event does not count: shift it out of the window first.
        self.last[here] = i64::MIN / 2;
        let mut support = false;
        'rows: for yy in y0..=y1 {
            let row = yy * self.width;
            for t in &self.last[row + x0..=row + x1] {
                if *t >= since {
                    support = true;
                    break 'rows;
                }
            }
        }
        self.last[here] = t_us;
        support
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
