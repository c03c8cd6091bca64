//! Summary statistics of an event stream, accumulated batch by batch (what `evade info`
//! prints).
//!
//! The busiest-millisecond figure is a sliding window. [`StreamStats::add`] finds it with two
//! indices over the batch's timestamps (plus the previous batch's last millisecond), so a
//! pass costs a few instructions an event; `PeakWindow` (in the tests) is the plain queue
//! version it is tested against. Counts, extents and the check for backward steps are one
//! pass, through an AVX2 kernel (four events a step) where the processor has it, tested
//! against the plain fold beside it.

#[cfg(test)]
use std::collections::VecDeque;

use serde::Serialize;

use crate::event::{Event, EventBatch};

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
    /// Timestamps of the last millisecond before the current batch (those still in the
    /// window), oldest first; the batch's first events, whose windows reach back into it,
    /// are appended while they are scanned.
    #[serde(skip)]
    window: Vec<i64>,
}

/// How many backward jumps [`StreamStats`] keeps the details of.
pub const KEPT_JUMPS: usize = 8;

impl StreamStats {
    /// Adds a batch.
    pub fn add(&mut self, batch: &EventBatch) {
        self.special += batch.specials.len() as u64;
        let ev = &batch.events[..];
        let (Some(first), Some(last)) = (ev.first(), ev.last()) else {
            return;
        };
        if self.t_first_us.is_none() {
            self.t_first_us = Some(first.t_us);
        }
        let before = self.t_last_us.unwrap_or(first.t_us);
        let Summary {
            on,
            max_x,
            max_y,
            back,
        } = summary(ev, before);
        // Each backward jump starts a fresh window: `starts` holds the index where each
        // monotonic run of this batch after the first begins.
        let mut starts = Vec::new();
        if back {
            let mut prev = before;
            for (k, e) in ev.iter().enumerate() {
                if e.t_us < prev {
                    self.backward_jumps += 1;
                    if self.first_backward_jumps.len() < KEPT_JUMPS {
                        self.first_backward_jumps.push(BackwardJump {
                            index: self.events + k as u64,
                            from_us: prev,
                            to_us: e.t_us,
                        });
                    }
                    starts.push(k);
                }
                prev = e.t_us;
            }
        }
        let mut peak = self.peak_events_per_ms;
        // The first run continues the carried window (the last millisecond before this batch,
        // empty after a jump at the batch's first event). Its first `m` events' windows reach
        // back into it: those are scanned over the carried timestamps followed by theirs; the
        // rest, like every later run, over the batch alone.
        let first_end = starts.first().copied().unwrap_or(ev.len());
        let carried_last = self.window.last().copied();
        let m = carried_last.map_or(0, |c| {
            ev[..first_end].partition_point(|e| e.t_us.saturating_sub(1000) < c)
        });
        if m > 0 {
            let carried = self.window.len();
            self.window.extend(ev[..m].iter().map(|e| e.t_us));
            peak = run_peak(&self.window, |&t| t, 0, carried, carried + m, peak);
            self.window.truncate(carried);
        }
        let (mut run, mut from) = (0, m);
        for end in starts.iter().copied().chain([ev.len()]) {
            peak = run_peak(ev, |e| e.t_us, run, from, end, peak);
            run = end;
            from = end;
        }
        // The new carried window: the last millisecond of the last run, and of the old window
        // too where the batch is one run shorter than that.
        let cut = last.t_us.saturating_sub(1000);
        let start = starts.last().copied().unwrap_or(0);
        let keep = start + ev[start..].partition_point(|e| e.t_us <= cut);
        if starts.is_empty() && keep == 0 {
            let old = self.window.partition_point(|&t| t <= cut);
            self.window.drain(..old);
        } else {
            self.window.clear();
        }
        self.window.extend(ev[keep..].iter().map(|e| e.t_us));
        self.peak_events_per_ms = peak;
        self.events += ev.len() as u64;
        self.on += on;
        self.off = self.events - self.on;
        self.max_x_plus_one = self.max_x_plus_one.max(max_x.saturating_add(1));
        self.max_y_plus_one = self.max_y_plus_one.max(max_y.saturating_add(1));
        self.t_last_us = Some(last.t_us);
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

/// Counts and extents of a batch, and whether any timestamp steps back (from the one before
/// the batch, `before`, on): what one pass over it finds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Summary {
    on: u64,
    max_x: u16,
    max_y: u16,
    back: bool,
}

/// [`Summary`] of `ev`: through [`simd`]'s AVX2 kernel where the processor has AVX2, else
/// [`summary_plain`].
fn summary(ev: &[Event], before: i64) -> Summary {
    #[cfg(target_arch = "x86_64")]
    if simd::available() {
        return simd::summary(ev, before);
    }
    summary_plain(ev, before)
}

/// The plain [`Summary`]: one fold over the events, without branches or early exit. The
/// reference the AVX2 kernel is tested against.
fn summary_plain(ev: &[Event], before: i64) -> Summary {
    let (on, max_x, max_y, back, _) = ev.iter().fold(
        (0u64, 0u16, 0u16, false, before),
        |(n, x, y, back, prev), e| {
            let t = e.t_us;
            (
                n + e.polarity as u64,
                x.max(e.x),
                y.max(e.y),
                back | (t < prev),
                t,
            )
        },
    );
    Summary {
        on,
        max_x,
        max_y,
        back,
    }
}

/// The AVX2 kernel of [`summary`] (x86_64 only): two events to a 256-bit register, four a
/// step.
///
/// Unsafe code, allowed here alone: the intrinsics' loads take raw pointers, and calling the
/// `avx2` function needs the run-time check first.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod simd {
    use std::arch::x86_64::*;

    use super::{Summary, summary_plain};
    use crate::event::Event;

    // The lanes below read an event as `event.rs` asserts its layout.
    pub(super) use crate::recording::avx2::available;

    /// [`Summary`] of `ev`, its whole groups of four through AVX2 and the rest plainly.
    pub(super) fn summary(ev: &[Event], before: i64) -> Summary {
        let whole = ev.len() / 4 * 4;
        if whole == 0 {
            return summary_plain(ev, before);
        }
        // SAFETY: `available()` is true where the caller runs this (checked in `summary`).
        let head = unsafe { summary_avx2(&ev[..whole], before) };
        let tail = summary_plain(&ev[whole..], ev[whole - 1].t_us);
        Summary {
            on: head.on + tail.on,
            max_x: head.max_x.max(tail.max_x),
            max_y: head.max_y.max(tail.max_y),
            back: head.back | tail.back,
        }
    }

    /// `ev.len()` is a multiple of 4.
    #[target_feature(enable = "avx2")]
    unsafe fn summary_avx2(ev: &[Event], before: i64) -> Summary {
        debug_assert_eq!(ev.len() % 4, 0);
        let p = ev.as_ptr().cast::<__m256i>();
        // A register holds events 2k and 2k + 1: 64-bit lanes 0 and 2 their times, 16-bit
        // lanes 4 and 12 their x, 5 and 13 their y, bytes 12 and 28 their polarity (0 or 1).
        // The other lanes' maxima and sums are never read; padding bytes are masked out.
        let t_lanes = _mm256_set_epi64x(0, -1, 0, -1);
        let polarity_byte = _mm256_set_epi64x(0xFF_0000_0000, 0, 0xFF_0000_0000, 0);
        let zero = _mm256_setzero_si256();
        let mut max = zero;
        let mut on = zero;
        let mut back = zero;
        // The event before the group, in 64-bit lane 2 (the time of the last event of the
        // group before, or `before`).
        let mut prev = _mm256_set_epi64x(0, before, 0, 0);
        for k in (0..ev.len() / 2).step_by(2) {
            // SAFETY: `2k + 4 <= ev.len()`: both registers' 32 bytes lie inside `ev`.
            let (a, b) = unsafe {
                (
                    _mm256_loadu_si256(p.add(k)),
                    _mm256_loadu_si256(p.add(k + 1)),
                )
            };
            max = _mm256_max_epu16(max, _mm256_max_epu16(a, b));
            let pol = _mm256_add_epi8(
                _mm256_and_si256(a, polarity_byte),
                _mm256_and_si256(b, polarity_byte),
            );
            on = _mm256_add_epi64(on, _mm256_sad_epu8(pol, zero));
            // Each event's predecessor: [prev's e3 | e0] for a, [e1 | e2] for b.
            let pa = _mm256_permute2x128_si256(prev, a, 0x21);
            let pb = _mm256_permute2x128_si256(a, b, 0x21);
            let stepped = _mm256_or_si256(_mm256_cmpgt_epi64(pa, a), _mm256_cmpgt_epi64(pb, b));
            back = _mm256_or_si256(back, _mm256_and_si256(stepped, t_lanes));
            prev = b;
        }
        let mut m = [0u16; 16];
        let mut s = [0u64; 4];
        // SAFETY: 32-byte stores into arrays of 32 bytes.
        unsafe {
            _mm256_storeu_si256(m.as_mut_ptr().cast(), max);
            _mm256_storeu_si256(s.as_mut_ptr().cast(), on);
        }
        Summary {
            on: s.iter().sum(),
            max_x: m[4].max(m[12]),
            max_y: m[5].max(m[13]),
            back: _mm256_testz_si256(back, back) == 0,
        }
    }
}

/// `s.partition_point(pred)` for a slice partitioned by `pred` (true, then false), found by
/// doubling steps from the front and then a binary search, so a boundary `k` places in costs
/// about `2 log2 k` probes near the front rather than `log2 s.len()` spread over all of it:
/// [`run_peak`]'s window start moves only a little between searches.
fn gallop<T>(s: &[T], pred: impl Fn(&T) -> bool) -> usize {
    let mut known = 0; // s[..known] all satisfy pred
    let mut step = 1;
    while known + step <= s.len() && pred(&s[known + step - 1]) {
        known += step;
        step *= 2;
    }
    let end = (known + step).min(s.len());
    known + s[known..end].partition_point(pred)
}

/// Events [`run_peak`] steps through one by one where the window is as full as the peak.
const PEAK_BLOCK: usize = 16;

/// The largest number of timestamps of `ts` (`t_us` of each) within `(t - 1000, t]` for `t`
/// that of `ts[i]`, `i` in `from..end`, and at least `peak`, where `ts[run..end]` is one run
/// whose times do not decrease (`run <= from`).
///
/// Where the window at event `a` holds `h` events fewer than the peak so far, none of the
/// next `h` events can beat it (each adds at most one), so they are skipped after one binary
/// search; only where the window is as full as the peak are events stepped through one by
/// one ([`PEAK_BLOCK`] at a time).
fn run_peak<T>(
    ts: &[T],
    t_us: impl Fn(&T) -> i64,
    run: usize,
    from: usize,
    end: usize,
    mut peak: u64,
) -> u64 {
    // Where the window of the event at hand starts, or before it.
    let mut lo = run;
    let mut a = from;
    while a < end {
        let cut = t_us(&ts[a]).saturating_sub(1000);
        lo += gallop(&ts[lo..=a], |x| t_us(x) <= cut);
        let count = (a + 1 - lo) as u64;
        if count < peak {
            a += (peak - count) as usize;
            continue;
        }
        let b = (a + PEAK_BLOCK).min(end);
        for (i, t) in ts.iter().enumerate().take(b).skip(a) {
            let cut = t_us(t).saturating_sub(1000);
            while t_us(&ts[lo]) <= cut {
                lo += 1;
            }
            peak = peak.max((i + 1 - lo) as u64);
        }
        a = b;
    }
    peak
}

/// The paper-literal sliding 1 ms window: a queue of the timestamps in `(t - 1000, t]`,
/// cleared when time goes backwards. The reference [`StreamStats::add`] is tested against.
#[cfg(test)]
#[derive(Clone, Debug, Default)]
pub struct PeakWindow {
    window: VecDeque<i64>,
    /// The largest number of events seen within 1 ms.
    pub peak: u64,
}

#[cfg(test)]
impl PeakWindow {
    /// Adds one timestamp.
    pub fn push(&mut self, t_us: i64) {
        if self.window.back().is_some_and(|&b| t_us < b) {
            self.window.clear();
        }
        self.window.push_back(t_us);
        while self.window.front().is_some_and(|&f| f <= t_us - 1000) {
            self.window.pop_front();
        }
        self.peak = self.peak.max(self.window.len() as u64);
    }
}

/// The `q`-quantile of `sorted` (ascending, NaN-free), `0 ≤ q ≤ 1`: linear interpolation
/// between the closest ranks, at position `q·(n − 1)` counted from 0 (Hyndman and Fan's
/// definition 7, numpy's and R's default). `None` for an empty slice; `q` outside `[0, 1]` is
/// clamped. The workspace's one percentile definition (the latency bootstrap and summary use
/// it; the runtime's evaluation keeps its own nearest-rank copy in `runtime/src/eval.rs`).
pub fn quantile_sorted(sorted: &[f64], q: f64) -> Option<f64> {
    let last = sorted.len().checked_sub(1)?;
    let pos = q.clamp(0.0, 1.0) * last as f64;
    let i = pos.floor() as usize;
    let f = pos - i as f64;
    Some(if i >= last {
        sorted[last]
    } else {
        sorted[i] * (1.0 - f) + sorted[i + 1] * f
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Polarity;

    /// By hand: of 1, 2, 4, 8, 16, the 10th percentile sits at position 0.4 (1·0.6 + 2·0.4),
    /// the 90th at 3.6 (8·0.4 + 16·0.6).
    #[test]
    fn quantiles_by_hand() {
        let v = [1.0, 2.0, 4.0, 8.0, 16.0];
        for (q, want) in [
            (0.0, 1.0),
            (0.1, 1.4),
            (0.25, 2.0),
            (0.5, 4.0),
            (0.9, 12.8),
            (1.0, 16.0),
            (1.5, 16.0),
            (-1.0, 1.0),
        ] {
            let got = quantile_sorted(&v, q).expect("not empty");
            assert!((got - want).abs() < 1e-12, "q {q}: {got} != {want}");
        }
        assert_eq!(quantile_sorted(&[3.0], 0.7), Some(3.0));
        assert_eq!(quantile_sorted(&[], 0.5), None);
    }
    use proptest::prelude::*;

    proptest! {
        /// The summary [`summary`] runs (the AVX2 kernel here) against the plain fold, on any
        /// times (backward steps included, at the batch's start too), coordinates and length.
        #[test]
        fn summary_kernel_agrees_with_the_plain_fold(
            events in proptest::collection::vec(
                (any::<i64>(), any::<u16>(), any::<u16>(), any::<bool>()),
                0..70,
            ),
            ordered in any::<bool>(),
            before in any::<i64>(),
        ) {
            let mut ev: Vec<Event> = events
                .iter()
                .map(|&(t, x, y, on)| Event::new(t, x, y, Polarity::from_on(on)))
                .collect();
            if ordered {
                ev.sort_by_key(|e| e.t_us);
            }
            prop_assert_eq!(summary(&ev, before), summary_plain(&ev, before));
        }

        /// [`gallop`] is `partition_point` on every partitioned slice.
        #[test]
        fn gallop_is_partition_point(len in 0usize..300, cut in 0usize..300) {
            let s: Vec<usize> = (0..len).collect();
            prop_assert_eq!(gallop(&s, |&v| v < cut), s.partition_point(|&v| v < cut));
        }
    }

    /// The kernel's test above checks AVX2 only on a processor that has it.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_summary_kernel_is_exercised() {
        assert!(
            simd::available(),
            "the statistics kernel test needs a processor with AVX2"
        );
    }

    proptest! {
        #[test]
        fn agrees_with_the_plain_window(
            steps in proptest::collection::vec(
                (-1500i64..800, 0u16..400, any::<bool>(), 0usize..4),
                0..3000,
            ),
            density in proptest::collection::vec(1i64..400, 4),
            cuts in proptest::collection::vec(0usize..3000, 0..60),
        ) {
            let mut t = 0i64;
            let events: Vec<Event> = steps
                .iter()
                .map(|&(dt, x, on, d)| {
                    // Mostly forward at one of four densities (up to some 400 events in a
                    // millisecond, so that blocks are both scanned and skipped), sometimes
                    // backwards.
                    t += if dt < -1000 { dt } else { dt.abs() / density[d] };
                    Event::new(t, x, x / 3, Polarity::from_on(on))
                })
                .collect();
            let mut cuts: Vec<usize> = cuts.into_iter().map(|c| c.min(events.len())).collect();
            cuts.push(0);
            cuts.push(events.len());
            cuts.sort_unstable();
            let mut s = StreamStats::default();
            for w in cuts.windows(2) {
                let mut b = EventBatch::default();
                b.events.extend_from_slice(&events[w[0]..w[1]]);
                s.add(&b);
            }
            let mut reference = PeakWindow::default();
            let mut jumps = 0;
            for (i, e) in events.iter().enumerate() {
                reference.push(e.t_us);
                if i > 0 && e.t_us < events[i - 1].t_us {
                    jumps += 1;
                }
            }
            prop_assert_eq!(s.peak_events_per_ms, reference.peak);
            prop_assert_eq!(s.backward_jumps, jumps);
            prop_assert_eq!(s.events, events.len() as u64);
            prop_assert_eq!(s.on, events.iter().filter(|e| e.polarity.is_on()).count() as u64);
            prop_assert_eq!(s.t_last_us, events.last().map(|e| e.t_us));
            prop_assert_eq!(
                s.max_x_plus_one,
                events.iter().map(|e| e.x + 1).max().unwrap_or(0)
            );
        }
    }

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

    /// The window is `(t - 1000, t]`: events exactly 1 ms apart are never in one window,
    /// 999 µs apart they are, in one batch or across two.
    #[test]
    fn the_window_is_open_at_one_millisecond() {
        for (times, peak) in [(&[0i64, 1000, 2000][..], 1), (&[0, 999, 1999][..], 2)] {
            for cut in 0..=times.len() {
                let mut s = StreamStats::default();
                for part in [&times[..cut], &times[cut..]] {
                    let mut b = EventBatch::default();
                    b.events
                        .extend(part.iter().map(|&t| Event::new(t, 0, 0, Polarity::On)));
                    s.add(&b);
                }
                assert_eq!(s.peak_events_per_ms, peak, "{times:?} cut at {cut}");
            }
        }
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
