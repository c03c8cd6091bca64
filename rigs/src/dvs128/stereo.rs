//! A stereo pair of DVS128 streaming into the process: [`record::record`](super::record::record)
//! runs in its own thread, each camera's batches arrive on one channel, and (optionally) both
//! streams are also recorded to `left.aedat` and `right.aedat`.
//!
//! This is what `evade run --live` and `evade calib --live` read from; the camera logic is
//! generic over [`Transport`], so tests drive it with scripted peers.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;

use super::record::{CameraReport, Channel, RecordOptions, record};
use super::{Biases, Camera, Role, Transport, UsbError, find};
use crate::error::{Error, Result};
use crate::event::{Event, EventBatch};
use crate::recording::{EventWriter, WriteOptions, aedat2};

/// A camera's batch: `(camera, events)`, camera 0 the left (master), 1 the right (slave).
pub type Batch = (usize, Vec<Event>);

/// An [`EventWriter`] that hands each batch to a channel and, optionally, records it.
struct Tee {
    file: Option<aedat2::Writer<std::fs::File>>,
    camera: usize,
    tx: mpsc::Sender<Batch>,
}

impl EventWriter for Tee {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        if let Some(f) = &mut self.file {
            f.write_batch(batch)?;
        }
        // The consumer may have finished; recording goes on regardless.
        let _ = self.tx.send((self.camera, batch.events.clone()));
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        match &mut self.file {
            Some(f) => f.flush(),
            None => Ok(()),
        }
    }

    fn finish(self: Box<Self>) -> Result<()> {
        match self.file {
            Some(f) => Box::new(f).finish(),
            None => Ok(()),
        }
    }
}

/// A running stereo pair.
pub struct LiveStereo {
    /// The cameras' batches, in arrival order.
    pub rx: mpsc::Receiver<Batch>,
    /// Set to stop (the caller may hand in its Ctrl-C flag).
    pub stop: Arc<AtomicBool>,
    recorder: JoinHandle<Vec<CameraReport>>,
}

impl LiveStereo {
    /// Opens the DVS128 with serial `left` (timestamp master) and `right` (slave) and starts
    /// streaming with the fast biases; with `record_dir`, both streams are also written to
    /// `left.aedat` and `right.aedat` there. Setting `stop` ends the streaming.
    pub fn start(
        left: &str,
        right: &str,
        record_dir: Option<&Path>,
        stop: Arc<AtomicBool>,
    ) -> Result<LiveStereo> {
        if left == right {
            return Err(UsbError::SameCamera {
                serial: left.into(),
            }
            .into());
        }
        let cameras = [find(left)?.open()?, find(right)?.open()?];
        Self::from_cameras(cameras, record_dir, stop)
    }

    /// [`LiveStereo::start`] on cameras already open, `[left, right]`.
    pub fn from_cameras<T: Transport + 'static>(
        cameras: [Camera<T>; 2],
        record_dir: Option<&Path>,
        stop: Arc<AtomicBool>,
    ) -> Result<LiveStereo> {
        let (tx, rx) = mpsc::channel();
        let mut channels = Vec::with_capacity(2);
        for (k, (camera, role, name)) in cameras
            .into_iter()
            .zip([(Role::Master, "left.aedat"), (Role::Slave, "right.aedat")])
            .map(|(c, (r, n))| (c, r, n))
            .enumerate()
        {
            let file = match record_dir {
                Some(dir) => Some(record_file(dir, name, camera.serial())?),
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

    /// Stops the cameras, finishes the files and returns each camera's report (its error, if
    /// one ended its stream); `None` if the recording thread panicked.
    pub fn finish(self) -> Option<Vec<CameraReport>> {
        self.stop.store(true, Ordering::SeqCst);
        self.recorder.join().ok()
    }
}

fn record_file(dir: &Path, name: &str, serial: &str) -> Result<aedat2::Writer<std::fs::File>> {
    std::fs::create_dir_all(dir).map_err(|cause| Error::Io {
        path: dir.into(),
        cause,
    })?;
    let path = dir.join(name);
    let f = std::fs::File::create(&path).map_err(|cause| Error::Io {
        path: path.clone(),
        cause,
    })?;
    aedat2::Writer::new(
        f,
        &path,
        &WriteOptions {
            source: Some(format!("DVS128 {serial}")),
            geometry: None,
        },
    )
}
