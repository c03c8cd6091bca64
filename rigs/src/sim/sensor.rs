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

use super::pixel::{Pixel, PixelParams};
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
    active: Vec<u32>,
    is_active: Vec<bool>,
    rng: ChaCha8Rng,
    jitter: Option<Normal<f64>>,
    raw: Vec<(f64, u32, bool)>,
    pending: Vec<(i64, u32, bool)>,
    noise_next_us: f64,
    flushed_to_us: f64,
    bus_free_us: f64,
    last_out_us: i64,
    emitted: u64,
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
        let mut s = Sensor {
            model,
            rays,
            params,
            pixels,
            intensity: vec![initial as f32; n],
            active: Vec::new(),
            is_active: vec![false; n],
            rng,
            jitter,
            raw: Vec::new(),
            pending: Vec::new(),
            noise_next_us: t0_us,
            flushed_to_us: t0_us,
            bus_free_us: f64::NEG_INFINITY,
            last_out_us: i64::MIN,
            emitted: 0,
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
        let u = libm::log(v as f64 + self.params.dark_offset);
        let p = &mut self.pixels[index];
        *p = Pixel::at_rest(u, self.params.tau_us(v as f64), t_us, p.c_on, p.c_off);
    }

    /// Pixel `index` sees linear intensity `value` from `t_us` on.
    #[inline]
    pub fn set_intensity(&mut self, index: usize, t_us: f64, value: f64) {
        let v = value.max(0.0) as f32;
        if self.intensity[index] == v {
            return;
        }
        self.intensity[index] = v;
        let u = libm::log(v as f64 + self.params.dark_offset);
        let tau = self.params.tau_us(v as f64);
        let refr = self.params.refractory_us;
        let raw = &mut self.raw;
        let idx = index as u32;
        self.pixels[index].set_input(t_us, u, tau, refr, |t, on| raw.push((t, idx, on)));
        self.commit_raw();
        if !self.is_active[index] {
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
        let refr = self.params.refractory_us;
        let mut i = 0;
        while i < self.active.len() {
            let idx = self.active[i] as usize;
            let raw = &mut self.raw;
            let p = &mut self.pixels[idx];
            p.advance(t_us, refr, |t, on| raw.push((t, idx as u32, on)));
            if p.settled() {
                self.is_active[idx] = false;
                self.active.swap_remove(i);
            } else {
                i += 1;
            }
        }
        while self.noise_next_us <= t_us {
            let t = self.noise_next_us;
            let idx = self.rng.random_range(0..self.pixels.len()) as u32;
            let on = self.rng.random::<f64>() < self.params.noise_on_fraction;
            self.raw.push((t, idx, on));
            self.noise_next_us = t + self.noise_gap_us();
        }
        self.commit_raw();
        // One u64 key (time, then pixel) sorts faster than the tuple.
        self.pending
            .sort_unstable_by_key(|e| ((e.0 as u64) << 24) | e.1 as u64);
        let limit = t_us.floor() as i64;
        let split = self.pending.partition_point(|e| e.0 <= limit);
        let w = self.model.width as u32;
        for &(t, idx, on) in &self.pending[..split] {
            let mut t = t as f64;
            if let Some(b) = self.params.bus_limit_hz {
                t = t.max(self.bus_free_us);
                self.bus_free_us = t + 1e6 / b;
            }
            // Jitter near a flush boundary must not make the stream go backwards.
            let t = (t.round() as i64).max(self.last_out_us);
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

    /// Jitters and quantises the raw events into the pending list.
    fn commit_raw(&mut self) {
        for (t, idx, on) in self.raw.drain(..) {
            let j = match self.jitter {
                Some(j) => j.sample(&mut self.rng),
                None => 0.0,
            };
            self.pending.push(((t + j).round() as i64, idx, on));
        }
    }
}
