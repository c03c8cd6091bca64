//! Summary statistics of an event stream, accumulated batch by batch (what `evade info`
//! prints).

use std::collections::VecDeque;

use serde::Serialize;

use crate::event::EventBatch;

/// A place where the timestamps went backwards.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct BackwardJump {
    /// 0-based index of the pixel event whose timestamp is smaller than its predecessor's.
    pub index: u64,
    /// The predecessor's timestamp.
    pub from_us: i64,
    /// This event's timestamp.
    pub to_us: i64,
}

/// Counts, time span, rates and monotonicity of a stream.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct StreamStats {
    /// Pixel events.
    pub events: u64,
    /// ON events.
    pub on: u64,
    /// OFF events.
    pub off: u64,
    /// Special events.
    pub special: u64,
    /// First pixel event's timestamp.
    pub t_first_us: Option<i64>,
    /// Last pixel event's timestamp.
    pub t_last_us: Option<i64>,
    /// Largest number of pixel events within any 1 ms window `[t, t + 1000 µs)` (a sliding
    /// window, so the figure does not depend on where the clock starts).
    pub peak_events_per_ms: u64,
    /// Number of places where the timestamp decreased.
    pub backward_jumps: u64,
    /// The first few of those places.
    pub first_backward_jumps: Vec<BackwardJump>,
    /// Largest x seen plus one.
    pub max_x_plus_one: u16,
    /// Largest y seen plus one.
    pub max_y_plus_one: u16,
    #[serde(skip)]
    window: VecDeque<i64>,
}

/// How many backward jumps [`StreamStats`] keeps the details of.
pub const KEPT_JUMPS: usize = 8;

impl StreamStats {
    /// Adds a batch.
    pub fn add(&mut self, batch: &EventBatch) {
        self.special += batch.specials.len() as u64;
        let mut last = self.t_last_us;
        for e in &batch.events {
            if let Some(prev) = last
                && e.t_us < prev
            {
                self.backward_jumps += 1;
                if self.first_backward_jumps.len() < KEPT_JUMPS {
                    self.first_backward_jumps.push(BackwardJump {
                        index: self.events,
                        from_us: prev,
                        to_us: e.t_us,
                    });
                }
            }
            last = Some(e.t_us);
            if self.t_first_us.is_none() {
                self.t_first_us = Some(e.t_us);
            }
            self.events += 1;
            if e.polarity.is_on() {
                self.on += 1;
            }
            self.max_x_plus_one = self.max_x_plus_one.max(e.x.saturating_add(1));
            self.max_y_plus_one = self.max_y_plus_one.max(e.y.saturating_add(1));
            if self.window.back().is_some_and(|&b| e.t_us < b) {
                // Time went backwards: start a fresh window.
                self.window.clear();
            }
            self.window.push_back(e.t_us);
            while self.window.front().is_some_and(|&f| f <= e.t_us - 1000) {
                self.window.pop_front();
            }
            self.peak_events_per_ms = self.peak_events_per_ms.max(self.window.len() as u64);
        }
        self.off = self.events - self.on;
        self.t_last_us = last;
    }

    /// Whether no timestamp ever decreased.
    pub fn monotonic(&self) -> bool {
        self.backward_jumps == 0
    }

    /// Last minus first timestamp, in seconds.
    pub fn duration_s(&self) -> f64 {
        match (self.t_first_us, self.t_last_us) {
            (Some(a), Some(b)) => (b - a) as f64 * 1e-6,
            _ => 0.0,
        }
    }

    /// Mean pixel-event rate over the duration, in events per second.
    pub fn mean_rate_hz(&self) -> f64 {
        let d = self.duration_s();
        if d > 0.0 { self.events as f64 / d } else { 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::{Event, Polarity};

    #[test]
    fn counts_rates_and_jumps() {
        let mut b = EventBatch::default();
        for (t, on) in [
            (0, true),
            (500, false),
            (999, true),
            (1000, true),
            (1400, true),
            (900, false),
        ] {
            b.events.push(Event::new(t, 3, 4, Polarity::from_on(on)));
        }
        let mut s = StreamStats::default();
        s.add(&b);
        assert_eq!((s.events, s.on, s.off), (6, 4, 2));
        // [500, 1500) holds 500, 999, 1000 and 1400.
        assert_eq!(s.peak_events_per_ms, 4);
        assert_eq!(s.backward_jumps, 1);
        assert_eq!(
            s.first_backward_jumps[0],
            BackwardJump {
                index: 5,
                from_us: 1400,
                to_us: 900
            }
        );
        assert!(!s.monotonic());
        assert_eq!((s.max_x_plus_one, s.max_y_plus_one), (4, 5));
    }

    #[test]
    fn jump_across_batches() {
        let mut s = StreamStats::default();
        let mut b = EventBatch::default();
        b.events.push(Event::new(10, 0, 0, Polarity::On));
        s.add(&b);
        b.events[0].t_us = 5;
        s.add(&b);
        assert_eq!(s.backward_jumps, 1);
        assert_eq!(s.t_first_us, Some(10));
        assert_eq!(s.t_last_us, Some(5));
    }
}
