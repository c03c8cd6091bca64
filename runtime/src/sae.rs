//! Surfaces of Active Events and the sub-pixel disparity of section V-C (eqs. 5-7).
//!
//! Each camera keeps, per polarity and rectified pixel, the time of its last event (eq. 5).
//! The disparity of a matched tracker pair is the shift that best matches the left and right
//! *shifted* SAEs (eq. 7: `max(Sigma - t_now + Delta T, 0)`, so only the last `Delta T` count,
//! the most recent most) over a window around the left tracker (eq. 6), evaluated in 1 px
//! steps, then in 0.1 px steps around the best, with the right SAE linearly interpolated along
//! the row. With disparity `d = u_left - u_right`, the right surface is read at `u - d`.
//!
//! Where eq. 6 maximises the raw product of the two surfaces, evade minimises their sum of
//! squared differences: on the SAE's time ramps the product prefers shifts towards the most
//! recent events and locks to whole pixels (a test shows 7.6 px measured as 8), while the
//! squared difference is minimal at the true shift. The sub-pixel information is in the
//! event times: a moving outline crosses each pixel at a time that encodes where it is.

use crate::config::DisparityConfig;

/// One camera's SAE on the rectified pixel grid.
#[derive(Clone, Debug)]
pub struct Sae {
    width: usize,
    height: usize,
    /// `[polarity][pixel]`, µs; `i64::MIN` for never.
    t: [Vec<i64>; 2],
}

impl Sae {
    /// An empty surface.
    pub fn new(width: u16, height: u16) -> Self {
        let n = width as usize * height as usize;
        Sae {
            width: width as usize,
            height: height as usize,
            t: [vec![i64::MIN; n], vec![i64::MIN; n]],
        }
    }

    /// Eq. 5 for an event at rectified `(u, v)` (rounded to the pixel grid).
    #[inline]
    pub fn push(&mut self, u: f32, v: f32, on: bool, t_us: i64) {
        // Rounding by truncation of `u + 0.5`, valid (and cheaper than `round`) for u >= -0.5.
        if u >= -0.5 && v >= -0.5 {
            let (x, y) = ((u + 0.5) as usize, (v + 0.5) as usize);
            if x < self.width && y < self.height {
                self.t[on as usize][y * self.width + x] = t_us;
            }
        }
    }

    /// Eq. 7 at integer pixel `(x, y)`.
    #[inline]
    fn shifted(&self, p: usize, x: i64, y: i64, now: i64, dt: f64) -> f64 {
        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
            return 0.0;
        }
        let t = self.t[p][y as usize * self.width + x as usize];
        if t == i64::MIN {
            return 0.0;
        }
        ((t - now) as f64 + dt).max(0.0)
    }

    /// Eq. 7 at sub-pixel column `x` (linear interpolation along the row).
    #[inline]
    fn shifted_at(&self, p: usize, x: f64, y: i64, now: i64, dt: f64) -> f64 {
        let x0 = x.floor();
        let w = x - x0;
        let a = self.shifted(p, x0 as i64, y, now, dt);
        let b = self.shifted(p, x0 as i64 + 1, y, now, dt);
        a + w * (b - a)
    }
}

/// A sub-pixel stereo measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refined {
    /// Centre of mass of the left window's events of the last `centroid_dt_us`, rectified px.
    pub u: f64,
    /// Its row.
    pub v: f64,
    /// Disparity, px.
    pub d: f64,
    /// The matching score at the best shift (negative SSD, for diagnostics).
    pub peak: f64,
}

fn correlation(
    left: &Sae,
    right: &Sae,
    win: (i64, i64, i64, i64),
    d: f64,
    now: i64,
    dt: f64,
) -> f64 {
    let (x0, x1, y0, y1) = win;
    // Negative sum of squared differences: a proper matching score. The raw product of
    // eq. 6 is not translation invariant on the SAE's time ramps (it prefers shifts towards
    // the most recent events) and locks to whole pixels.
    let mut s = 0.0;
    for p in 0..2 {
        for y in y0..=y1 {
            for x in x0..=x1 {
                let l = left.shifted(p, x, y, now, dt);
                let r = right.shifted_at(p, x as f64 - d, y, now, dt);
                s -= (l - r) * (l - r);
            }
        }
    }
    s
}

const MAX_SIDE: usize = 25;
const MAX_RIGHT: usize = 64;

/// The window's shifted SAE values, read once per refinement: the left window and the right
/// rows over every column a searched shift can reach.
struct Patch {
    side: (usize, usize),
    left: [[f64; MAX_SIDE * MAX_SIDE]; 2],
    right: [[f64; MAX_SIDE * MAX_RIGHT]; 2],
    right_x0: i64,
    right_w: usize,
    x0: i64,
}

impl Patch {
    /// `None` when the window or the searched shifts do not fit the fixed buffers.
    fn new(
        left: &Sae,
        right: &Sae,
        win: (i64, i64, i64, i64),
        shifts: (f64, f64),
        now: i64,
        dt: f64,
    ) -> Option<Self> {
        let (x0, x1, y0, y1) = win;
        let (w, h) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
        let right_x0 = x0 - shifts.1.ceil() as i64 - 1;
        let right_x1 = x1 - shifts.0.floor() as i64 + 1;
        let right_w = (right_x1 - right_x0 + 1) as usize;
        if w > MAX_SIDE || h > MAX_SIDE || right_w > MAX_RIGHT {
            return None;
        }
        let mut p = Patch {
            side: (w, h),
            left: [[0.0; MAX_SIDE * MAX_SIDE]; 2],
            right: [[0.0; MAX_SIDE * MAX_RIGHT]; 2],
            right_x0,
            right_w,
            x0,
        };
        for pol in 0..2 {
            for (yi, y) in (y0..=y1).enumerate() {
                for (xi, x) in (x0..=x1).enumerate() {
                    p.left[pol][yi * w + xi] = left.shifted(pol, x, y, now, dt);
                }
                for (xi, x) in (right_x0..=right_x1).enumerate() {
                    p.right[pol][yi * right_w + xi] = right.shifted(pol, x, y, now, dt);
                }
            }
        }
        Some(p)
    }

    /// The matching score of shift `d` (see [`correlation`]).
    fn score(&self, d: f64) -> f64 {
        let (w, h) = self.side;
        let mut s = 0.0;
        for pol in 0..2 {
            let (l, r) = (&self.left[pol], &self.right[pol]);
            for yi in 0..h {
                for xi in 0..w {
                    let xr = (self.x0 + xi as i64) as f64 - d - self.right_x0 as f64;
                    let c = xr.floor();
                    let frac = xr - c;
                    let i = yi * self.right_w + c as usize;
                    let rv = r[i] + frac * (r[i + 1] - r[i]);
                    let diff = l[yi * w + xi] - rv;
                    s -= diff * diff;
                }
            }
        }
        s
    }
}

/// Where to look: a left tracker's centre `(u, v)` and radius, and the disparity its match
/// suggests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Around {
    /// Column, rectified px.
    pub u: f64,
    /// Row.
    pub v: f64,
    /// Radius, px.
    pub radius: f64,
    /// Disparity from the tracker match, px.
    pub disparity: f64,
}

/// Eqs. 6-7: refines the disparity around `at`; `None` when the window holds no recent events
/// or the best shift is not positive.
pub fn refine(
    left: &Sae,
    right: &Sae,
    at: &Around,
    now: i64,
    c: &DisparityConfig,
) -> Option<Refined> {
    let (u, v, r, d0) = (at.u, at.v, at.radius, at.disparity);
    // Bounded, so one measurement's cost is bounded however large the object looks.
    let reach = (c.window_radii * r + 2.0).ceil().min(12.0) as i64;
    let (cx, cy) = (u.round() as i64, v.round() as i64);
    let win = (cx - reach, cx + reach, cy - reach, cy + reach);
    let dt = c.delta_t_us;
    // Centre of mass of the left window's recent events (eq. 7 with `centroid_dt_us`).
    let (mut sw, mut su, mut sv) = (0.0, 0.0, 0.0);
    for p in 0..2 {
        for y in win.2..=win.3 {
            for x in win.0..=win.1 {
                let w = left.shifted(p, x, y, now, c.centroid_dt_us);
                sw += w;
                su += w * x as f64;
                sv += w * y as f64;
            }
        }
    }
    if sw <= 0.0 {
        return None;
    }
    let mut best = (f64::NEG_INFINITY, d0);
    let steps = (c.search_px / c.coarse_step_px).round() as i64;
    let reach_d = (steps + 1) as f64 * c.coarse_step_px;
    let patch = Patch::new(
        left,
        right,
        win,
        (d0.round() - reach_d, d0.round() + reach_d),
        now,
        dt,
    );
    let score = |d: f64| match &patch {
        Some(p) => p.score(d),
        None => correlation(left, right, win, d, now, dt),
    };
    for k in -steps..=steps {
        let d = d0.round() + k as f64 * c.coarse_step_px;
        let s = score(d);
        if s > best.0 {
            best = (s, d);
        }
    }
    let centre = best.1;
    let fine = (c.coarse_step_px / c.fine_step_px).round() as i64;
    for k in -fine..=fine {
        let d = centre + k as f64 * c.fine_step_px;
        let s = score(d);
        if s > best.0 {
            best = (s, d);
        }
    }
    (best.1 > 0.0 && best.0.is_finite()).then_some(Refined {
        u: su / sw,
        v: sv / sw,
        d: best.1,
        peak: best.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ring of events at `(cx, cy)` radius `r`, stamped at `t`.
    fn ring(s: &mut Sae, cx: f64, cy: f64, r: f64, t: i64) {
        for k in 0..720 {
            let a = k as f64 / 720.0 * std::f64::consts::TAU;
            s.push(
                (cx + r * a.cos()) as f32,
                (cy + r * a.sin()) as f32,
                k % 2 == 0,
                t + k,
            );
        }
    }

    /// A ball of radius `r` moving from `(x0, y0)` at `(vx, vy)` px/ms for 40 ms: its
    /// outline's events, rounded to pixels, carry the sub-pixel position in their times.
    fn moving(s: &mut Sae, x0: f64, y0: f64, vx: f64, vy: f64, r: f64) {
        let mut a = 0.0f64;
        for k in 0..40_000i64 {
            a += 2.399_963;
            let t = k;
            let (cx, cy) = (x0 + vx * t as f64 / 1000.0, y0 + vy * t as f64 / 1000.0);
            s.push(
                (cx + r * a.cos()) as f32,
                (cy + r * a.sin()) as f32,
                a.cos() * vx + a.sin() * vy > 0.0,
                t,
            );
        }
    }

    #[test]
    fn recovers_a_known_subpixel_shift() {
        let c = DisparityConfig::default();
        for (true_d, vx, vy) in [
            (3.1, 0.2, 0.1),
            (4.05, -0.15, 0.2),
            (7.6, 0.1, -0.25),
            (12.3, 0.3, 0.0),
        ] {
            let (mut l, mut r) = (Sae::new(128, 128), Sae::new(128, 128));
            moving(&mut l, 60.0, 50.0, vx, vy, 3.0);
            moving(&mut r, 60.0 - true_d, 50.0, vx, vy, 3.0);
            let (u, v) = (60.0 + 40.0 * vx, 50.0 + 40.0 * vy);
            let m = refine(
                &l,
                &r,
                &Around {
                    u,
                    v,
                    radius: 3.0,
                    disparity: true_d.round() + 1.0,
                },
                40_000,
                &c,
            )
            .expect("found");
            assert!((m.d - true_d).abs() <= 0.15, "true {true_d}, got {}", m.d);
            // The centre of mass of the recent events lies on the path between its middle and
            // its end (recent events weigh more).
            for (got, mid, end) in [(m.u, 60.0 + 20.0 * vx, u), (m.v, 50.0 + 20.0 * vy, v)] {
                let (lo, hi) = (mid.min(end) - 0.5, mid.max(end) + 0.5);
                assert!(got >= lo && got <= hi, "{m:?}: {got} outside [{lo}, {hi}]");
            }
        }
    }

    const AT: Around = Around {
        u: 60.0,
        v: 50.0,
        radius: 4.0,
        disparity: 5.0,
    };

    #[test]
    fn the_patch_scores_as_the_surfaces_do() {
        let (mut l, mut r) = (Sae::new(128, 128), Sae::new(128, 128));
        moving(&mut l, 60.0, 50.0, 0.2, 0.1, 3.0);
        moving(&mut r, 55.0, 50.0, 0.2, 0.1, 3.0);
        let win = (55, 75, 45, 65);
        let p = Patch::new(&l, &r, win, (0.0, 10.0), 40_000, 50_000.0).expect("fits");
        for d in [0.0, 3.3, 5.0, 7.9, 10.0] {
            let a = p.score(d);
            let b = correlation(&l, &r, win, d, 40_000, 50_000.0);
            assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{d}: {a} vs {b}");
        }
        assert!(Patch::new(&l, &r, (0, 40, 0, 40), (0.0, 1.0), 0, 1.0).is_none());
    }

    #[test]
    fn old_events_do_not_count() {
        let c = DisparityConfig::default();
        let (mut l, mut r) = (Sae::new(128, 128), Sae::new(128, 128));
        ring(&mut l, 60.0, 50.0, 4.0, 0);
        ring(&mut r, 55.0, 50.0, 4.0, 0);
        // 60 ms later, everything is older than Delta T = 50 ms (and than the centroid window).
        assert_eq!(refine(&l, &r, &AT, 60_000, &c), None);
        assert!(refine(&l, &r, &AT, 5_000, &c).is_some());
    }
}
