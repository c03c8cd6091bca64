//! Stereo matching of active trackers (section V-B): positive disparity, close rows, similar
//! radii, and each tracker in at most one pair (greedy on the row and radius differences).

use crate::config::{DisparityConfig, StereoConfig};
use crate::sae::search_scale;
use crate::tracker::{MAX_TRACKERS, Tracker};

// The used-tracker sets are bits of a `u64`.
const _: () = assert!(MAX_TRACKERS <= 64);

/// A matched pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Match {
    /// The left tracker.
    pub left: Tracker,
    /// The right tracker.
    pub right: Tracker,
    /// Their disparity `x_left - x_right`, px (principal points equal after rectification).
    pub disparity: f64,
}

/// Candidate pairs `(cost, left, right)`, reused between calls so matching allocates nothing
/// once warm.
pub type Candidates = Vec<(f64, usize, usize)>;

/// Matches `left` and `right` trackers into `out` (cleared first); `offset` is
/// `c_left.x - c_right.x` of the rectification (zero with OpenCV's zero-disparity flag),
/// `max_disparity_px` the search's reach (`c.max_disparity_px`, or its default for the rig).
/// The rows may differ by `c.max_row_difference_px` scaled as the disparity search is for the
/// pair's smaller tracker ([`crate::sae::search_scale`]): a near object's trackers sit
/// anywhere on its outline, in each camera somewhere else (a moving ball's leading and
/// trailing edges may each hold one, within its own radius of the ball's centre).
#[allow(clippy::too_many_arguments)]
pub fn match_trackers(
    left: &[Tracker],
    right: &[Tracker],
    offset: f64,
    c: &StereoConfig,
    disparity: &DisparityConfig,
    max_disparity_px: f64,
    cands: &mut Candidates,
    out: &mut Vec<Match>,
) {
    out.clear();
    cands.clear();
    for (i, l) in left.iter().enumerate() {
        for (j, r) in right.iter().enumerate() {
            if pairable(l, r, offset, c, disparity, max_disparity_px) {
                let dy = (l.y - r.y).abs();
                cands.push((dy + (l.radius - r.radius).abs(), i, j));
            }
        }
    }
    cands.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let mut used_l = 0u64;
    let mut used_r = 0u64;
    for &(_, i, j) in cands.iter() {
        if i < MAX_TRACKERS && j < MAX_TRACKERS && used_l & (1 << i) == 0 && used_r & (1 << j) == 0
        {
            used_l |= 1 << i;
            used_r |= 1 << j;
            out.push(Match {
                left: left[i],
                right: right[j],
                disparity: (left[i].x - right[j].x) - offset,
            });
        }
    }
}

/// Whether left tracker `l` and right tracker `r` may be a pair (the geometric constraints of
/// [`match_trackers`]).
pub(crate) fn pairable(
    l: &Tracker,
    r: &Tracker,
    offset: f64,
    c: &StereoConfig,
    disparity: &DisparityConfig,
    max_disparity_px: f64,
) -> bool {
    let d = (l.x - r.x) - offset;
    let dy = (l.y - r.y).abs();
    let ratio = l.radius.max(r.radius) / l.radius.min(r.radius).max(1e-6);
    let rows = c.max_row_difference_px * search_scale(disparity, l.radius.min(r.radius));
    d > 0.0 && d <= max_disparity_px && dy <= rows && ratio <= c.max_radius_ratio
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracker_at(x: f64, y: f64, r: f64) -> Tracker {
        Tracker::new(1, x, y, r, 0)
    }

    /// Rows of near objects' trackers may differ by the smaller tracker's radius (beyond
    /// `max_row_difference_px`, 3 px), far ones' not.
    #[test]
    fn the_row_check_widens_with_the_trackers_radii() {
        let c = StereoConfig::default();
        let dc = DisparityConfig::default();
        let mut out = Vec::new();
        let pair = |r: f64, dy: f64, out: &mut Vec<Match>| {
            let l = [tracker_at(60.0, 40.0, r)];
            let rr = [tracker_at(40.0, 40.0 + dy, r)];
            match_trackers(&l, &rr, 0.0, &c, &dc, 60.0, &mut Vec::new(), out);
            out.len()
        };
        assert_eq!(pair(2.0, 3.0, &mut out), 1);
        assert_eq!(pair(2.0, 3.5, &mut out), 0, "a far object's rows");
        assert_eq!(pair(5.0, 4.8, &mut out), 1, "a near object's rows");
        assert_eq!(pair(5.0, 5.2, &mut out), 0);
        // Capped where the disparity search is (12 px).
        assert_eq!(pair(30.0, 12.5, &mut out), 0);
    }

    #[test]
    fn constraints_and_one_to_one() {
        let c = StereoConfig::default();
        let l = [tracker_at(60.0, 40.0, 3.0), tracker_at(90.0, 80.0, 5.0)];
        let r = [
            tracker_at(56.0, 40.5, 3.2),  // matches l[0] at d = 4
            tracker_at(95.0, 80.0, 5.0),  // negative disparity for l[1]
            tracker_at(80.0, 79.0, 12.0), // radius too different for l[1]
            tracker_at(57.0, 41.0, 3.0),  // a second candidate for l[0], worse
        ];
        let mut out = Vec::new();
        match_trackers(
            &l,
            &r,
            0.0,
            &c,
            &DisparityConfig::default(),
            60.0,
            &mut Vec::new(),
            &mut out,
        );
        assert_eq!(out.len(), 1, "{out:?}");
        assert!((out[0].disparity - 4.0).abs() < 1e-12, "{out:?}");
        assert_eq!(out[0].right.x, 56.0);
    }
}
