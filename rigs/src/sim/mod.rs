//! The event-camera simulator: evade's embedded default when no camera is attached, and the
//! ground truth of most tests.
//!
//! - [`pixel`]: one DVS pixel solved in closed form (log photoreceptor low-pass with
//!   brightness-dependent bandwidth, ON/OFF thresholds with per-pixel mismatch, refractory
//!   period), so event times fall between simulation steps.
//! - [`sensor`]: the array, with background-activity noise, timestamp jitter, 1 µs
//!   quantisation and an optional bus limit.
//! - [`replay`]: under a periodic input (a still LED board) a pixel whose state repeats from one
//!   period to the next replays its cached solve instead of solving again; the `period`
//!   module replays whole periods of the array once nearly all its pixels repeat, and the
//!   scene stops drawing its edges meanwhile.
//! - [`fastmath`]: division-free `exp` and `ln` (within a few ulp of `libm`'s, the same bits on
//!   any platform) for the board sweep's default solver.
//! - Scenes: [`board_sweep`] (an LED board held at N poses), [`throw`] (a ball thrown at the
//!   vehicle) and [`led_toggle`] (one LED switched at given instants).
//!
//! Only pixels whose input changes are touched (a moving LED board is redrawn once its outline
//! has moved half a pixel, [`board_sweep::BoardSweepConfig::motion_step_px`]), which is what
//! makes a stereo 128 x 128 scene run many times faster than real time. Runs are deterministic for a seed (ChaCha8 streams,
//! `libm` for the scenes' and pixels' transcendental functions, or [`fastmath`]'s, which use
//! only IEEE-754 arithmetic, so a seed gives the same events on any platform; the poses'
//! rotations are nalgebra's, on the platform's `sin` and `cos`).

pub mod board_sweep;
pub mod fastmath;
pub mod led_toggle;
mod period;
pub mod pixel;
pub mod replay;
pub mod sensor;
pub mod texture;
pub mod throw;
pub mod truth;

pub use pixel::PixelParams;
pub use sensor::Sensor;

use crate::rig::Rig;

/// Why a simulation could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A parameter is out of range.
    #[error("simulator: {0}")]
    Config(String),
    /// The scene cannot be placed as asked (board outside the images, unreachable target).
    #[error("simulator: {0}")]
    Placement(String),
    /// Writing the events failed.
    #[error(transparent)]
    Output(#[from] crate::Error),
}

/// Where a scene hands its events: `sink(camera_index, events)`, events in time order per
/// camera (0 left, 1 right).
pub type EventSink<'a> = dyn FnMut(usize, &[crate::Event]) -> Result<(), SimError> + 'a;

/// Splits a seed into independent per-camera seeds (SplitMix64).
pub fn derive_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15u64.wrapping_mul(stream + 1));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The two sensors of a rig.
pub struct Stereo {
    /// Left, right.
    pub sensors: Vec<Sensor>,
}

impl Stereo {
    /// Both sensors of `rig`, at rest under uniform `initial` intensity.
    pub fn new(rig: &Rig, params: &PixelParams, seed: u64, initial: f64) -> Self {
        Stereo {
            sensors: vec![
                Sensor::new(rig.left, *params, derive_seed(seed, 0), initial, 0.0),
                Sensor::new(rig.right, *params, derive_seed(seed, 1), initial, 0.0),
            ],
        }
    }
}

/// `v` (named `n`) must be finite and in `[lo, hi]`.
pub(crate) fn check_range(n: &str, v: f64, lo: f64, hi: f64) -> Result<(), String> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(format!(
            "{n} must be a finite number in [{lo}, {hi}], got {v}"
        ))
    }
}

/// `v` (named `n`) must be finite, above 0 and at most `hi`.
pub(crate) fn check_positive(n: &str, v: f64, hi: f64) -> Result<(), String> {
    if v.is_finite() && v > 0.0 && v <= hi {
        Ok(())
    } else {
        Err(format!("{n} must be positive and at most {hi}, got {v}"))
    }
}
