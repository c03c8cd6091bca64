//! The hardware sensors: a DVS128 over USB (rigs' driver) with the burst detector, and (with the
//! `opencv` feature) a frame camera through OpenCV's videoio (V4L2/UVC) with the
//! region-of-interest threshold.
//!
//! Detection times are host times at which the data that shows the change arrived, so the
//! measured latency is the paper's round trip: command, pin, sensor, transfer, detection.
//! Neither has been run against a real device here.

use std::time::Duration;

use evade_rigs::dvs128::{self, Biases, Camera, NusbTransport, Role};
use evade_rigs::{Event, EventBatch};

use crate::bench::BenchError;
use crate::detect::DvsDetector;
use crate::sensor::ChangeSensor;
use crate::trigger::Trigger;
use evade_rigs::clock::Clock;

/// Calibration toggles each sensor asks for.
pub(crate) const CALIBRATION_TOGGLES: usize = 8;

/// A DVS128 watching the LED.
pub struct Dvs128Sensor {
    camera: Camera<NusbTransport>,
    clock: Clock,
    detector: Option<DvsDetector>,
    batch: EventBatch,
    /// Host µs minus DVS µs, the smallest seen (events arrive after they happen).
    offset_us: f64,
    serial: String,
}

impl Dvs128Sensor {
    /// Opens the DVS128 with `serial` (or the only one connected) and starts it.
    pub fn open(serial: Option<&str>, clock: Clock) -> Result<Self, BenchError> {
        let info = match serial {
            Some(s) => dvs128::find(s),
            None => dvs128::list().and_then(|mut l| {
                let found = l.iter().map(|d| d.serial.clone()).collect();
                match l.len() {
                    1 => Ok(l.remove(0)),
                    _ => Err(dvs128::UsbError::NotFound {
                        serial: None,
                        found,
                    }),
                }
            }),
        }
        .map_err(|e| BenchError::Sensor(e.to_string()))?;
        let mut camera = info.open().map_err(|e| BenchError::Sensor(e.to_string()))?;
        camera
            .configure(Role::Master, &Biases::FAST)
            .and_then(|()| camera.start())
            .map_err(|e| BenchError::Sensor(e.to_string()))?;
        Ok(Dvs128Sensor {
            serial: info.serial.clone(),
            camera,
            clock,
            detector: None,
            batch: EventBatch::default(),
            offset_us: f64::INFINITY,
        })
    }

    /// Reads one transfer; returns its events' host arrival time.
    fn read(&mut self) -> Result<Option<f64>, BenchError> {
        let got = self
            .camera
            .next_batch(&mut self.batch, Duration::from_millis(2))
            .map_err(|e| BenchError::Sensor(e.to_string()))?;
        let now = self.clock.now_us();
        if got.is_none() {
            return Ok(None);
        }
        if let Some(last) = self.batch.events.last() {
            self.offset_us = self.offset_us.min(now - last.t_us as f64);
        }
        Ok(Some(now))
    }
}

impl ChangeSensor for Dvs128Sensor {
    fn calibrate(&mut self, trigger: &mut dyn Trigger) -> Result<(), BenchError> {
        let mut events: Vec<Event> = Vec::new();
        let mut edges = Vec::new();
        for k in 0..CALIBRATION_TOGGLES {
            let on = k % 2 == 0;
            let edge = trigger.switch(on)?;
            let host = edge.board_edge_us.unwrap_or(edge.sent_us);
            // Watch 150 ms after the edge itself: a camera-trigger pulse's off edge comes
            // TRIG_ACT_TIME after its shot, later than the (automatic) switch returns.
            let until = self.clock.now_us().max(host) + 150_000.0;
            while self.clock.now_us() < until {
                if self.read()?.is_some() {
                    events.extend_from_slice(&self.batch.events);
                }
            }
            edges.push(((host - self.offset_us) as i64, on));
        }
        self.detector = DvsDetector::calibrate(&events, &edges, 128, 128, 30_000);
        match &self.detector {
            Some(d) => {
                tracing::info!(
                    "DVS128 {}: LED region of {} pixels, background {:.1} ev/s",
                    self.serial,
                    d.region().pixels,
                    d.region().background_hz
                );
                Ok(())
            }
            None => Err(BenchError::Sensor(format!(
                "DVS128 {}: the LED produced no events during {CALIBRATION_TOGGLES} calibration toggles: \
                 aim the camera at it and check the focus and the LED's brightness",
                self.serial
            ))),
        }
    }

    fn detect(
        &mut self,
        on: bool,
        after_us: f64,
        deadline_us: f64,
    ) -> Result<Option<f64>, BenchError> {
        let offset = self.offset_us;
        let Some(d) = self.detector.as_mut() else {
            return Err(BenchError::Sensor(
                "the DVS128 detector is not calibrated".into(),
            ));
        };
        d.arm(on, (after_us - offset) as i64);
        while self.clock.now_us() < deadline_us {
            let Some(arrived) = self.read()? else {
                continue;
            };
            let Some(d) = self.detector.as_mut() else {
                break;
            };
            if d.push(&self.batch.events).is_some() {
                return Ok(Some(arrived));
            }
        }
        Ok(None)
    }

    fn measured_frame_period_ms(&self) -> Option<f64> {
        None
    }

    fn describe(&self) -> String {
        format!("DVS128 {}", self.serial)
    }
}

#[cfg(feature = "opencv")]
pub use crate::framecam::FrameCameraSensor;
