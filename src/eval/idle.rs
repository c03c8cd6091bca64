//! Idle scenes: a real single-camera recording paired with a shifted copy of itself, so that
//! every object in it sits at the constant depth `f b / shift` and moves only sideways.
//! Nothing approaches, so any warning the predictor gives on such a pair is false. The real
//! recordings' false-warning figure (warnings per idle minute) comes from here.

use evade_rigs::{Event, Rig};

use evade_runtime::{Output, Predictor, PredictorConfig, RectifiedRig};

use super::throws::EvalError;

/// How the right camera's copy is made from the left camera's events.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shift {
    /// Horizontal shift to the left, px (the disparity of everything in the scene). A
    /// fractional shift rounds each event's shifted column up or down at random, with the
    /// probability that makes the mean shift exact.
    pub shift_px: f64,
    /// Vertical offset of the copy, px (a rectification error).
    pub dy_px: i32,
    /// Replay speed-up (2: the recording plays twice as fast).
    pub speed: u32,
    /// Seed of the random rounding.
    pub seed: u64,
}

/// The left and right streams of an idle pair: `events` (time-ordered) sped up by
/// `s.speed`, and its copy shifted by `s.shift_px` to the left and `s.dy_px` down; events
/// shifted off a `width` x `height` array are dropped.
pub fn shifted_pair(events: &[Event], width: u16, height: u16, s: &Shift) -> [Vec<Event>; 2] {
    let t0 = events.first().map_or(0, |e| e.t_us);
    let speed = i64::from(s.speed.max(1));
    let left: Vec<Event> = events
        .iter()
        .map(|e| Event {
            t_us: t0 + (e.t_us - t0) / speed,
            ..*e
        })
        .collect();
    let (base, frac) = (s.shift_px.floor(), s.shift_px - s.shift_px.floor());
    let mut state = s.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut uniform = move || {
        // xorshift64*
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    };
    let right = left
        .iter()
        .filter_map(|e| {
            let extra = if uniform() < frac { 1.0 } else { 0.0 };
            let x = f64::from(e.x) - base - extra;
            let y = i32::from(e.y) + s.dy_px;
            (x >= 0.0 && x < f64::from(width) && y >= 0 && y < i32::from(height)).then_some(Event {
                x: x as u16,
                y: y as u16,
                ..*e
            })
        })
        .collect();
    [left, right]
}

/// What the predictor did on one idle pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdleRun {
    /// Replayed stream time, µs.
    pub duration_us: i64,
    /// Warnings (all false).
    pub warnings: u64,
    /// Stereo measurements.
    pub measurements: u64,
    /// Accepted EKF updates.
    pub accepted: u64,
}

/// Runs the predictor with `calibration` on the pair `left`, `right` and counts its warnings.
pub fn run_pair(
    calibration: &Rig,
    config: &PredictorConfig,
    left: &[Event],
    right: &[Event],
) -> Result<IdleRun, EvalError> {
    let geom = RectifiedRig::new(calibration)?;
    let mut p = Predictor::new(geom, config)?;
    let mut warnings = 0;
    p.push_streams(left, right, &mut |o| {
        if let Output::Warning { .. } = o {
            warnings += 1;
        }
    });
    let first = left.first().map_or(0, |e| e.t_us);
    let last = left.last().map_or(0, |e| e.t_us);
    let s = p.stats();
    Ok(IdleRun {
        duration_us: last - first,
        warnings,
        measurements: s.measurements,
        accepted: s.accepted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use evade_rigs::Polarity;

    #[test]
    fn fractional_shifts_are_exact_on_average_and_speed_compresses_time() {
        let events: Vec<Event> = (0..20_000)
            .map(|i| Event::new(1_000 + i * 10, 64, 64, Polarity::On))
            .collect();
        let s = Shift {
            shift_px: 2.3,
            dy_px: -1,
            speed: 4,
            seed: 7,
        };
        let [l, r] = shifted_pair(&events, 128, 128, &s);
        assert_eq!(l.len(), r.len());
        let mean = r.iter().map(|e| 64.0 - f64::from(e.x)).sum::<f64>() / r.len() as f64;
        assert!((mean - 2.3).abs() < 0.02, "{mean}");
        assert!(r.iter().all(|e| e.x == 61 || e.x == 62) && r.iter().all(|e| e.y == 63));
        assert_eq!(l.last().map(|e| e.t_us), Some(1_000 + 19_999 * 10 / 4));
        // Off the array: dropped.
        let edge = [Event::new(0, 1, 0, Polarity::Off)];
        let s = Shift {
            shift_px: 2.0,
            dy_px: 0,
            speed: 1,
            seed: 1,
        };
        assert!(shifted_pair(&edge, 128, 128, &s)[1].is_empty());
    }
}
