//! Two DVS128 streaming into the process: the stereo recorder runs in its own thread, each
//! camera's batches arrive on a channel, and (optionally) both streams are also recorded.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;

use anyhow::{Context, bail};
use evade_rigs::dvs128::record::{CameraReport, Channel, RecordOptions, record};
use evade_rigs::dvs128::{self, Biases, Role};
use evade_rigs::recording::{EventWriter, WriteOptions, aedat2};
use evade_rigs::{Event, EventBatch};

/// A camera's batch: `(camera, events)`, 0 left.
pub type Batch = (usize, Vec<Event>);

/// An [`EventWriter`] that hands each batch to a channel and, optionally, records it.
struct Tee {
    file: Option<aedat2::Writer<std::fs::File>>,
    camera: usize,
    tx: mpsc::Sender<Batch>,
}

impl EventWriter for Tee {
    fn write_batch(&mut self, batch: &EventBatch) -> evade_rigs::Result<()> {
        if let Some(f) = &mut self.file {
            f.write_batch(batch)?;
        }
        // The consumer may have finished; recording goes on regardless.
        let _ = self.tx.send((self.camera, batch.events.clone()));
        Ok(())
    }

    fn flush(&mut self) -> evade_rigs::Result<()> {
        match &mut self.file {
            Some(f) => f.flush(),
            None => Ok(()),
        }
    }

    fn finish(self: Box<Self>) -> evade_rigs::Result<()> {
        match self.file {
            Some(f) => Box::new(f).finish(),
            None => Ok(()),
        }
    }
}

/// A running stereo pair.
pub struct LiveStereo {
    /// The cameras' batches.
    pub rx: mpsc::Receiver<Batch>,
    /// Set to stop (Ctrl-C sets it too).
    pub stop: Arc<AtomicBool>,
    recorder: JoinHandle<Vec<CameraReport>>,
}

impl LiveStereo {
    /// Opens `left` (timestamp master) and `right` by serial and starts streaming; with
    /// `record_dir`, both streams are also written to `left.aedat` and `right.aedat` there.
    pub fn start(left: &str, right: &str, record_dir: Option<&Path>) -> anyhow::Result<Self> {
        if left == right {
            bail!("--left and --right name the same camera {left}");
        }
        let (tx, rx) = mpsc::channel();
        let mut channels = Vec::new();
        for (k, (serial, role, name)) in [
            (left, Role::Master, "left.aedat"),
            (right, Role::Slave, "right.aedat"),
        ]
        .into_iter()
        .enumerate()
        {
            let camera = dvs128::find(serial)?.open()?;
            let file = match record_dir {
                Some(dir) => {
                    std::fs::create_dir_all(dir)
                        .with_context(|| format!("cannot create {}", dir.display()))?;
                    let path = dir.join(name);
                    let f = std::fs::File::create(&path)
                        .with_context(|| format!("cannot create {}", path.display()))?;
                    Some(aedat2::Writer::new(
                        f,
                        &path,
                        &WriteOptions {
                            source: Some(format!("DVS128 {serial}")),
                            geometry: None,
                        },
                    )?)
                }
                None => None,
            };
            channels.push(Channel {
                camera,
                role,
                writer: Tee {
                    file,
                    camera: k,
                    tx: tx.clone(),
                },
            });
        }
        drop(tx);
        let stop = crate::signals::stop_flag();
        let rec_stop = Arc::clone(&stop);
        let recorder = std::thread::spawn(move || {
            record(
                channels,
                &RecordOptions {
                    biases: Biases::FAST,
                    ..RecordOptions::default()
                },
                rec_stop,
            )
        });
        Ok(LiveStereo { rx, stop, recorder })
    }

    /// Stops the cameras and reports their errors as warnings.
    pub fn finish(self) -> anyhow::Result<()> {
        self.stop.store(true, Ordering::SeqCst);
        let reports = self
            .recorder
            .join()
            .map_err(|_| anyhow::anyhow!("the recording thread panicked"))?;
        for r in &reports {
            if let Some(e) = &r.error {
                eprintln!("warning: {}: {e}", r.serial);
            }
        }
        Ok(())
    }
}
