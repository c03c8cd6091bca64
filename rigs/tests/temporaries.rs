//! [`remove_temporaries`] (what the binary runs on SIGINT/SIGTERM) deletes every live temporary
//! file and folder. Alone in its test binary: it deletes the temporaries of every thread.

use evade_rigs::recording::{AtomicDir, AtomicFile, remove_temporaries};

#[test]
fn remove_temporaries_deletes_the_live_ones() {
    let dir = tempfile::tempdir().expect("tempdir");
    let f = AtomicFile::create(&dir.path().join("f")).expect("f");
    let d = AtomicDir::create(&dir.path().join("d")).expect("d");
    std::fs::write(d.path().join("inside"), b"x").expect("write");
    assert_eq!(std::fs::read_dir(dir.path()).expect("ls").count(), 2);
    assert_eq!(remove_temporaries(), 2);
    assert_eq!(std::fs::read_dir(dir.path()).expect("ls").count(), 0);
    drop((f, d));
    assert_eq!(remove_temporaries(), 0);
}
