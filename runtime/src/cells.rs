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

/// Cells further than this from every raw pixel's rectified position stay empty, px: they lie
/// beyond the image (a raw pixel covers at most about 1.4 cells where rectification stretches
/// the image most, so no cell inside it is further than this from its nearest pixel).
const MAX_FILL_DISTANCE_PX: f32 = std::f32::consts::SQRT_2;

/// For each raw pixel (by index), a second cell its events also go to ([`Sae::OUTSIDE`] for
/// none), so that no cell inside the image is empty.
///
/// Rounding each raw pixel's rectified position to its cell leaves *holes*: where the
/// rectification stretches the image (a lens's barrel distortion undone, a focal length
/// rescaled upwards) some cells receive no pixel. On the dvs128-4mm rig 6 % of the central
/// 64 x 64 cells are holes, at places that differ between the two cameras, so their surfaces
/// differ in a pattern eq. 6's matching reads as disparity. A hole takes the events of the
/// raw pixel whose rectified position is nearest its centre (the nearest-neighbour
/// resampling of an image's rectification), among the pixels not already filling another
/// hole; cells further than [`MAX_FILL_DISTANCE_PX`] from every pixel stay empty.
///
/// `cells[i]` and `positions[i]` are raw pixel `i`'s cell (or [`Sae::OUTSIDE`]) and rectified
/// position (NaN for none) on a `width` x `height` grid of cells.
///
/// [`Sae::OUTSIDE`]: crate::sae::Sae::OUTSIDE
pub(crate) fn hole_fills(
    cells: &[u32],
    positions: &[[f32; 2]],
    width: usize,
    height: usize,
) -> Vec<u32> {
    use crate::sae::Sae;
    let n = width * height;
    // The raw pixels rounded into each cell.
    let mut into: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, &c) in cells.iter().enumerate() {
        if let Some(list) = into.get_mut(c as usize) {
            list.push(i);
        }
    }
    let mut fill = vec![Sae::OUTSIDE; cells.len()];
    let mut candidates: Vec<(f32, usize)> = Vec::new();
    for cell in 0..n {
        if !into[cell].is_empty() {
            continue;
        }
        let (cx, cy) = ((cell % width) as i64, (cell / width) as i64);
        candidates.clear();
        for y in (cy - 2).max(0)..=(cy + 2).min(height as i64 - 1) {
            for x in (cx - 2).max(0)..=(cx + 2).min(width as i64 - 1) {
                for &i in &into[y as usize * width + x as usize] {
                    let [u, v] = positions[i];
                    let dist = (u - cx as f32).hypot(v - cy as f32);
                    if dist <= MAX_FILL_DISTANCE_PX {
                        candidates.push((dist, i));
                    }
                }
            }
        }
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        if let Some(&(_, i)) = candidates.iter().find(|(_, i)| fill[*i] == Sae::OUTSIDE) {
            fill[i] = cell as u32;
        }
    }
    fill
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sae::Sae;

    #[test]
    fn a_stretched_grid_has_its_holes_filled_by_the_nearest_pixel() {
        // Raw pixel x lies at rectified 1.25 x (one row): cells 0, 1, 2(.5 -> 3), 4, 5, 6(.25),
        // ... receive pixels; the holes between take the nearest pixel.
        let (w, h) = (17usize, 1usize);
        let positions: Vec<[f32; 2]> = (0..12).map(|x| [1.25 * x as f32, 0.0]).collect();
        let cells: Vec<u32> = positions
            .iter()
            .map(|[u, _]| {
                let c = (u + 0.5).floor() as usize;
                if c < w { c as u32 } else { Sae::OUTSIDE }
            })
            .collect();
        let fill = hole_fills(&cells, &positions, w, h);
        let mut covered = vec![false; w];
        for (i, &c) in cells.iter().enumerate() {
            for c in [c, fill[i]] {
                if let Some(k) = covered.get_mut(c as usize) {
                    *k = true;
                }
            }
        }
        // Every cell up to 1.41 px past the last pixel (13.75) is covered, none beyond.
        assert!(covered[..=15].iter().all(|&k| k), "{covered:?}");
        assert!(!covered[16]);
        for (i, &c) in fill.iter().enumerate() {
            if c != Sae::OUTSIDE {
                // The filling pixel is the hole's nearest, within 1.41 px.
                let d = (positions[i][0] - c as f32).abs();
                assert!(d <= MAX_FILL_DISTANCE_PX, "pixel {i} fills cell {c} at {d}");
                let nearest = positions
                    .iter()
                    .map(|p| (p[0] - c as f32).abs())
                    .fold(f32::INFINITY, f32::min);
                assert_eq!(d, nearest, "cell {c}");
            }
        }
    }

    #[test]
    fn an_exact_grid_has_no_holes_to_fill() {
        let (w, h) = (8usize, 8usize);
        let positions: Vec<[f32; 2]> = (0..w * h)
            .map(|i| [(i % w) as f32, (i / w) as f32])
            .collect();
        let cells: Vec<u32> = (0..(w * h) as u32).collect();
        assert!(
            hole_fills(&cells, &positions, w, h)
                .iter()
                .all(|&c| c == Sae::OUTSIDE)
        );
    }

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
