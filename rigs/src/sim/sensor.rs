//! A simulated DVS: an array of [`Pixel`]s over one camera model, with background-activity
//! noise, timestamp jitter, 1 µs quantisation and an optional bus limit.
//!
//! Scenes tell the sensor when a pixel's input changes ([`Sensor::set_intensity`]); pixels
//! whose input is constant are not touched unless they are still relaxing. [`Sensor::flush`]
//! brings every unsettled pixel up to a time, adds noise, sorts, and hands out the events whose
//! (jittered, quantised) timestamps are not later than that time.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::period::PeriodLog;
use super::pixel::{Fast, Kernel, Libm, Pixel, PixelParams};
use super::replay::Replay;
use crate::camera::CameraModel;
use crate::event::{Event, Polarity};

/// One simulated sensor.
pub struct Sensor {
    /// The camera model (for the scenes).
    pub model: CameraModel,
    /// Per-pixel viewing rays (`Z = 1`) in the camera frame, row-major.
    pub rays: Vec<[f64; 3]>,
    params: PixelParams,
    pixels: Vec<Pixel>,
    intensity: Vec<f32>,
    /// Per pixel, the intensity it saw before the current one, that intensity's log input and
    /// its time constant: a blinking LED alternates between two intensities, so this saves a
    /// `ln` and a division per edge.
    previous: Vec<(f32, f64, f64)>,
    active: Vec<u32>,
    is_active: Vec<bool>,
    rng: ChaCha8Rng,
    jitter: Option<Normal<f64>>,
    /// The jitter's own stream (one number an event: xoshiro256++ is a few times cheaper than
    /// ChaCha8), seeded from `rng`.
    jitter_rng: Xoshiro256PlusPlus,
    raw: Vec<(f64, u32, bool)>,
    pending: Vec<(i64, u32, bool)>,
    /// Scratch for sorting `pending`.
    sort_scratch: SortScratch,
    noise_next_us: f64,
    flushed_to_us: f64,
    bus_free_us: f64,
    last_out_us: i64,
    emitted: u64,
    /// Cached solves replayed under a periodic input (`None`: every call solved exactly).
    replay: Option<Replay>,
    /// Whether the replay is paused (the input is known not to repeat: calls solved exactly
    /// without looking up or filling the caches).
    replay_paused: bool,
    /// Whole periods recorded and replayed for the array (`None`: off).
    periods: Option<PeriodLog>,
    /// Whether pixels are solved with [`super::fastmath`]'s functions (else `libm`'s).
    fast_math: bool,
}

impl Sensor {
    /// A sensor looking at a uniform intensity `initial` from time `t0_us`, with its own
    /// random stream from `seed`.
    pub fn new(
        model: CameraModel,
        params: PixelParams,
        seed: u64,
        initial: f64,
        t0_us: f64,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = model.width as usize * model.height as usize;
        let mut rays = Vec::with_capacity(n);
        for y in 0..model.height {
            for x in 0..model.width {
                let r = model.ray(x as f64, y as f64);
                rays.push([r.x, r.y, r.z]);
            }
        }
        let mismatch = Normal::new(0.0, params.c_sigma.max(1e-12)).ok();
        let u = libm::log(initial + params.dark_offset);
        let tau = params.tau_us(initial);
        let mut threshold = |c: f64| {
            let d = mismatch.map_or(0.0, |m| m.sample(&mut rng));
            (c + d).max(0.2 * c)
        };
        let pixels = (0..n)
            .map(|_| {
                let (on, off) = (threshold(params.c_on), threshold(params.c_off));
                Pixel::at_rest(u, tau, t0_us, on, off)
            })
            .collect();
        let jitter = (params.jitter_us > 0.0)
            .then(|| Normal::new(0.0, params.jitter_us).ok())
            .flatten();
        let jitter_rng = Xoshiro256PlusPlus::seed_from_u64(rng.random());
        let mut s = Sensor {
            model,
            rays,
            params,
            pixels,
            intensity: vec![initial as f32; n],
            previous: vec![(f32::NAN, 0.0, 0.0); n],
            active: Vec::new(),
            is_active: vec![false; n],
            rng,
            jitter,
            jitter_rng,
            raw: Vec::new(),
            pending: Vec::new(),
            sort_scratch: Default::default(),
            noise_next_us: t0_us,
            flushed_to_us: t0_us,
            bus_free_us: f64::NEG_INFINITY,
            last_out_us: i64::MIN,
            emitted: 0,
            replay: None,
            replay_paused: false,
            periods: None,
            fast_math: false,
        };
        s.noise_next_us = t0_us + s.noise_gap_us();
        s
    }

    /// The pixel parameters.
    pub fn params(&self) -> &PixelParams {
        &self.params
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.pixels.len()
    }

    /// Whether the array is empty (never, for a valid model).
    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// Events handed out so far.
    pub fn emitted(&self) -> u64 {
        self.emitted
    }

    /// Replays each pixel's cached solve of the same phase of `period_us` when its state
    /// matches it (see [`super::replay`]): for inputs periodic with `period_us`, such as an LED
    /// board held still. `None` (the default) solves every call exactly. The events agree with
    /// the exact solver's within the bound the module states.
    pub fn set_replay_period(&mut self, period_us: Option<f64>) {
        self.replay = period_us
            .filter(|p| p.is_finite() && *p > 0.0)
            .map(|p| Replay::new(self.pixels.len(), p));
    }

    /// Pauses the replay (`true`) while the input is known not to repeat, such as while the
    /// board moves, or resumes it. Only the speed changes: a cached solve is replayed only
    /// when the pixel's state matches it. Pausing also stops recording whole periods.
    pub fn pause_replay(&mut self, paused: bool) {
        self.replay_paused = paused;
        if paused && let Some(log) = self.periods.as_mut() {
            debug_assert!(!log.replaying(), "end the period replay first");
            if log.recording() {
                log.stop();
            }
        }
    }

    /// Records whole periods of [`Sensor::set_replay_period`]'s period and lets the scene
    /// replay them for the whole array (the `period` module): call [`Sensor::period_boundary`]
    /// at each of the period's boundaries while the input is periodic. Off without a replay
    /// period.
    pub fn set_period_replay(&mut self, on: bool) {
        self.periods = match (&self.replay, on) {
            (Some(r), true) => Some(PeriodLog::new(self.pixels.len(), r.period_us())),
            _ => None,
        };
    }

    /// A boundary of the input's period at `t_us` (all calls before it made, its flush done,
    /// none of its own calls yet), while the input is periodic: returns whether nearly all the
    /// pixels the period that ended here touched ended it in the state they began it in (the
    /// period is then a template). If so, the scene may call [`Sensor::replay_period`] now,
    /// instead of making the next period's calls.
    pub fn period_boundary(&mut self, t_us: f64) -> bool {
        match self.periods.as_mut() {
            Some(log) if !self.replay_paused => log.boundary(t_us, &self.pixels),
            _ => false,
        }
    }

    /// The period from the boundary `t_us` repeats the last one that repeated: its flushes hand
    /// out that period's events, shifted, and the scene makes no calls until
    /// [`Sensor::end_period_replay`]. The first call must follow a
    /// [`Sensor::period_boundary`] at `t_us` that returned `true`.
    pub fn replay_period(&mut self, t_us: f64) {
        let Some(log) = self.periods.as_mut() else {
            return;
        };
        if log.replay_period(t_us) {
            // The converged pixels' events come from the template: off the list of pixels
            // the flushes advance.
            let mut i = 0;
            while i < self.active.len() {
                let idx = self.active[i];
                if log.converged(idx as usize) {
                    log.parked.push(idx);
                    self.active.swap_remove(i);
                } else {
                    i += 1;
                }
            }
        }
    }

    /// Periods replayed so far ([`Sensor::replay_period`]).
    pub fn periods_replayed(&self) -> u64 {
        self.periods.as_ref().map_or(0, |log| log.periods_replayed)
    }

    /// Ends a period replay at the boundary `t_us`: the pixels take the state the replayed
    /// periods end in.
    pub fn end_period_replay(&mut self, t_us: f64) {
        if let Some(log) = self.periods.as_mut()
            && log.replaying()
        {
            log.end_replay(t_us, &mut self.pixels);
            self.active.append(&mut log.parked);
        }
    }

    /// Solves the pixels with [`super::fastmath`]'s division-free `exp` and `ln` (`true`) or
    /// `libm`'s (`false`, the default, the reference). The fast functions lie within a few ulp
    /// of `libm`'s, so event times move by about `1e-13` µs: an event's microsecond changes
    /// only when its time falls that close to a rounding boundary. Set it before
    /// [`Sensor::reset_intensity`], which takes the log input with the chosen function.
    pub fn set_fast_math(&mut self, fast: bool) {
        self.fast_math = fast;
    }

    /// Pixel calls replayed and solved exactly so far (`None` without replay).
    pub fn replay_counts(&self) -> Option<(u64, u64)> {
        self.replay.as_ref().map(Replay::counts)
    }

    /// The intensity pixel `index` currently sees.
    pub fn intensity(&self, index: usize) -> f64 {
        self.intensity[index] as f64
    }

    fn noise_gap_us(&mut self) -> f64 {
        let rate = self.params.noise_hz * self.pixels.len() as f64;
        if rate <= 0.0 {
            return f64::INFINITY;
        }
        let u: f64 = self.rng.random::<f64>();
        -libm::log(1.0 - u) / rate * 1e6
    }

    /// Puts pixel `index` at rest under intensity `value` at `t_us`, without events (the
    /// scene as the sensor first sees it).
    pub fn reset_intensity(&mut self, index: usize, value: f64, t_us: f64) {
        let v = value.max(0.0) as f32;
        self.intensity[index] = v;
        let x = v as f64 + self.params.dark_offset;
        let u = if self.fast_math {
            Fast::ln(x)
        } else {
            Libm::ln(x)
        };
        let p = &mut self.pixels[index];
        *p = Pixel::at_rest(u, self.params.tau_us(v as f64), t_us, p.c_on, p.c_off);
    }

    /// Pixel `index` sees linear intensity `value` from `t_us` on.
    #[inline]
    pub fn set_intensity(&mut self, index: usize, t_us: f64, value: f64) {
        if self.fast_math {
            self.set_intensity_with::<Fast>(index, t_us, value);
        } else {
            self.set_intensity_with::<Libm>(index, t_us, value);
        }
    }

    #[inline]
    fn set_intensity_with<K: Kernel>(&mut self, index: usize, t_us: f64, value: f64) {
        let v = value.max(0.0) as f32;
        if self.intensity[index] == v {
            return;
        }
        let (seen, seen_u, seen_tau) = self.previous[index];
        let (u, tau) = if seen == v {
            (seen_u, seen_tau)
        } else {
            (
                K::ln(v as f64 + self.params.dark_offset),
                self.params.tau_us(v as f64),
            )
        };
        let p = &self.pixels[index];
        if let Some(log) = self.periods.as_mut() {
            debug_assert!(!log.converged(index), "no calls of a replayed pixel");
            log.touch(index, p);
            log.record_call(t_us, index, v);
        }
        self.previous[index] = (self.intensity[index], p.u, p.tau_us);
        self.intensity[index] = v;
        let refr = self.params.refractory_us;
        let raw = &mut self.raw;
        let idx = index as u32;
        let p = &mut self.pixels[index];
        let replay = self.replay.as_mut().filter(|_| !self.replay_paused);
        // Without the replay (a moving board's texture), most calls change the input of a
        // pixel that cannot fire: the shortcut leaves it as the exact call would, settled.
        if replay.is_none() && p.hold_settled_with::<K>(t_us, u, tau) {
            return;
        }
        match replay {
            Some(r) => {
                r.advance_with::<K>(p, idx, t_us, refr, raw);
                p.u = u;
                p.tau_us = tau;
            }
            None => p.set_input_with::<K>(t_us, u, tau, refr, |t, on| raw.push((t, idx, on))),
        }
        if !self.raw.is_empty() {
            if let Some(log) = self.periods.as_mut() {
                log.record_events(&self.raw);
            }
            self.commit_raw();
        }
        // A settled pixel makes no event before its input changes again: flushes need not
        // advance it (its next input change relaxes it in one step).
        if !self.is_active[index] && !self.pixels[index].settled() {
            self.is_active[index] = true;
            self.active.push(idx);
        }
    }

    /// Brings every unsettled pixel to `t_us`, adds noise up to it, and passes the events with
    /// timestamps up to `t_us`, in time order, to `out` (as one slice).
    pub fn flush(&mut self, t_us: f64, out: &mut Vec<Event>) {
        out.clear();
        if t_us <= self.flushed_to_us {
            return;
        }
        // While a period is replayed the sensor makes the unconverged pixels' input changes
        // itself, and the converged ones' events come from the template (see `super::period`).
        let mut log = self.periods.take();
        let replayed = log.as_mut().and_then(|log| log.replayed_flush(t_us));
        if let Some(f) = &replayed {
            for &(t, idx, v) in f.calls {
                self.set_intensity(idx as usize, f.start_us + t, v as f64);
            }
            self.commit(f.call_events.iter().copied(), f.start_us);
        }
        if self.fast_math {
            self.advance_active::<Fast>(t_us);
        } else {
            self.advance_active::<Libm>(t_us);
        }
        match replayed {
            Some(f) => self
                .raw
                .extend(f.flush_events.iter().map(|e| (e.0 + f.start_us, e.1, e.2))),
            None => {
                if let Some(log) = log.as_mut() {
                    log.record_flush(t_us, &self.raw);
                }
            }
        }
        self.periods = log;
        while self.noise_next_us <= t_us {
            let t = self.noise_next_us;
            let idx = self.rng.random_range(0..self.pixels.len()) as u32;
            let on = self.rng.random::<f64>() < self.params.noise_on_fraction;
            self.raw.push((t, idx, on));
            self.noise_next_us = t + self.noise_gap_us();
        }
        self.commit_raw();
        sort_by_time(&mut self.pending, &mut self.sort_scratch);
        let limit = t_us.floor() as i64;
        let split = self.pending.partition_point(|e| e.0 <= limit);
        let w = self.model.width as u32;
        out.reserve(split);
        for &(t, idx, on) in &self.pending[..split] {
            let t = match self.params.bus_limit_hz {
                Some(b) => {
                    let t = (t as f64).max(self.bus_free_us);
                    self.bus_free_us = t + 1e6 / b;
                    t.round() as i64
                }
                None => t,
            };
            // Jitter near a flush boundary must not make the stream go backwards.
            let t = t.max(self.last_out_us);
            self.last_out_us = t;
            out.push(Event::new(
                t,
                (idx % w) as u16,
                (idx / w) as u16,
                Polarity::from_on(on),
            ));
        }
        self.pending.drain(..split);
        self.emitted += out.len() as u64;
        self.flushed_to_us = t_us;
    }

    /// Brings every unsettled pixel to `t_us`, dropping the settled ones from the list.
    fn advance_active<K: Kernel>(&mut self, t_us: f64) {
        let refr = self.params.refractory_us;
        let mut replay = self.replay.as_mut().filter(|_| !self.replay_paused);
        let mut i = 0;
        while i < self.active.len() {
            let idx = self.active[i] as usize;
            let raw = &mut self.raw;
            let p = &mut self.pixels[idx];
            if let Some(log) = self.periods.as_mut() {
                log.touch(idx, p);
            }
            match replay.as_deref_mut() {
                Some(r) => r.advance_with::<K>(p, idx as u32, t_us, refr, raw),
                None => p.advance_with::<K>(t_us, refr, |t, on| raw.push((t, idx as u32, on))),
            }
            if p.settled() {
                self.is_active[idx] = false;
                self.active.swap_remove(i);
            } else {
                i += 1;
            }
        }
    }

    /// Jitters and quantises the raw events into the pending list.
    fn commit_raw(&mut self) {
        let raw = std::mem::take(&mut self.raw);
        self.commit(raw.iter().copied(), 0.0);
        self.raw = raw;
        self.raw.clear();
    }

    /// Jitters and quantises `events`, their times shifted by `shift_us`, into the pending
    /// list.
    #[inline]
    fn commit(&mut self, events: impl Iterator<Item = (f64, u32, bool)>, shift_us: f64) {
        for (t, idx, on) in events {
            let j = match self.jitter {
                Some(j) => j.sample(&mut self.jitter_rng),
                None => 0.0,
            };
            self.pending.push((round_i64((t + shift_us) + j), idx, on));
        }
    }
}

/// `x.round() as i64` (half away from zero, saturating, NaN to 0) without the software
/// `round` a baseline x86-64 calls, and without branches (a jittered time rounds up or down at
/// random): truncation and the exact fractional part.
#[inline]
fn round_i64(x: f64) -> i64 {
    let t = x as i64;
    // Exact: below 2⁵² the fraction is representable, above it `x` is whole (`f` is 0).
    let f = x - t as f64;
    t.saturating_add((f >= 0.5) as i64)
        .saturating_sub((f <= -0.5) as i64)
}

/// [`sort_by_time`]'s buffers: the histogram, the events in time order.
type SortScratch = (Vec<u32>, Vec<(i64, u32, bool)>);

/// The longest span of times, µs, [`sort_by_time`] sorts in one counting pass (a flush's
/// millisecond and its jitter need about 1,010).
const COUNTING_SPAN_US: u64 = 1 << 14;

/// Sorts `events` by time, stably (events of one microsecond stay in the order the sensor made
/// them, as a DVS's arbiter hands out events of one timestamp in some order of its own), with
/// `scratch` as the buffers: times spanning less than [`COUNTING_SPAN_US`] (a flush's) by one
/// counting pass on the microsecond, several times cheaper than a comparison sort on the
/// thousands of events a flush sorts; longer spans (a jitter of milliseconds) by the standard
/// library's stable sort.
fn sort_by_time(events: &mut Vec<(i64, u32, bool)>, scratch: &mut SortScratch) {
    if events.len() < 64 {
        events.sort_by_key(|e| e.0);
        return;
    }
    let (mut t_min, mut t_max) = (i64::MAX, i64::MIN);
    for e in events.iter() {
        t_min = t_min.min(e.0);
        t_max = t_max.max(e.0);
    }
    let span = t_max.abs_diff(t_min);
    if span >= COUNTING_SPAN_US {
        events.sort_by_key(|e| e.0);
        return;
    }
    let (counts, sorted) = scratch;
    counts.clear();
    counts.resize(span as usize + 2, 0);
    for e in events.iter() {
        counts[(e.0 - t_min) as usize + 1] += 1;
    }
    let mut sum = 0;
    for c in counts.iter_mut() {
        sum += *c;
        *c = sum;
    }
    sorted.clear();
    sorted.resize(events.len(), (0, 0, false));
    for &e in events.iter() {
        let slot = &mut counts[(e.0 - t_min) as usize];
        sorted[*slot as usize] = e;
        *slot += 1;
    }
    std::mem::swap(events, sorted);
}

#[cfg(test)]
mod tests {
    use super::{PixelParams, Sensor};
    use super::{round_i64, sort_by_time};
    use crate::camera::CameraModel;
    use crate::event::Event;
    use proptest::prelude::*;

    /// A 16 x 16 sensor whose 40 first pixels see a 1 kHz square wave of different heights
    /// (with noise and jitter), flushed every ms; its events and replay counts.
    fn blinking(period: Option<f64>) -> (Vec<Event>, Option<(u64, u64)>) {
        let params = PixelParams {
            noise_hz: 50.0,
            ..PixelParams::default()
        };
        let mut s = Sensor::new(CameraModel::ideal(16, 16, 20.0), params, 9, 0.3, 0.0);
        s.set_replay_period(period);
        let (mut all, mut out) = (Vec::new(), Vec::new());
        for k in 0..400 {
            let t = k as f64 * 500.0;
            if k % 2 == 0 && k > 0 {
                s.flush(t, &mut out);
                all.extend_from_slice(&out);
            }
            for i in 0..40 {
                let v = if k % 2 == 0 { 0.5 + i as f64 } else { 0.3 };
                s.set_intensity(i, t, v);
            }
        }
        s.flush(200_000.0, &mut out);
        all.extend_from_slice(&out);
        (all, s.replay_counts())
    }

    /// The sensor with replay hands out the exact sensor's events (pixels, noise, jitter, the
    /// flush list's order), and replays most calls.
    #[test]
    fn a_replaying_sensor_emits_the_exact_sensors_events() {
        let (exact, none) = blinking(None);
        let (fast, counts) = blinking(Some(1000.0));
        assert_eq!(none, None);
        assert!(exact.len() > 10_000, "{}", exact.len());
        assert_eq!(exact, fast);
        let (hits, misses) = counts.expect("replay on");
        assert!(hits > 10 * misses, "{hits} replayed, {misses} solved");
    }

    proptest! {
        /// The fast rounding is `f64::round` then `as i64`, also at halves and odd values.
        #[test]
        fn the_fast_round_is_the_librarys(
            x in prop_oneof![
                -1e7f64..1e7,
                (-20_000_000i64..20_000_000).prop_map(|k| k as f64 * 0.5),
                any::<f64>(),
                prop::sample::select(vec![
                    0.49999999999999994, -0.49999999999999994, 4503599627370495.5,
                    -4503599627370495.5, 9.3e18, -9.3e18, f64::INFINITY, f64::NEG_INFINITY,
                    f64::NAN, -0.0,
                ]),
            ],
        ) {
            prop_assert_eq!(round_i64(x), x.round() as i64, "{}", x);
        }

        /// Both ways of the sort (counting, the standard library's) are a plain stable sort by
        /// time.
        #[test]
        fn the_sort_is_a_plain_stable_sort_by_time(
            base in -1_000_000_000i64..1_000_000_000,
            spans in prop::sample::select(vec![10i64, 3_000, 1 << 14, (1 << 14) + 1, 1 << 20, 1 << 40]),
            raw in proptest::collection::vec((0i64..1 << 40, 0u32..90_000, any::<bool>()), 0..3000),
        ) {
            let mut events: Vec<(i64, u32, bool)> =
                raw.iter().map(|&(t, i, on)| (base + t % spans, i, on)).collect();
            let mut want = events.clone();
            want.sort_by_key(|e| e.0);
            sort_by_time(&mut events, &mut Default::default());
            prop_assert_eq!(events, want);
        }
    }
}
