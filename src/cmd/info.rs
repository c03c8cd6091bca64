//! `evade info FILE`: what a recording holds.

use std::io::Write;
use std::process::ExitCode;

use evade_rigs::recording::{self, Format, OpenOptions, bag, mcap};
use evade_rigs::{EventBatch, StreamStats};
use serde_json::json;

use crate::cli::InfoArgs;

/// Everything `info` reports about one recording.
pub struct Summary {
    /// Recording format.
    pub format: &'static str,
    /// Source named in the file.
    pub source: Option<String>,
    /// Array size (from the file, or inferred from the events for text).
    pub width: u16,
    /// Array size.
    pub height: u16,
    /// Whether the size was inferred from the largest coordinates.
    pub size_inferred: bool,
    /// The statistics.
    pub stats: StreamStats,
    /// For a ROS bag or MCAP file: every topic in it.
    pub topics: Vec<bag::Topic>,
}

/// The size of the file behind a recording path (0 for `-` and pipes), for progress bars.
pub fn input_len(path: &std::path::Path) -> u64 {
    let (file, _) = recording::split_topic(path);
    std::fs::metadata(file)
        .ok()
        .filter(|m| m.is_file())
        .map_or(0, |m| m.len())
}

/// Reads the whole recording at `path`.
pub fn summarise(
    path: &std::path::Path,
    stream: Option<i32>,
    topic: Option<String>,
) -> anyhow::Result<Summary> {
    let len = input_len(path);
    let mut reader = recording::open_with(
        path,
        &OpenOptions {
            format: None,
            stream,
            topic,
            max_unpacked: None,
        },
    )?;
    let bar = crate::progress::bytes(len, "reading");
    let mut stats = StreamStats::default();
    let mut batch = EventBatch::default();
    while reader.read_batch(&mut batch)? {
        stats.add(&batch);
        bar.set_position(reader.position());
    }
    bar.finish_and_clear();
    let info = reader.info();
    let (width, height, size_inferred) = match info.geometry {
        Some(g) => (g.width, g.height, false),
        None => (stats.max_x_plus_one, stats.max_y_plus_one, true),
    };
    let topics = match info.format {
        Format::Bag => bag::topics(&recording::split_topic(path).0)?,
        Format::Mcap => mcap::topics(&recording::split_topic(path).0)?,
        _ => Vec::new(),
    };
    Ok(Summary {
        topics,
        format: info.format.name(),
        source: info.source.clone(),
        width,
        height,
        size_inferred,
        stats,
    })
}

/// Runs `evade info`.
pub fn run(args: &InfoArgs) -> anyhow::Result<ExitCode> {
    let s = summarise(&args.file, args.stream, args.topic.clone())?;
    let mut out = std::io::stdout().lock();
    let st = &s.stats;
    let peak_rate_hz = st.peak_events_per_ms as f64 * 1000.0;
    if args.json {
        let v = json!({
            "file": args.file.display().to_string(),
            "format": s.format,
            "source": s.source,
            "width": s.width,
            "height": s.height,
            "size_inferred": s.size_inferred,
            "events": st.events,
            "on": st.on,
            "off": st.off,
            "special": st.special,
            "t_first_us": st.t_first_us,
            "t_last_us": st.t_last_us,
            "duration_s": st.duration_s(),
            "mean_rate_hz": st.mean_rate_hz(),
            "peak_rate_hz": peak_rate_hz,
            "monotonic": st.monotonic(),
            "backward_jumps": st.backward_jumps,
            "first_backward_jumps": st.first_backward_jumps,
            "topics": s.topics.iter().map(|t| json!({
                "topic": t.name,
                "type": t.msg_type,
                "messages": t.messages,
                "start_ns": t.start_ns,
                "end_ns": t.end_ns,
                "duration_s": t.end_ns.saturating_sub(t.start_ns) as f64 * 1e-9,
            })).collect::<Vec<_>>(),
        });
        writeln!(out, "{v}")?;
        return Ok(ExitCode::SUCCESS);
    }
    let t = |v: Option<i64>| v.map_or("-".to_string(), |v| format!("{v} us"));
    writeln!(out, "file       {}", args.file.display())?;
    writeln!(out, "format     {}", s.format)?;
    writeln!(out, "source     {}", s.source.as_deref().unwrap_or("-"))?;
    if !s.topics.is_empty() {
        writeln!(out, "topics     {}", s.topics.len())?;
        for t in &s.topics {
            writeln!(
                out,
                "           {}  {}  {} messages  {:.6} s ({} .. {} ns)",
                t.name,
                t.msg_type,
                t.messages,
                t.end_ns.saturating_sub(t.start_ns) as f64 * 1e-9,
                t.start_ns,
                t.end_ns
            )?;
        }
    }
    writeln!(
        out,
        "size       {} x {}{}",
        s.width,
        s.height,
        if s.size_inferred {
            " (inferred from the largest coordinates)"
        } else {
            ""
        }
    )?;
    writeln!(
        out,
        "events     {} (on {}, off {}), special {}",
        st.events, st.on, st.off, st.special
    )?;
    writeln!(out, "first      {}", t(st.t_first_us))?;
    writeln!(out, "last       {}", t(st.t_last_us))?;
    writeln!(out, "duration   {:.6} s", st.duration_s())?;
    writeln!(
        out,
        "rate       mean {:.1} ev/s, peak {:.1} ev/s (busiest 1 ms: {} events)",
        st.mean_rate_hz(),
        peak_rate_hz,
        st.peak_events_per_ms
    )?;
    if st.monotonic() {
        writeln!(out, "monotonic  yes")?;
    } else {
        writeln!(out, "monotonic  no: {} backward jumps", st.backward_jumps)?;
        for j in &st.first_backward_jumps {
            writeln!(
                out,
                "           at event {}: {} us -> {} us",
                j.index, j.from_us, j.to_us
            )?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
