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

#[cfg(test)]
mod tests {
    use super::*;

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
