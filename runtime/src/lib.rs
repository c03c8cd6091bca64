//! evade-runtime: the onboard collision predictor of the paper's section V, fed by two
//! calibrated DVS event streams and ending in a maneuver decision. It builds without OpenCV.
//!
//! # Entry points
//!
//! - [`Predictor`] (with its [`PredictorConfig`]): raw events of both cameras in
//!   ([`Predictor::push_streams`], [`Predictor::push_all`], [`Predictor::push`], or
//!   [`replay`]), [`Output`]s out — measurements, EKF states and warnings — and [`Stats`].
//! - [`Predictor::reference`]: the same interface with each camera's trackers computed the
//!   paper-literal way (per event, eq. 1's argmax over all trackers in `f64`, exact decays,
//!   std `exp` and `sqrt`; module `reference`), for tests that compare the fast path with it
//!   (`runtime/tests/reference.rs`); its disparity refinement (eqs. 6-7) is summed directly
//!   over the SAEs (`sae::refine_plain`). Stereo matching, the EKF and the decision are shared.
//! - [`RectifiedRig`]: the calibrated rig, rectified, that the predictor works in; [`Side`]
//!   names a camera.
//! - [`replay_files`]: two recordings through the predictor (as `evade run` replays them),
//!   each behind its [`ClockGuard`], with what was seen of them ([`Inputs`],
//!   [`input_hints`]).
//! - [`ClockGuard`]: a robust running clock per camera, in front of the predictor.
//! - [`Ekf`]: the mixed-state EKF on its own (eqs. 9-12), for consistency checks.
//!
//! # The hot path (per event, no allocation)
//!
//! `camera` (time order, `noise` filter, rectification table, `sae` eq. 5) → `bank`
//! (`lanes`: eq. 1's choice of tracker, vectorised over blocks of 32 events; `tracker`:
//! eqs. 2-3 on the chosen tracker; `seeding` for unexplained events). Every millisecond the
//! banks are maintained (`bank`: merge, kill); every `disparity.interval_us` the predictor
//! matches trackers (`stereo`), refines the disparity on the SAEs (`sae`, eqs. 6-7), updates
//! the EKF (`ekf`, eqs. 9-12) and decides (`closest`, eqs. 13-14; `decision`, eqs. 15-19).
//! Start reading at `predictor.rs`, then `camera.rs` and `bank.rs`; docs/crates/runtime.md
//! lists the invariants.
//!
//! # Modules
//!
//! - `config`: every parameter, with the paper's values as defaults (and the documented
//!   places where evade differs), loadable from YAML.
//! - `decay`: the fast `exp(-x)` of the per-event decays.
//! - `noise`: the background-activity filter in front of everything.
//! - `geometry`: the rectified pair (per-pixel tables) and eq. 10.
//! - `tracker`: one circle tracker, eqs. 1-4; `bank`: a camera's trackers, the assignment of
//!   events to them and their life cycle; `seeding`: spawning from unexplained events;
//!   `lanes`: the vectorised choice of tracker (eq. 1) beside its plain form.
//! - `reference`: the paper-literal tracker bank of [`Predictor::reference`] (no blocks, lanes
//!   or lazy reference times).
//! - `stereo`: matching trackers across cameras (section V-B).
//! - `sae`: Surfaces of Active Events and the sub-pixel disparity, eqs. 5-7; `cells`: where
//!   an SAE cell's events lie on the rectified plane, which corrects eq. 6's disparity for
//!   the rounding of eq. 5.
//! - `ekf`: the mixed-state EKF, eqs. 9-12.
//! - `clock`: a robust running clock per camera.
//! - `closest`: the critical time, eqs. 13-14.
//! - `decision`: propagation and the maneuver decision, eqs. 15-19.
//! - `predictor`: the event pipeline tying them together; `replay` feeds it two event lists.

#![deny(missing_docs)]

mod bank;
mod camera;
mod cells;
mod clock;
mod closest;
mod config;
mod decay;
mod decision;
mod ekf;
mod geometry;
mod lanes;
mod noise;
mod predictor;
mod reference;
mod replay;
mod resample;
mod sae;
mod seeding;
mod stereo;
mod tracker;

pub use clock::{ClockGuard, ClockStats};
pub use config::{
    ConfigError, DecisionConfig, DisparityConfig, EkfConfig, FilterConfig, PredictorConfig,
    StereoConfig, TrackerConfig,
};
pub use decision::Decision;
pub use ekf::{Ekf, Measurement, Update};
pub use geometry::{GeometryError, RectifiedRig, Side};
pub use predictor::{Output, Predictor, PredictorError, Stats};
pub use replay::{Inputs, ReplayError, ReplayOptions, input_hints, replay, replay_files};
pub use tracker::{MAX_TRACKERS, Tracker};
