//! Which tracker an event belongs to: eq. 1's highest score, for a block of events at once.
//!
//! Eq. 1 scores an event at distance `dᵢ` from tracker `i`'s centre by
//! `pᵢ = 1/(√(2π) σᵢ) · exp(−½ ((dᵢ − μ_r,ᵢ)/σᵢ)²)`; the event belongs to
//! `i_max = argmaxᵢ pᵢ` among the trackers whose residual `|zᵢ| = |dᵢ − μ_r,ᵢ|/σᵢ` is within
//! `z_max` (the bank's `min_score` gate). [`best_plain`] is that definition, literally, in
//! `f64`; [`Lanes`] is the fast form the bank uses, and a property test says they agree.
//!
//! **Ties** go to the tracker in the lowest slot, which is the oldest tracker: the bank keeps
//! its trackers in the order they spawned (see [`crate::bank`]), so the rule does not depend on
//! how the trackers happen to be stored.
//!
//! The fast form: a snapshot of the trackers' centres, radii and spreads is held in `f32`;
//! the events of a block are scored against each tracker in turn by fixed-width loops over
//! the block without branches, which the compiler turns into vector instructions (eight
//! events per AVX2 instruction), and each event keeps its running maximum in its own lane, so
//! no maximum across lanes is needed. A score is `ln pᵢ` up to a constant,
//! `ln(1/σᵢ) − zᵢ²/2`, shifted to be positive, with the tracker's slot, inverted
//! (`SLOT_MASK − slot`), in its lowest mantissa bits: one maximum gives both the best score and
//! its slot, and scores equal to within the key's resolution (`KEY_TOP · 2⁻¹⁷`, 0.02 % of the
//! score) go to the lower slot, whatever order the trackers are visited in. Residuals beyond
//! `z_max` score zero.
//!
//! The `f32` snapshot only chooses; the chosen tracker's update (eqs. 2-3) recomputes the
//! residual in `f64` from its current state.

use crate::bank::BLOCK;
use crate::tracker::{MAX_TRACKERS, Tracker};

/// Trackers whose `ln(1/sigma)` is computed together (one vector).
const LANES: usize = 8;
/// Bits of a packed score that hold the slot (one slot per tracker, up to [`MAX_TRACKERS`]).
const SLOT_BITS: u32 = MAX_TRACKERS.trailing_zeros();
const SLOT_MASK: u32 = (1 << SLOT_BITS) - 1;
const _: () = assert!(MAX_TRACKERS.is_power_of_two());
/// Packed scores lie in `(0, KEY_TOP]`: with 17 mantissa bits left, scores closer than
/// `KEY_TOP · 2⁻¹⁷` (0.02 % of the score at `KEY_TOP` 32) tie and the lower slot wins.
const KEY_TOP: f32 = 32.0;
/// No tracker.
pub(crate) const NO_SLOT: u32 = u32::MAX;

/// The trackers' snapshot, one array per quantity, indexed by slot (the tracker's index in
/// the bank).
#[derive(Clone, Debug)]
pub(crate) struct Lanes {
    x: [f32; MAX_TRACKERS],
    y: [f32; MAX_TRACKERS],
    radius: [f32; MAX_TRACKERS],
    inv_sigma: [f32; MAX_TRACKERS],
    /// `ln(1/sigma)` plus the bank's offset.
    key0: [f32; MAX_TRACKERS],
    used: usize,
    z2_max: f32,
    /// Added to `ln(1/sigma)` so that the best possible score, at `sigma_floor`, is
    /// `KEY_TOP`.
    offset: f64,
}

impl Lanes {
    /// A snapshot for gate `z_max` and spreads of at least `sigma_floor`.
    pub(crate) fn new(z_max: f64, sigma_floor: f64) -> Self {
        Lanes {
            x: [0.0; MAX_TRACKERS],
            y: [0.0; MAX_TRACKERS],
            radius: [0.0; MAX_TRACKERS],
            inv_sigma: [1.0; MAX_TRACKERS],
            key0: [0.0; MAX_TRACKERS],
            used: 0,
            z2_max: (z_max * z_max) as f32,
            offset: KEY_TOP as f64 + sigma_floor.ln(),
        }
    }

    /// Takes the snapshot of `trackers` (at most [`MAX_TRACKERS`]; more are ignored).
    #[inline(always)]
    pub(crate) fn load(&mut self, trackers: &[Tracker]) {
        let trackers = &trackers[..trackers.len().min(MAX_TRACKERS)];
        for (i, tr) in trackers.iter().enumerate() {
            let (x, y, radius, inv_sigma) = tr.lane_state();
            self.x[i] = x as f32;
            self.y[i] = y as f32;
            self.radius[i] = radius as f32;
            self.inv_sigma[i] = inv_sigma as f32;
        }
        let offset = self.offset as f32;
        let groups = trackers.len().div_ceil(LANES);
        for (keys, inv) in self
            .key0
            .chunks_exact_mut(LANES)
            .zip(self.inv_sigma.chunks_exact(LANES))
            .take(groups)
        {
            for (k, &inv_sigma) in keys.iter_mut().zip(inv) {
                *k = ln(inv_sigma) + offset;
            }
        }
        self.used = trackers.len();
    }

    /// [`Lanes::assign`] for one event at `(u, v)`: the trackers in vector lanes, eight at a
    /// time, and a tree of maxima at the end. The packed scores and so the slot are the same.
    #[inline(always)]
    // One index over arrays of the same lane width: the form the compiler vectorises.
    #[allow(clippy::needless_range_loop)]
    pub(crate) fn assign_one(&self, u: f64, v: f64) -> u32 {
        let (u, v) = (u as f32, v as f32);
        let mut best = [0.0f32; LANES];
        for g in 0..self.used.div_ceil(LANES) {
            let at = g * LANES;
            let (x, y) = (&self.x[at..at + LANES], &self.y[at..at + LANES]);
            let (r, inv) = (
                &self.radius[at..at + LANES],
                &self.inv_sigma[at..at + LANES],
            );
            let key0 = &self.key0[at..at + LANES];
            for l in 0..LANES {
                let slot = (at + l) as u32;
                let lane = [x[l], y[l], r[l], inv[l], key0[l]];
                let p = packed_score(u, v, lane, slot, self.z2_max);
                // Lanes past the last tracker hold stale values.
                let p = if (slot as usize) < self.used { p } else { 0.0 };
                best[l] = max(p, best[l]);
            }
        }
        let mut half = [0.0f32; LANES / 2];
        for (l, h) in half.iter_mut().enumerate() {
            *h = max(best[l], best[l + LANES / 2]);
        }
        slot_of_best(max(max(half[0], half[2]), max(half[1], half[3])))
    }

    /// For each event of a block at `(u[l], v[l])`: the slot of the tracker with the highest
    /// score whose residual is within `z_max`, or [`NO_SLOT`]. All [`BLOCK`] entries are
    /// computed, used or not.
    #[inline(always)]
    // One index over the block's arrays of the same width: the form the compiler vectorises.
    #[allow(clippy::needless_range_loop)]
    pub(crate) fn assign(&self, u: &[f64; BLOCK], v: &[f64; BLOCK]) -> [u32; BLOCK] {
        let mut uf = [0.0f32; BLOCK];
        let mut vf = [0.0f32; BLOCK];
        for l in 0..BLOCK {
            uf[l] = u[l] as f32;
            vf[l] = v[l] as f32;
        }
        let mut best = [0.0f32; BLOCK];
        let n = self.used;
        for (slot, ((((&x, &y), &r), &inv_sigma), &key0)) in self.x[..n]
            .iter()
            .zip(&self.y[..n])
            .zip(&self.radius[..n])
            .zip(&self.inv_sigma[..n])
            .zip(&self.key0[..n])
            .enumerate()
        {
            let lane = [x, y, r, inv_sigma, key0];
            for l in 0..BLOCK {
                best[l] = max(
                    packed_score(uf[l], vf[l], lane, slot as u32, self.z2_max),
                    best[l],
                );
            }
        }
        let mut slots = [NO_SLOT; BLOCK];
        for l in 0..BLOCK {
            slots[l] = slot_of_best(best[l]);
        }
        slots
    }
}

/// The log of eq. 1 for an event at `(u, v)` and the tracker in `slot` whose snapshot `lane`
/// is `[x, y, radius, 1/sigma, key0]`, packed with the inverted slot (see the module docs),
/// so that of equal keys the lower slot's is the larger; 0 beyond
/// `z2_max` (comparisons with NaN are false: a non-finite tracker never scores).
#[inline(always)]
fn packed_score(u: f32, v: f32, lane: [f32; 5], slot: u32, z2_max: f32) -> f32 {
    let [x, y, r, inv_sigma, key0] = lane;
    let (dx, dy) = (u - x, v - y);
    let z = ((dx * dx + dy * dy).sqrt() - r) * inv_sigma;
    let z2 = z * z;
    let key = key0 - 0.5 * z2;
    let inside = 0u32.wrapping_sub((z2 <= z2_max) as u32);
    f32::from_bits(((key.to_bits() & !SLOT_MASK) | (SLOT_MASK - slot)) & inside)
}

/// The larger of two packed scores: positive floats order as their bits do, so the (inverted)
/// slot bits only break ties, towards the lower slot, and a (degenerate) negative key never
/// beats no tracker's 0.
#[inline(always)]
fn max(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// The slot of the best packed score, [`NO_SLOT`] for 0 (without branches: whether an event
/// has a tracker is as good as random).
#[inline(always)]
fn slot_of_best(best: f32) -> u32 {
    let none = ((best > 0.0) as u32).wrapping_sub(1);
    (SLOT_MASK - (best.to_bits() & SLOT_MASK)) | none
}

/// Eq. 1's choice as the paper states it, in `f64` (the reference [`Lanes`] is tested
/// against): the slot of the tracker with the highest score
/// `pᵢ = 1/(√(2π) σᵢ) · exp(−½ zᵢ²)`, `zᵢ = (‖p − μ_p,ᵢ‖ − μ_r,ᵢ)/σᵢ`, among those with
/// `|zᵢ| ≤ z_max`, ties to the lowest slot; `None` if there is none.
pub(crate) fn best_plain(trackers: &[Tracker], u: f64, v: f64, z_max: f64) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, tr) in trackers.iter().enumerate().take(MAX_TRACKERS) {
        let (x, y, r, inv_sigma) = tr.lane_state();
        let z = (((u - x).powi(2) + (v - y).powi(2)).sqrt() - r) * inv_sigma;
        if z.is_nan() || z.abs() > z_max {
            continue;
        }
        let p = inv_sigma / (2.0 * std::f64::consts::PI).sqrt() * (-0.5 * z * z).exp();
        // Strictly greater: an equal score later (a higher slot) does not displace it.
        if best.is_none_or(|(_, q)| p > q) {
            best = Some((i, p));
        }
    }
    best.map(|(i, _)| i)
}

/// `ln(x)` for the score keys, in `f32` and without branches (so the lanes' keys vectorise):
/// the exponent bits plus `2 atanh(s)`, `s = (m - 1) / (m + 1)`, of the mantissa `m` reduced
/// to `[sqrt(1/2), sqrt(2))` (`|s| <= 0.172`), to the seventh power; absolute error below
/// `1e-5 max(1, |ln x|)` for positive normal `x`. Other `x` give keys that never win: a
/// spread is at least `sigma_floor`, so `1/sigma` is positive and finite.
#[inline(always)]
fn ln(x: f32) -> f32 {
    let bits = x.to_bits();
    let mantissa = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let high = (mantissa > std::f32::consts::SQRT_2) as u32;
    let m = f32::from_bits(mantissa.to_bits() - (high << 23));
    let e = ((bits >> 23) & 0xff) as i32 - 127 + high as i32;
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let series = 1.0 + s2 * (1.0 / 3.0 + s2 * (1.0 / 5.0 + s2 * (1.0 / 7.0)));
    e as f32 * std::f32::consts::LN_2 + 2.0 * s * series
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    /// One event's slot, by the block assignment (checked against the one-event form).
    fn slot_of(lanes: &Lanes, u: f64, v: f64) -> usize {
        let to_index = |s: u32| if s == NO_SLOT { usize::MAX } else { s as usize };
        let mut block = ([0.0; BLOCK], [0.0; BLOCK]);
        block.0[3] = u;
        block.1[3] = v;
        let slot = lanes.assign(&block.0, &block.1)[3];
        assert_eq!(lanes.assign_one(u, v), slot, "one event at ({u}, {v})");
        to_index(slot)
    }

    /// The reference: the highest score of eq. 1 (in `f64`) within `z_max`.
    fn direct(trackers: &[Tracker], u: f64, v: f64, z_max: f64) -> Option<(usize, f64)> {
        trackers
            .iter()
            .enumerate()
            .filter_map(|(i, tr)| {
                let (x, y, r, is) = tr.lane_state();
                let z = (((u - x).powi(2) + (v - y).powi(2)).sqrt() - r) * is;
                (z.abs() <= z_max).then_some((i, is.ln() - 0.5 * z * z))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }

    #[test]
    fn the_lanes_choose_the_highest_score_within_the_gate() {
        let z_max = (-2.0f64 * 0.05f64.ln()).sqrt();
        let mut rng = StdRng::seed_from_u64(5);
        let mut rnd = || rng.random::<f64>();
        for n in [1usize, 3, 8, 9, 23, 64] {
            let mut lanes = Lanes::new(z_max, 0.5);
            let mut agree = 0;
            let mut close = 0;
            for _ in 0..200 {
                let trackers: Vec<Tracker> = (0..n)
                    .map(|i| {
                        let mut t = Tracker::new(
                            i as u32,
                            30.0 + 40.0 * rnd(),
                            30.0 + 40.0 * rnd(),
                            1.0 + 8.0 * rnd(),
                            0,
                        );
                        t.set_spread(0.2 + 6.0 * rnd(), 0.5);
                        t
                    })
                    .collect();
                lanes.load(&trackers);
                for _ in 0..50 {
                    let (u, v) = (20.0 + 60.0 * rnd(), 20.0 + 60.0 * rnd());
                    let got = slot_of(&lanes, u, v);
                    match direct(&trackers, u, v, z_max) {
                        None => assert_eq!(got, usize::MAX, "{u} {v}"),
                        Some((i, key)) if got == i => {
                            let _ = key;
                            agree += 1;
                        }
                        Some((_, key)) => {
                            // Only a near tie (or a residual at the gate) may differ.
                            let (x, y, r, is) = trackers[got].lane_state();
                            let z = (((u - x).powi(2) + (v - y).powi(2)).sqrt() - r) * is;
                            assert!(
                                (is.ln() - 0.5 * z * z - key).abs() < 1e-3
                                    || z.abs() > z_max - 1e-3,
                                "{u} {v}: {got} vs best"
                            );
                            close += 1;
                        }
                    }
                }
            }
            assert!(close * 1000 <= agree, "{n}: {close} near ties in {agree}");
        }
    }

    #[test]
    fn trackers_gone_since_the_last_snapshot_never_win() {
        let mut lanes = Lanes::new(2.0, 0.5);
        let at = |x: f64| Tracker::new(0, x, 50.0, 2.0, 0);
        lanes.load(&[at(10.0), at(30.0), at(50.0), at(70.0)]);
        assert_eq!(slot_of(&lanes, 72.0, 50.0), 3);
        // Two trackers now: the stale lanes 2 and 3 must not score.
        lanes.load(&[at(10.0), at(30.0)]);
        assert_eq!(slot_of(&lanes, 72.0, 50.0), usize::MAX);
        assert_eq!(slot_of(&lanes, 32.0, 50.0), 1);
    }

    #[test]
    fn non_finite_trackers_never_win() {
        let mut lanes = Lanes::new(2.0, 0.5);
        let mut bad = Tracker::new(0, f64::NAN, 5.0, 2.0, 0);
        bad.set_spread(1.0, 0.5);
        let good = Tracker::new(1, 50.0, 50.0, 2.0, 0);
        lanes.load(&[bad, good]);
        assert_eq!(slot_of(&lanes, 52.0, 50.0), 1);
        assert_eq!(slot_of(&lanes, 5.0, 5.0), usize::MAX);
    }

    #[test]
    fn the_key_logarithm_matches_libm() {
        let mut x = 1e-30f32;
        while x < 1e30 {
            for f in [1.0f32, 1.1, 1.414, 1.4143, 1.7, 1.99999] {
                let y = x * f;
                let err = (ln(y) as f64 - (y as f64).ln()).abs();
                assert!(
                    err <= 1e-5 * (y as f64).ln().abs().max(1.0),
                    "{y}: {}",
                    ln(y)
                );
            }
            x *= 2.9;
        }
        assert_eq!(ln(1.0), 0.0);
    }

    /// `ln p` of eq. 1 up to a constant, and the residual `|z|`, in `f64`.
    fn log_score(tr: &Tracker, u: f64, v: f64) -> (f64, f64) {
        let (x, y, r, is) = tr.lane_state();
        let z = (((u - x).powi(2) + (v - y).powi(2)).sqrt() - r) * is;
        (is.ln() - 0.5 * z * z, z.abs())
    }

    /// The fast choice `fast` is right for an event whose trackers score `scores` (`ln p`,
    /// `|z|`): it is the argmax of eq. 1 over the trackers clearly inside the gate plus any
    /// of those within `eps` of it (where `f32` and `f64` may decide the gate differently),
    /// up to near-ties of `eps` in `ln p`. Returns why not, if it is not.
    fn check_choice(
        scores: &[(f64, f64)],
        fast: usize,
        z_max: f64,
        eps: f64,
    ) -> Result<(), String> {
        let inside = |i: &usize| scores[*i].1 <= z_max - eps;
        let at_gate = |i: &usize| (scores[*i].1 - z_max).abs() < eps;
        let n = scores.len();
        let top_inside = (0..n)
            .filter(inside)
            .map(|i| scores[i].0)
            .fold(f64::NEG_INFINITY, f64::max);
        if fast == usize::MAX {
            return match (0..n).find(inside) {
                Some(i) => Err(format!("no tracker chosen, but {i} is inside the gate")),
                None => Ok(()),
            };
        }
        if fast >= n || !(inside(&fast) || at_gate(&fast)) {
            return Err(format!("{fast} is outside the gate"));
        }
        let chosen = scores[fast].0;
        if chosen < top_inside - eps {
            return Err(format!(
                "{fast} scores {chosen}, below {top_inside} inside the gate"
            ));
        }
        match (0..n).find(|i| inside(i) && scores[*i].0 > chosen + eps) {
            Some(i) => Err(format!("{i} scores clearly above {fast}")),
            None => Ok(()),
        }
    }

    /// A case proptest found: tracker 0's residual is 2.1e-4 beyond the gate in `f64`, and
    /// the fast form, which excludes it too, rightly chooses tracker 1; an earlier version
    /// of the property wrongly required the excluded tracker.
    #[test]
    fn a_tracker_just_beyond_the_gate_gives_way_to_the_next() {
        let z_max = (-2.0f64 * 0.05f64.ln()).sqrt();
        let specs = [
            (
                64.91066593680017,
                46.164404084446666,
                5.76802669486403,
                4.361231125587538,
            ),
            (
                55.42038376308438,
                33.83756635530222,
                6.179828953782729,
                5.416375701907117,
            ),
            (30.0, 30.0, 1.0, 0.2),
        ];
        let trackers: Vec<Tracker> = specs
            .iter()
            .enumerate()
            .map(|(i, &(x, y, r, sigma))| {
                let mut t = Tracker::new(i as u32, x, y, r, 0);
                t.set_spread(sigma, 0.5);
                t
            })
            .collect();
        let mut lanes = Lanes::new(z_max, 0.5);
        lanes.load(&trackers);
        let (u, v) = (74.69242783328902, 32.945974780389854);
        let scores: Vec<(f64, f64)> = trackers.iter().map(|t| log_score(t, u, v)).collect();
        assert!(
            scores[0].1 > z_max && scores[0].1 < z_max + 1e-3,
            "{scores:?}"
        );
        assert_eq!(best_plain(&trackers, u, v, z_max), Some(1));
        assert_eq!(slot_of(&lanes, u, v), 1);
        assert_eq!(check_choice(&scores, 1, z_max, 1e-3), Ok(()));
        // The rule is not vacuous: the excluded tracker, no tracker and the far one all fail.
        assert!(check_choice(&scores, 2, z_max, 1e-3).is_err());
        assert!(check_choice(&scores, usize::MAX, z_max, 1e-3).is_err());
        assert!(check_choice(&[(-1.0, 0.5), (-2.0, 0.5)], 1, z_max, 1e-3).is_err());
        assert!(check_choice(&[(-1.0, 0.5), (-1.0005, 0.5)], 1, z_max, 1e-3).is_ok());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]
        /// The fast choice equals the plain argmax of eq. 1 wherever the best score is
        /// clear of the others and of the gate by the fast form's resolution (1e-3 in
        /// `ln p`), and on exact ties (copies of a tracker) both take the lowest slot; in
        /// the narrow bands between, both choices pass [`check_choice`].
        #[test]
        fn the_lanes_agree_with_the_plain_argmax_ties_included(
            specs in prop::collection::vec(
                (30.0f64..70.0, 30.0f64..70.0, 1.0f64..9.0, 0.2f64..6.2),
                1..=MAX_TRACKERS,
            ),
            copies in prop::collection::vec(
                (any::<prop::sample::Index>(), any::<prop::sample::Index>()),
                0..8,
            ),
            events in prop::collection::vec((20.0f64..80.0, 20.0f64..80.0), 1..40),
        ) {
            let z_max = (-2.0f64 * 0.05f64.ln()).sqrt();
            let mut trackers: Vec<Tracker> = specs
                .iter()
                .enumerate()
                .map(|(i, &(x, y, r, sigma))| {
                    let mut t = Tracker::new(i as u32, x, y, r, 0);
                    t.set_spread(sigma, 0.5);
                    t
                })
                .collect();
            let n = trackers.len();
            let mut events = events;
            for (from, to) in &copies {
                let (f, t) = (from.index(n), to.index(n));
                let id = trackers[t].id;
                trackers[t] = trackers[f];
                trackers[t].id = id;
                // An event on the copied circle: the copies tie for it.
                events.push((trackers[f].x + trackers[f].radius, trackers[f].y));
            }
            let mut lanes = Lanes::new(z_max, 0.5);
            lanes.load(&trackers);
            let eps = 1e-3;
            for &(u, v) in &events {
                let fast = slot_of(&lanes, u, v);
                let plain = best_plain(&trackers, u, v, z_max);
                let scores: Vec<(f64, f64)> = trackers.iter().map(|t| log_score(t, u, v)).collect();
                let cand: Vec<usize> = (0..n).filter(|&i| scores[i].1 <= z_max + eps).collect();
                let top = cand.iter().map(|&i| scores[i].0).fold(f64::NEG_INFINITY, f64::max);
                let near: Vec<usize> =
                    cand.iter().copied().filter(|&i| scores[i].0 >= top - eps).collect();
                let borderline = cand.iter().any(|&i| scores[i].1 > z_max - eps);
                let same = near
                    .iter()
                    .all(|&i| trackers[i].lane_state() == trackers[near[0]].lane_state());
                if cand.is_empty() {
                    prop_assert_eq!(fast, usize::MAX);
                    prop_assert_eq!(plain, None);
                } else if !borderline && same {
                    prop_assert_eq!(plain, Some(near[0]), "({}, {})", u, v);
                    prop_assert_eq!(fast, near[0], "({}, {})", u, v);
                } else {
                    let why = |c: usize| check_choice(&scores, c, z_max, eps);
                    prop_assert!(why(fast).is_ok(), "({}, {}) fast: {:?}", u, v, why(fast));
                    let p = plain.unwrap_or(usize::MAX);
                    prop_assert!(why(p).is_ok(), "({}, {}) plain: {:?}", u, v, why(p));
                }
            }
        }
    }

    #[test]
    fn ties_go_to_the_lowest_slot() {
        let mut lanes = Lanes::new(2.0, 0.5);
        let at = |id: u32, x: f64| Tracker::new(id, x, 50.0, 2.0, 0);
        // Slots 1 and 3 are the same circle; slot 1 is the older tracker.
        let trackers = [at(1, 10.0), at(2, 30.0), at(3, 70.0), at(4, 30.0)];
        lanes.load(&trackers);
        assert_eq!(slot_of(&lanes, 32.0, 50.0), 1);
        assert_eq!(best_plain(&trackers, 32.0, 50.0, 2.0), Some(1));
    }
}
