//! Where an SAE cell's events lie on the rectified image plane.
//!
//! Eq. 5 records an event at the SAE cell nearest its rectified position, so a cell stands for
//! the raw pixels rounded into it, whose rectified positions lie up to half a pixel away. On
//! the paper's rig (identical distortion-free cameras) rectification maps every raw pixel onto
//! a cell exactly; on any other rig the offset `rectified − cell` drifts slowly across the
//! image (a focal length rescaled by 1 % cycles through a whole pixel every 100 px) and is
//! locally the same for every pixel of an object. Eq. 6 matches the two cameras' *cells*, so
//! the disparity it finds is `d_cells = d − o_L + o_R`, off by the local mean offsets of the
//! left and the right window: up to ±0.5 px, several per cent of a ball's disparity at a few
//! metres (measured on dvs128-4mm before this correction: −0.38 px mean over simulated throws
//! against −0.08 px on the paper's rig). [`CellOffsets::mean`] gives the offset of a window, so
//! that the predictor measures `d = d_cells + o_L − o_R` and the position `p_cells + o_L`.

/// Per SAE cell: the sum of the offsets `rectified − cell` of the raw pixels rounded into it,
/// and their number (cells no pixel rounds into never hold events).
#[derive(Clone, Debug)]
pub(crate) struct CellOffsets {
    width: usize,
    height: usize,
    sum: Vec<[f64; 2]>,
    pixels: Vec<u32>,
}

impl CellOffsets {
    /// No pixels yet, for a `width` × `height` grid of cells.
    pub(crate) fn new(width: u16, height: u16) -> Self {
        let n = width as usize * height as usize;
        CellOffsets {
            width: width as usize,
            height: height as usize,
            sum: vec![[0.0; 2]; n],
            pixels: vec![0; n],
        }
    }

    /// A raw pixel at rectified `(u, v)` rounds into `cell` (an index into the grid, row by
    /// row; out-of-grid cells are ignored).
    pub(crate) fn add(&mut self, cell: u32, u: f32, v: f32) {
        let i = cell as usize;
        if let (Some(s), Some(n)) = (self.sum.get_mut(i), self.pixels.get_mut(i)) {
            let (x, y) = ((i % self.width) as f64, (i / self.width) as f64);
            s[0] += u as f64 - x;
            s[1] += v as f64 - y;
            *n += 1;
        }
    }

    /// The mean offset `rectified − cell` of the raw pixels rounded into the cells within
    /// `reach` of `(u, v)` (a square window, clipped to the grid): the shift that takes the
    /// window's cell coordinates to rectified ones; `[0, 0]` where no pixel rounds into it.
    pub(crate) fn mean(&self, u: f64, v: f64, reach: i64) -> [f64; 2] {
        if !(u.is_finite() && v.is_finite()) {
            return [0.0; 2];
        }
        let (cx, cy) = (u.round() as i64, v.round() as i64);
        let clip = |c: i64, n: usize| (c - reach).max(0)..=(c + reach).min(n as i64 - 1);
        let mut acc = [0.0; 2];
        let mut n = 0u64;
        for y in clip(cy, self.height) {
            let row = y as usize * self.width;
            for x in clip(cx, self.width) {
                let i = row + x as usize;
                acc[0] += self.sum[i][0];
                acc[1] += self.sum[i][1];
                n += self.pixels[i] as u64;
            }
        }
        if n == 0 {
            return [0.0; 2];
        }
        acc.map(|a| a / n as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid whose pixel `(x, y)` lies at rectified `(a x + b, y + c)`, rounded as the SAE does.
    fn affine(a: f32, b: f32, c: f32) -> CellOffsets {
        let mut o = CellOffsets::new(128, 128);
        for y in 0..128 {
            for x in 0..128 {
                let (u, v) = (a * x as f32 + b, y as f32 + c);
                let (cx, cy) = ((u + 0.5).floor(), (v + 0.5).floor());
                if (0.0..128.0).contains(&cx) && (0.0..128.0).contains(&cy) {
                    o.add((cy as u32) * 128 + cx as u32, u, v);
                }
            }
        }
        o
    }

    #[test]
    fn an_integer_mapping_has_no_offset() {
        let o = affine(1.0, 3.0, -2.0);
        assert_eq!(o.mean(60.0, 60.0, 6), [0.0, 0.0]);
    }

    #[test]
    fn a_fractional_shift_is_the_offset_everywhere() {
        // Rectified = raw + 1.25: rounded down to raw + 1, so rectified − cell = +0.25.
        let o = affine(1.0, 1.25, 0.4);
        for (u, v) in [(10.0, 10.0), (64.0, 70.0), (120.0, 3.0)] {
            let [dx, dy] = o.mean(u, v, 5);
            assert!(
                (dx - 0.25).abs() < 1e-5 && (dy - 0.4).abs() < 1e-5,
                "{dx} {dy}"
            );
        }
    }

    #[test]
    fn a_rescaled_grid_has_the_local_mean_offset() {
        // Rectified = 0.99 raw + 0.6: the offset drifts by 0.01 px per pixel; the window's mean
        // is the mean over the raw pixels rounded into it, which the direct sum gives.
        let (a, b) = (0.99f32, 0.6f32);
        let o = affine(a, b, 0.0);
        for u in [20.0, 64.0, 100.0] {
            let reach = 4;
            let mut acc = 0.0;
            let mut n = 0;
            for x in 0..128 {
                let r = a * x as f32 + b;
                let cell = (r + 0.5).floor();
                if (cell as f64 - u).abs() <= reach as f64 {
                    acc += (r - cell) as f64;
                    n += 1;
                }
            }
            let [dx, _] = o.mean(u, 64.0, reach);
            assert!(
                (dx - acc / n as f64).abs() < 1e-6,
                "{u}: {dx} vs {}",
                acc / n as f64
            );
        }
    }

    #[test]
    fn outside_the_grid_or_non_finite_is_no_offset() {
        let o = affine(1.0, 1.25, 0.0);
        assert_eq!(o.mean(f64::NAN, 3.0, 4), [0.0, 0.0]);
        assert_eq!(o.mean(-50.0, 3.0, 4), [0.0, 0.0]);
        // Clipped at the border, it is still the border cells' offset.
        let [dx, _] = o.mean(-2.0, 3.0, 4);
        assert!((dx - 0.25).abs() < 1e-6, "{dx}");
    }
}
