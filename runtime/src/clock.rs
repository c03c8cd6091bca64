//! A robust running clock for one camera's event stream.
//!
//! The predictor drops a camera's event that is older than the camera's previous one, so a
//! single timestamp far in the future (one flipped bit) used to make it drop everything after
//! it. [`ClockGuard`] sits in front: an event within [`ClockGuard::gap_us`] of the running
//! clock passes at once; an event out of line is held, and passes only when the next
//! [`CONFIRM`] events follow it (a real jump: a quiet stretch, a clock reset), so a lone bad
//! timestamp, future or past, costs exactly that event and a real jump costs nothing. The clock
//! starts at the median of the first [`START`] events. Held events wait in fixed arrays: the
//! per-event path allocates nothing.

use evade_rigs::Event;

/// Events that must agree with an out-of-line timestamp before the clock follows it.
pub const CONFIRM: usize = 4;
/// The default [`ClockGuard::gap_us`]: 20 ms.
pub const DEFAULT_GAP_US: i64 = 20_000;
/// Confirmed forward jumps longer than this count as clock jumps in [`ClockStats`], µs.
pub const REPORTED_JUMP_US: i64 = 1_000_000;
/// The clock starts at the median of the stream's first this many events (those more than the
/// gap from it are dropped), so that a bad first timestamp does not set it.
pub const START: usize = 7;

/// What a [`ClockGuard`] saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClockStats {
    /// Events given to the guard.
    pub events_in: u64,
    /// Events passed on.
    pub passed: u64,
    /// Events dropped as out of line (not followed by the next events).
    pub outliers: u64,
    /// Confirmed forward jumps of more than `REPORTED_JUMP_US` (1 s).
    pub jumps_forward: u64,
    /// Confirmed backward jumps of more than the gap (the clock went back).
    pub jumps_backward: u64,
    /// Time of the first event passed, µs.
    pub first_us: Option<i64>,
    /// Latest time passed, µs.
    pub last_us: Option<i64>,
}

/// One camera's robust running clock; see the module documentation.
#[derive(Clone, Debug)]
pub struct ClockGuard {
    gap_us: i64,
    clock_us: Option<i64>,
    held: [Event; CONFIRM],
    n_held: usize,
    start: [Event; START],
    n_start: usize,
    stats: ClockStats,
}

impl Default for ClockGuard {
    fn default() -> Self {
        ClockGuard::new(DEFAULT_GAP_US)
    }
}

impl ClockGuard {
    /// A guard that passes at once events within `gap_us` of its clock (at least 1 µs).
    pub fn new(gap_us: i64) -> Self {
        ClockGuard {
            gap_us: gap_us.max(1),
            clock_us: None,
            held: [Event::default(); CONFIRM],
            n_held: 0,
            start: [Event::default(); START],
            n_start: 0,
            stats: ClockStats::default(),
        }
    }

    /// The largest step from the clock that passes without confirmation, µs.
    pub fn gap_us(&self) -> i64 {
        self.gap_us
    }

    /// What the guard saw so far.
    pub fn stats(&self) -> &ClockStats {
        &self.stats
    }

    /// Takes the next event of the stream; the events that pass go to `out`, in order.
    pub fn push(&mut self, e: Event, out: &mut impl FnMut(Event)) {
        self.stats.events_in += 1;
        let Some(clock) = self.clock_us else {
            self.start[self.n_start] = e;
            self.n_start += 1;
            if self.n_start == START {
                self.settle(out);
            }
            return;
        };
        if self.n_held > 0 {
            let last = self.held[self.n_held - 1].t_us;
            let from_held = e.t_us.abs_diff(last);
            if from_held < e.t_us.abs_diff(clock) && e.t_us >= last - self.gap_us {
                self.hold(e, out);
                return;
            }
            // The held events were out of line: the stream goes on where the clock is.
            self.drop_held();
        }
        if e.t_us.abs_diff(clock) <= self.gap_us as u64 {
            self.clock_us = Some(clock.max(e.t_us));
            self.pass(e, out);
        } else {
            self.hold(e, out);
        }
    }

    /// Ends the stream: held events pass if at least two agree (a lone one is dropped); a
    /// stream shorter than `START` events passes whole (too few to judge).
    pub fn finish(&mut self, out: &mut impl FnMut(Event)) {
        if self.clock_us.is_none() {
            let n = std::mem::take(&mut self.n_start);
            for i in 0..n {
                let e = self.start[i];
                self.pass(e, out);
            }
            return;
        }
        if self.n_held >= 2 {
            self.release(out);
        } else {
            self.drop_held();
        }
    }

    /// Sets the clock from the first [`START`] events: their median; the events within the
    /// gap of it pass, in order, the others are dropped.
    fn settle(&mut self, out: &mut impl FnMut(Event)) {
        let mut times = [0i64; START];
        for (t, e) in times.iter_mut().zip(&self.start) {
            *t = e.t_us;
        }
        times.sort_unstable();
        let median = times[START / 2];
        let mut latest = median;
        for i in 0..START {
            let e = self.start[i];
            if e.t_us.abs_diff(median) <= self.gap_us as u64 {
                latest = latest.max(e.t_us);
                self.pass(e, out);
            } else {
                self.stats.outliers += 1;
            }
        }
        self.n_start = 0;
        self.clock_us = Some(latest);
    }

    fn hold(&mut self, e: Event, out: &mut impl FnMut(Event)) {
        self.held[self.n_held] = e;
        self.n_held += 1;
        if self.n_held == CONFIRM {
            self.release(out);
        }
    }

    /// The held events are confirmed: the clock follows them.
    fn release(&mut self, out: &mut impl FnMut(Event)) {
        if self.n_held == 0 {
            return;
        }
        if let Some(clock) = self.clock_us {
            let jump = self.held[0].t_us - clock;
            if jump > REPORTED_JUMP_US {
                self.stats.jumps_forward += 1;
            } else if jump < -self.gap_us {
                self.stats.jumps_backward += 1;
            }
        }
        let n = std::mem::take(&mut self.n_held);
        let mut latest = self.held[0].t_us;
        for i in 0..n {
            let e = self.held[i];
            latest = latest.max(e.t_us);
            self.pass(e, out);
        }
        self.clock_us = Some(latest);
    }

    fn drop_held(&mut self) {
        self.stats.outliers += self.n_held as u64;
        self.n_held = 0;
    }

    fn pass(&mut self, e: Event, out: &mut impl FnMut(Event)) {
        self.stats.passed += 1;
        self.stats.first_us.get_or_insert(e.t_us);
        self.stats.last_us = Some(self.stats.last_us.map_or(e.t_us, |l| l.max(e.t_us)));
        out(e);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use evade_rigs::Polarity;
    use proptest::prelude::*;

    fn ev(t: i64) -> Event {
        Event::new(t, 1, 2, Polarity::On)
    }

    fn run(times: &[i64]) -> (Vec<i64>, ClockStats) {
        let mut g = ClockGuard::default();
        let mut out = Vec::new();
        for &t in times {
            g.push(ev(t), &mut |e| out.push(e.t_us));
        }
        g.finish(&mut |e| out.push(e.t_us));
        (out, *g.stats())
    }

    #[test]
    fn one_timestamp_far_in_the_future_costs_only_itself() {
        // 268 s ahead: a flipped bit 28.
        let mut times: Vec<i64> = (0..10_000).map(|i| 1_000_000 + i * 100).collect();
        let bad = times[5000] + (1 << 28);
        times[5000] = bad;
        let (out, s) = run(&times);
        let mut want = times.clone();
        want.remove(5000);
        assert_eq!(out, want);
        assert_eq!((s.outliers, s.jumps_forward, s.jumps_backward), (1, 0, 0));
    }

    #[test]
    fn one_timestamp_far_in_the_past_costs_only_itself() {
        let mut times: Vec<i64> = (0..1000).map(|i| 5_000_000 + i * 100).collect();
        times[500] = 3;
        let (out, s) = run(&times);
        assert_eq!(out.len(), 999);
        assert!(!out.contains(&3));
        assert_eq!(s.outliers, 1);
    }

    #[test]
    fn a_bad_first_timestamp_does_not_set_the_clock() {
        let mut times: Vec<i64> = (0..100).map(|i| 1000 + i * 10).collect();
        times[0] = 1 << 40;
        let (out, s) = run(&times);
        assert_eq!(out, times[1..].to_vec());
        assert_eq!(s.outliers, 1);
        assert_eq!(s.first_us, Some(1010));
    }

    #[test]
    fn real_jumps_and_sparse_streams_lose_nothing() {
        // A 5 s quiet stretch, then events 50 ms apart (sparser than the gap).
        let mut times: Vec<i64> = (0..100).map(|i| i * 100).collect();
        times.extend((0..40).map(|i| 5_000_000 + i * 50_000));
        let (out, s) = run(&times);
        assert_eq!(out, times);
        assert_eq!((s.outliers, s.jumps_forward), (0, 1));
        // A clock that restarts: followed, and counted.
        let mut times: Vec<i64> = (0..100).map(|i| 9_000_000 + i * 100).collect();
        times.extend((0..100).map(|i| i * 100));
        let (out, s) = run(&times);
        assert_eq!(out, times);
        assert_eq!(s.jumps_backward, 1);
    }

    #[test]
    fn short_streams_pass_whole() {
        assert_eq!(run(&[]).0, Vec::<i64>::new());
        assert_eq!(run(&[7]).0, vec![7]);
        assert_eq!(run(&[7, 9_000_000]).0, vec![7, 9_000_000]);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// In a stream with steps within the gap, any one corrupted timestamp (any bit of it
        /// flipped) costs at most that event, and the others pass in order.
        #[test]
        fn any_single_flipped_bit_costs_at_most_one_event(
            steps in prop::collection::vec(0i64..2_000, 20..400),
            at in any::<prop::sample::Index>(),
            bit in 0u32..62,
        ) {
            let mut t = 1_000_000i64;
            let times: Vec<i64> = steps.iter().map(|s| { t += s; t }).collect();
            let i = at.index(times.len());
            let mut bad = times.clone();
            bad[i] ^= 1 << bit;
            let (out, s) = run(&bad);
            let mut others = times.clone();
            others.remove(i);
            prop_assert!(out.len() >= times.len() - 1);
            prop_assert!(s.outliers <= 1);
            // Everything but the corrupted one passes, in order.
            let kept: Vec<i64> = out.iter().copied().filter(|&x| x != bad[i]).collect();
            let others_kept: Vec<i64> = others.iter().copied().filter(|&x| x != bad[i]).collect();
            prop_assert_eq!(kept, others_kept);
        }
    }
}
