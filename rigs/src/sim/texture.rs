//! Smooth deterministic textures (value noise) for boards, walls and backgrounds.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[inline]
fn floor_i64(v: f64) -> i64 {
    let t = v as i64;
    if (t as f64) > v { t - 1 } else { t }
}

/// Value noise on a `size x size` lattice with `cell` metres between nodes, wrapped, with a
/// smooth (smoothstep) bilinear interpolation, summed over `octaves` halving cells. Values lie
/// in about `[-1, 1]`.
#[derive(Clone, Debug)]
pub struct Texture {
    cell: f64,
    octaves: u32,
    /// The sum of the octaves' amplitudes.
    norm: f64,
    lattice: Box<[f32; SIZE * SIZE]>,
}

/// The lattice's side (a power of two: coordinates wrap with a mask).
const SIZE: usize = 64;

impl Texture {
    /// A texture from `seed`.
    pub fn new(seed: u64, cell: f64, octaves: u32) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut lattice = Box::new([0.0f32; SIZE * SIZE]);
        for v in lattice.iter_mut() {
            *v = rng.random_range(-1.0f32..1.0);
        }
        let octaves = octaves.max(1);
        // The amplitudes' sum, added as `at` used to add it (the same bits).
        let (mut norm, mut amp) = (0.0, 1.0);
        for _ in 0..octaves {
            norm += amp;
            amp *= 0.5;
        }
        Texture {
            cell,
            octaves,
            norm,
            lattice,
        }
    }

    #[inline]
    fn node(&self, i: i64, j: i64) -> f64 {
        // The lattice side is a power of two: wrap with a mask.
        let m = SIZE as i64 - 1;
        self.lattice[(((i & m) * (m + 1) + (j & m)) as usize) & (SIZE * SIZE - 1)] as f64
    }

    #[inline]
    fn octave(&self, x: f64, y: f64) -> f64 {
        let (i, j) = (floor_i64(x), floor_i64(y));
        let (fx, fy) = (i as f64, j as f64);
        let s = |t: f64| t * t * (3.0 - 2.0 * t);
        let (tx, ty) = (s(x - fx), s(y - fy));
        let a = self.node(i, j) * (1.0 - tx) + self.node(i + 1, j) * tx;
        let b = self.node(i, j + 1) * (1.0 - tx) + self.node(i + 1, j + 1) * tx;
        a * (1.0 - ty) + b * ty
    }

    /// This texture over `[lo, hi]` (metres) as a [`Raster`] an eighth of its finest octave's
    /// cell apart.
    pub fn raster(&self, lo: (f64, f64), hi: (f64, f64)) -> Raster {
        let finest = self.cell / (1u64 << (self.octaves - 1).min(60)) as f64;
        Raster::new(self, lo, hi, finest / 8.0)
    }

    /// The texture at `(x, y)` metres.
    #[inline]
    pub fn at(&self, x: f64, y: f64) -> f64 {
        let mut sum = 0.0;
        let mut amp = 1.0;
        let mut scale = 1.0 / self.cell;
        for k in 0..self.octaves {
            // Offset octaves so they do not share lattice nodes.
            let o = k as f64 * 17.31;
            sum += amp * self.octave(x * scale + o, y * scale - o);
            amp *= 0.5;
            scale *= 2.0;
        }
        sum / self.norm
    }
}

/// A [`Texture`] sampled on a square grid over a rectangle and read back by bilinear
/// interpolation: one lookup of four values instead of an evaluation per octave, for a moving
/// board redrawn many times. With the grid an eighth of the finest octave's cell, it lies
/// within 1 % of the texture's range of the texture itself (the test's bound; 0.7 % measured,
/// and the interpolation's error grows with the square of the step); outside its rectangle it
/// holds the value at the nearest edge.
#[derive(Clone, Debug)]
pub struct Raster {
    x0: f64,
    y0: f64,
    inv_step: f64,
    nx: usize,
    ny: usize,
    values: Vec<f32>,
}

impl Raster {
    /// The most samples a side (4 MiB at most: a coarser step beyond).
    pub const MAX_SIDE: usize = 1024;

    /// Samples `texture` every `step` metres over `[x0, x1] x [y0, y1]` (at most
    /// [`Raster::MAX_SIDE`] samples a side).
    pub fn new(texture: &Texture, (x0, y0): (f64, f64), (x1, y1): (f64, f64), step: f64) -> Self {
        let span = (x1 - x0).max(y1 - y0).max(0.0);
        let step = step.max(span / (Self::MAX_SIDE - 2) as f64).max(1e-9);
        let nx = ((x1 - x0).max(0.0) / step).ceil() as usize + 2;
        let ny = ((y1 - y0).max(0.0) / step).ceil() as usize + 2;
        let mut values = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                values.push(texture.at(x0 + i as f64 * step, y0 + j as f64 * step) as f32);
            }
        }
        Raster {
            x0,
            y0,
            inv_step: 1.0 / step,
            nx,
            ny,
            values,
        }
    }

    /// The texture at `(x, y)` metres, interpolated.
    #[inline]
    pub fn at(&self, x: f64, y: f64) -> f64 {
        let gx = ((x - self.x0) * self.inv_step).clamp(0.0, (self.nx - 1) as f64);
        let gy = ((y - self.y0) * self.inv_step).clamp(0.0, (self.ny - 1) as f64);
        let (i, j) = (
            (gx as usize).min(self.nx - 2),
            (gy as usize).min(self.ny - 2),
        );
        let (fx, fy) = (gx - i as f64, gy - j as f64);
        let k = j * self.nx + i;
        let v = |k: usize| self.values[k] as f64;
        let a = v(k) + (v(k + 1) - v(k)) * fx;
        let b = v(k + self.nx) + (v(k + self.nx + 1) - v(k + self.nx)) * fx;
        a + (b - a) * fy
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_raster_is_the_texture() {
        let t = Texture::new(5, 0.02, 2);
        // The finest octave's cell is 0.01 m: an eighth of it.
        let r = t.raster((-0.05, -0.05), (0.25, 0.25));
        let (mut worst, mut lo, mut hi) = (0.0f64, f64::MAX, f64::MIN);
        for a in 0..300 {
            for b in 0..300 {
                let (x, y) = (-0.05 + a as f64 * 0.001003, -0.05 + b as f64 * 0.000997);
                let want = t.at(x, y);
                worst = worst.max((r.at(x, y) - want).abs());
                (lo, hi) = (lo.min(want), hi.max(want));
            }
        }
        assert!(
            worst < 0.01 * (hi - lo),
            "{worst} of a range of {}",
            hi - lo
        );
        // Exact at the nodes (but for the f32 rounding); the nearest edge outside.
        assert!((r.at(0.0, 0.0) - t.at(0.0, 0.0)).abs() < 1e-6);
        assert!((r.at(-1.0, 0.0) - t.at(-0.05, 0.0)).abs() < 1e-6);
        assert!((r.at(0.1, 9.0) - r.at(0.1, 0.25 + 0.00125)).abs() < 1e-6);
    }

    #[test]
    fn bounded_smooth_and_deterministic() {
        let a = Texture::new(3, 0.1, 3);
        let b = Texture::new(3, 0.1, 3);
        let mut max_step: f64 = 0.0;
        for k in 0..1000 {
            let x = k as f64 * 0.001;
            let v = a.at(x, 0.37);
            assert!((-1.0..=1.0).contains(&v));
            assert_eq!(v, b.at(x, 0.37));
            max_step = max_step.max((a.at(x + 0.001, 0.37) - v).abs());
        }
        assert!(max_step < 0.2, "{max_step}");
        assert_ne!(a.at(0.5, 0.5), Texture::new(4, 0.1, 3).at(0.5, 0.5));
    }
}
