//! Per-pixel blink detection: which pixels see an LED blinking at the board's (or the
//! marker's) frequency?
//!
//! A blinking LED makes a pixel fire a burst of ON events at each rising edge and a burst of
//! OFF events at each falling edge. The detector keeps, per pixel, the time a burst of each
//! polarity started (the first event of that polarity after one of the other) and compares the
//! interval between consecutive burst starts with the expected periods: ON→ON and OFF→OFF are
//! one period whatever the duty cycle, so a 50 % duty cycle, extra events inside a burst and a
//! missed burst (two periods) do not matter. Background noise and moving edges do not produce
//! a regular interval and do not pass.

use evade_rigs::{Event, Polarity};

/// How close an interval must be to a period to count, as a fraction of the period.
pub const TOLERANCE: f64 = 0.12;

#[derive(Clone, Copy, Debug, Default)]
struct PixelState {
    last: Option<Polarity>,
    on_start: i64,
    off_start: i64,
    has_on: bool,
    has_off: bool,
}

/// Counts, per pixel, burst intervals matching each of a few candidate periods.
#[derive(Clone, Debug)]
pub struct BlinkMap {
    width: u16,
    height: u16,
    periods_us: Vec<f64>,
    state: Vec<PixelState>,
    /// `counts[k][pixel]`: intervals matching period `k` since the last [`BlinkMap::clear`].
    counts: Vec<Vec<u16>>,
    /// Events per pixel since the last clear (evidence weight for centroids).
    events: Vec<u32>,
    /// ON events per pixel since the last clear (the OFF events are the rest).
    on_events: Vec<u32>,
}

impl BlinkMap {
    /// A map for a `width` x `height` sensor and LEDs blinking at `frequencies_hz`.
    pub fn new(width: u16, height: u16, frequencies_hz: &[f64]) -> Self {
        let n = width as usize * height as usize;
        BlinkMap {
            width,
            height,
            periods_us: frequencies_hz.iter().map(|f| 1e6 / f).collect(),
            state: vec![PixelState::default(); n],
            counts: vec![vec![0; n]; frequencies_hz.len()],
            events: vec![0; n],
            on_events: vec![0; n],
        }
    }

    /// Sensor width.
    pub fn width(&self) -> u16 {
        self.width
    }

    /// Sensor height.
    pub fn height(&self) -> u16 {
        self.height
    }

    /// Feeds events in time order.
    pub fn push(&mut self, events: &[Event]) {
        let w = self.width as usize;
        for e in events {
            if e.x >= self.width || e.y >= self.height {
                continue;
            }
            let i = e.y as usize * w + e.x as usize;
            self.events[i] = self.events[i].saturating_add(1);
            if e.polarity.is_on() {
                self.on_events[i] = self.on_events[i].saturating_add(1);
            }
            let s = &mut self.state[i];
            if s.last == Some(e.polarity) {
                continue;
            }
            s.last = Some(e.polarity);
            let (start, has) = if e.polarity.is_on() {
                (&mut s.on_start, &mut s.has_on)
            } else {
                (&mut s.off_start, &mut s.has_off)
            };
            if *has {
                let d = (e.t_us - *start) as f64;
                // One period; failing that, two (a missed burst) — so a 500 Hz marker's
                // interval counts for the marker, not as two periods of a 1 kHz grid LED.
                let near = |p: f64, m: f64| (d - m * p).abs() < TOLERANCE * p;
                let mut matched = false;
                for (k, &p) in self.periods_us.iter().enumerate() {
                    if near(p, 1.0) {
                        self.counts[k][i] = self.counts[k][i].saturating_add(1);
                        matched = true;
                    }
                }
                if !matched {
                    for (k, &p) in self.periods_us.iter().enumerate() {
                        if near(p, 2.0) {
                            self.counts[k][i] = self.counts[k][i].saturating_add(1);
                        }
                    }
                }
            }
            *start = e.t_us;
            *has = true;
        }
    }

    /// Number of candidate frequencies.
    pub fn frequencies(&self) -> usize {
        self.periods_us.len()
    }

    /// Matching intervals of period `k` per pixel.
    pub fn counts(&self, k: usize) -> &[u16] {
        &self.counts[k]
    }

    /// Events per pixel since the last clear.
    pub fn events(&self) -> &[u32] {
        &self.events
    }

    /// ON events per pixel since the last clear (a pixel's OFF events are
    /// `events()[i] - on_events()[i]`).
    pub fn on_events(&self) -> &[u32] {
        &self.on_events
    }

    /// Clears the counts (the per-pixel burst state is kept, so windows can be contiguous).
    pub fn clear(&mut self) {
        for c in &mut self.counts {
            c.iter_mut().for_each(|v| *v = 0);
        }
        self.events.iter_mut().for_each(|v| *v = 0);
        self.on_events.iter_mut().for_each(|v| *v = 0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn burst(out: &mut Vec<Event>, t: i64, x: u16, on: bool, n: usize) {
        for k in 0..n {
            out.push(Event::new(t + 10 * k as i64, x, 0, Polarity::from_on(on)));
        }
    }

    #[test]
    fn counts_regular_bursts_only() {
        let mut ev = Vec::new();
        // Pixel 0 blinks at 1 kHz (bursts of 3 events), pixel 1 at 500 Hz, pixel 2 once.
        for k in 0..20 {
            burst(&mut ev, k * 1000, 0, true, 3);
            burst(&mut ev, k * 1000 + 500, 0, false, 3);
        }
        for k in 0..10 {
            burst(&mut ev, k * 2000 + 7, 1, true, 2);
            burst(&mut ev, k * 2000 + 1007, 1, false, 2);
        }
        burst(&mut ev, 3000, 2, true, 5);
        burst(&mut ev, 9000, 2, false, 5);
        ev.sort_by_key(|e| e.t_us);
        let mut m = BlinkMap::new(4, 1, &[1000.0, 500.0]);
        m.push(&ev);
        assert_eq!(m.counts(0)[0], 38); // 19 ON→ON + 19 OFF→OFF intervals of 1 ms
        assert_eq!(m.counts(0)[1], 0);
        // 2 ms intervals are one 500 Hz period, not two 1 kHz periods.
        assert_eq!(m.counts(1)[1], 18);
        assert_eq!(m.counts(0)[1], 0);
        // Without a 500 Hz candidate, a missed burst (2 ms) still counts for 1 kHz.
        let mut g = BlinkMap::new(4, 1, &[1000.0]);
        g.push(&ev);
        assert_eq!(g.counts(0)[1], 18);
        assert_eq!(m.counts(0)[2] + m.counts(1)[2], 0);
    }
}
