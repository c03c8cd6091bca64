//! `evade record`: one DVS128, or a synchronised stereo pair, to AEDAT 2.0 files.

use std::fs::File;
use std::path::Path;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, bail};
use evade_rigs::dvs128::record::{Channel, RecordOptions, record};
use evade_rigs::dvs128::{self, Biases, Role};
use evade_rigs::recording::{WriteOptions, aedat2};

use crate::cli::RecordArgs;

/// Runs `evade record`.
pub fn run(args: &RecordArgs) -> anyhow::Result<ExitCode> {
    let cameras: Vec<(String, Role, &str)> = match (&args.left, &args.right, &args.mono) {
        (Some(l), Some(r), None) => {
            if l == r {
                bail!("--left and --right name the same camera {l}");
            }
            vec![
                (l.clone(), Role::Master, "left.aedat"),
                (r.clone(), Role::Slave, "right.aedat"),
            ]
        }
        (None, None, Some(m)) => vec![(m.clone(), Role::Master, "events.aedat")],
        _ => bail!("give --left SERIAL --right SERIAL for a stereo pair, or --mono SERIAL"),
    };
    let duration = match args.duration {
        Some(s) if !(s.is_finite() && s > 0.0) => {
            bail!("--duration must be a positive number of seconds")
        }
        Some(s) => Some(Duration::from_secs_f64(s)),
        None => None,
    };
    let biases = match &args.biases {
        Some(p) => Biases::load(p)?,
        None => Biases::FAST,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut channels = Vec::new();
    for (serial, role, name) in &cameras {
        let camera = dvs128::find(serial)?.open()?;
        let path = args.out.join(name);
        channels.push(Channel {
            camera,
            role: *role,
            writer: writer(&path, serial)?,
        });
    }
    let stop = crate::signals::stop_flag();
    eprintln!(
        "recording {} to {} ({}); Ctrl-C stops",
        cameras
            .iter()
            .map(|c| c.0.as_str())
            .collect::<Vec<_>>()
            .join(" + "),
        args.out.display(),
        duration.map_or("until stopped".to_string(), |d| format!(
            "{:.1} s",
            d.as_secs_f64()
        ))
    );
    let reports = record(
        channels,
        &RecordOptions {
            duration,
            biases,
            ..RecordOptions::default()
        },
        stop,
    );
    let mut failed = false;
    for ((_, _, name), r) in cameras.iter().zip(&reports) {
        eprintln!(
            "{} ({:?}): {} events, {} special -> {}{}",
            r.serial,
            r.role,
            r.events,
            r.specials,
            args.out.join(name).display(),
            if r.reset_directly {
                " (slave reset directly: check the sync cable)"
            } else {
                ""
            }
        );
        if let Some(e) = &r.error {
            eprintln!("error: {}: {e}; what was recorded so far is kept", r.serial);
            failed = true;
        }
    }
    Ok(if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

fn writer(path: &Path, serial: &str) -> anyhow::Result<aedat2::Writer<File>> {
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    Ok(aedat2::Writer::new(
        file,
        path,
        &WriteOptions {
            source: Some(format!("DVS128 {serial}")),
            geometry: None,
        },
    )?)
}
