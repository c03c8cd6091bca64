//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use evade_rigs::recording::EventReader;
use evade_rigs::{EventBatch, StreamStats};

/// `../shared/realdata/NAME`; panics when it is absent (CI has `../shared`: a test must not
/// pass by skipping).
pub fn realdata(name: &str) -> PathBuf {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/realdata")
        .join(name);
    assert!(
        path.exists(),
        "{} is missing: this test needs the shared real recordings",
        path.display()
    );
    path
}

/// Reads every batch, concatenated.
pub fn read_all(reader: &mut dyn EventReader) -> evade_rigs::Result<EventBatch> {
    let mut all = EventBatch::default();
    let mut b = EventBatch::default();
    while reader.read_batch(&mut b)? {
        all.events.extend_from_slice(&b.events);
        all.specials.extend_from_slice(&b.specials);
    }
    Ok(all)
}

/// Statistics of a whole recording.
pub fn stats_of(path: &Path) -> StreamStats {
    let mut r = evade_rigs::recording::open(path).expect("opens");
    let mut s = StreamStats::default();
    let mut b = EventBatch::default();
    while r.read_batch(&mut b).expect("reads") {
        s.add(&b);
    }
    s
}
