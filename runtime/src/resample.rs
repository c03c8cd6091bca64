//! Eq. 7's surfaces resampled onto the rectified grid from each camera's raw pixels, as an
//! image is rectified.
//!
//! The cell SAE of [`crate::sae`] records each event at the rectified cell nearest its raw
//! pixel's rectified position (eq. 5 on the rectified grid). Where rectification is not a
//! whole-pixel shift (a lens's distortion undone, unequal intrinsics, the cameras' relative
//! rotation), the raw pixels fall on the cells at sub-pixel offsets that vary across the image
//! and differ between the cameras, and some cells receive no pixel or two: eq. 6 then reads the
//! two sampling patterns as disparity. On dvs128-4mm and on random rigs the measured
//! disparity's errors had a heavy low tail from this (more than 0.4 px low in 8-16 % of the
//! measurements beyond 2 m against 2-3 % on the paper's rig, whose maps are whole pixels).
//!
//! Here each camera keeps eq. 5 on its raw pixel grid instead, and at each measurement the
//! window's rectified cells are filled by inverse mapping: cell `(u, v)` takes eq. 7's value
//! (`max(Σ − t_now + ΔT, 0)`) interpolated bilinearly between the four raw pixels around its
//! raw position (the inverse of the rectification, [`RectifiedRig::unrectify_point`]),
//! stored as the time that has that value (`t_now − ΔT + value`), so that the matching of
//! [`crate::sae`] runs on it unchanged. The cells then stand for their exact rectified
//! positions: no cell offsets, no row offset between the cameras, no holes. On the paper's
//! rig every cell's raw position is a whole pixel, and the surfaces are the cell SAE's.
//!
//! [`RectifiedRig::unrectify_point`]: crate::RectifiedRig::unrectify_point

use crate::geometry::{RectifiedRig, Side};
use crate::sae::Sae;

/// One camera's raw surface, its inverse map, and the rectified surface last resampled.
#[derive(Clone, Debug)]
pub(crate) struct Resampler {
    width: usize,
    height: usize,
    /// Eq. 5 on the raw pixel grid.
    raw: Sae,
    /// Per rectified cell: the four raw pixels around its raw position and their bilinear
    /// weights ([`Sae::OUTSIDE`] and 0 beyond the sensor).
    taps: Vec<Taps>,
    /// Per raw pixel, its rectified position (NaN for none) and the cell it rounds into
    /// (`i32::MIN` for none).
    rectified: Vec<([f32; 2], [i32; 2])>,
    /// The rectified surface over the last region filled, never elsewhere.
    surface: Sae,
    /// That region, `[x0, x1, y0, y1]` inclusive (cleared before the next is filled).
    filled: Option<[usize; 4]>,
}

/// A rectified cell's four raw pixels (by index) and their bilinear weights.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Taps {
    pixel: [u32; 4],
    weight: [f32; 4],
}

/// A rectangle of cells, inclusive, possibly reaching beyond the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Region {
    /// First and last column.
    pub(crate) x: [i64; 2],
    /// First and last row.
    pub(crate) y: [i64; 2],
}

impl Region {
    /// The cells within `reach` of `(u, v)` (rounded) across, and `reach_v` up and down.
    pub(crate) fn around(u: f64, v: f64, reach_u: i64, reach_v: i64) -> Self {
        let (u, v) = (u.round() as i64, v.round() as i64);
        Region {
            x: [u.saturating_sub(reach_u), u.saturating_add(reach_u)],
            y: [v.saturating_sub(reach_v), v.saturating_add(reach_v)],
        }
    }
}

impl Resampler {
    /// The `side` camera's resampler on `geom`'s grid (the sensor's size).
    pub(crate) fn new(geom: &RectifiedRig, side: Side) -> Self {
        let (w, h) = geom.size();
        let (wi, hi) = (i64::from(w), i64::from(h));
        let mut taps = Vec::with_capacity(w as usize * h as usize);
        for v in 0..h {
            for u in 0..w {
                let mut t = Taps {
                    pixel: [Sae::OUTSIDE; 4],
                    weight: [0.0; 4],
                };
                if let Some(p) = geom
                    .unrectify_point(side, f64::from(u), f64::from(v))
                    .filter(|p| p.x.is_finite() && p.y.is_finite())
                {
                    let (x0, y0) = (p.x.floor(), p.y.floor());
                    let (fx, fy) = (p.x - x0, p.y - y0);
                    let corners = [
                        (0, 0, (1.0 - fx) * (1.0 - fy)),
                        (1, 0, fx * (1.0 - fy)),
                        (0, 1, (1.0 - fx) * fy),
                        (1, 1, fx * fy),
                    ];
                    for (k, (dx, dy, wk)) in corners.into_iter().enumerate() {
                        let (x, y) = (x0 as i64 + dx, y0 as i64 + dy);
                        if (0..wi).contains(&x) && (0..hi).contains(&y) {
                            t.pixel[k] = (y * wi + x) as u32;
                            t.weight[k] = wk as f32;
                        }
                    }
                }
                taps.push(t);
            }
        }
        let mut rectified = Vec::with_capacity(w as usize * h as usize);
        for y in 0..h {
            for x in 0..w {
                let p = geom.rectify(side, x, y).unwrap_or([f32::NAN; 2]);
                let cell = p.map(|c| {
                    if c.is_finite() {
                        (c + 0.5).floor() as i32
                    } else {
                        i32::MIN
                    }
                });
                rectified.push((p, cell));
            }
        }
        Resampler {
            width: w as usize,
            height: h as usize,
            raw: Sae::new(w, h),
            taps,
            rectified,
            surface: Sae::new(w, h),
            filled: None,
        }
    }

    /// Eq. 5 on the raw grid: an event of polarity `on` at raw pixel `(x, y)` (inside the
    /// sensor) at `t_us`.
    #[inline]
    pub(crate) fn record(&mut self, x: usize, y: usize, on: bool, t_us: i64) {
        self.raw.set((y * self.width + x) as u32, on, t_us);
    }

    /// Fills the cells of `region` (clipped to the grid) from the raw surface as of `now`
    /// with eq. 7's window `dt_us`, after clearing the region filled before. Allocates
    /// nothing.
    pub(crate) fn fill(&mut self, region: Region, now: i64, dt_us: f64) {
        let w = self.width;
        if let Some([x0, x1, y0, y1]) = self.filled.take() {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    for p in 0..2 {
                        self.surface.put(p, (y * w + x) as u32, i64::MIN);
                    }
                }
            }
        }
        let clip = |r: [i64; 2], n: usize| [r[0].max(0), r[1].min(n as i64 - 1)];
        let ([x0, x1], [y0, y1]) = (clip(region.x, self.width), clip(region.y, self.height));
        if x0 > x1 || y0 > y1 {
            return;
        }
        let (x0, x1, y0, y1) = (x0 as usize, x1 as usize, y0 as usize, y1 as usize);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let cell = y * w + x;
                let taps = self.taps[cell];
                if taps.weight[0] == 1.0 {
                    // The cell's raw position is a whole pixel: its surface is that pixel's
                    // (eq. 7 of the time is the time's own value).
                    for p in 0..2 {
                        let t = self.raw.time(p, taps.pixel[0]);
                        let t = if ramp(t, now, dt_us) > 0.0 {
                            t
                        } else {
                            i64::MIN
                        };
                        self.surface.put(p, cell as u32, t);
                    }
                    continue;
                }
                for p in 0..2 {
                    let times = taps.pixel.map(|i| self.raw.time(p, i));
                    // Nothing within the window (most of it, the background): never.
                    if times.iter().all(|&t| ramp(t, now, dt_us) <= 0.0) {
                        self.surface.put(p, cell as u32, i64::MIN);
                        continue;
                    }
                    let mut value = 0.0;
                    for (t, wk) in times.into_iter().zip(taps.weight) {
                        value += f64::from(wk) * ramp(t, now, dt_us);
                    }
                    let t = if value > 0.0 {
                        now - dt_us.round() as i64 + value.round() as i64
                    } else {
                        i64::MIN
                    };
                    self.surface.put(p, cell as u32, t);
                }
            }
        }
        self.filled = Some([x0, x1, y0, y1]);
    }

    /// The centre of mass, in rectified coordinates, of the raw pixels' events of the last
    /// `dt_us` whose pixels round into the cells within `reach` of `(u, v)` (rounded): the
    /// refinement's window. Each pixel counts at its own rectified position, weighted by
    /// eq. 7 with `dt_us`, as the cell SAE's centroid counts each cell's; `None` without
    /// events.
    pub(crate) fn centroid(
        &self,
        u: f64,
        v: f64,
        reach: i64,
        now: i64,
        dt_us: f64,
    ) -> Option<[f64; 2]> {
        let (cx, cy) = (u.round() as i64, v.round() as i64);
        let (w, h) = (self.width as i64, self.height as i64);
        // The raw pixels around the window's cells' raw positions.
        let (mut lo, mut hi) = ([i64::MAX; 2], [i64::MIN; 2]);
        for y in (cy - reach).max(0)..=(cy + reach).min(h - 1) {
            for x in (cx - reach).max(0)..=(cx + reach).min(w - 1) {
                let p = self.taps[(y * w + x) as usize].pixel[0];
                if p != Sae::OUTSIDE {
                    let (px, py) = (i64::from(p) % w, i64::from(p) / w);
                    lo = [lo[0].min(px), lo[1].min(py)];
                    hi = [hi[0].max(px), hi[1].max(py)];
                }
            }
        }
        if lo[0] > hi[0] {
            return None;
        }
        let inside = |c: i32, centre: i64| (i64::from(c) - centre).abs() <= reach;
        let (mut sw, mut su, mut sv) = (0.0, 0.0, 0.0);
        for y in (lo[1] - 2).max(0)..=(hi[1] + 2).min(h - 1) {
            for x in (lo[0] - 2).max(0)..=(hi[0] + 2).min(w - 1) {
                let i = (y * w + x) as usize;
                let ([pu, pv], [ku, kv]) = self.rectified[i];
                if !(inside(ku, cx) && inside(kv, cy)) {
                    continue;
                }
                for p in 0..2 {
                    let wt = ramp(self.raw.time(p, i as u32), now, dt_us);
                    sw += wt;
                    su += wt * f64::from(pu);
                    sv += wt * f64::from(pv);
                }
            }
        }
        (sw > 0.0).then(|| [su / sw, sv / sw])
    }

    /// The rectified surface of the last [`Resampler::fill`] (never outside its region).
    pub(crate) fn surface(&self) -> &Sae {
        &self.surface
    }
}

/// Eq. 7's value of a cell last set at `t` (`i64::MIN`: never), µs.
fn ramp(t: i64, now: i64, dt_us: f64) -> f64 {
    (t.saturating_sub(now) as f64 + dt_us).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use evade_rigs::catalog;

    fn rig(name: &str) -> RectifiedRig {
        RectifiedRig::new(&catalog::load_rig(name).expect("rig")).expect("geometry")
    }

    /// On the paper's rig (identical distortion-free cameras, no rotation) every cell's raw
    /// position is its own pixel: the resampled surface is the raw one wherever eq. 7 is
    /// positive.
    #[test]
    fn whole_pixel_maps_resample_to_the_raw_surface() {
        let g = rig("paper");
        let mut r = Resampler::new(&g, Side::Left);
        let now = 1_000_000;
        for (x, y, t) in [
            (10, 20, now - 1_000),
            (64, 64, now - 49_000),
            (70, 3, now - 60_000),
        ] {
            r.record(x, y, true, t);
        }
        r.fill(
            Region {
                x: [0, 127],
                y: [0, 127],
            },
            now,
            50_000.0,
        );
        let s = r.surface();
        assert_eq!(s.time(1, 20 * 128 + 10), now - 1_000);
        assert_eq!(s.time(1, 64 * 128 + 64), now - 49_000);
        // Older than the window: eq. 7 is 0 there, so the cell is never.
        assert_eq!(s.time(1, 3 * 128 + 70), i64::MIN);
        assert_eq!(s.time(0, 20 * 128 + 10), i64::MIN);
        assert_eq!(s.time(1, 20 * 128 + 11), i64::MIN);
    }

    /// A time surface linear in the raw position (an edge sweeping across the sensor) is
    /// linear in it at every cell's raw position too: each resampled cell holds the time of
    /// its own raw position, on the 4 mm rig's distorted, rotated cameras.
    #[test]
    fn a_linear_time_surface_is_read_at_each_cells_raw_position() {
        let g = rig("dvs128-4mm");
        for side in [Side::Left, Side::Right] {
            let mut r = Resampler::new(&g, side);
            let now = 10_000_000;
            let time = |x: f64, y: f64| now as f64 - 40_000.0 + 150.0 * x + 40.0 * y;
            for y in 0..128 {
                for x in 0..128 {
                    r.record(x, y, false, time(x as f64, y as f64).round() as i64);
                }
            }
            r.fill(
                Region {
                    x: [30, 90],
                    y: [30, 90],
                },
                now,
                60_000.0,
            );
            for (u, v) in [(30.0, 30.0), (64.0, 64.0), (90.0, 41.0), (47.0, 88.0)] {
                let p = g.unrectify_point(side, u, v).expect("inside");
                let want = time(p.x, p.y);
                let got = r.surface().time(0, (v as usize * 128 + u as usize) as u32) as f64;
                assert!(
                    (got - want).abs() <= 1.0,
                    "{side:?} ({u}, {v}): {got} vs {want}"
                );
            }
            // Outside the region: never.
            assert_eq!(r.surface().time(0, 10 * 128 + 10), i64::MIN);
        }
    }

    /// The centroid counts each raw pixel at its own rectified position: one recent event
    /// puts it there exactly, two weigh by their age.
    #[test]
    fn the_centroid_is_at_the_pixels_rectified_positions() {
        let g = rig("dvs128-4mm");
        let mut r = Resampler::new(&g, Side::Left);
        let now = 1_000_000;
        r.record(60, 62, true, now - 2_000);
        let [pu, pv] = g.rectify(Side::Left, 60, 62).expect("inside");
        let c = r
            .centroid(f64::from(pu), f64::from(pv), 4, now, 10_000.0)
            .expect("events");
        assert!((c[0] - f64::from(pu)).abs() < 1e-9 && (c[1] - f64::from(pv)).abs() < 1e-9);
        // A second event, older (weight 4,000 against 8,000): a third of the way to it.
        r.record(62, 62, false, now - 6_000);
        let [qu, qv] = g.rectify(Side::Left, 62, 62).expect("inside");
        let c = r
            .centroid(f64::from(pu), f64::from(pv), 4, now, 10_000.0)
            .expect("events");
        let want = [
            (2.0 * f64::from(pu) + f64::from(qu)) / 3.0,
            (2.0 * f64::from(pv) + f64::from(qv)) / 3.0,
        ];
        assert!(
            (c[0] - want[0]).abs() < 1e-6 && (c[1] - want[1]).abs() < 1e-6,
            "{c:?} vs {want:?}"
        );
        // Events older than the window do not count.
        assert_eq!(
            r.centroid(f64::from(pu), f64::from(pv), 4, now + 20_000, 10_000.0),
            None
        );
    }

    /// Filling a second region clears the first.
    #[test]
    fn a_new_region_clears_the_old() {
        let g = rig("paper");
        let mut r = Resampler::new(&g, Side::Right);
        r.record(5, 5, true, 100);
        let all = Region {
            x: [0, 20],
            y: [0, 20],
        };
        r.fill(all, 200, 1_000.0);
        assert_eq!(r.surface().time(1, 5 * 128 + 5), 100);
        r.fill(Region::around(100.0, 100.0, 3, 3), 200, 1_000.0);
        assert_eq!(r.surface().time(1, 5 * 128 + 5), i64::MIN);
        // A region wholly outside the grid fills nothing and does not panic.
        r.fill(Region::around(-50.0, 400.0, 3, 3), 200, 1_000.0);
    }
}
