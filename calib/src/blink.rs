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
//!
//! It also keeps when each pixel's events come: per polarity and frequency the mean phase of
//! the burst starts that matched, and per polarity the events of matched bursts with their
//! times after their burst's start ([`BlinkMap::timing`]); the LED centres weigh them
//! ([`crate::blobs`]).

use evade_rigs::{Event, Polarity};

/// How close an interval must be to a period to count, as a fraction of the period.
pub const TOLERANCE: f64 = 0.12;

/// One pixel's matched burst starts of one polarity and frequency, as phases in the period.
#[derive(Clone, Copy, Debug, Default)]
struct StartPhase {
    /// The first one's phase since the last clear, µs in `[0, period)`.
    reference: f32,
    /// Sum of the later ones' offsets from `reference`, each wrapped into half a period, µs.
    offsets: f32,
    /// How many.
    n: u32,
    /// The [`BlinkMap`]'s epoch these are of (older ones count as none).
    epoch: u32,
}

/// One pixel's events of one polarity in bursts whose start matched a period.
#[derive(Clone, Copy, Debug, Default)]
struct BurstEvents {
    /// How many.
    n: u32,
    /// Sum of their times after their burst's start, µs (whole µs, as the timestamps).
    after_start_us: u32,
}

impl StartPhase {
    /// This, emptied first if it is of an older epoch than `epoch`.
    #[inline]
    fn at(&mut self, epoch: u32) -> &mut Self {
        if self.epoch != epoch {
            *self = StartPhase {
                epoch,
                ..StartPhase::default()
            };
        }
        self
    }
}

impl PixelState {
    /// Empties `bursts` if they are of an older epoch than `epoch`.
    #[inline]
    fn renew(&mut self, epoch: u32) {
        if self.epoch != epoch {
            self.epoch = epoch;
            self.bursts = [BurstEvents::default(); 2];
        }
    }
}

/// When one pixel's events of one polarity came since the last clear ([`BlinkMap::timing`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelTiming {
    /// Mean phase of the burst starts that matched the frequency's period, µs in
    /// `[0, period)`.
    pub start_phase_us: f64,
    /// How many burst starts matched it.
    pub starts: u32,
    /// Events in bursts whose start matched a period (the starts included).
    pub events: u32,
    /// Sum over those events of their time after their burst's start, µs.
    pub after_start_us: f64,
}

#[derive(Clone, Copy, Debug, Default)]
struct PixelState {
    on_start: i64,
    off_start: i64,
    /// The OFF (`[0]`) and ON (`[1]`) events in matched bursts (kept here, next to the burst
    /// state every event reads, rather than in an array of their own).
    bursts: [BurstEvents; 2],
    /// The [`BlinkMap`]'s epoch `bursts` are of (older ones count as none).
    epoch: u32,
    /// The current OFF (`[0]`) and ON (`[1]`) burst started one or two periods after the
    /// one before.
    matched: [bool; 2],
    last: Option<Polarity>,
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
    /// `starts[(pixel · frequencies + k) · 2 + on]`.
    starts: Vec<StartPhase>,
    /// Advanced by [`BlinkMap::clear`]: `starts` and `bursts` of older epochs are empty, so a
    /// clear need not rewrite them.
    epoch: u32,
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
            starts: vec![StartPhase::default(); 2 * n * frequencies_hz.len()],
            epoch: 1,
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
            let s = &mut self.state[i];
            s.renew(self.epoch);
            let on = e.polarity.is_on() as usize;
            if s.last == Some(e.polarity) {
                if s.matched[on] {
                    let start = if on == 1 { s.on_start } else { s.off_start };
                    let b = &mut s.bursts[on];
                    b.n = b.n.saturating_add(1);
                    let d = u32::try_from(e.t_us - start).unwrap_or(u32::MAX);
                    b.after_start_us = b.after_start_us.saturating_add(d);
                }
                continue;
            }
            s.last = Some(e.polarity);
            let (start, has) = if e.polarity.is_on() {
                (&mut s.on_start, &mut s.has_on)
            } else {
                (&mut s.off_start, &mut s.has_off)
            };
            let mut matched = false;
            if *has {
                let d = (e.t_us - *start) as f64;
                // One period; failing that, two (a missed burst) — so a 500 Hz marker's
                // interval counts for the marker, not as two periods of a 1 kHz grid LED.
                let near = |p: f64, m: f64| (d - m * p).abs() < TOLERANCE * p;
                let nf = self.periods_us.len();
                let epoch = self.epoch;
                let mut add = |k: usize, p: f64| {
                    self.counts[k][i] = self.counts[k][i].saturating_add(1);
                    add_start(self.starts[(i * nf + k) * 2 + on].at(epoch), e.t_us, p);
                };
                for (k, &p) in self.periods_us.iter().enumerate() {
                    if near(p, 1.0) {
                        add(k, p);
                        matched = true;
                    }
                }
                if !matched {
                    for (k, &p) in self.periods_us.iter().enumerate() {
                        if near(p, 2.0) {
                            add(k, p);
                            matched = true;
                        }
                    }
                }
            }
            s.matched[on] = matched;
            if matched {
                let b = &mut s.bursts[on];
                b.n = b.n.saturating_add(1);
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

    /// Pixel `i`'s events of polarity `on` in bursts that started one (or two) periods after
    /// the previous burst of that polarity, since the last clear.
    pub fn burst_events(&self, on: bool, i: usize) -> u32 {
        self.state
            .get(i)
            .filter(|s| s.epoch == self.epoch)
            .map_or(0, |s| s.bursts[on as usize].n)
    }

    /// When pixel `i`'s events of polarity `on` came since the last clear: the mean phase of
    /// its burst starts that matched the period of frequency `k`, and its events in matched
    /// bursts; `None` if no burst start matched period `k`.
    pub fn timing(&self, k: usize, on: bool, i: usize) -> Option<PixelTiming> {
        let nf = self.periods_us.len();
        if k >= nf {
            return None;
        }
        let st = self.starts.get((i * nf + k) * 2 + on as usize)?;
        let ps = self.state.get(i)?;
        let b = if ps.epoch == self.epoch {
            ps.bursts[on as usize]
        } else {
            BurstEvents::default()
        };
        (st.n > 0 && st.epoch == self.epoch).then(|| PixelTiming {
            start_phase_us: (st.reference as f64 + st.offsets as f64 / st.n as f64)
                .rem_euclid(self.periods_us[k]),
            starts: st.n,
            events: b.n,
            after_start_us: b.after_start_us as f64,
        })
    }

    /// The period of frequency `k`, µs.
    pub fn period_us(&self, k: usize) -> f64 {
        self.periods_us[k]
    }

    /// Clears the counts (the per-pixel burst state is kept, so windows can be contiguous).
    pub fn clear(&mut self) {
        for c in &mut self.counts {
            c.iter_mut().for_each(|v| *v = 0);
        }
        self.events.iter_mut().for_each(|v| *v = 0);
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            // After 2³² clears an old epoch could come round again: empty everything.
            self.starts
                .iter_mut()
                .for_each(|v| *v = StartPhase::default());
            self.state
                .iter_mut()
                .for_each(|v| v.bursts = [BurstEvents::default(); 2]);
            self.epoch = 1;
        }
    }
}

/// Adds a burst start at `t_us` to `st` (period `period_us`).
#[inline]
fn add_start(st: &mut StartPhase, t_us: i64, period_us: f64) {
    // `rem_euclid` without its libm `fmod` call (a burst start in three is one).
    let t = t_us as f64;
    let phase = (t - period_us * (t / period_us).floor()).clamp(0.0, period_us);
    if st.n == 0 {
        st.reference = phase as f32;
    } else {
        st.offsets += wrap(phase - st.reference as f64, period_us) as f32;
    }
    st.n = st.n.saturating_add(1);
}

/// `d` wrapped into `[-period/2, period/2)`.
#[inline]
pub fn wrap(d: f64, period: f64) -> f64 {
    (d + 0.5 * period).rem_euclid(period) - 0.5 * period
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
        // When the events came: the first burst of each polarity has no interval to match.
        let t = m.timing(0, true, 0).expect("timing");
        assert_eq!((t.starts, t.events), (19, 57));
        assert!(t.start_phase_us.abs() < 1e-9);
        assert!((t.after_start_us - 19.0 * 30.0).abs() < 1e-9);
        let t = m.timing(0, false, 0).expect("timing");
        assert!((t.start_phase_us - 500.0).abs() < 1e-9);
        let t = m.timing(1, true, 1).expect("timing");
        assert_eq!((t.starts, t.events), (9, 18));
        assert!((t.start_phase_us - 7.0).abs() < 1e-9);
        assert_eq!(m.timing(0, true, 1), None);
        assert_eq!(m.timing(0, true, 2), None);
        m.clear();
        assert_eq!(m.timing(0, true, 0), None);
    }
}
