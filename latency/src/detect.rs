//! Change detectors: when has the sensor seen the LED switch?
//!
//! - [`DvsDetector`]: a burst of events of the expected polarity in the LED's region, above the
//!   region's measured background rate. The region and the rate come from a few calibration
//!   toggles ([`DvsDetector::calibrate`]).
//! - [`FrameDetector`]: a frame camera's mean intensity in a region of interest crossing the
//!   midpoint between its off and on levels; the frame timestamps give the real frame period.

use evade_rigs::{Event, Polarity};

/// Pixels that belong to the LED, and the region's background activity.
#[derive(Clone, Debug, PartialEq)]
pub struct DvsRegion {
    /// Pixel mask, row-major, `width · height`.
    pub mask: Vec<bool>,
    /// Sensor width.
    pub width: u16,
    /// Background events per second inside the mask.
    pub background_hz: f64,
    /// Pixels in the mask.
    pub pixels: usize,
}

/// Burst detector over DVS events.
#[derive(Clone, Debug)]
pub struct DvsDetector {
    region: DvsRegion,
    /// Events in a window of `window_us` that make a detection.
    pub threshold: usize,
    /// Sliding window length, µs.
    pub window_us: i64,
    recent: std::collections::VecDeque<i64>,
    armed: Option<(bool, i64)>,
}

impl DvsDetector {
    /// Finds the LED's pixels from events recorded around calibration toggles: `edges` are the
    /// toggle times on the events' clock. Pixels whose events cluster within `response_us` after
    /// the edges (at least half as often as the busiest pixel) form the region.
    pub fn calibrate(
        events: &[Event],
        edges: &[(i64, bool)],
        width: u16,
        height: u16,
        response_us: i64,
    ) -> Option<Self> {
        if edges.is_empty() || events.is_empty() {
            return None;
        }
        let n = width as usize * height as usize;
        let mut near = vec![0u32; n];
        let mut far = vec![0u32; n];
        for e in events {
            let idx = e.y as usize * width as usize + e.x as usize;
            if idx >= n {
                continue;
            }
            let close = edges
                .iter()
                .any(|&(t, _)| e.t_us >= t && e.t_us < t + response_us);
            if close {
                near[idx] += 1;
            } else {
                far[idx] += 1;
            }
        }
        let best = *near.iter().max()?;
        if best < edges.len() as u32 {
            return None;
        }
        let mask: Vec<bool> = near.iter().map(|&c| c * 2 >= best).collect();
        let pixels = mask.iter().filter(|&&m| m).count();
        let (t0, t1) = (events[0].t_us, events[events.len() - 1].t_us);
        let quiet_us = ((t1 - t0) - response_us * edges.len() as i64).max(1);
        let bg: u32 = far
            .iter()
            .zip(&mask)
            .filter(|(_, m)| **m)
            .map(|(c, _)| *c)
            .sum();
        let background_hz = bg as f64 / (quiet_us as f64 * 1e-6);
        // Threshold: well above what background produces in a window, at least three events.
        let window_us = 2000;
        let expected = background_hz * window_us as f64 * 1e-6;
        let threshold = ((expected + 5.0 * expected.sqrt()).ceil() as usize)
            .max(3)
            .min(pixels.max(3) * 2);
        Some(DvsDetector {
            region: DvsRegion {
                mask,
                width,
                background_hz,
                pixels,
            },
            threshold,
            window_us,
            recent: std::collections::VecDeque::new(),
            armed: None,
        })
    }

    /// The region found by calibration.
    pub fn region(&self) -> &DvsRegion {
        &self.region
    }

    /// Starts looking for a change to `on` in events from `after_us` on.
    pub fn arm(&mut self, on: bool, after_us: i64) {
        self.armed = Some((on, after_us));
        self.recent.clear();
    }

    /// Feeds events; returns the timestamp of the event that completed the burst, if one did.
    pub fn push(&mut self, events: &[Event]) -> Option<i64> {
        let (on, after) = self.armed?;
        let want = Polarity::from_on(on);
        for e in events {
            if e.t_us < after || e.polarity != want {
                continue;
            }
            let idx = e.y as usize * self.region.width as usize + e.x as usize;
            if !self.region.mask.get(idx).copied().unwrap_or(false) {
                continue;
            }
            self.recent.push_back(e.t_us);
            while self
                .recent
                .front()
                .is_some_and(|&t| t <= e.t_us - self.window_us)
            {
                self.recent.pop_front();
            }
            if self.recent.len() >= self.threshold {
                self.armed = None;
                return Some(e.t_us);
            }
        }
        None
    }
}

/// Threshold detector over a frame camera's region-of-interest mean intensity.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameDetector {
    /// Mean ROI intensity with the LED off.
    pub off_level: f64,
    /// With the LED on.
    pub on_level: f64,
    armed: Option<bool>,
    last_frame_us: Option<f64>,
    intervals: Vec<f64>,
}

impl FrameDetector {
    /// A detector from calibration levels; `None` if on and off are not distinguishable
    /// (less than 5 % of the range apart).
    pub fn new(off_level: f64, on_level: f64) -> Option<Self> {
        let span = (on_level - off_level).abs();
        if span < 0.05 * on_level.abs().max(off_level.abs()).max(1.0) {
            return None;
        }
        Some(FrameDetector {
            off_level,
            on_level,
            armed: None,
            last_frame_us: None,
            intervals: Vec::new(),
        })
    }

    /// Starts looking for a change to `on`.
    pub fn arm(&mut self, on: bool) {
        self.armed = Some(on);
    }

    /// Feeds one frame's ROI mean and timestamp; true if it shows the armed change.
    pub fn push(&mut self, mean: f64, t_us: f64) -> bool {
        if let Some(last) = self.last_frame_us {
            self.intervals.push(t_us - last);
        }
        self.last_frame_us = Some(t_us);
        let Some(on) = self.armed else { return false };
        let mid = (self.off_level + self.on_level) / 2.0;
        let bright_is_on = self.on_level > self.off_level;
        let looks_on = (mean > mid) == bright_is_on;
        if looks_on == on {
            self.armed = None;
            return true;
        }
        false
    }

    /// The frame period from the timestamps, ms: the median interval (robust to dropped frames,
    /// which show as doubled intervals).
    pub fn frame_period_ms(&self) -> Option<f64> {
        if self.intervals.len() < 3 {
            return None;
        }
        let mut v = self.intervals.clone();
        v.sort_by(f64::total_cmp);
        Some(v[v.len() / 2] / 1000.0)
    }

    /// Intervals longer than 1.5 periods: dropped frames.
    pub fn dropped_frames(&self) -> usize {
        let Some(p) = self.frame_period_ms() else {
            return 0;
        };
        self.intervals
            .iter()
            .filter(|&&d| d > 1.5 * p * 1000.0)
            .count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use evade_rigs::camera::CameraModel;
    use evade_rigs::sim::PixelParams;
    use evade_rigs::sim::led_toggle::{LedToggle, LedToggleConfig};

    fn dvs128() -> CameraModel {
        CameraModel::ideal(128, 128, 129.0)
    }

    /// Simulated DVS events of an LED switched at `edges`, with background noise.
    fn events(edges: &[(i64, bool)], end_us: f64, noise_hz: f64) -> Vec<Event> {
        let params = PixelParams {
            noise_hz,
            ..PixelParams::default()
        };
        let config = LedToggleConfig {
            centre_px: nalgebra::Vector2::new(40.0, 90.0),
            ..LedToggleConfig::default()
        };
        let mut sim = LedToggle::new(dvs128(), &params, &config, 4).expect("sim");
        let mut out = Vec::new();
        for &(t, on) in edges {
            out.extend_from_slice(sim.run_until(t as f64));
            sim.switch(t as f64, on);
        }
        out.extend_from_slice(sim.run_until(end_us));
        out
    }

    #[test]
    fn dvs_detector_finds_the_led_and_detects_each_edge_promptly() {
        let calib: Vec<(i64, bool)> = (0..8)
            .map(|k| (100_000 + k * 100_000, k % 2 == 0))
            .collect();
        let trials: Vec<(i64, bool)> = (0..40)
            .map(|k| (1_000_000 + k * 73_313, k % 2 == 0))
            .collect();
        let all_edges: Vec<(i64, bool)> = calib.iter().chain(&trials).copied().collect();
        let ev = events(&all_edges, 4_100_000.0, 5.0);
        let cal_events: Vec<Event> = ev.iter().filter(|e| e.t_us < 950_000).copied().collect();
        let mut d =
            DvsDetector::calibrate(&cal_events, &calib, 128, 128, 20_000).expect("calibrates");
        // The region is the LED's spot around (40, 90), not the whole sensor.
        let r = d.region();
        assert!(r.pixels > 3 && r.pixels < 200, "{} pixels", r.pixels);
        assert!(r.mask[90 * 128 + 40]);
        assert!(!r.mask[10 * 128 + 10]);
        for &(t, on) in &trials {
            d.arm(on, t);
            let window: Vec<Event> = ev
                .iter()
                .filter(|e| e.t_us >= t && e.t_us < t + 60_000)
                .copied()
                .collect();
            let got = d.push(&window).expect("detected");
            assert!(
                got >= t && got - t < 5_000,
                "{on}: detected {} us after the edge",
                got - t
            );
        }
        // Noise alone does not trigger it.
        d.arm(true, 4_000_000);
        let quiet: Vec<Event> = ev.iter().filter(|e| e.t_us >= 4_000_000).copied().collect();
        assert_eq!(d.push(&quiet), None);
    }

    #[test]
    fn frame_detector_levels_period_and_drops() {
        assert!(FrameDetector::new(100.0, 102.0).is_none());
        let mut f = FrameDetector::new(20.0, 180.0).expect("distinct");
        let mut t = 0.0;
        for k in 0..50 {
            // Frame 30 is dropped.
            t += if k == 30 { 50_000.0 } else { 25_000.0 };
            f.push(20.0, t);
        }
        assert!((f.frame_period_ms().expect("period") - 25.0).abs() < 1e-9);
        assert_eq!(f.dropped_frames(), 1);
        f.arm(true);
        assert!(!f.push(25.0, t + 25_000.0));
        assert!(f.push(170.0, t + 50_000.0));
        f.arm(false);
        assert!(!f.push(150.0, t + 75_000.0));
        assert!(f.push(30.0, t + 100_000.0));
    }
}
