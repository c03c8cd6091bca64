//! The DVS128 over USB: discovery, configuration, streaming and stereo recording.
//!
//! The nouns follow nusb's chain: [`list`] gives [`Dvs128Info`]s, [`Dvs128Info::open`] gives a
//! [`Camera`], [`Camera::start`] streams, and [`Camera::next_batch`] decodes transfers into an
//! [`EventBatch`]. The camera logic is written against the small
//! [`Transport`] trait, which the nusb backend implements and tests replace with a scripted
//! peer; decoding is the pure [`decode::Decoder`].
//!
//! Stereo: the left camera is the timestamp master and the right a slave clocked by the
//! master's OUT pin (wire master OUT to slave IN, and GND to GND). [`record::record`] resets
//! the timestamps once both stream and drops whatever each camera sent before its reset;
//! [`stereo::LiveStereo`] runs it in a thread and hands the batches to the process.

pub mod decode;
mod device;
pub mod protocol;
pub mod record;
pub mod stereo;

use std::time::Duration;

pub use decode::{Decoder, ResetAt};
pub use device::{Dvs128Info, NusbTransport, find, list};
pub use protocol::{Biases, VendorRequest};

use crate::event::EventBatch;

/// What went wrong talking to a DVS128.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum UsbError {
    /// No DVS128 (or none with the serial asked for) is connected.
    #[error("{}", not_found_message(.serial.as_deref(), .found))]
    NotFound {
        /// The serial asked for, if any.
        serial: Option<String>,
        /// Serials of the DVS128 that are connected.
        found: Vec<String>,
    },
    /// The machine has no usable USB subsystem (no /sys/bus/usb, a container, ...).
    #[error("USB is unavailable here: {reason}")]
    NoUsb {
        /// What nusb said.
        reason: String,
    },
    /// The operating system refused access.
    #[error(
        "no permission to open DVS128 {serial} ({cause}); install the udev rule: \
         sudo cp rigs/udev/65-evade-dvs128.rules /etc/udev/rules.d/ && \
         sudo udevadm control --reload && replug the camera"
    )]
    PermissionDenied {
        /// The camera.
        serial: String,
        /// What nusb said.
        cause: nusb::Error,
    },
    /// Opening or claiming the device failed for another reason (busy, in use by jAER, ...).
    #[error("cannot open DVS128 {serial}: {what}: {cause}")]
    Open {
        /// The camera.
        serial: String,
        /// The step that failed.
        what: &'static str,
        /// What nusb said.
        cause: nusb::Error,
    },
    /// A control request failed.
    #[error("DVS128 {serial}: {request} failed: {reason}")]
    Control {
        /// The camera.
        serial: String,
        /// The request.
        request: &'static str,
        /// The transfer error.
        reason: String,
    },
    /// The camera was unplugged.
    #[error("DVS128 {serial} disconnected")]
    Disconnected {
        /// The camera.
        serial: String,
    },
    /// A stereo pair was asked to open one camera as both left and right.
    #[error("left and right name the same DVS128 {serial}")]
    SameCamera {
        /// The camera.
        serial: String,
    },
    /// A bulk transfer failed.
    #[error("DVS128 {serial}: bulk transfer failed: {reason}")]
    Transfer {
        /// The camera.
        serial: String,
        /// The transfer error.
        reason: String,
    },
}

fn not_found_message(serial: Option<&str>, found: &[String]) -> String {
    let hint = "check the cable; without the udev rule (rigs/udev/65-evade-dvs128.rules) \
                cameras may be invisible to non-root users";
    match (serial, found.is_empty()) {
        (Some(s), false) => format!(
            "no DVS128 with serial {s} (connected: {}); {hint}",
            found.join(", ")
        ),
        (Some(s), true) => format!("no DVS128 with serial {s}: none connected; {hint}"),
        (None, _) => format!("no DVS128 found; {hint}"),
    }
}

/// A camera's role in the shared clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Runs its own 1 µs clock and drives OUT; its IN pin makes sync events.
    Master,
    /// Counts the master's clock on its IN pin.
    Slave,
}

/// The USB operations a [`Camera`] needs. Implemented by [`NusbTransport`]; tests implement it
/// with a scripted peer.
pub trait Transport: Send {
    /// Sends a vendor control-OUT request.
    fn control_out(&mut self, request: &VendorRequest) -> Result<(), UsbError>;
    /// Queues the bulk IN transfers.
    fn start_transfers(&mut self) -> Result<(), UsbError>;
    /// Waits up to `timeout` for the next completed transfer and appends its bytes to `out`.
    /// Returns `Ok(false)` on timeout.
    fn read(&mut self, out: &mut Vec<u8>, timeout: Duration) -> Result<bool, UsbError>;
    /// Cancels the queued transfers.
    fn stop_transfers(&mut self);
    /// The camera's serial number.
    fn serial(&self) -> &str;
}

/// An open DVS128.
pub struct Camera<T: Transport> {
    transport: T,
    decoder: Decoder,
    raw: Vec<u8>,
    streaming: bool,
}

impl<T: Transport> Camera<T> {
    /// Wraps an open transport.
    pub fn new(transport: T) -> Self {
        Camera {
            transport,
            decoder: Decoder::new(),
            raw: Vec::with_capacity(protocol::TRANSFER_SIZE),
            streaming: false,
        }
    }

    /// The camera's serial number.
    pub fn serial(&self) -> &str {
        self.transport.serial()
    }

    /// Sets the clock role and loads `biases`.
    pub fn configure(&mut self, role: Role, biases: &Biases) -> Result<(), UsbError> {
        self.transport
            .control_out(&VendorRequest::timestamp_master(role == Role::Master))?;
        self.transport.control_out(&VendorRequest::biases(biases))
    }

    /// Resets the timestamp counter; the stream answers with a reset marker.
    pub fn reset_timestamps(&mut self) -> Result<(), UsbError> {
        self.transport
            .control_out(&VendorRequest::reset_timestamps())
    }

    /// Queues the transfers, then starts the event stream (libcaer's order).
    pub fn start(&mut self) -> Result<(), UsbError> {
        self.transport.start_transfers()?;
        self.transport.control_out(&VendorRequest::start())?;
        self.streaming = true;
        Ok(())
    }

    /// Clears `batch` and decodes the next transfer into it. Returns `None` if nothing
    /// arrived within `timeout`, else where a timestamp reset fell in the batch, if one did.
    pub fn next_batch(
        &mut self,
        batch: &mut EventBatch,
        timeout: Duration,
    ) -> Result<Option<Option<ResetAt>>, UsbError> {
        batch.clear();
        self.raw.clear();
        if !self.transport.read(&mut self.raw, timeout)? {
            return Ok(None);
        }
        Ok(Some(self.decoder.decode(&self.raw, batch)))
    }

    /// The transport, mutably, for tests.
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// Stops the event stream, then cancels the transfers.
    pub fn stop(&mut self) -> Result<(), UsbError> {
        if !self.streaming {
            return Ok(());
        }
        self.streaming = false;
        let r = self.transport.control_out(&VendorRequest::stop());
        self.transport.stop_transfers();
        r
    }

    /// The transport, for tests.
    pub fn transport(&self) -> &T {
        &self.transport
    }
}

impl<T: Transport> Drop for Camera<T> {
    fn drop(&mut self) {
        if self.streaming {
            let _ = self.stop();
        }
    }
}
