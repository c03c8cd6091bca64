//! [`remove_temporaries_and_exit`] (what the binary runs on SIGINT/SIGTERM) leaves no
//! temporary even while the command's main thread keeps making new ones: a signal that came
//! just before the main thread started an output used to let that output's temporary folder
//! be made after the removal and survive the exit (`tests/latency_limits.rs` saw a
//! `.bench.tmp-<pid>` left by a SIGTERM). The test runs itself as a child process (its own
//! binary, with an environment variable) that makes and drops temporary folders in a loop
//! while another thread removes the temporaries and exits; the parent then looks for any left.

use std::path::Path;
use std::process::Command;

use evade_rigs::recording::{AtomicDir, remove_temporaries_and_exit};

const CHILD: &str = "EVADE_TEMPORARIES_EXIT_CHILD";

/// In the child: temporaries made and dropped as fast as possible in `dir`, and after
/// `delay_us` the "signal handler" thread removing them and exiting.
fn child(dir: &Path, delay_us: u64) -> ! {
    std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_micros(delay_us));
        remove_temporaries_and_exit(7);
    });
    let mut k = 0u64;
    loop {
        if let Ok(d) = AtomicDir::create(&dir.join(format!("out{}", k % 4))) {
            let _ = std::fs::write(d.path().join("x"), b"x");
            // Half of them are still live when the process exits.
            if k % 2 == 0 {
                drop(d);
            } else {
                std::mem::forget(d);
            }
        }
        k += 1;
    }
}

#[test]
fn no_temporary_survives_the_exit() {
    if let Ok(dir) = std::env::var(CHILD) {
        let (dir, delay) = dir.split_once('|').expect("dir|delay");
        child(Path::new(dir), delay.parse().expect("delay"));
    }
    let exe = std::env::current_exe().expect("exe");
    let root = tempfile::tempdir().expect("tempdir");
    for round in 0..20u64 {
        let dir = root.path().join(format!("round{round}"));
        std::fs::create_dir(&dir).expect("mkdir");
        let status = Command::new(&exe)
            .args(["--exact", "no_temporary_survives_the_exit", "--nocapture"])
            .env(CHILD, format!("{}|{}", dir.display(), 2_000 + 700 * round))
            .status()
            .expect("child");
        assert_eq!(
            status.code(),
            Some(7),
            "round {round}: the child did not exit as asked"
        );
        let left: Vec<String> = std::fs::read_dir(&dir)
            .expect("read_dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect();
        assert!(left.is_empty(), "round {round}: left {left:?}");
    }
}
