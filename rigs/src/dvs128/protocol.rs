//! DVS128 USB constants and vendor requests.
//!
//! The camera is a Cypress FX2 with a CPLD: configuration goes through vendor control-OUT
//! requests (bmRequestType 0x40) and events arrive on bulk endpoint 0x86 as 4-byte words (see
//! [`super::decode`]). Values are those of libcaer's `dvs128.h` and jAER's DVS128 hardware
//! interface.

use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result};

/// USB vendor id (Thesycon, allocated to iniLabs).
pub const VENDOR_ID: u16 = 0x152A;
/// USB product id of the DVS128.
pub const PRODUCT_ID: u16 = 0x8400;
/// Firmware version (low byte of bcdDevice) that libcaer requires.
pub const FIRMWARE_VERSION: u8 = 14;
/// The configuration to select.
pub const CONFIGURATION: u8 = 1;
/// The interface to claim.
pub const INTERFACE: u8 = 0;
/// Bulk IN endpoint carrying event words.
pub const DATA_ENDPOINT: u8 = 0x86;
/// Bulk transfers kept in flight.
pub const TRANSFERS: usize = 8;
/// Bytes per bulk transfer.
pub const TRANSFER_SIZE: usize = 4096;

/// Vendor request: start sending events.
pub const REQUEST_START: u8 = 0xB3;
/// Vendor request: stop sending events.
pub const REQUEST_STOP: u8 = 0xB4;
/// Vendor request: load the 12 biases (36 bytes).
pub const REQUEST_BIASES: u8 = 0xB8;
/// Vendor request: reset the timestamp counter; the stream then carries a reset marker.
pub const REQUEST_RESET_TIMESTAMPS: u8 = 0xBB;
/// Vendor request: timestamp master (wValue 1, IN pin makes sync events) or slave (wValue 0,
/// IN pin clocks the counter).
pub const REQUEST_TIMESTAMP_MASTER: u8 = 0xBE;

/// One vendor control-OUT request to the device (recipient: device).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VendorRequest {
    /// `bRequest`.
    pub request: u8,
    /// `wValue`.
    pub value: u16,
    /// `wIndex`.
    pub index: u16,
    /// Data stage.
    pub data: Vec<u8>,
}

impl VendorRequest {
    fn bare(request: u8, value: u16) -> Self {
        VendorRequest {
            request,
            value,
            index: 0,
            data: Vec::new(),
        }
    }

    /// Start the event stream.
    pub fn start() -> Self {
        Self::bare(REQUEST_START, 0)
    }

    /// Stop the event stream.
    pub fn stop() -> Self {
        Self::bare(REQUEST_STOP, 0)
    }

    /// Reset the timestamp counter.
    pub fn reset_timestamps() -> Self {
        Self::bare(REQUEST_RESET_TIMESTAMPS, 0)
    }

    /// Make the camera the timestamp master (`true`) or a slave clocked by its IN pin.
    pub fn timestamp_master(master: bool) -> Self {
        Self::bare(REQUEST_TIMESTAMP_MASTER, u16::from(master))
    }

    /// Load `biases`.
    pub fn biases(biases: &Biases) -> Self {
        VendorRequest {
            request: REQUEST_BIASES,
            value: 0,
            index: 0,
            data: biases.to_bytes().to_vec(),
        }
    }

    /// A short name for logs and errors.
    pub fn name(&self) -> &'static str {
        match self.request {
            REQUEST_START => "start transfer (0xB3)",
            REQUEST_STOP => "stop transfer (0xB4)",
            REQUEST_BIASES => "send biases (0xB8)",
            REQUEST_RESET_TIMESTAMPS => "reset timestamps (0xBB)",
            REQUEST_TIMESTAMP_MASTER => "timestamp master/slave (0xBE)",
            _ => "vendor request",
        }
    }
}

/// The DVS128's twelve 24-bit bias currents, in the order the device's shift register takes
/// them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Biases {
    /// Photoreceptor cascode.
    pub cas: u32,
    /// Differentiator switch level.
    #[serde(rename = "injGnd")]
    pub inj_gnd: u32,
    /// AER request pull-down.
    #[serde(rename = "reqPd")]
    pub req_pd: u32,
    /// AER static pull-up, second dimension.
    #[serde(rename = "puX")]
    pub pu_x: u32,
    /// OFF threshold (lower raises the threshold).
    #[serde(rename = "diffOff")]
    pub diff_off: u32,
    /// OFF request inverter.
    pub req: u32,
    /// Refractory period.
    pub refr: u32,
    /// AER static pull-up, first dimension.
    #[serde(rename = "puY")]
    pub pu_y: u32,
    /// ON threshold (higher raises the threshold).
    #[serde(rename = "diffOn")]
    pub diff_on: u32,
    /// Differentiator.
    pub diff: u32,
    /// Source follower between photoreceptor and differentiator.
    pub foll: u32,
    /// Photoreceptor.
    #[serde(rename = "Pr")]
    pub pr: u32,
}

/// The largest value a 24-bit bias takes.
pub const BIAS_MAX: u32 = 0xFF_FFFF;

impl Biases {
    /// The "fast" preset (libcaer's default, jAER's DVS128Fast, rpg's fast.yaml).
    pub const FAST: Biases = Biases {
        cas: 1992,
        inj_gnd: 1_108_364,
        req_pd: 16_777_215,
        pu_x: 8_159_221,
        diff_off: 132,
        req: 309_590,
        refr: 969,
        pu_y: 16_777_215,
        diff_on: 209_996,
        diff: 13_125,
        foll: 271,
        pr: 217,
    };

    /// The values in shift-register order: cas, injGnd, reqPd, puX, diffOff, req, refr, puY,
    /// diffOn, diff, foll, Pr.
    pub fn values(&self) -> [u32; 12] {
        [
            self.cas,
            self.inj_gnd,
            self.req_pd,
            self.pu_x,
            self.diff_off,
            self.req,
            self.refr,
            self.pu_y,
            self.diff_on,
            self.diff,
            self.foll,
            self.pr,
        ]
    }

    /// The 36-byte payload of the bias request: each value as 3 bytes, most significant first.
    pub fn to_bytes(&self) -> [u8; 36] {
        let mut out = [0u8; 36];
        for (i, v) in self.values().iter().enumerate() {
            out[3 * i] = (v >> 16) as u8;
            out[3 * i + 1] = (v >> 8) as u8;
            out[3 * i + 2] = *v as u8;
        }
        out
    }

    /// Checks that every value fits 24 bits.
    pub fn validate(&self) -> std::result::Result<(), String> {
        const NAMES: [&str; 12] = [
            "cas", "injGnd", "reqPd", "puX", "diffOff", "req", "refr", "puY", "diffOn", "diff",
            "foll", "Pr",
        ];
        for (name, v) in NAMES.iter().zip(self.values()) {
            if v > BIAS_MAX {
                return Err(format!("{name}: {v} exceeds the 24-bit maximum {BIAS_MAX}"));
            }
        }
        Ok(())
    }

    /// Parses a bias set from YAML: the twelve keys above (jAER/rpg spelling), either at top
    /// level or under `biases:`.
    pub fn from_yaml(text: &str, path: &Path) -> Result<Self> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Wrapped {
            biases: Biases,
        }
        let config = |reason: String| Error::Config {
            path: path.into(),
            reason,
        };
        let biases = match serde_yaml::from_str::<Wrapped>(text) {
            Ok(w) => w.biases,
            Err(_) => serde_yaml::from_str::<Biases>(text).map_err(|e| config(e.to_string()))?,
        };
        biases.validate().map_err(config)?;
        Ok(biases)
    }

    /// Loads a bias set from a YAML file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::yaml::read_text(path)?;
        Self::from_yaml(&text, path)
    }
}

impl Default for Biases {
    fn default() -> Self {
        Biases::FAST
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_bias_bytes() {
        let b = Biases::FAST.to_bytes();
        // cas = 1992 = 0x0007C8, Pr = 217 = 0x0000D9.
        assert_eq!(&b[0..3], &[0x00, 0x07, 0xC8]);
        assert_eq!(&b[6..9], &[0xFF, 0xFF, 0xFF]);
        assert_eq!(&b[33..36], &[0x00, 0x00, 0xD9]);
        assert_eq!(VendorRequest::biases(&Biases::FAST).data.len(), 36);
    }

    #[test]
    fn requests() {
        assert_eq!(VendorRequest::timestamp_master(true).value, 1);
        assert_eq!(VendorRequest::timestamp_master(false).value, 0);
        assert_eq!(VendorRequest::start().request, 0xB3);
        assert_eq!(VendorRequest::stop().request, 0xB4);
        assert_eq!(VendorRequest::reset_timestamps().request, 0xBB);
    }

    #[test]
    fn yaml_biases() {
        let text = "biases:\n  cas: 54\n  injGnd: 1108364\n  reqPd: 16777215\n  puX: 8159221\n  diffOff: 132\n  req: 159147\n  refr: 6\n  puY: 16777215\n  diffOn: 482443\n  diff: 30153\n  foll: 51\n  Pr: 3\n";
        let b = Biases::from_yaml(text, Path::new("slow.yaml")).expect("parses");
        assert_eq!(b.cas, 54);
        let bad = text.replace("Pr: 3", "Pr: 16777216");
        let e = Biases::from_yaml(&bad, Path::new("slow.yaml")).expect_err("too big");
        assert!(e.to_string().contains("Pr"), "{e}");
        let missing = text.replace("  Pr: 3\n", "");
        assert!(Biases::from_yaml(&missing, Path::new("m.yaml")).is_err());
    }
}
