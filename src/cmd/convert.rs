//! `evade convert IN OUT`: streaming conversion between recording formats.

use std::process::ExitCode;

use anyhow::{Context, bail};
use evade_rigs::EventBatch;
use evade_rigs::recording::{self, Format, Geometry, OpenOptions, WriteOptions};

use crate::cli::ConvertArgs;

/// Runs `evade convert`.
pub fn run(args: &ConvertArgs) -> anyhow::Result<ExitCode> {
    let format = match &args.to {
        Some(name) => Format::from_name(name)
            .with_context(|| format!("unknown output format '{name}' (use {})", format_names()))?,
        None => {
            let out = args.output.to_string_lossy();
            let file = out.rsplit_once("#/").map_or(out.as_ref(), |(f, _)| f);
            match Format::from_extension(std::path::Path::new(file)) {
                Some(f) => f,
                None => bail!(
                    "cannot tell the output format from '{}': give --to {}",
                    args.output.display(),
                    format_names().replace(", ", "|")
                ),
            }
        }
    };
    let len = crate::cmd::info::input_len(&args.input);
    let mut reader = recording::open_with(
        &args.input,
        &OpenOptions {
            format: None,
            stream: args.stream,
            topic: args.topic.clone(),
            max_unpacked: None,
        },
    )?;
    let info = reader.info().clone();
    let declared = args
        .sensor_size
        .map(|(width, height)| Geometry { width, height });
    let geometry = match (info.geometry, declared) {
        (Some(g), Some(d)) if g != d => bail!(
            "{}: the recording is {}x{} but --sensor-size says {}x{}",
            args.input.display(),
            g.width,
            g.height,
            d.width,
            d.height
        ),
        (Some(g), _) => Some(g),
        (None, Some(d)) => Some(d),
        // AEDAT 4 states the array size; the other formats may leave it out, and none is
        // assumed.
        (None, None) if format == Format::Aedat4 => bail!(
            "{}: a {} recording does not state its sensor size, which an aedat4 file must: \
             give --sensor-size WIDTHxHEIGHT (e.g. 128x128 for a DVS128, 346x260 for a DAVIS346)",
            args.input.display(),
            info.format
        ),
        (None, None) => None,
    };
    // Only a declared size needs checking here: readers enforce the size a file states.
    let check = declared.filter(|_| info.geometry.is_none());
    let mut writer = recording::create(
        &args.output,
        format,
        &WriteOptions {
            source: info.source.clone(),
            geometry,
        },
    )?;
    let bar = crate::progress::bytes(len, "converting");
    let mut batch = EventBatch::default();
    let (mut events, mut specials) = (0u64, 0u64);
    let mut shift: Option<i64> = None;
    while reader.read_batch(&mut batch)? {
        if args.rebase {
            let s = *shift.get_or_insert_with(|| first_timestamp(&batch));
            batch.events.iter_mut().for_each(|e| e.t_us -= s);
            batch.specials.iter_mut().for_each(|e| e.t_us -= s);
        }
        if let Some(g) = check
            && let Some(i) = g.first_outside(&batch.events)
        {
            let e = &batch.events[i];
            bail!(
                "{}: event {} at pixel ({}, {}) is outside the {}x{} array of --sensor-size",
                args.input.display(),
                events + i as u64,
                e.x,
                e.y,
                g.width,
                g.height
            );
        }
        writer.write_batch(&batch)?;
        events += batch.events.len() as u64;
        specials += batch.specials.len() as u64;
        bar.set_position(reader.position());
    }
    writer.finish()?;
    bar.finish_and_clear();
    if let Some(s) = shift {
        eprintln!("timestamps shifted by {} us", -s);
    }
    eprintln!(
        "converted {} ({}) -> {} ({}): {events} events, {specials} special",
        args.input.display(),
        info.format,
        args.output.display(),
        format
    );
    Ok(ExitCode::SUCCESS)
}

/// The format names the CLI accepts.
fn format_names() -> String {
    Format::ALL
        .iter()
        .map(|f| f.name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The earliest timestamp of a batch's first pixel and first special event.
fn first_timestamp(batch: &EventBatch) -> i64 {
    let e = batch.events.first().map(|e| e.t_us);
    let s = batch.specials.first().map(|s| s.t_us);
    match (e, s) {
        (Some(a), Some(b)) => a.min(b),
        (a, b) => a.or(b).unwrap_or(0),
    }
}
