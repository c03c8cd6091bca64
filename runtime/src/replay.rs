//! Replaying two cameras' event lists through a [`Predictor`] in time order (a two-way merge).

use evade_rigs::Event;

use crate::predictor::{Output, Predictor};

/// Feeds `left` and `right` (each time-ordered) to `p`, merged by timestamp (left first on
/// ties).
pub fn replay(p: &mut Predictor, left: &[Event], right: &[Event], out: &mut dyn FnMut(Output)) {
    let (mut i, mut j) = (0, 0);
    while i < left.len() || j < right.len() {
        let take_left = j >= right.len() || (i < left.len() && left[i].t_us <= right[j].t_us);
        if take_left {
            p.push(0, &left[i], out);
            i += 1;
        } else {
            p.push(1, &right[j], out);
            j += 1;
        }
    }
}
