//! Replaying two cameras' event lists through a [`Predictor`] in time order.

use evade_rigs::Event;

use crate::predictor::{Output, Predictor};

/// Feeds `left` and `right` (each time-ordered) to `p`, merged by timestamp (left first on
/// ties); see [`Predictor::push_streams`].
pub fn replay(p: &mut Predictor, left: &[Event], right: &[Event], out: &mut dyn FnMut(Output)) {
    p.push_streams(left, right, out);
}
