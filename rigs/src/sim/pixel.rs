//! One DVS pixel, solved in closed form between input changes.
//!
//! The photoreceptor is a first-order low-pass on log intensity, `τ·dL/dt = u − L`, whose
//! bandwidth grows with brightness (`f_c = min(f_max, f_ref · I / I_ref)`, `τ = 1/(2π f_c)`).
//! With the input `u = ln(I + ε)` held between changes, `L(t) = u + (L₀ − u)·e^{−(t−t₀)/τ}`,
//! so the instant `L` crosses `ref ± C` is exact: `t = t₀ + τ·ln((u − L₀)/(u − level))`.
//! An event sets `ref` to the crossing level and holds the pixel in reset for the refractory
//! period; at release `ref` takes the current `L` (what changed meanwhile is lost, as in a
//! real pixel). Event times therefore fall between simulation steps, not on them.

/// Per-array pixel parameters (defaults: a DVS128 under good light with fast biases).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelParams {
    /// Mean ON threshold, log units.
    pub c_on: f64,
    /// Mean OFF threshold, log units.
    pub c_off: f64,
    /// Per-pixel 1σ threshold mismatch, log units.
    pub c_sigma: f64,
    /// Refractory period, µs.
    pub refractory_us: f64,
    /// Photoreceptor cut-off at intensity 1 (the scene's nominal white), Hz.
    pub cutoff_hz_at_unit: f64,
    /// Largest cut-off, Hz (about 3 kHz for a DVS128 in bright light).
    pub cutoff_hz_max: f64,
    /// Dark offset ε added before the log, in the scene's intensity units.
    pub dark_offset: f64,
    /// Background-activity noise, events per pixel per second.
    pub noise_hz: f64,
    /// Fraction of noise events that are ON.
    pub noise_on_fraction: f64,
    /// 1σ Gaussian timestamp jitter, µs (timestamps are then rounded to 1 µs).
    pub jitter_us: f64,
    /// Largest event rate the sensor's bus delivers, events/s (`None`: unlimited). Events
    /// beyond it queue and leave late, as on a saturated AER bus.
    pub bus_limit_hz: Option<f64>,
}

impl Default for PixelParams {
    fn default() -> Self {
        PixelParams {
            c_on: 0.18,
            c_off: 0.18,
            c_sigma: 0.03,
            refractory_us: 100.0,
            cutoff_hz_at_unit: 2000.0,
            cutoff_hz_max: 3000.0,
            dark_offset: 0.02,
            noise_hz: 0.1,
            noise_on_fraction: 0.5,
            jitter_us: 1.0,
            bus_limit_hz: None,
        }
    }
}

impl PixelParams {
    /// Checks the values; the message names the parameter.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |v: f64, n: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{n} must be positive, got {v}"))
            }
        };
        let nonneg = |v: f64, n: &str| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(format!("{n} must be zero or positive, got {v}"))
            }
        };
        pos(self.c_on, "c_on")?;
        pos(self.c_off, "c_off")?;
        nonneg(self.c_sigma, "c_sigma")?;
        nonneg(self.refractory_us, "refractory_us")?;
        pos(self.cutoff_hz_at_unit, "cutoff_hz_at_unit")?;
        pos(self.cutoff_hz_max, "cutoff_hz_max")?;
        pos(self.dark_offset, "dark_offset")?;
        nonneg(self.noise_hz, "noise_hz")?;
        nonneg(self.jitter_us, "jitter_us")?;
        // Upper bounds keep the event count and the run time bounded: a real DVS's background
        // rate is about 0.1 Hz per pixel.
        for (v, n, max) in [
            (self.noise_hz, "noise_hz", 1_000.0),
            (self.jitter_us, "jitter_us", 1e6),
            (self.refractory_us, "refractory_us", 1e7),
            (self.cutoff_hz_max, "cutoff_hz_max", 1e7),
            (self.cutoff_hz_at_unit, "cutoff_hz_at_unit", 1e7),
        ] {
            if v > max {
                return Err(format!("{n} must be at most {max}, got {v}"));
            }
        }
        if !(0.0..=1.0).contains(&self.noise_on_fraction) {
            return Err("noise_on_fraction must lie in [0, 1]".into());
        }
        if let Some(b) = self.bus_limit_hz {
            pos(b, "bus_limit_hz")?;
            if b > 1e9 {
                return Err(format!("bus_limit_hz must be at most 1e9, got {b}"));
            }
        }
        Ok(())
    }

    /// The time constant for linear intensity `i`, µs.
    #[inline]
    pub fn tau_us(&self, i: f64) -> f64 {
        let fc = (self.cutoff_hz_at_unit * i.max(0.0)).clamp(1.0, self.cutoff_hz_max);
        1e6 / (2.0 * std::f64::consts::PI * fc)
    }
}

/// The transcendental functions a pixel is solved with, and how its events follow each other.
pub trait Kernel {
    /// Whether [`Pixel::advance_with`] finds an input's later events by the recurrence of
    /// [`Pixel::advance_recurrent`] (else each by [`Pixel::advance_literal`]'s steps).
    const RECURRENT: bool = false;
    /// `e^x`.
    fn exp(x: f64) -> f64;
    /// `ln x`.
    fn ln(x: f64) -> f64;
}

/// `libm`'s `exp` and `log`: the exact solver, the reference.
#[derive(Clone, Copy, Debug)]
pub struct Libm;

impl Kernel for Libm {
    #[inline]
    fn exp(x: f64) -> f64 {
        libm::exp(x)
    }
    #[inline]
    fn ln(x: f64) -> f64 {
        libm::log(x)
    }
}

/// [`super::fastmath`]'s division-free `exp` and `ln` (within a few ulp of [`Libm`]'s).
#[derive(Clone, Copy, Debug)]
pub struct Fast;

impl Kernel for Fast {
    const RECURRENT: bool = true;
    #[inline]
    fn exp(x: f64) -> f64 {
        super::fastmath::exp(x)
    }
    #[inline]
    fn ln(x: f64) -> f64 {
        super::fastmath::ln(x)
    }
}

/// What one [`Pixel::step`] did.
enum Step {
    /// A release from the refractory period, or an event at once: more may follow.
    Went,
    /// An event at a crossing of a level, rising or falling.
    Crossed { rising: bool },
    /// Relaxed to the call's end: no event before it.
    Done,
}

/// The state of one pixel (one cache line: the sensor reaches its pixels in scattered order).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(align(64))]
pub struct Pixel {
    /// Filtered log intensity at `t_us`.
    pub l: f64,
    /// Log input held since `t_us`.
    pub u: f64,
    /// Time constant for the current input, µs.
    pub tau_us: f64,
    /// Time of this state, µs.
    pub t_us: f64,
    /// Reference level of the change detector.
    pub reference: f64,
    /// End of the current refractory period, µs.
    pub refractory_until_us: f64,
    /// This pixel's ON threshold.
    pub c_on: f64,
    /// This pixel's OFF threshold.
    pub c_off: f64,
}

impl Pixel {
    /// A pixel at rest at log input `u` from time `t_us`.
    pub fn at_rest(u: f64, tau_us: f64, t_us: f64, c_on: f64, c_off: f64) -> Self {
        Pixel {
            l: u,
            u,
            tau_us,
            t_us,
            reference: u,
            refractory_until_us: f64::NEG_INFINITY,
            c_on,
            c_off,
        }
    }

    /// Whether the pixel cannot fire again before its input changes: it is out of its
    /// refractory period and its input lies strictly inside the band `ref − C_off .. ref + C_on`
    /// (the filtered level moves monotonically towards the input, so it can reach neither
    /// level). Such a pixel need not be advanced until its input changes.
    #[inline]
    pub fn settled(&self) -> bool {
        self.u < self.reference + self.c_on
            && self.u > self.reference - self.c_off
            && self.refractory_until_us <= self.t_us
    }

    #[inline]
    fn relax<K: Kernel>(&mut self, to_us: f64) {
        let dt = to_us - self.t_us;
        if dt > 0.0 {
            self.l = self.u + (self.l - self.u) * K::exp(-dt / self.tau_us);
            self.t_us = to_us;
        }
    }

    /// Advances to `to_us` under the held input, calling `fire(t_us, on)` for each event.
    #[inline]
    pub fn advance(&mut self, to_us: f64, refractory_us: f64, fire: impl FnMut(f64, bool)) {
        self.advance_with::<Libm>(to_us, refractory_us, fire);
    }

    /// [`Pixel::advance`] with the functions of `K`: [`Pixel::advance_recurrent`] if
    /// `K::RECURRENT`, else [`Pixel::advance_literal`].
    #[inline]
    pub fn advance_with<K: Kernel>(
        &mut self,
        to_us: f64,
        refractory_us: f64,
        fire: impl FnMut(f64, bool),
    ) {
        if K::RECURRENT {
            self.advance_recurrent::<K>(to_us, refractory_us, fire);
        } else {
            self.advance_literal::<K>(to_us, refractory_us, fire);
        }
    }

    /// The pixel model step by step: release from the refractory period (one `exp`), the time
    /// to the next level (one `ln`), fire, and again. The reference solver.
    #[inline]
    pub fn advance_literal<K: Kernel>(
        &mut self,
        to_us: f64,
        refractory_us: f64,
        mut fire: impl FnMut(f64, bool),
    ) {
        while self.t_us < to_us {
            if let Step::Done = self.step::<K>(to_us, refractory_us, &mut fire) {
                break;
            }
        }
    }

    /// [`Pixel::advance_literal`], but the events after the first of a call follow by a
    /// recurrence. After an event at level `L` (rising; falling mirrors it) the distance to the
    /// input is `b = u − L`. At release, `R` later, it is `a = b·D` with `D = e^{−R/τ}` (one
    /// `exp` a call, not one an event); the reference is `u − a`, the next level `u − a + C`,
    /// so the next distance is `b' = a − C`, reached (if `b' > 0`) `τ·ln(a/b')` after the
    /// release. The distances depend only on each other, not on the times, so the `ln` of
    /// successive events no longer wait on one another. The same events as the literal
    /// solver but for rounding (the property test bounds it).
    #[inline]
    pub fn advance_recurrent<K: Kernel>(
        &mut self,
        to_us: f64,
        refractory_us: f64,
        mut fire: impl FnMut(f64, bool),
    ) {
        while self.t_us < to_us {
            match self.step::<K>(to_us, refractory_us, &mut fire) {
                Step::Done => return,
                Step::Went => {}
                Step::Crossed { rising } => {
                    self.fire_on::<K>(to_us, refractory_us, rising, &mut fire);
                    return;
                }
            }
        }
    }

    /// One step of the pixel model towards `to_us`: a release from the refractory period, an
    /// event (at a crossing, or at once when the level lies behind), or the relaxation to
    /// `to_us` when no level is reached before it.
    #[inline(always)]
    fn step<K: Kernel>(
        &mut self,
        to_us: f64,
        refractory_us: f64,
        fire: &mut impl FnMut(f64, bool),
    ) -> Step {
        if self.refractory_until_us > self.t_us {
            let release = self.refractory_until_us.min(to_us);
            self.relax::<K>(release);
            if release >= self.refractory_until_us {
                self.reference = self.l;
            }
            return Step::Went;
        }
        let (rising, level) = if self.u > self.l {
            (true, self.reference + self.c_on)
        } else {
            (false, self.reference - self.c_off)
        };
        // Will L reach the level before settling at u?
        let reach = if rising {
            self.u > level && self.l < level
        } else {
            self.u < level && self.l > level
        };
        if !reach {
            if (rising && self.l >= level) || (!rising && self.l <= level) {
                // Already beyond the level (thresholds moved under it): fire now.
                let t = self.t_us;
                self.fire_at(t, level, rising, refractory_us, fire);
                return Step::Went;
            }
            self.relax::<K>(to_us);
            return Step::Done;
        }
        let dt = self.tau_us * K::ln((self.u - self.l) / (self.u - level));
        let t = self.t_us + dt.max(0.0);
        if t > to_us {
            self.relax::<K>(to_us);
            return Step::Done;
        }
        self.fire_at(t, level, rising, refractory_us, fire);
        Step::Crossed { rising }
    }

    /// The events after one just fired (the pixel at its level, refractory), up to `to_us`, by
    /// [`Pixel::advance_recurrent`]'s recurrence; leaves the pixel at `to_us`.
    #[inline]
    fn fire_on<K: Kernel>(
        &mut self,
        to_us: f64,
        refractory_us: f64,
        rising: bool,
        fire: &mut impl FnMut(f64, bool),
    ) {
        let (s, c) = if rising {
            (1.0, self.c_on)
        } else {
            (-1.0, self.c_off)
        };
        let (u, tau) = (self.u, self.tau_us);
        let mut decay = f64::NAN;
        let mut b = s * (u - self.l);
        loop {
            let release = self.refractory_until_us;
            if release >= to_us {
                // Still refractory at the call's end.
                self.relax::<K>(to_us);
                return;
            }
            if decay.is_nan() {
                decay = K::exp(-refractory_us / tau);
            }
            let a = b * decay;
            let next = a - c;
            if next > 0.0 {
                let t = release + (tau * K::ln(a / next)).max(0.0);
                if t <= to_us {
                    let level = (u - s * a) + s * c;
                    self.fire_at(t, level, rising, refractory_us, fire);
                    b = next;
                    continue;
                }
            }
            // Released, and no level reached before the call's end.
            self.l = u - s * a;
            self.reference = self.l;
            self.t_us = release;
            self.relax::<K>(to_us);
            return;
        }
    }

    #[inline]
    fn fire_at(
        &mut self,
        t: f64,
        level: f64,
        on: bool,
        refractory_us: f64,
        fire: &mut impl FnMut(f64, bool),
    ) {
        self.l = level;
        self.t_us = t;
        self.reference = level;
        self.refractory_until_us = t + refractory_us;
        fire(t, on);
    }

    /// [`Pixel::set_input_with`] for a pixel that cannot fire: settled, its filtered level
    /// inside the band too, and the new input `u` inside it (no level can be reached before or
    /// after the change). Then `set_input_with` only relaxes the level to `t_us`, which this
    /// does with the same operations, without the event loop; otherwise it changes nothing and
    /// returns `false`.
    #[inline]
    pub fn hold_settled_with<K: Kernel>(&mut self, t_us: f64, u: f64, tau_us: f64) -> bool {
        let (hi, lo) = (self.reference + self.c_on, self.reference - self.c_off);
        let quiet = self.settled() && self.l < hi && self.l > lo && u < hi && u > lo;
        if quiet {
            self.relax::<K>(t_us);
            self.u = u;
            self.tau_us = tau_us;
        }
        quiet
    }

    /// Advances to `t_us`, then holds the new input `u` with time constant `tau_us`.
    #[inline]
    pub fn set_input(
        &mut self,
        t_us: f64,
        u: f64,
        tau_us: f64,
        refractory_us: f64,
        fire: impl FnMut(f64, bool),
    ) {
        self.set_input_with::<Libm>(t_us, u, tau_us, refractory_us, fire);
    }

    /// [`Pixel::set_input`] with the functions of `K`.
    #[inline]
    pub fn set_input_with<K: Kernel>(
        &mut self,
        t_us: f64,
        u: f64,
        tau_us: f64,
        refractory_us: f64,
        fire: impl FnMut(f64, bool),
    ) {
        self.advance_with::<K>(t_us, refractory_us, fire);
        self.u = u;
        self.tau_us = tau_us;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn events_of_step(contrast: f64, c: f64, refr: f64) -> Vec<(f64, bool)> {
        let mut p = Pixel::at_rest(0.0, 50.0, 0.0, c, c);
        let mut ev = Vec::new();
        p.set_input(0.0, contrast, 50.0, refr, |t, on| ev.push((t, on)));
        p.advance(10_000.0, refr, |t, on| ev.push((t, on)));
        ev
    }

    #[test]
    fn a_step_gives_floor_of_contrast_over_threshold_events_at_exact_times() {
        let ev = events_of_step(0.99, 0.2, 0.0);
        // Levels 0.2, 0.4, 0.6, 0.8 are crossed; 1.0 lies beyond the input.
        assert_eq!(ev.len(), 4);
        for (k, &(t, on)) in ev.iter().enumerate() {
            let level = 0.2 * (k + 1) as f64;
            let want = 50.0 * ((0.99_f64 - 0.0) / (0.99 - level)).ln();
            assert!(on);
            assert!((t - want).abs() < 1e-9, "{t} vs {want}");
        }
        // Down again: OFF events.
        let mut p = Pixel::at_rest(0.99, 50.0, 0.0, 0.2, 0.2);
        let mut n = 0;
        p.set_input(0.0, 0.0, 50.0, 0.0, |_, _| {});
        p.advance(1e4, 0.0, |_, on| {
            assert!(!on);
            n += 1
        });
        assert_eq!(n, 4);
    }

    #[test]
    fn refractory_period_suppresses_and_resets() {
        // With a refractory period longer than the whole rise, only one event fires, and the
        // reference then sits at the settled level: no more events.
        let ev = events_of_step(1.0, 0.2, 1000.0);
        assert_eq!(ev.len(), 1);
        let ev = events_of_step(1.0, 0.2, 5.0);
        assert!(ev.len() >= 2 && ev.len() <= 4, "{ev:?}");
        for w in ev.windows(2) {
            assert!(w[1].0 - w[0].0 >= 5.0 - 1e-9);
        }
    }

    #[test]
    fn below_threshold_nothing_fires() {
        assert!(events_of_step(0.19, 0.2, 0.0).is_empty());
        let mut p = Pixel::at_rest(0.0, 50.0, 0.0, 0.2, 0.2);
        p.set_input(0.0, 0.19, 50.0, 0.0, |_, _| panic!("no event"));
        p.advance(1e5, 0.0, |_, _| panic!("no event"));
        assert!(p.settled());
    }

    /// A pixel under a square wave between `lo` and `hi` (log inputs), edges every `half_us`,
    /// solved with `K`: its events.
    fn square_wave<K: Kernel>(
        lo: f64,
        hi: f64,
        tau: (f64, f64),
        c: (f64, f64),
        refractory_us: f64,
        half_us: f64,
    ) -> Vec<(f64, bool)> {
        let mut p = Pixel::at_rest(lo, tau.0, 0.0, c.0, c.1);
        let mut ev = Vec::new();
        for k in 0..40 {
            let (u, t) = if k % 2 == 0 { (hi, tau.1) } else { (lo, tau.0) };
            p.set_input_with::<K>(k as f64 * half_us, u, t, refractory_us, |t, on| {
                ev.push((t, on))
            });
        }
        p.advance_with::<K>(40.0 * half_us, refractory_us, |t, on| ev.push((t, on)));
        ev
    }

    /// `libm`'s functions with the recurrent solver: to test the recurrence apart from the
    /// fast functions.
    struct LibmRecurrent;

    impl Kernel for LibmRecurrent {
        const RECURRENT: bool = true;
        fn exp(x: f64) -> f64 {
            libm::exp(x)
        }
        fn ln(x: f64) -> f64 {
            libm::log(x)
        }
    }

    proptest::proptest! {
        /// The shortcut for a pixel that cannot fire leaves the state `set_input` leaves, and is
        /// taken whenever the input stays inside the band of a settled pixel.
        #[test]
        fn the_settled_shortcut_is_set_input(
            l in -0.3f64..0.3,
            u0 in -0.3f64..0.3,
            u1 in -0.5f64..0.5,
            dt in 0.0f64..3000.0,
            refractory_left in proptest::sample::select(vec![0.0, 50.0]),
        ) {
            let mut p = Pixel::at_rest(u0, 80.0, 1000.0, 0.2, 0.25);
            p.l = l;
            p.refractory_until_us = 1000.0 + refractory_left;
            let (mut a, mut b) = (p, p);
            let mut events = 0;
            a.set_input(1000.0 + dt, u1, 120.0, 100.0, |_, _| events += 1);
            if b.hold_settled_with::<Libm>(1000.0 + dt, u1, 120.0) {
                proptest::prop_assert_eq!(events, 0);
                proptest::prop_assert_eq!(a, b);
            } else {
                proptest::prop_assert_eq!(b, p);
                let inside = |v: f64| v < u0 + 0.2 && v > u0 - 0.25;
                proptest::prop_assert!(
                    !(refractory_left == 0.0 && inside(l) && inside(u0) && inside(u1))
                );
            }
        }

        /// The fast solvers make the literal solver's events (count, polarities, order) at
        /// times within `0.01` µs:
        /// - the recurrence with `libm`'s functions differs by rounding only (its `e^{−R/τ}`
        ///   taken from `R`, not from the difference of two absolute times, and the distances
        ///   to the input carried from event to event);
        /// - the fast functions' few ulp move a time by about `1e-13` µs.
        ///
        /// A crossing near the input's asymptote, or an ulp of a reference taken at a release
        /// carried through later crossings, amplifies either (the largest measured over
        /// 200,000-250,000 cases: about `1e-3` µs; in some cases 2 % of the events move by
        /// over `1e-9`).
        #[test]
        fn the_fast_solvers_agree_with_the_literal_one(
            lo in -3.0f64..1.0,
            step in 0.05f64..5.0,
            tau_lo in 20.0f64..400.0,
            tau_hi in 20.0f64..400.0,
            c_on in 0.05f64..0.4,
            c_off in 0.05f64..0.4,
            refractory_us in proptest::sample::select(vec![0.0, 5.0, 100.0, 333.3]),
            half_us in proptest::sample::select(vec![250.0, 500.0, 777.7]),
        ) {
            let args = (lo, lo + step, (tau_lo, tau_hi), (c_on, c_off), refractory_us, half_us);
            let exact = square_wave::<Libm>(args.0, args.1, args.2, args.3, args.4, args.5);
            let recurrent =
                square_wave::<LibmRecurrent>(args.0, args.1, args.2, args.3, args.4, args.5);
            let fast = square_wave::<Fast>(args.0, args.1, args.2, args.3, args.4, args.5);
            for other in [&recurrent, &fast] {
                proptest::prop_assert_eq!(exact.len(), other.len());
                for (a, b) in exact.iter().zip(other) {
                    proptest::prop_assert_eq!(a.1, b.1);
                    proptest::prop_assert!((a.0 - b.0).abs() <= 1e-2, "{} vs {}", a.0, b.0);
                }
            }
        }
    }

    #[test]
    fn tau_follows_brightness() {
        let p = PixelParams::default();
        assert!((p.tau_us(1.0) - 1e6 / (2.0 * std::f64::consts::PI * 2000.0)).abs() < 1e-9);
        assert!((p.tau_us(100.0) - 1e6 / (2.0 * std::f64::consts::PI * 3000.0)).abs() < 1e-9);
        assert!(p.tau_us(0.1) > p.tau_us(1.0));
    }
}
