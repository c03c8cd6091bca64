//! LED blobs: 8-connected groups of blinking pixels and their evidence-weighted centres.

use crate::blink::BlinkMap;

/// One LED seen in one window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blob {
    /// Sub-pixel centre (event-count-weighted centroid), image coordinates.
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
            for &i in &part {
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
                });
            }
        }
    }
    refine_centres(&mut blobs, events, w, h);
    blobs
}

/// Largest radius of the window around an LED, pixels.
pub const WINDOW_MAX_PX: f64 = 5.0;
/// The window's radius as a fraction of the distance to the nearest other LED.
pub const WINDOW_FRACTION: f64 = 0.45;

/// Re-centres every blob on the event-weighted centroid of all pixels within a round window
/// around it (radius [`WINDOW_FRACTION`] of the distance to the nearest other blob, at most
/// [`WINDOW_MAX_PX`]; the window's edge tapers over one pixel), iterated so the window ends up
/// centred on the spot. Unlike the core's centroid this keeps the spot's faint halo, whose
/// pixels a threshold would cut asymmetrically when the lens distortion or blur stretches
/// the spot.
fn refine_centres(blobs: &mut [Blob], events: &[u32], w: usize, h: usize) {
    let centres: Vec<(f64, f64)> = blobs.iter().map(|b| (b.x, b.y)).collect();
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
        let (mut cx, mut cy) = (b.x, b.y);
        for _ in 0..6 {
            let (mut sx, mut sy, mut sm) = (0.0, 0.0, 0.0);
            let reach = radius.ceil() as i64 + 1;
            let (x0, y0) = (cx.round() as i64, cy.round() as i64);
            for y in (y0 - reach).max(0)..=(y0 + reach).min(h as i64 - 1) {
                for x in (x0 - reach).max(0)..=(x0 + reach).min(w as i64 - 1) {
                    let d = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
                    let taper = (radius + 0.5 - d).clamp(0.0, 1.0);
                    let c = taper * events[y as usize * w + x as usize] as f64;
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
