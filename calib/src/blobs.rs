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
    blobs
}
