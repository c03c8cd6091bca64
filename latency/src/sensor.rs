//! What sees the LED. The simulated sensors follow the paper's model exactly: a frame camera
//! captures at fixed frame times (so an edge waits `U(0, Δt)` for the next frame) and then
//! delivers and detects after `N(μ, σ)`; a DVS detects after `N(μ, σ)`. Their parameters are
//! the rows of Tables I and II.

use std::sync::{Arc, Mutex};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::bench::BenchError;
use crate::paper::Row;
use evade_rigs::clock::Clock;
use evade_rigs::mavlink::emulator::LedLine;

/// Something that detects the LED's changes.
pub trait ChangeSensor {
    /// Waits for the change to `on` that happens at or after `after_us`, at most until
    /// `deadline_us`; returns the detection time (µs) or `None` on a miss.
    fn detect(
        &mut self,
        on: bool,
        after_us: f64,
        deadline_us: f64,
    ) -> Result<Option<f64>, BenchError>;
    /// The frame period measured from the sensor's frame timestamps, ms (`None` for a DVS or
    /// before any frame).
    fn measured_frame_period_ms(&self) -> Option<f64>;
    /// A description for reports.
    fn describe(&self) -> String;
    /// Learns what the LED looks like by switching it a few times with `trigger` (the DVS
    /// region and background rate, a frame camera's on and off levels). Default: nothing.
    fn calibrate(&mut self, _trigger: &mut dyn crate::trigger::Trigger) -> Result<(), BenchError> {
        Ok(())
    }
}

/// A simulated sensor looking at an emulated LED.
pub struct SimSensor {
    row: Row,
    led: Arc<Mutex<LedLine>>,
    clock: Clock,
    rng: ChaCha8Rng,
    frame_phase_us: f64,
    /// Probability of never seeing an edge (to test misses).
    pub blind_probability: f64,
}

impl SimSensor {
    /// A sensor with the parameters of `row`.
    pub fn new(row: Row, led: Arc<Mutex<LedLine>>, clock: Clock, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let frame_phase_us = rng.random_range(0.0..row.dt_ms.max(1.0) * 1000.0);
        SimSensor {
            row,
            led,
            clock,
            rng,
            frame_phase_us,
            blind_probability: 0.0,
        }
    }
}

impl ChangeSensor for SimSensor {
    fn detect(
        &mut self,
        on: bool,
        after_us: f64,
        deadline_us: f64,
    ) -> Result<Option<f64>, BenchError> {
        let edge = self
            .led
            .lock()
            .map_err(|_| BenchError::Sensor("LED state poisoned".into()))?
            .next_edge(after_us - 1.0, on);
        let miss = self.rng.random::<f64>() < self.blind_probability;
        let Some(edge) = edge.filter(|_| !miss) else {
            self.clock.sleep_until_us(deadline_us);
            return Ok(None);
        };
        let d = if on { self.row.on } else { self.row.off };
        let capture = if self.row.dt_ms > 0.0 {
            let dt = self.row.dt_ms * 1000.0;
            self.frame_phase_us + ((edge - self.frame_phase_us) / dt).ceil() * dt
        } else {
            edge
        };
        let n = Normal::new(d.mu_ms * 1000.0, d.sigma_ms * 1000.0)
            .map_err(|e| BenchError::Sensor(e.to_string()))?
            .sample(&mut self.rng);
        let t = capture + n;
        if t > deadline_us {
            self.clock.sleep_until_us(deadline_us);
            return Ok(None);
        }
        self.clock.sleep_until_us(t);
        Ok(Some(t))
    }

    fn measured_frame_period_ms(&self) -> Option<f64> {
        (self.row.dt_ms > 0.0).then_some(self.row.dt_ms)
    }

    fn describe(&self) -> String {
        format!(
            "simulated {} ({} computer, paper Table {})",
            self.row.sensor,
            self.row.platform,
            if self.row.platform == "laptop" {
                "I"
            } else {
                "II"
            }
        )
    }
}
