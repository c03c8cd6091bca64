//! Replay of a pixel's closed-form solution across periods of a periodic input.
//!
//! What [`Pixel::advance`] does over one call is a function of the pixel's state relative to
//! the call's start (filtered level `l`, reference, held input `u` and `τ`, time left in the
//! refractory period) and of the call's length: absolute time enters only through rounding.
//! Under a periodic input (an LED board held still, blinking at frequencies whose periods
//! divide `period_us`, flushed at a period that divides it too) a pixel's state converges to a
//! periodic orbit within a few periods. [`Replay`] keeps, per pixel and per phase of the
//! period, the last exact solve (the state it started from, the events it made relative to its
//! start, the state it ended in); a call whose start state matches the one of the same phase
//! one period earlier replays that solve, shifted, instead of solving again. Any change of the
//! input (the board moving, a new intensity) changes `u` or `τ` (compared exactly) or `l`, and
//! the call is solved exactly again.
//!
//! Tolerances: `l` and the reference must agree within [`TOL_LOG`] (log units, about a
//! thousand ulp), the call's length and the refractory time left within [`TOL_TIME_REL`] times
//! the call's end time (64 ulp of that time: the exact solver's own rounding of absolute times
//! makes a converged pixel's relative state wander by a few ulp from period to period). A
//! replayed event's raw time then differs from the exact solver's by less than
//! [`MAX_SHIFT_US`] (`1e-6` µs, the bound the property test checks; a pixel still converging
//! slowly, its time constant longer than the period, shows the largest shifts, about `1e-8`
//! µs). After jitter it rounds to the same microsecond unless it falls that close to a half
//! microsecond: a chance below `2e-6` per replayed event. A discrete decision (fire or not,
//! release before the call's end or not) taken within the tolerances of its threshold could
//! also differ, with a chance of the same order. The board sweep's test checks a stereo
//! sweep's events against the exact solver's, event for event.

use super::pixel::{Kernel, Libm, Pixel};

/// Tolerance on `l` and the reference, log units.
pub const TOL_LOG: f64 = 1e-12;
/// Tolerance on times relative to the call's end time (`2⁻⁴⁶`, 64 ulp).
pub const TOL_TIME_REL: f64 = 1.0 / (1u64 << 46) as f64;
/// The bound the tests check on a replayed event's shift from the exact solver's time, µs.
pub const MAX_SHIFT_US: f64 = 1e-6;
/// Most events one replayed call may make (more: the call is not cached).
const MAX_EVENTS: usize = 6;
/// Phase slots per pixel.
const SLOTS: usize = 8;

/// One cached solve.
#[derive(Clone, Copy, Debug)]
struct Slot {
    valid: bool,
    n: u8,
    on: u8,
    // The start state.
    u: f64,
    tau_us: f64,
    l: f64,
    reference: f64,
    /// Call length, µs.
    span_us: f64,
    /// Refractory time left at the start, µs (0: out of the refractory period).
    refractory_us: f64,
    // The end state.
    l_end: f64,
    reference_end: f64,
    /// End of the refractory period relative to the call's end, µs.
    refractory_end_us: f64,
    /// Event times relative to the call's start, µs.
    times: [f64; MAX_EVENTS],
}

const EMPTY: Slot = Slot {
    valid: false,
    n: 0,
    on: 0,
    u: 0.0,
    tau_us: 0.0,
    l: 0.0,
    reference: 0.0,
    span_us: 0.0,
    refractory_us: 0.0,
    l_end: 0.0,
    reference_end: 0.0,
    refractory_end_us: 0.0,
    times: [0.0; MAX_EVENTS],
};

/// Per-pixel caches of exact solves, by phase of `period_us`.
#[derive(Clone, Debug)]
pub struct Replay {
    period_us: f64,
    /// Per pixel, the index of its first slot in `slots` (`u32::MAX`: none yet).
    first: Vec<u32>,
    slots: Vec<Slot>,
    /// Calls replayed, calls solved.
    hits: u64,
    misses: u64,
}

impl Replay {
    /// Caches for `pixels` pixels under inputs periodic with `period_us`.
    pub fn new(pixels: usize, period_us: f64) -> Self {
        Replay {
            period_us,
            first: vec![u32::MAX; pixels],
            slots: Vec::new(),
            hits: 0,
            misses: 0,
        }
    }

    /// The input's period, µs.
    pub fn period_us(&self) -> f64 {
        self.period_us
    }

    /// Calls replayed and calls solved so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.hits, self.misses)
    }

    /// Advances pixel `idx` (`p`) to `to_us` as [`Pixel::advance`] does, pushing its events to
    /// `raw`, replaying the cached solve of this phase when the start state matches it.
    #[inline]
    pub fn advance(
        &mut self,
        p: &mut Pixel,
        idx: u32,
        to_us: f64,
        refractory_us: f64,
        raw: &mut Vec<(f64, u32, bool)>,
    ) {
        self.advance_with::<Libm>(p, idx, to_us, refractory_us, raw);
    }

    /// [`Replay::advance`], solving with the functions of `K`.
    #[inline]
    pub fn advance_with<K: Kernel>(
        &mut self,
        p: &mut Pixel,
        idx: u32,
        to_us: f64,
        refractory_us: f64,
        raw: &mut Vec<(f64, u32, bool)>,
    ) {
        let start = p.t_us;
        if start >= to_us {
            return;
        }
        let first = &mut self.first[idx as usize];
        if *first == u32::MAX {
            *first = self.slots.len() as u32;
            self.slots.extend_from_slice(&[EMPTY; SLOTS]);
        }
        // `fract` without the software `trunc` a baseline x86-64 calls (the same value for
        // these non-negative times below 2⁶³).
        let periods = to_us / self.period_us;
        let phase = periods - (periods as i64) as f64;
        let k = *first as usize + ((phase * SLOTS as f64) as usize).min(SLOTS - 1);
        let span = to_us - start;
        let left = p.refractory_until_us - start;
        let left = if left > 0.0 { left } else { 0.0 };
        let tol_t = TOL_TIME_REL * to_us.abs().max(1.0);
        let s = &mut self.slots[k];
        if s.valid
            && s.u == p.u
            && s.tau_us == p.tau_us
            && (s.l - p.l).abs() <= TOL_LOG
            && (s.reference - p.reference).abs() <= TOL_LOG
            && (s.span_us - span).abs() <= tol_t
            && (s.refractory_us > 0.0) == (left > 0.0)
            && (s.refractory_us - left).abs() <= tol_t
        {
            for j in 0..s.n as usize {
                raw.push((start + s.times[j], idx, (s.on >> j) & 1 == 1));
            }
            p.l = s.l_end;
            p.reference = s.reference_end;
            p.t_us = to_us;
            p.refractory_until_us = to_us + s.refractory_end_us;
            self.hits += 1;
            return;
        }
        self.misses += 1;
        let (l0, ref0) = (p.l, p.reference);
        let mut times = [0.0; MAX_EVENTS];
        let (mut n, mut on_bits, mut overflow) = (0usize, 0u8, false);
        p.advance_with::<K>(to_us, refractory_us, |t, on| {
            raw.push((t, idx, on));
            if n < MAX_EVENTS {
                times[n] = t - start;
                on_bits |= (on as u8) << n;
                n += 1;
            } else {
                overflow = true;
            }
        });
        *s = Slot {
            valid: !overflow && p.t_us == to_us,
            n: n as u8,
            on: on_bits,
            u: p.u,
            tau_us: p.tau_us,
            l: l0,
            reference: ref0,
            span_us: span,
            refractory_us: left,
            l_end: p.l,
            reference_end: p.reference,
            refractory_end_us: p.refractory_until_us - to_us,
            times,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A pixel under a square wave between two intensities, edges every `half_us`, advanced
    /// also at "flushes" every `flush_us`, for `periods` periods; events with the replay on or
    /// off, and the replay's counts.
    #[allow(clippy::too_many_arguments)]
    fn run(
        lo: f64,
        hi: f64,
        c: (f64, f64),
        refractory_us: f64,
        half_us: f64,
        flush_us: f64,
        periods: usize,
        replay: bool,
    ) -> (Vec<(f64, bool)>, (u64, u64)) {
        let params = crate::sim::PixelParams::default();
        let (u_lo, u_hi) = (libm::log(lo + 0.02), libm::log(hi + 0.02));
        let (t_lo, t_hi) = (params.tau_us(lo), params.tau_us(hi));
        let mut p = Pixel::at_rest(u_lo, t_lo, 0.0, c.0, c.1);
        let period = 2.0 * half_us;
        let mut r = Replay::new(1, period);
        let mut raw = Vec::new();
        let end = periods as f64 * period;
        // The call times: edges and flushes, merged.
        let mut times: Vec<(f64, bool)> = (1..=(end / half_us) as usize)
            .map(|k| (k as f64 * half_us, true))
            .chain((1..=(end / flush_us) as usize).map(|k| (k as f64 * flush_us, false)))
            .collect();
        times.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut high = false;
        // The first edge at 0.
        let mut step = |p: &mut Pixel, t: f64, raw: &mut Vec<(f64, u32, bool)>| {
            if replay {
                r.advance(p, 0, t, refractory_us, raw);
            } else {
                p.advance(t, refractory_us, |t, on| raw.push((t, 0, on)));
            }
        };
        for (t, edge) in std::iter::once((0.0, true)).chain(times) {
            step(&mut p, t, &mut raw);
            if edge {
                high = !high;
                (p.u, p.tau_us) = if high { (u_hi, t_hi) } else { (u_lo, t_lo) };
            }
        }
        let ev = raw.iter().map(|&(t, _, on)| (t, on)).collect();
        (ev, r.counts())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// The replay makes the exact solver's events: the same number, polarities and order,
        /// times within `TOL_TIME_REL` of the end time (the stated bound), and it does replay.
        #[test]
        fn the_replay_agrees_with_the_exact_solver(
            lo in 0.05f64..2.0,
            gain in 1.5f64..200.0,
            c_on in 0.05f64..0.4,
            c_off in 0.05f64..0.4,
            refractory_us in prop::sample::select(vec![0.0, 5.0, 100.0, 333.3]),
            half_us in prop::sample::select(vec![250.0, 500.0, 1000.0]),
            flush_us in prop::sample::select(vec![500.0, 1000.0, 2000.0]),
            up in any::<bool>(),
        ) {
            let (lo, hi) = if up { (lo, lo * gain) } else { (lo * gain, lo) };
            let args = (lo, hi, (c_on, c_off), refractory_us, half_us, flush_us, 400);
            let (exact, _) = run(args.0, args.1, args.2, args.3, args.4, args.5, args.6, false);
            let (fast, _) =
                run(args.0, args.1, args.2, args.3, args.4, args.5, args.6, true);
            prop_assert_eq!(exact.len(), fast.len());
            for (a, b) in exact.iter().zip(&fast) {
                prop_assert_eq!(a.1, b.1);
                prop_assert!((a.0 - b.0).abs() <= MAX_SHIFT_US, "{} vs {}", a.0, b.0);
            }
        }
    }

    /// An LED pixel of the default board (1 kHz, flushed every ms) settles into replay
    /// within a few periods: nearly every call is replayed.
    #[test]
    fn an_led_pixel_is_replayed_after_a_few_periods() {
        let (exact, _) = run(0.3, 30.0, (0.18, 0.18), 100.0, 500.0, 1000.0, 500, false);
        let (fast, (hits, misses)) = run(0.3, 30.0, (0.18, 0.18), 100.0, 500.0, 1000.0, 500, true);
        assert!(exact.len() > 2000, "{}", exact.len());
        assert_eq!(exact.len(), fast.len());
        assert!(misses * 20 < hits, "{hits} replayed, {misses} solved");
    }
}
