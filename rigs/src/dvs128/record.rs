//! Recording one DVS128, or a synchronised stereo pair, to event writers.
//!
//! Sequence: every camera gets its clock role and biases (slaves first), every camera starts
//! streaming, then the master's timestamps are reset. The slave's counter follows through the
//! sync cable and its stream carries a reset marker too; if none arrives within
//! [`RecordOptions::slave_reset_wait`], the slave is reset directly and a warning says so.
//! Each camera drops what it sent before its reset, so both files start on the shared clock.
//! Every transfer is written and flushed as it arrives, so an interrupt or an unplugged
//! camera leaves valid files holding everything received.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

use super::{Biases, Camera, Role, Transport, UsbError};
use crate::error::Error;
use crate::event::EventBatch;
use crate::recording::EventWriter;

/// How to record.
#[derive(Clone, Debug)]
pub struct RecordOptions {
    /// Stop after this long (from the timestamp reset); `None` records until stopped.
    pub duration: Option<Duration>,
    /// Biases loaded into every camera.
    pub biases: Biases,
    /// How long a slave may take to show the master's reset before it is reset directly.
    pub slave_reset_wait: Duration,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            duration: None,
            biases: Biases::FAST,
            slave_reset_wait: Duration::from_secs(1),
        }
    }
}

/// What one camera recorded.
#[derive(Debug)]
pub struct CameraReport {
    /// The camera's serial.
    pub serial: String,
    /// Its role.
    pub role: Role,
    /// Pixel events written.
    pub events: u64,
    /// Special events seen after the reset.
    pub specials: u64,
    /// Whether the slave had to be reset directly (no reset marker through the cable).
    pub reset_directly: bool,
    /// The error that ended this camera's recording, if any.
    pub error: Option<Error>,
}

/// One camera to record, with its role and output.
pub struct Channel<T: Transport, W: EventWriter + Send> {
    /// The open camera.
    pub camera: Camera<T>,
    /// Master or slave.
    pub role: Role,
    /// Where its events go.
    pub writer: W,
}

/// Records every channel until `stop` is set, the duration passes, or a camera fails (which
/// stops the others too). Returns one report per channel, in order; files are finished
/// (flushed and closed) in every case.
pub fn record<T: Transport + 'static, W: EventWriter + Send + 'static>(
    channels: Vec<Channel<T, W>>,
    options: &RecordOptions,
    stop: Arc<AtomicBool>,
) -> Vec<CameraReport> {
    let n = channels.len();
    let barrier = Arc::new(Barrier::new(n));
    // Slaves are configured and started before the master.
    let mut channels: Vec<(usize, Channel<T, W>)> = channels.into_iter().enumerate().collect();
    channels.sort_by_key(|(_, c)| c.role == Role::Master);
    let mut setup_errors: Vec<Option<Error>> = Vec::with_capacity(n);
    for (_, ch) in channels.iter_mut() {
        let r = ch
            .camera
            .configure(ch.role, &options.biases)
            .and_then(|()| ch.camera.start());
        setup_errors.push(r.err().map(Error::from));
    }
    let failed_setup = setup_errors.iter().any(Option::is_some);
    let handles: Vec<_> = channels
        .into_iter()
        .zip(setup_errors)
        .map(|((index, ch), setup_error)| {
            let barrier = Arc::clone(&barrier);
            let stop = Arc::clone(&stop);
            let options = options.clone();
            std::thread::spawn(move || {
                let report = run_channel(ch, setup_error, failed_setup, &options, &barrier, &stop);
                (index, report)
            })
        })
        .collect();
    let mut reports: Vec<(usize, CameraReport)> =
        handles.into_iter().filter_map(|h| h.join().ok()).collect();
    reports.sort_by_key(|(i, _)| *i);
    reports.into_iter().map(|(_, r)| r).collect()
}

fn run_channel<T: Transport, W: EventWriter + Send>(
    ch: Channel<T, W>,
    setup_error: Option<Error>,
    failed_setup: bool,
    options: &RecordOptions,
    barrier: &Barrier,
    stop: &AtomicBool,
) -> CameraReport {
    let Channel {
        mut camera,
        role,
        mut writer,
    } = ch;
    let mut report = CameraReport {
        serial: camera.serial().to_string(),
        role,
        events: 0,
        specials: 0,
        reset_directly: false,
        error: setup_error,
    };
    // Everyone streams before the master resets.
    barrier.wait();
    if failed_setup {
        stop.store(true, Ordering::SeqCst);
    } else if role == Role::Master
        && let Err(e) = camera.reset_timestamps()
    {
        report.error = Some(e.into());
        stop.store(true, Ordering::SeqCst);
    }
    let started = Instant::now();
    let mut synced = false;
    let mut batch = EventBatch::with_capacity(super::protocol::TRANSFER_SIZE / 4);
    while !stop.load(Ordering::SeqCst) && report.error.is_none() {
        if let Some(d) = options.duration
            && synced
            && started.elapsed() >= d
        {
            break;
        }
        if !synced
            && role == Role::Slave
            && !report.reset_directly
            && started.elapsed() >= options.slave_reset_wait
        {
            tracing::warn!(
                "DVS128 {}: no timestamp reset arrived through the sync cable within {:?}; \
                 resetting it directly (check the master OUT -> slave IN wiring)",
                report.serial,
                options.slave_reset_wait
            );
            report.reset_directly = true;
            if let Err(e) = camera.reset_timestamps() {
                report.error = Some(e.into());
                break;
            }
        }
        match camera.next_batch(&mut batch, Duration::from_millis(100)) {
            Ok(None) => continue,
            Ok(Some(reset)) => {
                if let Some(at) = reset {
                    // Keep what followed the last reset; on a later reset the clock restarted.
                    if synced {
                        tracing::warn!("DVS128 {}: timestamp reset mid-recording", report.serial);
                    }
                    batch.events.drain(..at.events);
                    batch.specials.drain(..at.specials);
                    synced = true;
                } else if !synced {
                    continue;
                }
                report.events += batch.events.len() as u64;
                report.specials += batch.specials.len() as u64;
                if let Err(e) = writer.write_batch(&batch).and_then(|()| writer.flush()) {
                    report.error = Some(e);
                }
            }
            Err(e) => report.error = Some(e.into()),
        }
    }
    if report.error.is_some() {
        stop.store(true, Ordering::SeqCst);
    }
    let stop_result = camera.stop();
    if report.error.is_none()
        && let Err(e) = stop_result
        && !matches!(e, UsbError::Disconnected { .. })
    {
        report.error = Some(e.into());
    }
    if let Err(e) = Box::new(writer).finish()
        && report.error.is_none()
    {
        report.error = Some(e);
    }
    report
}
