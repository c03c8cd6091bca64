//! [`remove_temporaries`] (what the binary runs on SIGINT/SIGTERM) deletes a temporary folder
//! even while the command's main thread is still writing files into it, as it is when a
//! signal comes during an output's writing. Alone in its test binary: it deletes the
//! temporaries of every thread.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use evade_rigs::recording::{AtomicDir, remove_temporaries};

#[test]
fn a_folder_being_written_is_removed_whole() {
    let dir = tempfile::tempdir().expect("tempdir");
    for round in 0..20 {
        let d = AtomicDir::create(&dir.path().join("out")).expect("create");
        let tmp = d.path().to_path_buf();
        for k in 0..200 {
            std::fs::write(tmp.join(format!("old{k}")), b"x").expect("write");
        }
        let stop = Arc::new(AtomicBool::new(false));
        let writer = {
            let (tmp, stop) = (tmp.clone(), Arc::clone(&stop));
            // The command's main thread: it writes a file every 50 µs or so until the process
            // would exit, and fails (silently here) once its folder is gone.
            std::thread::spawn(move || {
                let mut k = 0;
                while !stop.load(Ordering::SeqCst) {
                    let _ = std::fs::write(tmp.join(format!("new{k}")), b"x");
                    k += 1;
                    std::thread::sleep(std::time::Duration::from_micros(50));
                }
            })
        };
        std::thread::sleep(std::time::Duration::from_micros(200));
        assert_eq!(remove_temporaries(), 1);
        let left = tmp.exists();
        stop.store(true, Ordering::SeqCst);
        writer.join().expect("writer");
        assert!(!left, "round {round}: the temporary folder survived");
        drop(d);
    }
}
