//! The shared real recordings (`../shared/realdata`, see its SOURCES.md) for the tests that
//! replay them (`real_idle.rs`, `reference.rs`). A missing copy fails the test loudly, naming
//! the path: CI has it.

use std::path::{Path, PathBuf};

use evade_rigs::recording::{self, Geometry};
use evade_rigs::{Event, EventBatch};

/// `../shared/realdata` (relative to the repository root); panics naming it when it is absent.
pub fn realdata() -> PathBuf {
    // The crate including this file is the runtime or the workspace root (the CLI's tests).
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let root = if manifest.join("Cargo.lock").exists() {
        manifest
    } else {
        manifest.parent().expect("workspace root")
    };
    let p = root.join("../shared/realdata");
    assert!(
        p.is_dir(),
        "{} is missing: this test needs the shared real recordings",
        p.display()
    );
    p
}

/// Every event of a recording, time-ordered (a reader's backwards steps dropped).
pub fn read_all(path: &Path) -> (Vec<Event>, Option<Geometry>) {
    let mut r = recording::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let geometry = r.info().geometry;
    let mut batch = EventBatch::default();
    let mut out: Vec<Event> = Vec::new();
    while r
        .read_batch(&mut batch)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    {
        for e in &batch.events {
            if out.last().is_none_or(|l| e.t_us >= l.t_us) {
                out.push(*e);
            }
        }
    }
    (out, geometry)
}

/// The DVS-sized recordings: the top-level AEDAT files whose array is 128 x 128, and each
/// camera of the stereo eDVS pendulum alone (text, 128 x 128 by its SOURCES.md).
pub fn recordings() -> Vec<(String, Vec<Event>)> {
    let dir = realdata();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("realdata")
        .map(|e| e.expect("entry").path())
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| e.starts_with("aedat"))
        })
        .collect();
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let (ev, g) = read_all(&f);
        let fits = match g {
            Some(g) => (g.width, g.height) == (128, 128),
            None => ev.iter().all(|e| e.x < 128 && e.y < 128),
        };
        if fits {
            out.push((file_name(&f), ev));
        }
    }
    for cam in ["left.txt", "right.txt"] {
        let f = dir.join("stereo-edvs-pendulum").join(cam);
        let (ev, _) = read_all(&f);
        assert!(ev.iter().all(|e| e.x < 128 && e.y < 128), "{}", f.display());
        out.push((format!("stereo-edvs-pendulum/{cam}"), ev));
    }
    assert!(
        out.len() >= 6,
        "expected 4 DVS128 files and 2 pendulum cameras"
    );
    out
}

pub fn file_name(p: &Path) -> String {
    p.file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("?")
        .to_string()
}
