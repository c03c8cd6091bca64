//! Decoding speed of evade's readers, for `scripts/bench-peers.sh`.
//!
//! `read_speed gen DIR N` writes the same N synthetic DVS128 events (a moving edge plus
//! noise) as `events.aedat`, `.aedat4`, `.txt`, `_evt2.raw`, `_evt3.raw`, `.dat`, `.bag` and
//! `.mcap`.
//! `read_speed read FILE [REPEATS]` decodes FILE into memory (`EventReader::read_all` into one
//! `EventBatch`) on one thread, REPEATS times (default 5), and prints one JSON line with the
//! event count and the best CPU and wall times, opening the file included. `--batches` reads
//! batch by batch (`read_batch`) and copies each into the one `Vec` instead, `--drain` reads
//! batch by batch and keeps nothing (the decode alone, its batch in cache); `--stats` also
//! runs `evade info`'s statistics pass over the batches. `read_speed floor N [REPEATS]` times
//! only filling fresh memory with N events, the floor under every reader that materialises them.

use std::path::Path;
use std::time::Instant;

use evade_rigs::recording::{self, Format, Geometry, WriteOptions};
use evade_rigs::{Event, EventBatch, Polarity, StreamStats};

fn generate(dir: &Path, n: usize) -> evade_rigs::Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| evade_rigs::Error::io(dir, e))?;
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut batch = EventBatch::default();
    let mut t = 1_000_000i64;
    for i in 0..n {
        t += (rnd() % 3) as i64;
        let r = rnd();
        let (x, y) = if r % 4 == 0 {
            ((r >> 8) % 128, (r >> 20) % 128)
        } else {
            (
                ((i / 2000) + (r >> 8) as usize % 3) as u64 % 128,
                (r >> 20) % 128,
            )
        };
        batch.events.push(Event::new(
            t,
            x as u16,
            y as u16,
            Polarity::from_on(r >> 40 & 1 == 1),
        ));
    }
    let opts = WriteOptions {
        source: Some("DVS128".into()),
        geometry: Some(Geometry::DVS128),
    };
    for (name, format) in [
        ("events.aedat", Format::Aedat2),
        ("events.aedat4", Format::Aedat4),
        ("events.txt", Format::Text),
        ("events_evt2.raw", Format::Evt2),
        ("events_evt3.raw", Format::Evt3),
        ("events.dat", Format::Dat),
        ("events.bag", Format::Bag),
        ("events.mcap", Format::Mcap),
    ] {
        let mut w = recording::create(&dir.join(name), format, &opts)?;
        for c in batch.events.chunks(EventBatch::DEFAULT_CAPACITY) {
            let mut b = EventBatch::default();
            b.events.extend_from_slice(c);
            w.write_batch(&b)?;
        }
        w.finish()?;
    }
    Ok(())
}

/// CPU time this thread has run, s (Linux `schedstat`), so that a busy machine inflates the
/// figure less than wall time; wall time elsewhere. The kernel brings a running thread's figure
/// up to date only at a scheduler tick (4 ms) or a switch: yielding first makes it exact
/// (without it, a 12 ms decode reads as 12 or 16 ms).
fn cpu_s(wall0: Instant) -> f64 {
    std::thread::yield_now();
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or_else(|| wall0.elapsed().as_secs_f64(), |ns| ns * 1e-9)
}

/// This process's memory on transparent huge pages, kB (`AnonHugePages` of
/// `/proc/self/smaps_rollup`; 0 where there is none): read with the events still held, it says
/// whether the reader's output was huge-page backed.
fn anon_huge_kb() -> u64 {
    std::fs::read_to_string("/proc/self/smaps_rollup")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("AnonHugePages:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        })
        .unwrap_or(0)
}

fn read(
    path: &Path,
    repeats: usize,
    stats: bool,
    batches: bool,
    drain: bool,
) -> evade_rigs::Result<()> {
    let mut best = f64::INFINITY;
    let mut best_wall = f64::INFINITY;
    let mut n = 0;
    let mut huge_kb = 0;
    let wall0 = Instant::now();
    for _ in 0..repeats {
        let start = Instant::now();
        let cpu0 = cpu_s(wall0);
        let mut r = recording::open(path)?;
        // Sized from the previous run, as a reader that knows its count up front would be.
        let mut all = EventBatch::with_capacity(if drain { 0 } else { n });
        let mut st = StreamStats::default();
        if drain {
            // Batch by batch, nothing kept: the decode alone, on a batch that stays in cache.
            let mut b = EventBatch::default();
            let mut k = 0;
            while r.read_batch(&mut b)? {
                k += b.events.len();
                std::hint::black_box(&b);
            }
            n = k;
        } else if stats || batches {
            let mut b = EventBatch::default();
            while r.read_batch(&mut b)? {
                all.events.extend_from_slice(&b.events);
                if stats {
                    st.add(&b);
                }
            }
        } else {
            r.read_all(&mut all)?;
        }
        best_wall = best_wall.min(start.elapsed().as_secs_f64());
        best = best.min(cpu_s(wall0) - cpu0);
        if !drain {
            n = all.events.len();
        }
        huge_kb = anon_huge_kb();
        std::hint::black_box((&all, &st));
    }
    println!(
        "{{\"file\": \"{}\", \"events\": {n}, \"best_cpu_s\": {best:.6}, \"best_wall_s\": \
         {best_wall:.6}, \"ns_per_event\": {:.2}, \"anon_huge_kb\": {huge_kb}}}",
        path.display(),
        best * 1e9 / n.max(1) as f64
    );
    Ok(())
}

/// The floor under any reader that materialises `n` events: filling fresh memory with them
/// (page faults, the kernel's zeroing and the stores), no decoding; best CPU of `repeats`.
fn floor(n: usize, repeats: usize) {
    let mut best = f64::INFINITY;
    let wall0 = Instant::now();
    for r in 0..repeats {
        let cpu0 = cpu_s(wall0);
        let mut all: Vec<Event> = Vec::with_capacity(n);
        all.extend((0..n).map(|i| Event::new(i as i64, r as u16, 0, Polarity::On)));
        best = best.min(cpu_s(wall0) - cpu0);
        std::hint::black_box(&all);
    }
    println!(
        "{{\"floor_events\": {n}, \"best_cpu_s\": {best:.6}, \"ns_per_event\": {:.2}}}",
        best * 1e9 / n.max(1) as f64
    );
}

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let r = match args.get(1).map(String::as_str) {
        Some("gen") if args.len() == 4 => match args[3].parse() {
            Ok(n) => generate(Path::new(&args[2]), n),
            Err(_) => {
                eprintln!("read_speed gen DIR N: N must be a count");
                return std::process::ExitCode::from(2);
            }
        },
        Some("floor") if args.len() >= 3 => {
            let n = args[2].parse().unwrap_or(5_000_000);
            floor(n, args.get(3).and_then(|a| a.parse().ok()).unwrap_or(5));
            Ok(())
        }
        Some("read") if args.len() >= 3 => {
            let stats = args.iter().any(|a| a == "--stats");
            let batches = args.iter().any(|a| a == "--batches");
            let drain = args.iter().any(|a| a == "--drain");
            let repeats = args
                .get(3)
                .and_then(|a| a.parse().ok())
                .unwrap_or(5usize)
                .max(1);
            read(Path::new(&args[2]), repeats, stats, batches, drain)
        }
        _ => {
            eprintln!(
                "usage: read_speed gen DIR N | read FILE [REPEATS] [--stats] [--batches] [--drain] | floor N [REPEATS]"
            );
            return std::process::ExitCode::from(2);
        }
    };
    match r {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{e}");
            std::process::ExitCode::FAILURE
        }
    }
}
