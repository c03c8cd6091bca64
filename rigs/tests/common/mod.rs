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

/// Whether an error message says where in its file the problem is: a byte offset (`byte 17`,
/// `bytes 0..91`), a message index (`message 4 of /dvs/events`), a record index or a line.
pub fn names_a_place(msg: &str) -> bool {
    ["byte ", "bytes ", "message ", "record ", "line "]
        .iter()
        .any(|kw| {
            msg.match_indices(kw).any(|(i, _)| {
                msg[i + kw.len()..]
                    .chars()
                    .next()
                    .is_some_and(|c| c.is_ascii_digit())
            })
        })
}

/// Whether an error from reading the damaged `file` names the file and the place in it. The
/// one exception is a container whose bytes still parse but whose message type no longer
/// names an event type (a flipped letter in `dvs_msgs/EventArray`): nothing in it is corrupt,
/// and the error lists the topics instead.
pub fn locates(msg: &str, file: &str) -> bool {
    msg.contains(file) && (names_a_place(msg) || msg.contains("has no event topic"))
}
