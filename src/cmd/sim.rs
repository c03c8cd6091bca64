//! `evade sim board|throw`: simulated stereo recordings with their ground truth.

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, bail};
use evade_rigs::recording::{
    self, AtomicDir, AtomicFile, EventWriter, Format, Geometry, WriteOptions,
};
use evade_rigs::sim::board_sweep::{self, BoardSweepConfig};
use evade_rigs::sim::throw::{self, Aim, HoverJitter, ThrowConfig};
use evade_rigs::sim::{PixelParams, SimError};
use evade_rigs::{Event, EventBatch, catalog};

use crate::cli::{SimBoardArgs, SimCommand, SimCommon, SimThrowArgs};

/// Runs `evade sim`.
pub fn run(cmd: &SimCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        SimCommand::Board(a) => board(a),
        SimCommand::Throw(a) => throw_cmd(a),
    }
}

/// The pixel parameters after the command-line overrides.
pub fn pixel_params(c: &SimCommon) -> anyhow::Result<PixelParams> {
    let mut p = PixelParams::default();
    if let Some(v) = c.noise_hz {
        p.noise_hz = v;
    }
    if let Some(v) = c.threshold {
        p.c_on = v;
        p.c_off = v;
    }
    if let Some(v) = c.threshold_sigma {
        p.c_sigma = v;
    }
    if let Some(v) = c.refractory_us {
        p.refractory_us = v;
    }
    if let Some(v) = c.jitter_us {
        p.jitter_us = v;
    }
    p.bus_limit_hz = c.bus_limit_hz;
    p.validate()
        .map_err(|e| anyhow::anyhow!("sensor options: {e}"))?;
    Ok(p)
}

/// Left and right writers into `dir`.
pub struct StereoOut {
    writers: Vec<Box<dyn EventWriter>>,
    batch: EventBatch,
    /// Events written per camera.
    pub counts: [u64; 2],
}

impl StereoOut {
    /// Creates `left.EXT` and `right.EXT` in `dir` (replaced atomically on finish).
    pub fn create(
        dir: &Path,
        format: &str,
        source: &str,
        geometry: [Geometry; 2],
    ) -> anyhow::Result<Self> {
        let format = Format::from_name(format).with_context(|| {
            format!("unknown --format '{format}' (use aedat2, aedat4, txt, evt2, evt3, dat, bag or mcap)")
        })?;
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let ext = format.extension();
        let mut writers = Vec::new();
        for (side, g) in ["left", "right"].iter().zip(geometry) {
            let path = dir.join(format!("{side}.{ext}"));
            writers.push(recording::create(
                &path,
                format,
                &WriteOptions {
                    source: Some(format!("{source} {side}")),
                    geometry: Some(g),
                },
            )?);
        }
        Ok(StereoOut {
            writers,
            batch: EventBatch::default(),
            counts: [0; 2],
        })
    }

    /// Writes one camera's events.
    pub fn write(&mut self, camera: usize, events: &[Event]) -> Result<(), SimError> {
        if events.is_empty() {
            return Ok(());
        }
        self.batch.events.clear();
        self.batch.events.extend_from_slice(events);
        self.counts[camera] += events.len() as u64;
        self.writers[camera].write_batch(&self.batch)?;
        Ok(())
    }

    /// Finishes both files.
    pub fn finish(self) -> anyhow::Result<()> {
        for w in self.writers {
            w.finish()?;
        }
        Ok(())
    }
}

fn geometry(rig: &evade_rigs::Rig) -> [Geometry; 2] {
    [
        Geometry {
            width: rig.left.width,
            height: rig.left.height,
        },
        Geometry {
            width: rig.right.width,
            height: rig.right.height,
        },
    ]
}

fn board(a: &SimBoardArgs) -> anyhow::Result<ExitCode> {
    let rig = catalog::load_rig(&a.common.rig)?;
    let board = catalog::load_board(&a.board)?;
    let params = pixel_params(&a.common)?;
    if a.poses == 0 {
        bail!("--poses must be at least 1");
    }
    let config = BoardSweepConfig {
        poses: a.poses,
        hold_s: a.hold,
        move_s: a.move_s,
        ..BoardSweepConfig::default()
    };
    config
        .validate()
        .map_err(|e| anyhow::anyhow!("sim board: {e}"))?;
    let start = Instant::now();
    // The recordings and truth.yaml appear together, replacing a previous run's as a set.
    let dir = AtomicDir::create(&a.common.out)?;
    let mut out = StereoOut::create(dir.path(), &a.common.format, "evade-sim", geometry(&rig))?;
    let truth = board_sweep::simulate(
        &rig,
        &board,
        &config,
        &params,
        a.common.seed,
        &mut |k, ev| out.write(k, ev),
    )?;
    let counts = out.counts;
    out.finish()?;
    let text = serde_yaml::to_string(&truth).context("serialising the truth")?;
    AtomicFile::write_all_to(&dir.path().join("truth.yaml"), text.as_bytes())?;
    dir.commit()?;
    let sim_s = truth.holds.last().map_or(0.0, |h| h.end_us as f64 * 1e-6);
    summary(&a.common.out, counts, sim_s, start.elapsed().as_secs_f64())?;
    Ok(ExitCode::SUCCESS)
}

fn throw_cmd(a: &SimThrowArgs) -> anyhow::Result<ExitCode> {
    let rig = catalog::load_rig(&a.common.rig)?;
    let params = pixel_params(&a.common)?;
    let aim = match (a.hit, a.miss, a.miss_distance) {
        (true, _, _) => Aim::Hit,
        (_, true, _) => Aim::Miss,
        (_, _, Some(d)) => Aim::MissDistance(d),
        _ => bail!("give --hit, --miss or --miss-distance D"),
    };
    let config = ThrowConfig {
        aim,
        drag_per_m: a.drag,
        ball_radius_m: a.ball_radius,
        hover_jitter: a.hover_jitter.then(HoverJitter::default),
        ..ThrowConfig::default()
    };
    config
        .validate()
        .map_err(|e| anyhow::anyhow!("sim throw: {e}"))?;
    let start = Instant::now();
    // The recordings and truth.yaml appear together, replacing a previous run's as a set.
    let dir = AtomicDir::create(&a.common.out)?;
    let mut out = StereoOut::create(dir.path(), &a.common.format, "evade-sim", geometry(&rig))?;
    let truth = throw::simulate(&rig, &config, &params, a.common.seed, &mut |k, ev| {
        out.write(k, ev)
    })?;
    let counts = out.counts;
    out.finish()?;
    let text = serde_yaml::to_string(&truth).context("serialising the truth")?;
    AtomicFile::write_all_to(&dir.path().join("truth.yaml"), text.as_bytes())?;
    dir.commit()?;
    let sim_s = truth
        .trajectory
        .last()
        .map_or(0.0, |s| s.t_us as f64 * 1e-6);
    summary(&a.common.out, counts, sim_s, start.elapsed().as_secs_f64())?;
    eprintln!(
        "throw: closest approach {:.3} m at {:.3} s, {} the {:.2} m safety sphere",
        truth.closest_approach_m,
        truth.closest_approach_us as f64 * 1e-6,
        if truth.enters_safety_sphere {
            "enters"
        } else {
            "misses"
        },
        truth.safety_radius_m
    );
    Ok(ExitCode::SUCCESS)
}

fn summary(dir: &Path, counts: [u64; 2], sim_s: f64, wall_s: f64) -> std::io::Result<()> {
    outln!(
        "sim: {} events left, {} right, {:.3} s simulated in {:.3} s wall ({:.1}x real time) -> {}",
        counts[0],
        counts[1],
        sim_s,
        wall_s,
        if wall_s > 0.0 {
            sim_s / wall_s
        } else {
            f64::INFINITY
        },
        dir.display()
    )?;
    Ok(())
}
