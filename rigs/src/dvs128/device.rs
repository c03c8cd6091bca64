//! The nusb backend: discovery and the [`Transport`] over a real DVS128.

use std::collections::VecDeque;
use std::time::Duration;

use nusb::MaybeFuture;
use nusb::transfer::{Buffer, Bulk, ControlOut, ControlType, In, Recipient, TransferError};

use super::protocol::{
    CONFIGURATION, DATA_ENDPOINT, FIRMWARE_VERSION, INTERFACE, PRODUCT_ID, TRANSFER_SIZE,
    TRANSFERS, VENDOR_ID,
};
use super::{Camera, Transport, UsbError, VendorRequest};

const CONTROL_TIMEOUT: Duration = Duration::from_secs(1);

/// A connected DVS128, found by [`list`].
#[derive(Clone, Debug)]
pub struct Dvs128Info {
    info: nusb::DeviceInfo,
    /// Serial number (e.g. `0298`), or libcaer's `TMP<bus*addr>` when the device has none.
    pub serial: String,
    /// Firmware version, the low byte of bcdDevice.
    pub firmware: u8,
    /// USB bus number.
    pub bus: String,
    /// Device address on the bus.
    pub address: u8,
}

impl Dvs128Info {
    /// Whether the firmware is the version libcaer expects.
    pub fn firmware_ok(&self) -> bool {
        self.firmware == FIRMWARE_VERSION
    }

    /// Opens the camera: selects configuration 1, claims interface 0 and opens the data
    /// endpoint.
    pub fn open(&self) -> Result<Camera<NusbTransport>, UsbError> {
        if !self.firmware_ok() {
            tracing::warn!(
                "DVS128 {} has firmware {}, evade was written for {}",
                self.serial,
                self.firmware,
                FIRMWARE_VERSION
            );
        }
        let serial = self.serial.clone();
        let fail = |what: &'static str, cause: nusb::Error| {
            if cause.kind() == nusb::ErrorKind::PermissionDenied {
                UsbError::PermissionDenied {
                    serial: serial.clone(),
                    cause,
                }
            } else {
                UsbError::Open {
                    serial: serial.clone(),
                    what,
                    cause,
                }
            }
        };
        let device = self.info.open().wait().map_err(|e| fail("open", e))?;
        let active = device
            .active_configuration()
            .map(|c| c.configuration_value());
        if active.ok() != Some(CONFIGURATION) {
            device
                .set_configuration(CONFIGURATION)
                .wait()
                .map_err(|e| fail("set configuration 1", e))?;
        }
        let interface = device
            .detach_and_claim_interface(INTERFACE)
            .wait()
            .map_err(|e| fail("claim interface 0", e))?;
        let endpoint = interface
            .endpoint::<Bulk, In>(DATA_ENDPOINT)
            .map_err(|e| fail("open endpoint 0x86", e))?;
        Ok(Camera::new(NusbTransport {
            serial: self.serial.clone(),
            interface,
            endpoint,
            spare: VecDeque::new(),
        }))
    }
}

/// Lists the connected DVS128 cameras.
pub fn list() -> Result<Vec<Dvs128Info>, UsbError> {
    let devices = nusb::list_devices().wait().map_err(|e| UsbError::NoUsb {
        reason: e.to_string(),
    })?;
    Ok(devices
        .filter(|d| d.vendor_id() == VENDOR_ID && d.product_id() == PRODUCT_ID)
        .map(|d| {
            let address = d.device_address();
            let bus = d.bus_id().to_string();
            let serial = d.serial_number().map(str::to_string).unwrap_or_else(|| {
                let busnum: u32 = bus.parse().unwrap_or(0);
                format!("TMP{:05}", busnum * address as u32)
            });
            Dvs128Info {
                firmware: (d.device_version() & 0xFF) as u8,
                serial,
                bus,
                address,
                info: d,
            }
        })
        .collect())
}

/// Finds the camera with `serial`.
pub fn find(serial: &str) -> Result<Dvs128Info, UsbError> {
    let all = list()?;
    let found = all.iter().map(|d| d.serial.clone()).collect();
    all.into_iter()
        .find(|d| d.serial == serial)
        .ok_or(UsbError::NotFound {
            serial: Some(serial.into()),
            found,
        })
}

/// The [`Transport`] over nusb: vendor requests on the control endpoint and
/// [`TRANSFERS`] bulk IN transfers of [`TRANSFER_SIZE`] bytes kept in flight on 0x86.
pub struct NusbTransport {
    serial: String,
    interface: nusb::Interface,
    endpoint: nusb::Endpoint<Bulk, In>,
    spare: VecDeque<Buffer>,
}

fn transfer_reason(e: TransferError) -> String {
    match e {
        TransferError::Cancelled => "cancelled or timed out".into(),
        TransferError::Stall => "endpoint stalled".into(),
        TransferError::Disconnected => "device disconnected".into(),
        TransferError::Fault => "hardware fault or protocol violation".into(),
        TransferError::InvalidArgument => "invalid argument".into(),
        TransferError::Unknown(code) => format!("OS error {code}"),
    }
}

impl Transport for NusbTransport {
    fn control_out(&mut self, request: &VendorRequest) -> Result<(), UsbError> {
        self.interface
            .control_out(
                ControlOut {
                    control_type: ControlType::Vendor,
                    recipient: Recipient::Device,
                    request: request.request,
                    value: request.value,
                    index: request.index,
                    data: &request.data,
                },
                CONTROL_TIMEOUT,
            )
            .wait()
            .map_err(|e| match e {
                TransferError::Disconnected => UsbError::Disconnected {
                    serial: self.serial.clone(),
                },
                e => UsbError::Control {
                    serial: self.serial.clone(),
                    request: request.name(),
                    reason: transfer_reason(e),
                },
            })
    }

    fn start_transfers(&mut self) -> Result<(), UsbError> {
        while self.endpoint.pending() < TRANSFERS {
            let buf = self
                .spare
                .pop_front()
                .unwrap_or_else(|| self.endpoint.allocate(TRANSFER_SIZE));
            self.endpoint.submit(buf);
        }
        Ok(())
    }

    fn read(&mut self, out: &mut Vec<u8>, timeout: Duration) -> Result<bool, UsbError> {
        if self.endpoint.pending() == 0 {
            return Ok(false);
        }
        let Some(done) = self.endpoint.wait_next_complete(timeout) else {
            return Ok(false);
        };
        let status = done.status;
        out.extend_from_slice(&done.buffer[..done.actual_len.min(done.buffer.len())]);
        let mut buf = done.buffer;
        match status {
            Ok(()) => {
                buf.clear();
                self.endpoint.submit(buf);
                Ok(true)
            }
            Err(TransferError::Disconnected) => Err(UsbError::Disconnected {
                serial: self.serial.clone(),
            }),
            Err(e) => {
                self.spare.push_back(buf);
                Err(UsbError::Transfer {
                    serial: self.serial.clone(),
                    reason: transfer_reason(e),
                })
            }
        }
    }

    fn stop_transfers(&mut self) {
        self.endpoint.cancel_all();
        while self.endpoint.pending() > 0 {
            match self.endpoint.wait_next_complete(CONTROL_TIMEOUT) {
                Some(done) => self.spare.push_back(done.buffer),
                None => break,
            }
        }
    }

    fn serial(&self) -> &str {
        &self.serial
    }
}
