//! Surfaces of Active Events and the sub-pixel disparity of section V-C (eqs. 5-7).
//!
//! Each camera keeps, per polarity and rectified pixel, the time of its last event (eq. 5).
//! The disparity of a matched tracker pair is the shift that best matches the left and right
//! *shifted* SAEs (eq. 7: `max(Sigma - t_now + Delta T, 0)`, so only the last `Delta T` count,
//! the most recent most) over a window around the left tracker (eq. 6), evaluated in 1 px
//! steps, then in 0.1 px steps from the best towards the better of its whole-pixel neighbours
//! (the two bracket the optimum), with the right SAE linearly interpolated along the row. With
//! disparity `d = u_left - u_right`, the right surface is read at `u - d`. A measurement reads
//! the window once into buffers allocated with the [`Refiner`], and skips the columns where
//! both surfaces are empty.
//!
//! Where eq. 6 maximises the raw product of the two surfaces, evade minimises their sum of
//! squared differences: on the SAE's time ramps the product prefers shifts towards the most
//! recent events and locks to whole pixels (a true 7.6 px is found at 8 px; the test
//! `the_papers_product_locks_to_whole_pixels_where_the_ssd_does_not`), while the
//! squared difference is minimal at the true shift. The sub-pixel information is in the
//! event times: a moving outline crosses each pixel at a time that encodes where it is.
//!
//! The right surface is read at the rows' expected offset between the cameras' cells
//! (`Around::row_offset_px`), a fraction of a row interpolated linearly between rows
//! (`RowShift`), so both windows compare the outline where each camera saw it.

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

    /// Eq. 5, `Σₚ(p) ← t`, for an event at rectified `p = (u, v)` (rounded to the pixel grid).
    #[inline]
    #[cfg(test)]
    pub fn push(&mut self, u: f32, v: f32, on: bool, t_us: i64) {
        self.set(self.cell(u, v), on, t_us);
    }

    /// The cell of rectified `(u, v)` (the nearest pixel), [`Sae::OUTSIDE`] when it is not in
    /// the image: computed once per raw pixel by the predictor's tables.
    pub fn cell(&self, u: f32, v: f32) -> u32 {
        // Rounding by truncation of `u + 0.5`, valid (and cheaper than `round`) for u >= -0.5.
        if u >= -0.5 && v >= -0.5 {
            // (Through i32: one conversion instruction, where a float to usize needs several.)
            let (x, y) = ((u + 0.5) as i32 as usize, (v + 0.5) as i32 as usize);
            if x < self.width && y < self.height {
                return (y * self.width + x) as u32;
            }
        }
        Self::OUTSIDE
    }

    /// No cell.
    pub const OUTSIDE: u32 = u32::MAX;

    /// Eq. 5 for an event at `cell` (from [`Sae::cell`]; [`Sae::OUTSIDE`] records nothing).
    #[inline]
    pub fn set(&mut self, cell: u32, on: bool, t_us: i64) {
        if let Some(t) = self.t[on as usize].get_mut(cell as usize) {
            *t = t_us;
        }
    }

    /// The last event time of polarity `p` at cell index `i` (`i64::MIN` for never or
    /// outside).
    #[inline]
    pub(crate) fn time(&self, p: usize, i: u32) -> i64 {
        self.t[p].get(i as usize).copied().unwrap_or(i64::MIN)
    }

    /// Sets cell index `i` of polarity `p` to `t` (outside: nothing).
    #[inline]
    pub(crate) fn put(&mut self, p: usize, i: u32, t: i64) {
        if let Some(c) = self.t[p].get_mut(i as usize) {
            *c = t;
        }
    }

    /// The last event time of polarity `p` at integer pixel `(x, y)`; `i64::MIN` for never and
    /// outside the image (the plain refinement's read, [`refine_plain`]).
    fn at(&self, p: usize, x: i64, y: i64) -> i64 {
        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
            return i64::MIN;
        }
        self.t[p][y as usize * self.width + x as usize]
    }

    /// The last event times of polarity `p` on row `y` from column `x0` on, into `out`
    /// (`i64::MIN` outside the image).
    #[inline]
    fn read_row(&self, p: usize, y: i64, x0: i64, out: &mut [i64]) {
        out.fill(i64::MIN);
        if y < 0 || y as usize >= self.height {
            return;
        }
        let row = &self.t[p][y as usize * self.width..(y as usize + 1) * self.width];
        let first = x0.max(0);
        let last = (x0 + out.len() as i64 - 1).min(self.width as i64 - 1);
        if first <= last {
            let (a, b) = (first as usize, last as usize);
            let o = (first - x0) as usize;
            out[o..o + (b - a + 1)].copy_from_slice(&row[a..=b]);
        }
    }

    /// Eq. 7, `Σ̃(p) = max(Σ(p) − t_curr + ΔT, 0)`, at integer pixel `(x, y)`.
    fn shifted(&self, p: usize, x: i64, y: i64, now: i64, dt: f64) -> f64 {
        ramp(self.at(p, x, y), now, dt)
    }

    /// Eq. 7 at column `x` and sub-pixel row `y` (linear interpolation between the rows).
    fn shifted_between_rows(&self, p: usize, x: i64, y: f64, now: i64, dt: f64) -> f64 {
        let (y0, w) = RowShift::new(y).parts();
        let a = self.shifted(p, x, y0, now, dt);
        if w == 0.0 {
            return a;
        }
        let b = self.shifted(p, x, y0 + 1, now, dt);
        a + w * (b - a)
    }

    /// Eq. 7 at sub-pixel column `x` and row `y` (linear interpolation between the rows,
    /// then along the row).
    fn shifted_at(&self, p: usize, x: f64, y: f64, now: i64, dt: f64) -> f64 {
        let x0 = x.floor();
        let w = x - x0;
        let a = self.shifted_between_rows(p, x0 as i64, y, now, dt);
        let b = self.shifted_between_rows(p, x0 as i64 + 1, y, now, dt);
        a + w * (b - a)
    }
}

/// A sub-pixel stereo measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refined {
    /// Centre of mass of the left window's events of the last `centroid_dt_us`, in SAE cells
    /// (see `crate::cells` for their rectified position).
    pub u: f64,
    /// Its row.
    pub v: f64,
    /// Disparity between the cameras' cells, px.
    pub d: f64,
    /// The matching score at the best shift (negative SSD, for diagnostics).
    pub peak: f64,
}

/// The matching score of shift `d` over `win`, the right surface read `dy` rows down (a
/// fraction of a row interpolated, see [`RowShift`]).
#[allow(clippy::too_many_arguments)]
fn correlation(
    left: &Sae,
    right: &Sae,
    win: (i64, i64, i64, i64),
    d: f64,
    dy: f64,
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
                let r = right.shifted_at(p, x as f64 - d, y as f64 + dy, now, dt);
                s -= (l - r) * (l - r);
            }
        }
    }
    s
}

/// The squared difference of the shifted surfaces (eq. 7) over `win` with the right surface
/// read `d` columns left (whole pixels) and `dy` rows down (a fraction of a row
/// interpolated): the score of a row-offset match. A plain reference for
/// [`Patch::row_offset_ssd`] (and [`refine_plain`]'s row check).
#[allow(clippy::too_many_arguments)]
fn row_offset_ssd(
    left: &Sae,
    right: &Sae,
    win: (i64, i64, i64, i64),
    d: i64,
    dy: f64,
    now: i64,
    dt: f64,
) -> f64 {
    let (x0, x1, y0, y1) = win;
    let mut s = 0.0;
    for p in 0..2 {
        for y in y0..=y1 {
            for x in x0..=x1 {
                let l = ramp(left.at(p, x, y), now, dt);
                let r = right.shifted_between_rows(p, x - d, y as f64 + dy, now, dt);
                s += (l - r) * (l - r);
            }
        }
    }
    s
}

/// The largest window side: [`refine`] caps the window's reach at 12 px.
const MAX_SIDE: usize = 25;
const MAX_REACH: i64 = 12;
/// Coarse scores kept for the fine step's choice of side.
const MAX_COARSE: usize = 65;
/// An empty column span.
const EMPTY: (usize, usize) = (usize::MAX, 0);

/// A vertical offset of the right surface's rows, px: a whole number of rows and the weight
/// of the next row. The two cameras' cells sample the rectified plane at row positions up to
/// half a pixel apart wherever their intrinsics differ (see `crate::cells`); matching a
/// window against the right rows a fraction of a row away, interpolated linearly between
/// them (the paper interpolates the SAE linearly along the row, eq. 6), compares the object's
/// outline where both cameras saw it, not half a row apart.
#[derive(Clone, Copy, Debug, PartialEq)]
struct RowShift {
    whole: i64,
    frac: f64,
}

impl RowShift {
    /// The offset `dy` (a non-finite one counts as none).
    fn new(dy: f64) -> Self {
        if !dy.is_finite() {
            return RowShift {
                whole: 0,
                frac: 0.0,
            };
        }
        let whole = dy.floor();
        RowShift {
            whole: whole as i64,
            frac: dy - whole,
        }
    }

    /// `(whole, frac)`.
    fn parts(self) -> (i64, f64) {
        (self.whole, self.frac)
    }
}

/// The first and last index of a non-zero value ([`EMPTY`] for none).
#[inline]
fn span(row: &[f64]) -> (usize, usize) {
    match (
        row.iter().position(|&v| v > 0.0),
        row.iter().rposition(|&v| v > 0.0),
    ) {
        (Some(a), Some(b)) => (a, b),
        _ => EMPTY,
    }
}

/// Eq. 7 for a raw SAE time `t` (`i64::MIN` for never, which saturates to nothing).
#[inline]
fn ramp(t: i64, now: i64, dt: f64) -> f64 {
    (t.saturating_sub(now) as f64 + dt).max(0.0)
}

/// The window's shifted SAE values, read once per refinement into buffers allocated once:
/// the left window (row stride = its width) and the right rows over every column a searched
/// shift can reach (row stride = their width).
#[derive(Clone, Debug)]
struct Patch {
    side: (usize, usize),
    left: [Vec<f64>; 2],
    right: [Vec<f64>; 2],
    right_x0: i64,
    right_w: usize,
    x0: i64,
    /// Per polarity and row, the columns holding the row's non-zero values, first and last
    /// (`(usize::MAX, 0)` for none): of the left window, and of the right rows (in their own
    /// columns). Zeros on both sides add nothing to a squared difference, so the scores skip
    /// them; a ball's outline leaves most of its window empty.
    left_span: [[(usize, usize); MAX_SIDE]; 2],
    right_span: [[(usize, usize); MAX_SIDE]; 2],
    /// Centre of mass of the left window's events of the last `centroid_dt_us`: weight and
    /// weighted column and row sums.
    centroid: (f64, f64, f64),
    /// The right rows' vertical offset of the last fill.
    rows: RowShift,
    /// One row of raw SAE times, and the next row's (for a fractional row offset).
    raw: Vec<i64>,
    raw_next: Vec<i64>,
}

impl Patch {
    /// Buffers for windows up to `MAX_SIDE` and shifts reaching `shift_reach` px either way.
    fn with_reach(shift_reach: f64) -> Self {
        let right_w = MAX_SIDE + 2 * (shift_reach.max(0.0).ceil() as usize + 2);
        Patch {
            side: (0, 0),
            left: [0, 1].map(|_| vec![0.0; MAX_SIDE * MAX_SIDE]),
            right: [0, 1].map(|_| vec![0.0; MAX_SIDE * right_w]),
            right_x0: 0,
            right_w: 0,
            x0: 0,
            left_span: [[EMPTY; MAX_SIDE]; 2],
            right_span: [[EMPTY; MAX_SIDE]; 2],
            centroid: (0.0, 0.0, 0.0),
            rows: RowShift::new(0.0),
            raw: vec![i64::MIN; right_w.max(MAX_SIDE)],
            raw_next: vec![i64::MIN; right_w.max(MAX_SIDE)],
        }
    }

    /// Reads the window `win` and the right columns for shifts in `shifts`, the right rows
    /// `dy` rows down (interpolated, see [`RowShift`]); `false` when they do not fit the
    /// buffers.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn fill(
        &mut self,
        left: &Sae,
        right: &Sae,
        win: (i64, i64, i64, i64),
        shifts: (f64, f64),
        dy: f64,
        now: i64,
        dt: f64,
        centroid_dt: f64,
    ) -> bool {
        let (x0, x1, y0, y1) = win;
        let (w, h) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
        let right_x0 = x0 - shifts.1.ceil() as i64 - 1;
        let right_x1 = x1 - shifts.0.floor() as i64 + 1;
        let right_w = (right_x1 - right_x0 + 1) as usize;
        if w > MAX_SIDE
            || h > MAX_SIDE
            || right_w > self.raw.len()
            || right_w * h > self.right[0].len()
        {
            return false;
        }
        self.side = (w, h);
        self.right_x0 = right_x0;
        self.right_w = right_w;
        self.x0 = x0;
        self.rows = RowShift::new(dy);
        let (dy_whole, dy_frac) = self.rows.parts();
        let (mut sw, mut su, mut sv) = (0.0, 0.0, 0.0);
        let raw = &mut self.raw[..right_w.max(w)];
        let raw_next = &mut self.raw_next[..right_w.max(w)];
        for pol in 0..2 {
            for (yi, y) in (y0..=y1).enumerate() {
                left.read_row(pol, y, x0, &mut raw[..w]);
                let lrow = &mut self.left[pol][yi * w..(yi + 1) * w];
                let mut row_weight = 0.0;
                for (xi, (l, &t)) in lrow.iter_mut().zip(raw.iter()).enumerate() {
                    *l = ramp(t, now, dt);
                    let c = ramp(t, now, centroid_dt);
                    row_weight += c;
                    su += c * (x0 + xi as i64) as f64;
                }
                sw += row_weight;
                sv += row_weight * y as f64;
                self.left_span[pol][yi] = span(lrow);
                right.read_row(pol, y + dy_whole, right_x0, &mut raw[..right_w]);
                let rrow = &mut self.right[pol][yi * right_w..(yi + 1) * right_w];
                for (r, &t) in rrow.iter_mut().zip(raw.iter()) {
                    *r = ramp(t, now, dt);
                }
                if dy_frac != 0.0 {
                    right.read_row(pol, y + dy_whole + 1, right_x0, &mut raw_next[..right_w]);
                    for (r, &t) in rrow.iter_mut().zip(raw_next.iter()) {
                        let b = ramp(t, now, dt);
                        *r += dy_frac * (b - *r);
                    }
                }
                self.right_span[pol][yi] = span(rrow);
            }
        }
        self.centroid = (sw, su, sv);
        true
    }

    /// The squared difference of the window (as filled) and the `right` surface read `d`
    /// columns left and `dy` rows down (whole pixels): one row read per window row, the left
    /// values from the buffers.
    #[inline(always)]
    fn row_offset_ssd(
        &mut self,
        right: &Sae,
        win: (i64, i64, i64, i64),
        d: i64,
        dy: i64,
        now: i64,
        dt: f64,
    ) -> f64 {
        let (x0, _, y0, _) = win;
        let (w, h) = self.side;
        let (dy_whole, dy_frac) = self.rows.parts();
        let raw = &mut self.raw[..w];
        let raw_next = &mut self.raw_next[..w];
        let mut s = 0.0;
        for pol in 0..2 {
            for yi in 0..h {
                let y = y0 + yi as i64 + dy + dy_whole;
                right.read_row(pol, y, x0 - d, raw);
                let l = &self.left[pol][yi * w..(yi + 1) * w];
                if dy_frac == 0.0 {
                    for (&lv, &t) in l.iter().zip(raw.iter()) {
                        let e = lv - ramp(t, now, dt);
                        s += e * e;
                    }
                } else {
                    right.read_row(pol, y + 1, x0 - d, raw_next);
                    for ((&lv, &t), &t_next) in l.iter().zip(raw.iter()).zip(raw_next.iter()) {
                        let a = ramp(t, now, dt);
                        let e = lv - (a + dy_frac * (ramp(t_next, now, dt) - a));
                        s += e * e;
                    }
                }
            }
        }
        s
    }

    /// The matching score of shift `d` (see [`correlation`]). The shift's whole-pixel offset
    /// and interpolation weight are the same for every pixel of the window.
    #[inline(always)]
    fn score(&self, d: f64) -> f64 {
        let (off, frac) = self.split(d);
        if frac == 0.0 {
            let mut s = 0.0;
            self.rows(off, |l, a, _| s -= row_ssd0(l, a));
            s
        } else {
            self.quadratic(off).at(frac)
        }
    }

    /// Shift `d` as the right rows' whole-pixel offset and the interpolation weight.
    #[inline(always)]
    fn split(&self, d: f64) -> (usize, f64) {
        let base = (self.x0 - self.right_x0) as f64 - d;
        let whole = base.floor();
        (whole as usize, base - whole)
    }

    /// The score of every shift with whole-pixel offset `off` (see [`Quadratic`]).
    #[inline(always)]
    fn quadratic(&self, off: usize) -> Quadratic {
        let mut q = Quadratic {
            off,
            sums: [0.0; 3],
        };
        self.rows(off, |l, a, b| {
            let s = row_sums(l, a, b);
            for (acc, v) in q.sums.iter_mut().zip(s) {
                *acc += v;
            }
        });
        q
    }

    /// Calls `f(l, a, b)` for each row's left values and its right neighbours at offset
    /// `off` and `off + 1`, over the columns whose left value or either right neighbour is
    /// non-zero (the others add nothing).
    #[inline(always)]
    fn rows(&self, off: usize, mut f: impl FnMut(&[f64], &[f64], &[f64])) {
        let (w, h) = self.side;
        for pol in 0..2 {
            for yi in 0..h {
                let (la, lb) = self.left_span[pol][yi];
                let (ra, rb) = self.right_span[pol][yi];
                let a = la.min(ra.saturating_sub(off + 1));
                let b = if rb >= off { lb.max(rb - off) } else { lb };
                if a == usize::MAX {
                    continue;
                }
                let (a, b) = (a.min(w - 1), b.min(w - 1));
                if a > b {
                    continue;
                }
                let l = &self.left[pol][yi * w + a..=yi * w + b];
                let r0 = yi * self.right_w + off + a;
                let r = &self.right[pol][r0..=r0 + (b - a) + 1];
                f(l, &r[..=b - a], &r[1..]);
            }
        }
    }
}

/// The scores of all shifts sharing one whole-pixel offset: with linear interpolation the
/// squared difference is a quadratic in the weight `f`,
/// `sum (l - a - f (b - a))^2 = S_ll - 2 f S_lb + f^2 S_bb` with `S_ll = sum (l - a)^2`,
/// `S_lb = sum (l - a)(b - a)` and `S_bb = sum (b - a)^2`, so the 0.1 px steps within one
/// pixel cost one pass over the window, not one each.
#[derive(Clone, Copy, Debug)]
struct Quadratic {
    off: usize,
    sums: [f64; 3],
}

impl Quadratic {
    /// The score (negative SSD) at weight `frac`.
    fn at(&self, frac: f64) -> f64 {
        let [ll, lb, bb] = self.sums;
        -(ll - 2.0 * frac * lb + frac * frac * bb)
    }
}

/// `sum (l - a)^2` over a row, in four independent lanes (so it vectorises).
#[inline(always)]
fn row_ssd0(l: &[f64], a: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (lc, ac) = (l.chunks_exact(4), a.chunks_exact(4));
    let tail = lc
        .remainder()
        .iter()
        .zip(ac.remainder())
        .map(|(l, a)| (l - a) * (l - a))
        .sum::<f64>();
    for (l, a) in lc.zip(ac) {
        for j in 0..4 {
            let e = l[j] - a[j];
            acc[j] += e * e;
        }
    }
    acc[0] + acc[1] + acc[2] + acc[3] + tail
}

/// `[sum (l - a)^2, sum (l - a)(b - a), sum (b - a)^2]` over a row (see [`Quadratic`]), in
/// four independent lanes.
#[inline(always)]
fn row_sums(l: &[f64], a: &[f64], b: &[f64]) -> [f64; 3] {
    let mut acc = [[0.0f64; 4]; 3];
    let (lc, ac, bc) = (l.chunks_exact(4), a.chunks_exact(4), b.chunks_exact(4));
    let mut tail = [0.0; 3];
    for ((l, a), b) in lc
        .remainder()
        .iter()
        .zip(ac.remainder())
        .zip(bc.remainder())
    {
        let (e, g) = (l - a, b - a);
        tail[0] += e * e;
        tail[1] += e * g;
        tail[2] += g * g;
    }
    for ((l, a), b) in lc.zip(ac).zip(bc) {
        for j in 0..4 {
            let (e, g) = (l[j] - a[j], b[j] - a[j]);
            acc[0][j] += e * e;
            acc[1][j] += e * g;
            acc[2][j] += g * g;
        }
    }
    [0, 1, 2].map(|i| acc[i][0] + acc[i][1] + acc[i][2] + acc[i][3] + tail[i])
}

/// The right rows' offset the surfaces are matched at: the rows' expected offset
/// (`Around::row_offset_px`) where `interpolate_rows` is set, else none (whole rows, the
/// offset left to the row check).
fn rows_read(c: &DisparityConfig, at: &Around) -> f64 {
    if c.interpolate_rows && at.row_offset_px.is_finite() {
        at.row_offset_px
    } else {
        0.0
    }
}

/// How far the correlated window reaches either side of a tracker of `radius` px under `c`
/// (see [`Refiner::reach`]).
fn window_reach(c: &DisparityConfig, radius: f64) -> i64 {
    (c.window_radii * radius + 2.0)
        .ceil()
        .clamp(0.0, MAX_REACH as f64) as i64
}

/// The widest disparity search either side of the trackers' (`search_px` is widened up to
/// it, [`search_scale`]), px: the correlated window's reach.
pub const MAX_SEARCH_PX: f64 = MAX_REACH as f64;

/// How much wider than configured the disparity search and its tolerance are around a
/// tracker of `radius` px: 1 while the radius is at most `search_px`, else `radius /
/// search_px`, the search capped at the window's reach (12 px). A near object's trackers sit
/// anywhere on its outline, in each camera somewhere else, so their disparity is off by up to
/// its image's radius: a search of a few pixels around it misses the object's disparity.
pub fn search_scale(c: &DisparityConfig, radius: f64) -> f64 {
    let cap = (MAX_SEARCH_PX / c.search_px).max(1.0);
    if radius.is_finite() {
        (radius / c.search_px).clamp(1.0, cap)
    } else {
        1.0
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
    /// The rows' offset expected between the cameras' cells here, px: the right surface's
    /// row of a point is the left's plus this (the difference of the cameras' rounding
    /// offsets, `crate::cells`; 0 on a rig whose pixels map onto the cells exactly).
    pub row_offset_px: f64,
}

/// The disparity refinement of eqs. 6-7 with its working buffers, allocated once (a
/// measurement allocates nothing).
#[derive(Clone, Debug)]
pub struct Refiner {
    config: DisparityConfig,
    patch: Patch,
    /// The processor has AVX2 (see [`Refiner::refine`]).
    #[cfg(target_arch = "x86_64")]
    avx2: bool,
}

impl Refiner {
    /// A refiner for `config`.
    pub fn new(config: &DisparityConfig) -> Self {
        // The widest search: `search_px` scaled by `search_scale` at most.
        let search = config.search_px.max(MAX_SEARCH_PX);
        let steps = (search / config.coarse_step_px).round();
        let reach = (steps + 1.0) * config.coarse_step_px + 1.0;
        Refiner {
            config: config.clone(),
            patch: Patch::with_reach(reach),
            #[cfg(target_arch = "x86_64")]
            avx2: std::arch::is_x86_feature_detected!("avx2"),
        }
    }

    /// How far the correlated window reaches either side of a tracker of `radius` px:
    /// `window_radii` radii plus 2 px, bounded, so one measurement's cost is bounded however
    /// large the object looks.
    pub fn reach(&self, radius: f64) -> i64 {
        window_reach(&self.config, radius)
    }

    /// Eqs. 6-7: refines the disparity around `at`; `None` when the window holds no recent
    /// events, the best shift is not positive, the searched shifts do not fit the buffers
    /// (a search wider than the configuration's), the rows' offset where the surfaces match
    /// best is beyond `max_row_offset_px`, or the correlation has no peak inside the
    /// search range (its best whole-pixel shift is at an end of the range: the optimum may lie
    /// beyond it, so the best shift found measures the search range, not the disparity).
    ///
    /// On x86-64 processors with AVX2 the same code runs compiled for AVX2 (chosen at run
    /// time; bit-identical results).
    pub fn refine(&mut self, left: &Sae, right: &Sae, at: &Around, now: i64) -> Option<Refined> {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `refine_avx2` needs AVX2 only, and `avx2` is set by run-time detection.
            #[allow(unsafe_code)]
            return unsafe { self.refine_avx2(left, right, at, now) };
        }
        self.refine_any(left, right, at, now)
    }

    /// [`Refiner::refine`] compiled for AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn refine_avx2(&mut self, left: &Sae, right: &Sae, at: &Around, now: i64) -> Option<Refined> {
        self.refine_any(left, right, at, now)
    }

    /// [`Refiner::refine`] for the instruction set it is compiled for (inlined into each).
    #[inline(always)]
    fn refine_any(&mut self, left: &Sae, right: &Sae, at: &Around, now: i64) -> Option<Refined> {
        let c = &self.config;
        let (u, v, r, d0) = (at.u, at.v, at.radius, at.disparity);
        if !(u.is_finite() && v.is_finite() && r.is_finite() && d0.is_finite()) {
            return None;
        }
        let reach = self.reach(r);
        let (cx, cy) = (u.round() as i64, v.round() as i64);
        let win = (cx - reach, cx + reach, cy - reach, cy + reach);
        let steps = (c.search_px * search_scale(c, r) / c.coarse_step_px).round() as i64;
        let reach_d = (steps + 1) as f64 * c.coarse_step_px;
        let centre0 = d0.round();
        let rows = rows_read(c, at);
        if !self.patch.fill(
            left,
            right,
            win,
            (centre0 - reach_d, centre0 + reach_d),
            rows,
            now,
            c.delta_t_us,
            c.centroid_dt_us,
        ) {
            return None;
        }
        let (sw, su, sv) = self.patch.centroid;
        if sw <= 0.0 {
            return None;
        }
        // 1 px steps over the search range.
        let mut best = (f64::NEG_INFINITY, d0);
        let mut best_k = 0;
        let mut coarse = [f64::NEG_INFINITY; MAX_COARSE];
        for k in -steps..=steps {
            let d = centre0 + k as f64 * c.coarse_step_px;
            let s = self.patch.score(d);
            if let Some(slot) = coarse.get_mut((k + steps) as usize) {
                *slot = s;
            }
            if s > best.0 {
                best = (s, d);
                best_k = k;
            }
        }
        if steps > 0 && best_k.abs() == steps {
            return None;
        }
        if c.max_row_offset_px > 0.0 && c.coarse_step_px == 1.0 {
            // Rectified rows must match best near no vertical offset: the best scores one row
            // up, on the row and one row down, through a parabola, put the rows' offset at its
            // vertex. Where it is further than `max_row_offset_px` (or the scores have no
            // minimum near the row), an oblique edge's shift along the row measures the rows'
            // misalignment (the aperture problem), not the object's disparity.
            let m0 = -best.0;
            let [m_up, m_down] = [-1, 1].map(|dy| {
                (best_k - 1..=best_k + 1)
                    .map(|k| {
                        let d = (centre0 + k as f64) as i64;
                        self.patch
                            .row_offset_ssd(right, win, d, dy, now, c.delta_t_us)
                    })
                    .fold(f64::INFINITY, f64::min)
            });
            let curvature = m_up - 2.0 * m0 + m_down;
            if curvature.is_nan() || curvature <= 0.0 {
                return None;
            }
            let vertex = (m_up - m_down) / (2.0 * curvature);
            if (vertex + rows - at.row_offset_px).abs() > c.max_row_offset_px {
                return None;
            }
        }
        // The better whole-pixel neighbour brackets the optimum with the best shift: 0.1 px
        // steps from the best towards it (and one step the other way, in case the optimum
        // is just past the best).
        let centre = best.1;
        let neighbour = |k: i64| centre0 + k as f64 * c.coarse_step_px;
        let score_at = |patch: &Patch, k: i64| match usize::try_from(k + steps) {
            Ok(i) if k.abs() <= steps && i < MAX_COARSE => coarse[i],
            _ => patch.score(neighbour(k)),
        };
        let below = score_at(&self.patch, best_k - 1);
        let above = score_at(&self.patch, best_k + 1);
        let towards = if above > below { 1.0 } else { -1.0 };
        let fine = (c.coarse_step_px / c.fine_step_px).round() as i64;
        // The fine shifts fall in two whole-pixel offsets: one pass over the window each.
        let mut quads: [Option<Quadratic>; 2] = [None; 2];
        for k in (-1..fine).filter(|&k| k != 0) {
            let d = centre + towards * k as f64 * c.fine_step_px;
            let (off, frac) = self.patch.split(d);
            let q = match quads.iter().flatten().find(|q| q.off == off) {
                Some(q) => *q,
                None => {
                    let q = self.patch.quadratic(off);
                    if let Some(free) = quads.iter_mut().find(|q| q.is_none()) {
                        *free = Some(q);
                    }
                    q
                }
            };
            let s = q.at(frac);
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
}

/// Eqs. 6-7 computed the plain way, for the reference predictor: the same steps and rules as
/// [`Refiner::refine`] (window, centroid, 1 px then 0.1 px shifts, the row check), each score
/// summed directly over the surfaces ([`correlation`], [`row_offset_ssd`]: no buffers, no
/// skipped columns, no quadratic in the interpolation weight, no AVX2). Slow (allocation-free,
/// but every shift reads the whole window again).
pub(crate) fn refine_plain(
    left: &Sae,
    right: &Sae,
    at: &Around,
    now: i64,
    c: &DisparityConfig,
) -> Option<Refined> {
    let (u, v, r, d0) = (at.u, at.v, at.radius, at.disparity);
    if !(u.is_finite() && v.is_finite() && r.is_finite() && d0.is_finite()) {
        return None;
    }
    let reach = window_reach(c, r);
    let (cx, cy) = (u.round() as i64, v.round() as i64);
    let win = (cx - reach, cx + reach, cy - reach, cy + reach);
    let (x0, x1, y0, y1) = win;
    // The centre of mass of the left window's events of the last `centroid_dt_us`.
    let (mut sw, mut su, mut sv) = (0.0, 0.0, 0.0);
    for p in 0..2 {
        for y in y0..=y1 {
            for x in x0..=x1 {
                let w = ramp(left.at(p, x, y), now, c.centroid_dt_us);
                sw += w;
                su += w * x as f64;
                sv += w * y as f64;
            }
        }
    }
    if sw <= 0.0 {
        return None;
    }
    let rows = rows_read(c, at);
    let score = |d: f64| correlation(left, right, win, d, rows, now, c.delta_t_us);
    let steps = (c.search_px * search_scale(c, r) / c.coarse_step_px).round() as i64;
    let centre0 = d0.round();
    let shift = |k: i64| centre0 + k as f64 * c.coarse_step_px;
    let mut best = (f64::NEG_INFINITY, d0);
    let mut best_k = 0;
    for k in -steps..=steps {
        let s = score(shift(k));
        if s > best.0 {
            best = (s, shift(k));
            best_k = k;
        }
    }
    if steps > 0 && best_k.abs() == steps {
        return None;
    }
    if c.max_row_offset_px > 0.0 && c.coarse_step_px == 1.0 {
        let m0 = -best.0;
        let [m_up, m_down] = [-1, 1].map(|dy| {
            (best_k - 1..=best_k + 1)
                .map(|k| {
                    let dy = rows + dy as f64;
                    row_offset_ssd(left, right, win, shift(k) as i64, dy, now, c.delta_t_us)
                })
                .fold(f64::INFINITY, f64::min)
        });
        let curvature = m_up - 2.0 * m0 + m_down;
        if curvature.is_nan() || curvature <= 0.0 {
            return None;
        }
        let vertex = (m_up - m_down) / (2.0 * curvature);
        if (vertex + rows - at.row_offset_px).abs() > c.max_row_offset_px {
            return None;
        }
    }
    let centre = best.1;
    let towards = if score(shift(best_k + 1)) > score(shift(best_k - 1)) {
        1.0
    } else {
        -1.0
    };
    let fine = (c.coarse_step_px / c.fine_step_px).round() as i64;
    for k in (-1..fine).filter(|&k| k != 0) {
        let d = centre + towards * k as f64 * c.fine_step_px;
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

/// [`Refiner::refine`] with a refiner made for the call (allocates: tests only).
#[cfg(test)]
fn refine(left: &Sae, right: &Sae, at: &Around, now: i64, c: &DisparityConfig) -> Option<Refined> {
    Refiner::new(c).refine(left, right, at, now)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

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
                    row_offset_px: 0.0,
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

    /// Eq. 6 as printed: the raw product of the left and right shifted surfaces (eq. 7) over
    /// `win`, the right surface read at `u − d`.
    fn product(left: &Sae, right: &Sae, win: (i64, i64, i64, i64), d: f64, dt: f64) -> f64 {
        let (x0, x1, y0, y1) = win;
        let now = 40_000;
        let mut s = 0.0;
        for p in 0..2 {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    s += left.shifted(p, x, y, now, dt)
                        * right.shifted_at(p, x as f64 - d, y as f64, now, dt);
                }
            }
        }
        s
    }

    /// The departure from eq. 6 (module docs): a ball moving at a true disparity of 7.6 px,
    /// matched over 5-11 px in 0.1 px steps on the same window, is found at a whole pixel by
    /// eq. 6's raw product and within 0.15 px by the sum of squared differences (and by the
    /// refinement).
    #[test]
    fn the_papers_product_locks_to_whole_pixels_where_the_ssd_does_not() {
        let c = DisparityConfig::default();
        let (true_d, vx, vy) = (7.6, 0.1, -0.25);
        let (mut l, mut r) = (Sae::new(128, 128), Sae::new(128, 128));
        moving(&mut l, 60.0, 50.0, vx, vy, 3.0);
        moving(&mut r, 60.0 - true_d, 50.0, vx, vy, 3.0);
        let (u, v) = (60.0 + 40.0 * vx, 50.0 + 40.0 * vy);
        let h = (c.window_radii * 3.0).ceil();
        let win = (
            (u - h) as i64,
            (u + h) as i64,
            (v - h) as i64,
            (v + h) as i64,
        );
        let dt = c.delta_t_us;
        let grid = || (50..=110).map(|k| k as f64 * 0.1);
        let argmax = |f: &dyn Fn(f64) -> f64| {
            grid()
                .max_by(|a, b| f(*a).total_cmp(&f(*b)))
                .expect("a grid")
        };
        let by_product = argmax(&|d| product(&l, &r, win, d, dt));
        let by_ssd = argmax(&|d| correlation(&l, &r, win, d, 0.0, 40_000, dt));
        eprintln!("true {true_d} px: eq. 6's product {by_product:.1} px, SSD {by_ssd:.1} px");
        assert!(
            (by_product - by_product.round()).abs() < 0.05 && (by_product - true_d).abs() > 0.3,
            "product at {by_product}"
        );
        assert!((by_ssd - true_d).abs() <= 0.15, "SSD at {by_ssd}");
        let m = refine(
            &l,
            &r,
            &Around {
                u,
                v,
                radius: 3.0,
                disparity: 9.0,
                row_offset_px: 0.0,
            },
            40_000,
            &c,
        )
        .expect("found");
        assert!((m.d - true_d).abs() <= 0.15, "refined {}", m.d);
    }

    const AT: Around = Around {
        u: 60.0,
        v: 50.0,
        radius: 4.0,
        disparity: 5.0,
        row_offset_px: 0.0,
    };

    #[test]
    fn the_patch_scores_as_the_surfaces_do() {
        let (mut l, mut r) = (Sae::new(128, 128), Sae::new(128, 128));
        moving(&mut l, 60.0, 50.0, 0.2, 0.1, 3.0);
        moving(&mut r, 55.0, 50.0, 0.2, 0.1, 3.0);
        let win = (55, 75, 45, 65);
        let mut p = Patch::with_reach(12.0);
        assert!(p.fill(&l, &r, win, (0.0, 10.0), 0.0, 40_000, 50_000.0, 10_000.0));
        for d in [0.0, 3.3, 5.0, 7.9, 10.0] {
            let a = p.score(d);
            let b = correlation(&l, &r, win, d, 0.0, 40_000, 50_000.0);
            assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{d}: {a} vs {b}");
        }
        assert!(!p.fill(&l, &r, (0, 40, 0, 40), (0.0, 1.0), 0.0, 0, 1.0, 1.0));
    }

    #[test]
    fn skipping_empty_columns_changes_no_score() {
        // Sparse random surfaces (a few events per row, some rows empty), every shift.
        let mut rng = StdRng::seed_from_u64(3);
        let mut next = |m: u64| rng.random_range(0..m);
        for _ in 0..20 {
            let (mut l, mut r) = (Sae::new(64, 64), Sae::new(64, 64));
            for _ in 0..(5 + next(40)) {
                let (x, y, t) = (next(64) as f32, next(64) as f32, next(50_000) as i64);
                l.push(x, y, next(2) == 0, t);
                let (x, y, t) = (next(64) as f32, next(64) as f32, next(50_000) as i64);
                r.push(x, y, next(2) == 0, t);
            }
            let win = (20, 44, 20, 44);
            let mut p = Patch::with_reach(12.0);
            assert!(p.fill(&l, &r, win, (-6.0, 10.0), 0.0, 50_000, 50_000.0, 10_000.0));
            for k in -60..=100 {
                let d = k as f64 * 0.1;
                let (a, b) = (
                    p.score(d),
                    correlation(&l, &r, win, d, 0.0, 50_000, 50_000.0),
                );
                assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{d}: {a} vs {b}");
            }
        }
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

    /// The search widens for trackers larger than it, up to the window's reach.
    #[test]
    fn the_search_scales_with_the_radius_up_to_the_window() {
        let c = DisparityConfig::default();
        assert_eq!(c.search_px, 3.0);
        for (r, want) in [(0.5, 1.0), (3.0, 1.0), (6.0, 2.0), (12.0, 4.0), (40.0, 4.0)] {
            assert_eq!(search_scale(&c, r), want, "radius {r}");
        }
        assert_eq!(search_scale(&c, f64::NAN), 1.0);
        let wide = DisparityConfig {
            search_px: 20.0,
            ..c
        };
        assert_eq!(
            search_scale(&wide, 40.0),
            1.0,
            "a search wider than the window"
        );
    }

    #[test]
    fn the_row_offset_score_equals_its_plain_reference() {
        let c = DisparityConfig::default();
        let (mut l, mut r) = (Sae::new(128, 128), Sae::new(128, 128));
        moving(&mut l, 60.0, 50.0, 0.2, 0.1, 3.0);
        moving(&mut r, 55.7, 51.0, 0.2, 0.1, 3.0);
        let mut refiner = Refiner::new(&c);
        let win = (58, 78, 44, 64);
        assert!(
            refiner
                .patch
                .fill(&l, &r, win, (0.0, 10.0), 0.0, 40_000, 50_000.0, 10_000.0)
        );
        let mut nonzero = 0;
        for d in 2..7 {
            for dy in [-1, 1] {
                let fast = refiner
                    .patch
                    .row_offset_ssd(&r, win, d, dy, 40_000, 50_000.0);
                let plain = row_offset_ssd(&l, &r, win, d, dy as f64, 40_000, 50_000.0);
                assert!(
                    (fast - plain).abs() <= 1e-9 * plain.max(1.0),
                    "{fast} vs {plain}"
                );
                nonzero += usize::from(plain > 0.0);
            }
        }
        assert!(nonzero > 5);
    }

    #[test]
    fn rows_out_of_line_are_refused() {
        // The same moving ball in both cameras, 4.3 px apart: measured on aligned rows, refused
        // when the right camera's rows are one or two pixels off.
        let c = DisparityConfig::default();
        for (dy, measured) in [(0.0, true), (1.0, false), (-2.0, false)] {
            let (l, r, at) = ball_rows_apart(dy, 0.0);
            let got = refine(&l, &r, &at, 40_000, &c);
            assert_eq!(got.is_some(), measured, "dy {dy}: {got:?}");
            if let Some(m) = got {
                assert!((m.d - 4.3).abs() < 0.15, "{m:?}");
            }
        }
    }

    /// The same obliquely moving ball in both cameras, 4.3 px apart, the right camera's `dy`
    /// rows lower, and where to look with the rows' expected offset `row_offset_px`.
    fn ball_rows_apart(dy: f64, row_offset_px: f64) -> (Sae, Sae, Around) {
        let (mut l, mut r) = (Sae::new(128, 128), Sae::new(128, 128));
        moving(&mut l, 60.0, 50.0, 0.2, 0.1, 3.0);
        moving(&mut r, 55.7, 50.0 + dy, 0.2, 0.1, 3.0);
        let at = Around {
            u: 68.0,
            v: 54.0,
            radius: 3.0,
            disparity: 4.0,
            row_offset_px,
        };
        (l, r, at)
    }

    #[test]
    fn rows_half_a_pixel_apart_are_matched_between_them() {
        // The right camera's cells sample an obliquely moving ball a fraction of a row lower
        // (its rows' expected offset): matched between the rows, the disparity is the true
        // 4.3 px to the 0.1 px step; on whole rows the outline's rows differ, and along an
        // oblique motion that misalignment reads as disparity (measured: 0.2-0.3 px off).
        for dy in [0.3, 0.5, 0.7] {
            let (l, r, at) = ball_rows_apart(dy, dy);
            let [between, whole] = [true, false].map(|interpolate_rows| {
                let c = DisparityConfig {
                    interpolate_rows,
                    ..DisparityConfig::default()
                };
                let fast = refine(&l, &r, &at, 40_000, &c).map(|m| m.d);
                assert_eq!(fast, refine_plain(&l, &r, &at, 40_000, &c).map(|m| m.d));
                (fast.expect("measured") - 4.3).abs()
            });
            assert!(between <= 0.1 + 1e-9, "dy {dy}: {between:.2} px off");
            assert!(
                whole > between,
                "dy {dy}: whole rows {whole:.2}, between {between:.2}"
            );
        }
    }

    #[test]
    fn the_plain_refinement_equals_the_buffered_one() {
        let c = DisparityConfig::default();
        let mut fast = Refiner::new(&c);
        let (mut l, mut r) = (Sae::new(128, 128), Sae::new(128, 128));
        moving(&mut l, 60.0, 50.0, 0.2, 0.1, 3.0);
        moving(&mut r, 55.7, 50.0, 0.2, 0.1, 3.0);
        let mut measured = 0;
        for d in [2.0, 3.0, 4.0, 4.6, 5.0, 6.0, 7.0] {
            for (u, v) in [(68.0, 54.0), (66.5, 53.2), (20.0, 20.0)] {
                let at = Around {
                    u,
                    v,
                    radius: 3.0,
                    disparity: d,
                    // Both honour the rows' expected offset (see `crate::cells`).
                    row_offset_px: if d > 4.5 { 0.4 } else { 0.0 },
                };
                let (a, b) = (
                    fast.refine(&l, &r, &at, 40_000),
                    refine_plain(&l, &r, &at, 40_000, &c),
                );
                assert_eq!(a.is_some(), b.is_some(), "{at:?}: {a:?} {b:?}");
                if let (Some(a), Some(b)) = (a, b) {
                    measured += 1;
                    // The same shift; the scores and the centroid to rounding.
                    assert_eq!(a.d, b.d, "{at:?}");
                    assert!(
                        (a.u - b.u).abs() < 1e-9 && (a.v - b.v).abs() < 1e-9,
                        "{a:?} {b:?}"
                    );
                    assert!((a.peak - b.peak).abs() <= 1e-9 * a.peak.abs().max(1.0));
                }
            }
        }
        assert!(measured >= 8, "{measured} measured");
    }

    #[test]
    fn the_avx2_refinement_equals_the_generic_one() {
        let c = DisparityConfig::default();
        let mut dispatched = Refiner::new(&c);
        assert!(
            dispatched.avx2,
            "this test compares the AVX2 path and needs a processor with AVX2"
        );
        let mut generic = Refiner::new(&c);
        let (mut l, mut r) = (Sae::new(128, 128), Sae::new(128, 128));
        moving(&mut l, 60.0, 50.0, 0.2, 0.1, 3.0);
        moving(&mut r, 55.7, 50.0, 0.2, 0.1, 3.0);
        for d in [3.0, 4.0, 5.0, 6.0, 7.0] {
            let at = Around {
                u: 68.0,
                v: 54.0,
                radius: 3.0,
                disparity: d,
                row_offset_px: 0.0,
            };
            let a = dispatched.refine(&l, &r, &at, 40_000);
            // The true 4.3 px is inside the searched 0-10 px except from 7 (4-10): its best
            // whole shift is the range's end, so there is no measurement.
            assert_eq!(a.is_some(), d < 7.0, "from {d}: {a:?}");
            assert_eq!(a, generic.refine_any(&l, &r, &at, 40_000));
        }
    }
}
