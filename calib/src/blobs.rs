//! LED blobs: 8-connected groups of blinking pixels and their evidence-weighted centres.

use crate::blink::BlinkMap;

/// One LED seen in one window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blob {
    /// Sub-pixel centre (count-weighted centroid), image coordinates.
    pub x: f64,
    /// Row coordinate of the centre.
    pub y: f64,
    /// Sum of the events of the blob's pixels.
    pub mass: f64,
    /// Pixels in the blob.
    pub pixels: usize,
    /// Index of the blink frequency the blob matches best.
    pub frequency: usize,
}

/// Finds blobs in `map`: a pixel takes part if its best frequency has at least `min_count`
/// matching intervals; 8-connected pixels of the same frequency form a blob, centred on the
/// event-count-weighted centroid; blobs with fewer than `min_mass` events are dropped.
pub fn find_blobs(map: &BlinkMap, min_count: u16, min_mass: f64) -> Vec<Blob> {
    let (w, h) = (map.width() as usize, map.height() as usize);
    let n = w * h;
    // Best frequency per pixel.
    let nf = map.frequencies();
    let mut best = vec![(0u16, usize::MAX); n];
    for k in 0..nf {
        for (i, &c) in map.counts(k).iter().enumerate() {
            if c >= min_count && c > best[i].0 {
                best[i] = (c, k);
            }
        }
    }
    let mut seen = vec![false; n];
    let mut blobs = Vec::new();
    let mut stack = Vec::new();
    for start in 0..n {
        if seen[start] || best[start].1 == usize::MAX {
            continue;
        }
        let f = best[start].1;
        let (mut sx, mut sy, mut sm, mut px) = (0.0, 0.0, 0.0, 0usize);
        seen[start] = true;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            // Events per pixel grow with the LED's log contrast there: the evidence weight.
            let c = map.events()[i] as f64;
            sx += c * x as f64;
            sy += c * y as f64;
            sm += c;
            px += 1;
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if !seen[j] && best[j].1 == f {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if sm >= min_mass {
            blobs.push(Blob {
                x: sx / sm,
                y: sy / sm,
                mass: sm,
                pixels: px,
                frequency: f,
            });
        }
    }
    blobs
}
