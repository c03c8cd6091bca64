//! A frame camera through OpenCV's videoio (V4L2/UVC) with the region-of-interest threshold
//! (the `opencv` feature).

use opencv::core::{Mat, Rect, Scalar};
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};

use evade_rigs::clock::Clock;

use crate::bench::BenchError;
use crate::detect::FrameDetector;
use crate::hw::CALIBRATION_TOGGLES;
use crate::sensor::ChangeSensor;
use crate::trigger::Trigger;

/// A frame camera through OpenCV's videoio.
pub struct FrameCameraSensor {
    capture: VideoCapture,
    roi: Option<Rect>,
    clock: Clock,
    detector: Option<FrameDetector>,
    index: i32,
    frame: Mat,
}

fn cv(e: opencv::Error) -> BenchError {
    BenchError::Sensor(format!("OpenCV: {e}"))
}

impl FrameCameraSensor {
    /// Opens camera `index`; `roi` (x, y, w, h) is the LED's region (found by calibration if
    /// `None`).
    pub fn open(
        index: i32,
        roi: Option<(i32, i32, i32, i32)>,
        clock: Clock,
    ) -> Result<Self, BenchError> {
        let capture = VideoCapture::new(index, videoio::CAP_ANY).map_err(cv)?;
        if !capture.is_opened().map_err(cv)? {
            return Err(BenchError::Sensor(format!(
                "cannot open camera {index} (is it connected, and is /dev/video{index} readable?)"
            )));
        }
        Ok(FrameCameraSensor {
            capture,
            roi: roi.map(|(x, y, w, h)| Rect::new(x, y, w, h)),
            clock,
            detector: None,
            index,
            frame: Mat::default(),
        })
    }

    /// Grabs a frame; returns its host arrival time.
    fn grab(&mut self) -> Result<f64, BenchError> {
        if !self.capture.read(&mut self.frame).map_err(cv)? {
            return Err(BenchError::Sensor(format!(
                "camera {}: no frame (unplugged?)",
                self.index
            )));
        }
        Ok(self.clock.now_us())
    }

    fn roi_mean(&self) -> Result<f64, BenchError> {
        let full = Rect::new(0, 0, self.frame.cols(), self.frame.rows());
        let r = self.roi.unwrap_or(full) & full;
        let view = Mat::roi(&self.frame, r).map_err(cv)?;
        let m: Scalar = opencv::core::mean(&view, &opencv::core::no_array()).map_err(cv)?;
        let channels = self.frame.channels().clamp(1, 4) as usize;
        Ok((0..channels).map(|i| m[i]).sum::<f64>() / channels as f64)
    }
}

impl ChangeSensor for FrameCameraSensor {
    fn calibrate(&mut self, trigger: &mut dyn Trigger) -> Result<(), BenchError> {
        let (mut on_sum, mut off_sum, mut n_on, mut n_off) = (0.0, 0.0, 0, 0);
        for k in 0..CALIBRATION_TOGGLES {
            let on = k % 2 == 0;
            trigger.switch(on)?;
            // Let the change settle for a few frames, then average a few.
            let settle = self.clock.now_us() + 200_000.0;
            while self.clock.now_us() < settle {
                self.grab()?;
            }
            for _ in 0..3 {
                self.grab()?;
                let m = self.roi_mean()?;
                if on {
                    on_sum += m;
                    n_on += 1;
                } else {
                    off_sum += m;
                    n_off += 1;
                }
            }
        }
        let (on, off) = (on_sum / n_on.max(1) as f64, off_sum / n_off.max(1) as f64);
        self.detector = FrameDetector::new(off, on);
        if self.detector.is_none() {
            return Err(BenchError::Sensor(format!(
                "camera {}: the region's brightness barely changes with the LED (off {off:.1}, on {on:.1}): \
                 give --sensor camera:{}:X,Y,W,H around the LED, lock exposure",
                self.index, self.index
            )));
        }
        Ok(())
    }

    fn detect(
        &mut self,
        on: bool,
        _after_us: f64,
        deadline_us: f64,
    ) -> Result<Option<f64>, BenchError> {
        let Some(d) = self.detector.as_mut() else {
            return Err(BenchError::Sensor(
                "the camera detector is not calibrated".into(),
            ));
        };
        d.arm(on);
        while self.clock.now_us() < deadline_us {
            let t = self.grab()?;
            let m = self.roi_mean()?;
            if self.detector.as_mut().is_some_and(|d| d.push(m, t)) {
                return Ok(Some(t));
            }
        }
        Ok(None)
    }

    fn measured_frame_period_ms(&self) -> Option<f64> {
        self.detector
            .as_ref()
            .and_then(FrameDetector::frame_period_ms)
    }

    fn describe(&self) -> String {
        format!("camera {}", self.index)
    }
}
