//! One LED switched at given instants, seen by one sensor: the simulated DVS of the latency
//! bench.

use nalgebra::Vector2;

use super::sensor::Sensor;
use super::{PixelParams, SimError};
use crate::camera::CameraModel;
use crate::event::Event;

/// The LED and its surroundings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LedToggleConfig {
    /// Where the LED's image lies, pixels.
    pub centre_px: Vector2<f64>,
    /// Its image's 1σ radius (lens blur and disc), pixels.
    pub sigma_px: f64,
    /// Peak intensity when on, relative to white (1.0).
    pub peak: f64,
    /// The background's intensity.
    pub background: f64,
}

impl Default for LedToggleConfig {
    fn default() -> Self {
        LedToggleConfig {
            centre_px: Vector2::new(63.5, 63.5),
            sigma_px: 1.5,
            peak: 10.0,
            background: 0.3,
        }
    }
}

/// A streaming LED-toggle simulation: call [`LedToggle::run_until`] with the LED state
/// changes as they are decided (the latency bench does not know its future).
pub struct LedToggle {
    sensor: Sensor,
    spot: Vec<(usize, f64)>,
    background: f64,
    on: bool,
    t_us: f64,
    out: Vec<Event>,
}

impl LedToggle {
    /// A sensor of `camera` looking at the LED, off, from time 0.
    pub fn new(
        camera: CameraModel,
        params: &PixelParams,
        config: &LedToggleConfig,
        seed: u64,
    ) -> Result<Self, SimError> {
        params.validate().map_err(SimError::Config)?;
        let sensor = Sensor::new(camera, *params, seed, config.background, 0.0);
        let mut spot = Vec::new();
        let reach = (3.0 * config.sigma_px).ceil() as i64 + 1;
        let (cx, cy) = (
            config.centre_px.x.round() as i64,
            config.centre_px.y.round() as i64,
        );
        for y in (cy - reach).max(0)..=(cy + reach).min(camera.height as i64 - 1) {
            for x in (cx - reach).max(0)..=(cx + reach).min(camera.width as i64 - 1) {
                let d2 = (x as f64 - config.centre_px.x).powi(2)
                    + (y as f64 - config.centre_px.y).powi(2);
                let w = config.peak * libm::exp(-d2 / (2.0 * config.sigma_px * config.sigma_px));
                if w > 1e-3 * config.peak {
                    spot.push(((y * camera.width as i64 + x) as usize, w));
                }
            }
        }
        if spot.is_empty() {
            return Err(SimError::Placement(
                "the LED's image lies outside the sensor".into(),
            ));
        }
        Ok(LedToggle {
            sensor,
            spot,
            background: config.background,
            on: false,
            t_us: 0.0,
            out: Vec::new(),
        })
    }

    /// The pixels the LED lights, with their peak added intensity.
    pub fn spot(&self) -> &[(usize, f64)] {
        &self.spot
    }

    /// Switches the LED at `t_us` (not earlier than the last call).
    pub fn switch(&mut self, t_us: f64, on: bool) {
        if on == self.on {
            return;
        }
        self.on = on;
        for &(i, w) in &self.spot {
            let v = self.background + if on { w } else { 0.0 };
            self.sensor.set_intensity(i, t_us.max(self.t_us), v);
        }
    }

    /// Simulates up to `t_us` and returns the events up to it.
    pub fn run_until(&mut self, t_us: f64) -> &[Event] {
        self.sensor.flush(t_us, &mut self.out);
        self.t_us = self.t_us.max(t_us);
        &self.out
    }
}
