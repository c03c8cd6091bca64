//! LED blobs: 8-connected groups of blinking pixels and their evidence-weighted centres.

use crate::blink::{BlinkMap, wrap};

/// One LED seen in one window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blob {
    /// Sub-pixel centre (centroid weighted by the events of [`Blob::on`]'s polarity and their
    /// times, see [`find_blobs`]), image coordinates.
    pub x: f64,
    /// Row coordinate of the centre.
    pub y: f64,
    /// Sum of the events of the blob's pixels.
    pub mass: f64,
    /// Pixels in the blob.
    pub pixels: usize,
    /// Index of the blink frequency the blob matches best.
    pub frequency: usize,
    /// Some pixel of the blob is on the image's outermost row or column: the spot may be cut
    /// off (an LED just outside the image lights the edge), so its centre cannot be trusted.
    pub at_border: bool,
    /// The centre weighs the ON events (`true`) or the OFF events: whichever polarity has more
    /// events in matched bursts over the blob's core (see [`find_blobs`]).
    pub on: bool,
}

/// Pixels kept when a blob is split: those with at least this fraction of its peak's events.
pub const CORE_FRACTION: f64 = 0.2;

/// 8-connected components of the pixels in `seeds` for which `member` holds; `seen` (one
/// flag per pixel, all false on entry) is restored to all false on return.
fn components(
    seeds: &[usize],
    member: &dyn Fn(usize) -> bool,
    w: usize,
    h: usize,
    seen: &mut [bool],
) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for &start in seeds {
        if seen[start] || !member(start) {
            continue;
        }
        let mut comp = Vec::new();
        seen[start] = true;
        stack.push(start);
        while let Some(i) = stack.pop() {
            comp.push(i);
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if !seen[j] && member(j) {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        out.push(comp);
    }
    for c in &out {
        for &i in c {
            seen[i] = false;
        }
    }
    out
}

/// Finds blobs in `map`: a pixel takes part if one frequency has at least `min_count` matching
/// intervals there; 8-connected such pixels form a group, which is split into cores (pixels
/// with at least [`CORE_FRACTION`] of the group's peak events, again 8-connected) so that the
/// touching halos of neighbouring LEDs do not merge them. Each core is centred on its
/// event-count-weighted centroid, takes the frequency with most matching intervals over it,
/// and is kept if it has at least `min_mass` events.
///
/// The centres are then refined (`refine_centres`) on the events of one polarity only (the
/// one with more events in matched bursts over the core), each weighted by how early in its
/// half period it came.
pub fn find_blobs(map: &BlinkMap, min_count: u16, min_mass: f64) -> Vec<Blob> {
    let (w, h) = (map.width() as usize, map.height() as usize);
    let nf = map.frequencies();
    let events = map.events();
    let blinking: Vec<bool> = (0..w * h)
        .map(|i| (0..nf).any(|k| map.counts(k)[i] >= min_count))
        .collect();
    let seeds: Vec<usize> = (0..w * h).filter(|&i| blinking[i]).collect();
    let mut seen = vec![false; w * h];
    let mut blobs = Vec::new();
    for group in components(&seeds, &|i| blinking[i], w, h, &mut seen) {
        let peak = group.iter().map(|&i| events[i]).max().unwrap_or(0) as f64;
        let in_core = |i: usize| blinking[i] && events[i] as f64 >= CORE_FRACTION * peak;
        for part in components(&group, &in_core, w, h, &mut seen) {
            let (mut sx, mut sy, mut sm) = (0.0, 0.0, 0.0);
            let mut per_freq = vec![0u64; nf];
            let mut at_border = false;
            let mut by_polarity = [0u64; 2];
            for &i in &part {
                for (on, m) in by_polarity.iter_mut().enumerate() {
                    *m += map.burst_events(on == 1, i) as u64;
                }
                let (x, y) = (i % w, i / w);
                at_border |= x == 0 || y == 0 || x + 1 == w || y + 1 == h;
                let c = events[i] as f64;
                sx += c * (i % w) as f64;
                sy += c * (i / w) as f64;
                sm += c;
                for (k, v) in per_freq.iter_mut().enumerate() {
                    *v += map.counts(k)[i] as u64;
                }
            }
            if sm >= min_mass {
                blobs.push(Blob {
                    x: sx / sm,
                    y: sy / sm,
                    mass: sm,
                    pixels: part.len(),
                    frequency: (0..nf).max_by_key(|&k| per_freq[k]).unwrap_or(0),
                    at_border,
                    on: by_polarity[1] >= by_polarity[0],
                });
            }
        }
    }
    refine_centres(&mut blobs, map, w, h);
    blobs
}

/// Largest radius of the window around an LED, pixels.
pub const WINDOW_MAX_PX: f64 = 5.0;
/// The window's radius as a fraction of the distance to the nearest other LED.
pub const WINDOW_FRACTION: f64 = 0.45;

/// Re-centres every blob on the weighted centroid of all pixels within a round window around
/// it (radius [`WINDOW_FRACTION`] of the distance to the nearest other blob, at most
/// [`WINDOW_MAX_PX`]; the window's edge tapers over one pixel), iterated so the window ends up
/// centred on the spot. Unlike the core's centroid this keeps the spot's faint halo, whose
/// pixels a threshold would cut asymmetrically when the lens distortion or blur stretches
/// the spot.
///
/// A pixel's weight: its events of the blob's polarity ([`Blob::on`]), each counted by the
/// time from it to the end of its half period (the LED's next edge, of the other polarity,
/// taken as the earliest mean burst start of that polarity in the window: the spot's brightest
/// pixel's latency late, tens of µs of a half period of hundreds). That is the time integral
/// of the pixel's event count over the half period. The count itself is a staircase of the
/// pixel's brightness with a few steps (the refractory period caps the events per burst), and
/// the spot's count image a plateau: the centroid of counts missed the truth by 0.084-0.089 px
/// RMS on Gaussian spots and 0.123-0.130 px on disc spots (`calib/tests/spot_bias.rs`). The
/// time integral is continuous in the brightness: a brighter pixel crosses its thresholds
/// sooner after the edge (its log step is larger and its photoreceptor faster; a real DVS's
/// latency falls with illuminance too, Lichtsteiner et al. 2008), and an event that only just
/// fires (one threshold crossing more than a dimmer pixel makes) fires at the end of the half
/// period, where it weighs almost nothing, so no step is left where the count steps. The
/// polarity: the one with more events has the finer steps. After the LED goes dark the
/// photoreceptor follows the dim level with its slow, low-light bandwidth and keeps firing for
/// most of the half period, while the ON response is fast and over after two or three events;
/// both summed mix the coarse staircase into the fine one. Measured there: OFF counts alone
/// 0.075-0.077 px (Gaussian) and 0.115-0.127 px (disc), ON counts 0.15-0.16 px, the OFF time
/// integral 0.065-0.069 and 0.111-0.115 px. Without a matched burst start of the other
/// polarity in the window a pixel weighs its events of the blob's polarity in matched bursts.
fn refine_centres(blobs: &mut [Blob], map: &BlinkMap, w: usize, h: usize) {
    let centres: Vec<(f64, f64)> = blobs.iter().map(|b| (b.x, b.y)).collect();
    let mut cache = Vec::new();
    for (k, b) in blobs.iter_mut().enumerate() {
        let nearest = centres
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != k)
            .map(|(_, c)| ((c.0 - b.x).powi(2) + (c.1 - b.y).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        let radius = (WINDOW_FRACTION * nearest).min(WINDOW_MAX_PX);
        if radius < 1.5 {
            continue;
        }
        let period = map.period_us(b.frequency);
        let end = next_edge(map, b, radius, w, h);
        let weight = |i: usize| -> f64 {
            match end {
                Some(e) => map.timing(b.frequency, b.on, i).map_or(0.0, |t| {
                    let to_end = (e - t.start_phase_us).rem_euclid(period);
                    (t.events as f64 * to_end - t.after_start_us).max(0.0)
                }),
                None => map.burst_events(b.on, i) as f64,
            }
        };
        // The weights around the blob, worked out once for all iterations (a centre that
        // moves further than `MARGIN` px works the rest out as it goes).
        const MARGIN: i64 = 2;
        let reach = radius.ceil() as i64 + 1;
        let half = reach + MARGIN;
        let side = 2 * half + 1;
        let (ox, oy) = (b.x.round() as i64 - half, b.y.round() as i64 - half);
        cache.clear();
        cache.extend((0..side * side).map(|k| {
            let (x, y) = (ox + k % side, oy + k / side);
            if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                0.0
            } else {
                weight(y as usize * w + x as usize)
            }
        }));
        let weight = |x: i64, y: i64| {
            let (dx, dy) = (x - ox, y - oy);
            if (0..side).contains(&dx) && (0..side).contains(&dy) {
                cache[(dy * side + dx) as usize]
            } else {
                weight(y as usize * w + x as usize)
            }
        };
        let (mut cx, mut cy) = (b.x, b.y);
        for _ in 0..6 {
            let (mut sx, mut sy, mut sm) = (0.0, 0.0, 0.0);
            let (x0, y0) = (cx.round() as i64, cy.round() as i64);
            for y in (y0 - reach).max(0)..=(y0 + reach).min(h as i64 - 1) {
                for x in (x0 - reach).max(0)..=(x0 + reach).min(w as i64 - 1) {
                    let d = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
                    let taper = (radius + 0.5 - d).clamp(0.0, 1.0);
                    let c = if taper > 0.0 {
                        taper * weight(x, y)
                    } else {
                        0.0
                    };
                    sx += c * x as f64;
                    sy += c * y as f64;
                    sm += c;
                }
            }
            if sm <= 0.0 {
                break;
            }
            let (nx, ny) = (sx / sm, sy / sm);
            let moved = ((nx - cx).powi(2) + (ny - cy).powi(2)).sqrt();
            (cx, cy) = (nx, ny);
            if moved < 1e-3 {
                break;
            }
        }
        b.x = cx;
        b.y = cy;
    }
}

/// The phase (µs within the period of `b`'s frequency) of the LED edge that ends the bursts
/// of `b`'s polarity: the earliest mean start of the other polarity's matched bursts among
/// the pixels within `radius` of `b` that have at least half the most starts there.
fn next_edge(map: &BlinkMap, b: &Blob, radius: f64, w: usize, h: usize) -> Option<f64> {
    let period = map.period_us(b.frequency);
    let reach = radius.ceil() as i64 + 1;
    let (x0, y0) = (b.x.round() as i64, b.y.round() as i64);
    let mut most: Option<(u32, f64)> = None;
    let mut earliest: Option<(u32, f64)> = None;
    // Two passes: the most starts (and a reference phase to unwrap against), then the
    // earliest start among the pixels with at least half as many.
    for pass in 0..2 {
        for y in (y0 - reach).max(0)..=(y0 + reach).min(h as i64 - 1) {
            for x in (x0 - reach).max(0)..=(x0 + reach).min(w as i64 - 1) {
                let d = ((x as f64 - b.x).powi(2) + (y as f64 - b.y).powi(2)).sqrt();
                if d > radius + 0.5 {
                    continue;
                }
                let Some(t) = map.timing(b.frequency, !b.on, y as usize * w + x as usize) else {
                    continue;
                };
                match (pass, most) {
                    (0, Some((n, _))) if n >= t.starts => {}
                    (0, _) => most = Some((t.starts, t.start_phase_us)),
                    (_, Some((n, r))) if 2 * t.starts >= n => {
                        let p = r + wrap(t.start_phase_us - r, period);
                        if earliest.is_none_or(|(_, e)| p < e) {
                            earliest = Some((t.starts, p));
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    earliest.map(|(_, p)| p.rem_euclid(period))
}

#[cfg(test)]
mod tests {
    use super::*;
    use evade_rigs::{Event, Polarity};

    /// A row of pixels blinking at 1 kHz with `on[k]` ON and `off[k]` OFF events per burst at
    /// pixel `(x0 + k, 3)`, for 20 periods.
    fn row(x0: u16, on: &[usize], off: &[usize]) -> BlinkMap {
        let mut ev = Vec::new();
        for p in 0..20i64 {
            for (k, (&n_on, &n_off)) in on.iter().zip(off).enumerate() {
                let x = x0 + k as u16;
                for j in 0..n_on {
                    ev.push(Event::new(
                        p * 1000 + 5 + 100 * j as i64,
                        x,
                        3,
                        Polarity::On,
                    ));
                }
                for j in 0..n_off {
                    ev.push(Event::new(
                        p * 1000 + 505 + 120 * j as i64,
                        x,
                        3,
                        Polarity::Off,
                    ));
                }
            }
        }
        ev.sort_by_key(|e| e.t_us);
        let mut m = BlinkMap::new(16, 8, &[1000.0]);
        m.push(&ev);
        m
    }

    fn centroid(x0: f64, w: &[f64]) -> f64 {
        let s: f64 = w.iter().sum();
        w.iter()
            .enumerate()
            .map(|(k, &c)| (x0 + k as f64) * c)
            .sum::<f64>()
            / s
    }

    /// Per pixel, the time from each of `n[k]` events `step` µs apart to the end of the half
    /// period, `lead` µs after the first.
    fn times_to_end(n: &[usize], lead: f64, step: f64) -> Vec<f64> {
        n.iter()
            .map(|&c| (0..c).map(|j| lead - step * j as f64).sum())
            .collect()
    }

    /// The centre weighs the polarity with more events only, each event by the time from it
    /// to the LED's next edge (the other polarity's earliest burst start).
    #[test]
    fn the_centre_weighs_the_events_of_the_polarity_with_more_by_their_time() {
        let (on, off) = ([2, 2, 2, 1, 1], [1, 4, 3, 2, 1]);
        let blobs = find_blobs(&row(4, &on, &off), 4, 8.0);
        assert_eq!(blobs.len(), 1, "{blobs:?}");
        let b = blobs[0];
        assert!(!b.on);
        // OFF events at 505 + 120 j, the next ON burst starts at 1005.
        let want = centroid(4.0, &times_to_end(&off, 500.0, 120.0));
        assert!((b.x - want).abs() < 1e-9, "{} vs {want}", b.x);
        assert!((b.y - 3.0).abs() < 1e-9);
        let counts: Vec<f64> = off.iter().map(|&c| c as f64).collect();
        assert!((b.x - centroid(4.0, &counts)).abs() > 0.01);
        let both: Vec<f64> = on.iter().zip(&off).map(|(a, b)| (a + b) as f64).collect();
        assert!((b.x - centroid(4.0, &both)).abs() > 0.05);
        // The polarities swapped: ON events at 5 + 100 j, the next OFF burst starts at 505.
        let blobs = find_blobs(&row(4, &off, &on), 4, 8.0);
        assert_eq!(blobs.len(), 1, "{blobs:?}");
        assert!(blobs[0].on);
        let want = centroid(4.0, &times_to_end(&off, 500.0, 100.0));
        assert!((blobs[0].x - want).abs() < 1e-9, "{} vs {want}", blobs[0].x);
    }
}
