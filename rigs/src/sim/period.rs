//! Replay of whole periods of a periodic input, for the whole array at once.
//!
//! [`super::replay`] replays one pixel's solve at a time, and under a still LED board nearly
//! every call is replayed: what is left is the calls themselves (the scene drawing each LED
//! edge, a cache lookup per pixel per call). A [`PeriodLog`] removes most of them. It records
//! one period of the sensor's calls (times relative to the period's start): the input changes,
//! the pixel events they and the flushes made, in the order the sensor made them, and the
//! state each pixel it touched had at the period's start. At the period's end, a touched pixel
//! in the state it started from, shifted by the period (inputs compared exactly, levels and
//! times within [`super::replay`]'s tolerances), has converged: its state at the end is its
//! state at the start of the next period, so it makes the same events again, shifted. When
//! nearly all have converged ([`MOST_CONVERGED`]; only a matter of speed), the period becomes
//! a template and the scene stops drawing its edges. Each flush then hands out the converged
//! pixels' events of that flush from the template (jitter, noise and the bus limit applied
//! afresh), while the sensor itself makes the other pixels' recorded input changes, which are
//! solved as before (a pixel whose orbit spans several periods never converges here). At the
//! end of the replay each converged pixel's times move on by the periods replayed.
//!
//! A converged pixel's replayed events lie within [`super::replay::TOL_TIME_REL`] of the
//! template's end time of the events its calls would make (what the pixel replay also allows):
//! its state reproduces itself within the tolerances, so the errors do not grow over the
//! periods. The jitter is drawn in another order than when every call is made (the template's
//! events after the unconverged pixels' own), so it differs event by event, not in
//! distribution; the noise has a stream of its own and stays the same.

use super::pixel::Pixel;
use super::replay::{TOL_LOG, TOL_TIME_REL};

/// The share of a period's pixels that must have converged to replay it (the rest are solved
/// as they were: a matter of speed, not of the events).
pub const MOST_CONVERGED: f64 = 0.875;

/// A flush of a recorded period: its time relative to the period's start, and where the
/// record's lists end for it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct FlushMark {
    t_rel_us: f64,
    /// End of the input changes made before it.
    calls_end: usize,
    /// End of the events those changes made.
    call_events_end: usize,
    /// End of the events the flush made itself.
    flush_events_end: usize,
}

/// One period's record.
#[derive(Clone, Debug, Default)]
struct Record {
    /// Input changes: time relative to the period's start, pixel, intensity.
    calls: Vec<(f64, u32, f32)>,
    /// Pixel events, times relative to the period's start, in the order they were made.
    events: Vec<(f64, u32, bool)>,
    flushes: Vec<FlushMark>,
    /// The pixels the period touched, with their state at its start.
    before: Vec<(u32, Pixel)>,
}

impl Record {
    fn clear(&mut self) {
        self.calls.clear();
        self.events.clear();
        self.flushes.clear();
        self.before.clear();
    }

    /// The record of the same period without the converged pixels' calls and without the
    /// others' events (the template).
    fn template(&self, converged: &[bool]) -> Record {
        let mut t = Record::default();
        let (mut calls, mut events) = (0, 0);
        for m in &self.flushes {
            t.calls.extend(
                self.calls[calls..m.calls_end]
                    .iter()
                    .filter(|c| !converged[c.1 as usize]),
            );
            let keep = |e: &&(f64, u32, bool)| converged[e.1 as usize];
            t.events
                .extend(self.events[events..m.call_events_end].iter().filter(keep));
            let call_events_end = t.events.len();
            t.events.extend(
                self.events[m.call_events_end..m.flush_events_end]
                    .iter()
                    .filter(keep),
            );
            t.flushes.push(FlushMark {
                t_rel_us: m.t_rel_us,
                calls_end: t.calls.len(),
                call_events_end,
                flush_events_end: t.events.len(),
            });
            (calls, events) = (m.calls_end, m.flush_events_end);
        }
        t.before = self
            .before
            .iter()
            .filter(|b| converged[b.0 as usize])
            .copied()
            .collect();
        t
    }
}

/// A replay in progress.
#[derive(Clone, Copy, Debug)]
struct Replaying {
    /// Start of the replay (the template's end: the state its pixels are in), µs.
    since_us: f64,
    /// Start of the period now replayed, µs.
    period_start_us: f64,
    /// The template's next flush.
    cursor: usize,
}

/// Records periods of a sensor's input and replays the last one whose pixels nearly all
/// converged.
#[derive(Clone, Debug)]
pub(crate) struct PeriodLog {
    period_us: f64,
    /// Start of the period being recorded (`None`: not recording).
    recording_since_us: Option<f64>,
    /// Per pixel, whether the period being recorded has touched it.
    touched: Vec<bool>,
    /// Per pixel, whether it converged in the template.
    converged: Vec<bool>,
    record: Record,
    /// The template, when the last period was one.
    template: Option<Record>,
    replaying: Option<Replaying>,
    /// Converged pixels taken off the sensor's list of unsettled pixels during the replay.
    pub parked: Vec<u32>,
    /// Periods replayed so far.
    pub periods_replayed: u64,
}

/// What one replayed flush does, as slices of the template, times relative to `start_us`.
pub(crate) struct ReplayedFlush<'a> {
    /// The unconverged pixels' input changes before the flush, to be made.
    pub calls: &'a [(f64, u32, f32)],
    /// The converged pixels' events of the changes before the flush.
    pub call_events: &'a [(f64, u32, bool)],
    /// The converged pixels' events of the flush itself.
    pub flush_events: &'a [(f64, u32, bool)],
    /// The start of the period replayed.
    pub start_us: f64,
}

impl PeriodLog {
    /// A log for `pixels` pixels under an input periodic with `period_us`.
    pub fn new(pixels: usize, period_us: f64) -> Self {
        PeriodLog {
            period_us,
            recording_since_us: None,
            touched: vec![false; pixels],
            converged: vec![false; pixels],
            record: Record::default(),
            template: None,
            replaying: None,
            parked: Vec::new(),
            periods_replayed: 0,
        }
    }

    /// Whether a period is being recorded.
    #[inline]
    pub fn recording(&self) -> bool {
        self.recording_since_us.is_some()
    }

    /// Whether a template is being replayed.
    pub fn replaying(&self) -> bool {
        self.replaying.is_some()
    }

    /// Whether pixel `index` converged in the template being replayed (its events come from
    /// the template).
    pub fn converged(&self, index: usize) -> bool {
        self.replaying.is_some() && self.converged[index]
    }

    /// Notes that pixel `index`, in state `p`, is about to change (first touch: its state kept).
    #[inline]
    pub fn touch(&mut self, index: usize, p: &Pixel) {
        if self.recording_since_us.is_some() && !self.touched[index] {
            self.touched[index] = true;
            self.record.before.push((index as u32, *p));
        }
    }

    /// Records an input change of pixel `index` to `value` at `t_us`.
    #[inline]
    pub fn record_call(&mut self, t_us: f64, index: usize, value: f32) {
        if let Some(start) = self.recording_since_us {
            self.record.calls.push((t_us - start, index as u32, value));
        }
    }

    /// Records pixel events (absolute raw times).
    #[inline]
    pub fn record_events(&mut self, raw: &[(f64, u32, bool)]) {
        if let Some(start) = self.recording_since_us {
            self.record
                .events
                .extend(raw.iter().map(|&(t, i, on)| (t - start, i, on)));
        }
    }

    /// Records a flush at `t_us`: `flush_events` are the pixel events it made itself.
    pub fn record_flush(&mut self, t_us: f64, flush_events: &[(f64, u32, bool)]) {
        let Some(start) = self.recording_since_us else {
            return;
        };
        let call_events_end = self.record.events.len();
        self.record_events(flush_events);
        self.record.flushes.push(FlushMark {
            t_rel_us: t_us - start,
            calls_end: self.record.calls.len(),
            call_events_end,
            flush_events_end: self.record.events.len(),
        });
    }

    /// Stops recording and forgets the template (the input is about to change).
    pub fn stop(&mut self) {
        debug_assert!(self.replaying.is_none(), "end the replay first");
        self.restart(None);
        self.template = None;
    }

    fn restart(&mut self, at_us: Option<f64>) {
        for &(i, _) in &self.record.before {
            self.touched[i as usize] = false;
        }
        self.record.clear();
        self.recording_since_us = at_us;
    }

    /// A boundary of the input's period at `t_us` (the pixels in `pixels` as they are then):
    /// ends the period recorded since `t_us − period`, if any, and returns whether nearly all
    /// the pixels it touched converged (the period is then the template); starts recording
    /// the next.
    pub fn boundary(&mut self, t_us: f64, pixels: &[Pixel]) -> bool {
        debug_assert!(self.replaying.is_none());
        let tol_t = TOL_TIME_REL * t_us.abs().max(1.0);
        self.template = None;
        if let Some(s) = self.recording_since_us
            && (s + self.period_us - t_us).abs() <= tol_t
        {
            let mut n = 0usize;
            for &(i, b) in &self.record.before {
                let c = same_state_shifted(&b, &pixels[i as usize], self.period_us, tol_t);
                self.converged[i as usize] = c;
                n += c as usize;
            }
            let touched = self.record.before.len();
            if n as f64 >= MOST_CONVERGED * touched as f64 {
                self.template = Some(self.record.template(&self.converged));
            } else {
                for &(i, _) in &self.record.before {
                    self.converged[i as usize] = false;
                }
            }
        }
        self.restart(Some(t_us));
        self.template.is_some()
    }

    /// Replays the template for the period from `t_us` (a boundary; the first call must come
    /// at the boundary whose [`PeriodLog::boundary`] returned `true`). Recording stops.
    /// Returns whether this starts the replay.
    pub fn replay_period(&mut self, t_us: f64) -> bool {
        if self.template.is_none() {
            debug_assert!(false, "no template to replay");
            return false;
        }
        if self.recording() {
            self.restart(None);
        }
        let first = self.replaying.is_none();
        self.periods_replayed += 1;
        let since_us = self.replaying.map_or(t_us, |r| r.since_us);
        self.replaying = Some(Replaying {
            since_us,
            period_start_us: t_us,
            cursor: 0,
        });
        first
    }

    /// What the flush at `t_us` replays (`None`: not replaying).
    pub fn replayed_flush(&mut self, t_us: f64) -> Option<ReplayedFlush<'_>> {
        let r = self.replaying.as_mut()?;
        let template = self.template.as_ref()?;
        debug_assert!(
            r.cursor < template.flushes.len(),
            "more flushes than the template's"
        );
        let mark = template.flushes.get(r.cursor)?;
        debug_assert!(
            (r.period_start_us + mark.t_rel_us - t_us).abs() < 1e-6,
            "a flush at {t_us} µs against the template's {} µs",
            r.period_start_us + mark.t_rel_us
        );
        let (calls_start, events_start) = match r.cursor {
            0 => (0, 0),
            c => (
                template.flushes[c - 1].calls_end,
                template.flushes[c - 1].flush_events_end,
            ),
        };
        r.cursor += 1;
        Some(ReplayedFlush {
            calls: &template.calls[calls_start..mark.calls_end],
            call_events: &template.events[events_start..mark.call_events_end],
            flush_events: &template.events[mark.call_events_end..mark.flush_events_end],
            start_us: r.period_start_us,
        })
    }

    /// Ends the replay at the boundary `t_us`: every converged pixel moves on by the time
    /// replayed (its state is the template's end state, that many periods later). The caller
    /// puts [`PeriodLog::parked`] back on its list.
    pub fn end_replay(&mut self, t_us: f64, pixels: &mut [Pixel]) {
        let Some(r) = self.replaying.take() else {
            return;
        };
        let shift = t_us - r.since_us;
        if let Some(template) = self.template.take() {
            for &(i, _) in &template.before {
                let p = &mut pixels[i as usize];
                p.t_us += shift;
                p.refractory_until_us += shift;
                self.converged[i as usize] = false;
            }
        }
    }
}

/// Whether `b`, a pixel's state at a period's start, and `a`, its state at the period's end,
/// are the same state `period_us` apart: the same input exactly, levels within [`TOL_LOG`],
/// times within `tol_t`, the refractory period over in both or left by the same time.
fn same_state_shifted(b: &Pixel, a: &Pixel, period_us: f64, tol_t: f64) -> bool {
    let over_b = b.refractory_until_us <= b.t_us;
    let over_a = a.refractory_until_us <= a.t_us;
    a.u == b.u
        && a.tau_us == b.tau_us
        && a.c_on == b.c_on
        && a.c_off == b.c_off
        && (a.l - b.l).abs() <= TOL_LOG
        && (a.reference - b.reference).abs() <= TOL_LOG
        && (a.t_us - b.t_us - period_us).abs() <= tol_t
        && over_a == over_b
        && (over_a || (a.refractory_until_us - b.refractory_until_us - period_us).abs() <= tol_t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pixel(l: f64, t_us: f64) -> Pixel {
        Pixel::at_rest(l, 50.0, t_us, 0.18, 0.18)
    }

    /// A period over 10 pixels: pixels 1-8 each get an input change at 100 µs and make an
    /// event at 700 µs, pixel 9 too, pixel 1 also an event at the flush at 1000 µs; at 2000
    /// µs the pixels are back in their state but for the level of those in `off`.
    fn one_period(log: &mut PeriodLog, pixels: &mut [Pixel], start: f64, off: &[usize]) -> bool {
        for (i, p) in pixels.iter().enumerate().skip(1) {
            log.touch(i, p);
            log.record_call(start + 100.0, i, 5.0);
            log.record_events(&[(start + 700.0, i as u32, true)]);
        }
        log.record_flush(start + 1000.0, &[(start + 900.0, 1, false)]);
        log.record_flush(start + 2000.0, &[]);
        for p in pixels[1..10].iter_mut() {
            p.t_us = start + 2000.0;
        }
        for &i in off {
            pixels[i].l += 0.01;
        }
        log.boundary(start + 2000.0, pixels)
    }

    #[test]
    fn a_period_whose_pixels_return_to_their_start_is_a_template() {
        let mut pixels = vec![pixel(0.0, 0.0); 10];
        let mut log = PeriodLog::new(10, 2000.0);
        assert!(!log.boundary(0.0, &pixels));
        // One pixel in nine not converged: still a template, without that pixel's events and
        // with its input changes.
        assert!(one_period(&mut log, &mut pixels, 0.0, &[9]));
        assert!(log.replay_period(2000.0));
        assert!(log.converged(1) && log.converged(8) && !log.converged(9));
        let f = log.replayed_flush(3000.0).expect("replaying");
        assert_eq!(f.calls, &[(100.0, 9, 5.0)]);
        let want: Vec<_> = (1..9).map(|i| (700.0, i, true)).collect();
        assert_eq!(f.call_events, &want[..]);
        assert_eq!(f.flush_events, &[(900.0, 1, false)]);
        assert_eq!(f.start_us, 2000.0);
        let f = log.replayed_flush(4000.0).expect("replaying");
        assert!(f.calls.is_empty() && f.call_events.is_empty() && f.flush_events.is_empty());
        assert!(!log.replay_period(4000.0));
        assert_eq!(
            log.replayed_flush(5000.0).expect("replaying").start_us,
            4000.0
        );
        let p9 = pixels[9];
        log.end_replay(6000.0, &mut pixels);
        // The converged pixels moved on by the two periods replayed; the others are as they
        // were (the sensor solved pixel 9 itself).
        assert!(pixels[1..9].iter().all(|p| p.t_us == 6000.0));
        assert_eq!(pixels[9], p9);
        assert_eq!(pixels[0], pixel(0.0, 0.0));
        assert!(!log.replaying() && !log.recording() && !log.converged(1));
        // Two pixels in nine not converged: no template.
        let mut log = PeriodLog::new(10, 2000.0);
        let mut pixels = vec![pixel(0.0, 0.0); 10];
        log.boundary(0.0, &pixels);
        assert!(!one_period(&mut log, &mut pixels, 0.0, &[8, 9]));
    }

    #[test]
    fn a_period_that_changes_a_pixel_is_not_a_template() {
        let mut pixels = vec![pixel(0.0, 0.0); 2];
        let mut log = PeriodLog::new(2, 2000.0);
        log.boundary(0.0, &pixels);
        for (change, why) in [
            (0.0, "the level"),
            (1.0, "the time"),
            (2.0, "the input"),
            (3.0, "the refractory period"),
        ] {
            log.touch(0, &pixels[0]);
            let mut p = pixels[0];
            p.t_us += 2000.0;
            match change as u8 {
                0 => p.l += 1e-9,
                1 => p.t_us += 1.0,
                2 => p.u += 1e-15,
                _ => p.refractory_until_us = p.t_us + 10.0,
            }
            let t = pixels[0].t_us + 2000.0;
            pixels[0] = p;
            assert!(!log.boundary(t, &pixels), "a change of {why}");
            pixels[0] = pixel(0.0, t);
        }
        // Not a whole period after the recording's start.
        let t = pixels[0].t_us;
        log.boundary(t, &pixels);
        assert!(!log.boundary(t + 1000.0, &pixels));
    }
}
