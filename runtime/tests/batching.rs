//! The predictor's batched paths (`push_streams`, `push_all`) against feeding the merged
//! streams one event at a time. Exactly the same: the events that reach each stage (counts of
//! events, backwards, filtered, outside) and the ticks. Not exactly the same: `push_streams`
//! and `push_all` assign the trackers' events in blocks of up to 32, against the trackers as
//! they were at the block's start, where a single `push` assigns each event after its
//! predecessor's update (see `TrackerBank::push_columns`); so the measurements may differ, and
//! the test asserts that their number differs by at most 5 % and the first warning by at most
//! 10 ms, on two noisy throws with defects (both warn either way).

// The evaluation lives in the CLI (it needs the simulator); the tests include its file.
#[path = "../../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

use evade_rigs::sim::throw::Aim;
use evade_rigs::{Event, catalog};
use evade_runtime::PredictorConfig;
use evade_runtime::RectifiedRig;
use evade_runtime::{Output, Predictor, Side, Stats};
use throws::simulate_noisy_throw;

/// A noisy throw with defects: timestamps going backwards and pixels outside the sensor
/// (which the background filter drops).
fn streams(seed: u64) -> [Vec<Event>; 2] {
    let rig = catalog::load_rig("paper").expect("rig");
    let (_, mut ev) = simulate_noisy_throw(&rig, Aim::Hit, seed, 1.0).expect("sim");
    for (k, s) in ev.iter_mut().enumerate() {
        for i in (1000 + 37 * k..s.len()).step_by(997) {
            s[i].t_us -= 5_000;
        }
        for i in (500..s.len()).step_by(1_511) {
            s[i].x = 200;
        }
    }
    ev
}

/// Feeds the merged streams one event at a time, or in maximal same-camera runs.
fn merged(p: &mut Predictor, l: &[Event], r: &[Event], runs: bool, out: &mut dyn FnMut(Output)) {
    let (mut i, mut j) = (0, 0);
    while i < l.len() || j < r.len() {
        let left = j >= r.len() || (i < l.len() && l[i].t_us <= r[j].t_us);
        let (k, s, pos, other) = if left {
            (Side::Left, l, &mut i, r.get(j).map(|e| (e.t_us, true)))
        } else {
            (Side::Right, r, &mut j, l.get(i).map(|e| (e.t_us, false)))
        };
        let mut end = *pos + 1;
        if runs {
            // The merge keeps taking this stream while its head comes first.
            while end < s.len()
                && other.is_none_or(|(t, tie)| s[end].t_us < t || (tie && s[end].t_us == t))
            {
                end += 1;
            }
            p.push_all(k, &s[*pos..end], out);
        } else {
            p.push(k, &s[*pos], out);
        }
        *pos = end;
    }
}

fn run(ev: &[Vec<Event>; 2], mode: u8) -> (Stats, Vec<Output>) {
    let rig = catalog::load_rig("paper").expect("rig");
    let mut p = Predictor::new(
        RectifiedRig::new(&rig).expect("geom"),
        &PredictorConfig::default(),
    )
    .expect("predictor");
    let mut outs = Vec::new();
    let mut out = |o| outs.push(o);
    match mode {
        0 => p.push_streams(&ev[0], &ev[1], &mut out),
        1 => merged(&mut p, &ev[0], &ev[1], false, &mut out),
        _ => merged(&mut p, &ev[0], &ev[1], true, &mut out),
    }
    (*p.stats(), outs)
}

fn first_warning(outs: &[Output]) -> Option<i64> {
    outs.iter().find_map(|o| match o {
        Output::Warning { t_us, .. } => Some(*t_us),
        _ => None,
    })
}

#[test]
fn batched_feeding_reaches_the_same_stages_and_ticks_as_single_events() {
    for seed in [3u64, 8] {
        let ev = streams(seed);
        let (a, oa) = run(&ev, 0);
        let (b, ob) = run(&ev, 1);
        let (c, oc) = run(&ev, 2);
        assert!(
            a.backwards[0] > 0 && a.backwards[1] > 0 && a.filtered > 0,
            "{a:?}"
        );
        for s in [&b, &c] {
            assert_eq!(
                (s.events, s.backwards, s.filtered, s.outside, s.ticks),
                (a.events, a.backwards, a.filtered, a.outside, a.ticks),
                "seed {seed}"
            );
        }
        // Block-wise assignment may change measurements (at most 5 % of their number) and move
        // the first warning (at most 10 ms).
        let m = |o: &[Output]| {
            o.iter()
                .filter(|o| matches!(o, Output::Measurement { .. }))
                .count() as i64
        };
        for o in [&ob, &oc] {
            assert!(
                (m(o) - m(&oa)).abs() * 20 <= m(&oa),
                "seed {seed}: {} vs {}",
                m(o),
                m(&oa)
            );
            let (wa, wo) = (first_warning(&oa), first_warning(o));
            assert!(wa.is_some() && wo.is_some(), "seed {seed}: {wa:?} {wo:?}");
            assert!(
                (wa.unwrap_or(0) - wo.unwrap_or(0)).abs() <= 10_000,
                "{wa:?} {wo:?}"
            );
        }
    }
}
