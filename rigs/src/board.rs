//! Calibration boards. The keys are a contract that other tools write. An LED board
//! (`type: led`, the default when `type` is absent):
//!
//! ```yaml
//! board:
//!   type: led                                 # optional
//!   rows: 5
//!   cols: 5
//!   spacing_m: 0.05
//!   blink_hz: 1000
//!   marker: {row: 0, col: 0, blink_hz: 500}   # optional orientation marker LED
//!   led_radius_m: 0.0025                      # optional
//!   duty: 0.5                                 # optional, fraction of the period the LED is on
//! ```
//! LED `(r, c)` sits at `(c · spacing, r · spacing, 0)` in the board frame.
//!
//! A checkerboard shown on a flickering screen (only its white squares make events):
//!
//! ```yaml
//! board:
//!   type: checkerboard
//!   rows: 4          # inner corners down the board
//!   cols: 8          # inner corners across
//!   square_m: 0.055
//!   flicker_hz: 30   # optional
//! ```
//! Inner corner `(r, c)` sits at `(c · square, r · square, 0)`.

use std::path::Path;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The orientation marker: one LED blinking at its own frequency.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Marker {
    /// Row of the marker LED.
    pub row: u32,
    /// Column of the marker LED.
    pub col: u32,
    /// Its blink frequency, Hz.
    pub blink_hz: f64,
}

fn default_led_radius() -> f64 {
    0.0025
}
fn default_duty() -> f64 {
    0.5
}

/// An LED board.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Board {
    /// Rows of LEDs.
    pub rows: u32,
    /// Columns of LEDs.
    pub cols: u32,
    /// Centre-to-centre spacing, metres.
    pub spacing_m: f64,
    /// Blink frequency of the grid LEDs, Hz.
    pub blink_hz: f64,
    /// Optional orientation marker.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker: Option<Marker>,
    /// LED radius, metres.
    #[serde(default = "default_led_radius")]
    pub led_radius_m: f64,
    /// Fraction of each period the LEDs are on.
    #[serde(default = "default_duty")]
    pub duty: f64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BoardFile {
    board: Board,
}

/// The most LEDs along a board side (a DVS128 cannot resolve more than a few dozen).
pub const MAX_LEDS_PER_SIDE: u32 = 256;
/// The fastest blink accepted, Hz (a DVS resolves a few kHz; the simulator steps every period).
pub const MAX_BLINK_HZ: f64 = 10_000.0;

/// A checkerboard on a flickering screen.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkerboard {
    /// Inner corners down the board.
    pub rows: u32,
    /// Inner corners across the board.
    pub cols: u32,
    /// Side of one square, metres.
    pub square_m: f64,
    /// How often the screen toggles the pattern, Hz (informative; detection does not need it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flicker_hz: Option<f64>,
}

impl Checkerboard {
    /// Checks every value; the message names the key.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.rows < 2 || self.cols < 2 || self.rows > 64 || self.cols > 64 {
            return Err(format!(
                "board.rows and board.cols: need 2-64 inner corners each, got {} x {}",
                self.rows, self.cols
            ));
        }
        if self.rows == self.cols {
            return Err(format!(
                "board.rows and board.cols: a square grid of inner corners ({} x {}) has no defined orientation; use a board with different counts",
                self.rows, self.cols
            ));
        }
        if !(self.square_m.is_finite() && self.square_m > 0.0 && self.square_m < 10.0) {
            return Err(format!(
                "board.square_m: must be positive (metres), got {}",
                self.square_m
            ));
        }
        if let Some(f) = self.flicker_hz
            && !(f.is_finite() && f > 0.0 && f <= 10_000.0)
        {
            return Err(format!("board.flicker_hz: must lie in (0, 10000], got {f}"));
        }
        Ok(())
    }

    /// Inner corners in row-major order, board frame.
    pub fn corners(&self) -> Vec<Vector3<f64>> {
        (0..self.rows)
            .flat_map(|r| {
                (0..self.cols).map(move |c| {
                    Vector3::new(c as f64 * self.square_m, r as f64 * self.square_m, 0.0)
                })
            })
            .collect()
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CheckerboardFile {
    board: Checkerboard,
}

/// Any calibration board: an LED board or a flickering checkerboard.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BoardSpec {
    /// Blinking LEDs.
    Led(Board),
    /// A checkerboard on a flickering screen.
    Checkerboard(Checkerboard),
}

/// The board file's `board.type` (`led` when absent), and the text without that key.
fn split_type(text: &str, path: &Path) -> Result<(String, String)> {
    let config = |reason: String| Error::Config {
        path: path.into(),
        reason,
    };
    let mut v: serde_yaml::Value = serde_yaml::from_str(text).map_err(|e| config(e.to_string()))?;
    let kind = match v.get_mut("board").and_then(|b| b.as_mapping_mut()) {
        Some(m) => match m.remove("type") {
            None => "led".to_string(),
            Some(serde_yaml::Value::String(s)) => s,
            Some(other) => {
                return Err(config(format!(
                    "board.type: must be `led` or `checkerboard`, got {other:?}"
                )));
            }
        },
        None => return Err(config("missing field `board`".into())),
    };
    let rest = serde_yaml::to_string(&v).map_err(|e| config(e.to_string()))?;
    Ok((kind, rest))
}

impl BoardSpec {
    /// Parses and validates a board file's text of either type.
    pub fn from_yaml(text: &str, path: &Path) -> Result<Self> {
        let config = |reason: String| Error::Config {
            path: path.into(),
            reason,
        };
        let (kind, rest) = split_type(text, path)?;
        match kind.as_str() {
            "led" => Board::from_yaml(&rest, path).map(BoardSpec::Led),
            "checkerboard" => {
                let f: CheckerboardFile =
                    serde_yaml::from_str(&rest).map_err(|e| config(e.to_string()))?;
                f.board.validate().map_err(config)?;
                Ok(BoardSpec::Checkerboard(f.board))
            }
            other => Err(config(format!(
                "board.type: must be `led` or `checkerboard`, got `{other}`"
            ))),
        }
    }

    /// Loads a board file of either type (bounded in size and nesting, [`crate::yaml`]).
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::yaml::read_text(path)?;
        Self::from_yaml(&text, path)
    }
}

impl Board {
    /// Checks every value; the message names the key.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.rows < 2 || self.cols < 2 {
            return Err(format!(
                "board.rows and board.cols: need at least 2 x 2 LEDs, got {} x {}",
                self.rows, self.cols
            ));
        }
        if !(self.spacing_m.is_finite() && self.spacing_m > 0.0) {
            return Err(format!(
                "board.spacing_m: must be positive, got {}",
                self.spacing_m
            ));
        }
        if self.rows > MAX_LEDS_PER_SIDE || self.cols > MAX_LEDS_PER_SIDE {
            return Err(format!(
                "board.rows and board.cols: at most {MAX_LEDS_PER_SIDE} x {MAX_LEDS_PER_SIDE} LEDs, got {} x {}",
                self.rows, self.cols
            ));
        }
        if !(self.blink_hz.is_finite() && self.blink_hz > 0.0 && self.blink_hz <= MAX_BLINK_HZ) {
            return Err(format!(
                "board.blink_hz: must be positive and at most {MAX_BLINK_HZ} Hz, got {}",
                self.blink_hz
            ));
        }
        if !(self.led_radius_m.is_finite()
            && self.led_radius_m > 0.0
            && self.led_radius_m < self.spacing_m / 2.0)
        {
            return Err(format!(
                "board.led_radius_m: must be positive and below half the spacing, got {}",
                self.led_radius_m
            ));
        }
        if !(self.duty > 0.0 && self.duty < 1.0) {
            return Err(format!(
                "board.duty: must lie strictly between 0 and 1, got {}",
                self.duty
            ));
        }
        if let Some(m) = self.marker {
            if m.row >= self.rows || m.col >= self.cols {
                return Err(format!(
                    "board.marker: ({}, {}) lies outside the {} x {} grid",
                    m.row, m.col, self.rows, self.cols
                ));
            }
            if !(m.blink_hz.is_finite() && m.blink_hz > 0.0 && m.blink_hz <= MAX_BLINK_HZ) {
                return Err(format!(
                    "board.marker.blink_hz: must be positive and at most {MAX_BLINK_HZ} Hz, got {}",
                    m.blink_hz
                ));
            }
            if (m.blink_hz - self.blink_hz).abs() < 0.05 * self.blink_hz {
                return Err(format!(
                    "board.marker.blink_hz: {} Hz is too close to the grid's {} Hz to tell apart",
                    m.blink_hz, self.blink_hz
                ));
            }
        }
        Ok(())
    }

    /// Parses and validates an LED board file's text (`type: led` or no `type`).
    pub fn from_yaml(text: &str, path: &Path) -> Result<Self> {
        let config = |reason: String| Error::Config {
            path: path.into(),
            reason,
        };
        let (kind, rest) = split_type(text, path)?;
        if kind != "led" {
            return Err(config(format!(
                "board.type: this needs an LED board (`type: led`), got `{kind}`"
            )));
        }
        let f: BoardFile = serde_yaml::from_str(&rest).map_err(|e| config(e.to_string()))?;
        f.board.validate().map_err(config)?;
        Ok(f.board)
    }

    /// Loads a board file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::yaml::read_text(path)?;
        Self::from_yaml(&text, path)
    }

    /// As a board file's YAML.
    pub fn to_yaml(&self) -> String {
        serde_yaml::to_string(&BoardFile { board: *self }).unwrap_or_default()
    }

    /// Position of LED `(row, col)` in the board frame.
    pub fn led_position(&self, row: u32, col: u32) -> Vector3<f64> {
        Vector3::new(
            col as f64 * self.spacing_m,
            row as f64 * self.spacing_m,
            0.0,
        )
    }

    /// The blink frequency of LED `(row, col)`.
    pub fn led_hz(&self, row: u32, col: u32) -> f64 {
        match self.marker {
            Some(m) if m.row == row && m.col == col => m.blink_hz,
            _ => self.blink_hz,
        }
    }

    /// All LEDs in row-major order: `(row, col, position, blink Hz)`.
    pub fn leds(&self) -> impl Iterator<Item = (u32, u32, Vector3<f64>, f64)> + '_ {
        (0..self.rows).flat_map(move |r| {
            (0..self.cols).map(move |c| (r, c, self.led_position(r, c), self.led_hz(r, c)))
        })
    }

    /// The board's centre in its own frame.
    pub fn centre(&self) -> Vector3<f64> {
        Vector3::new(
            (self.cols - 1) as f64 * self.spacing_m / 2.0,
            (self.rows - 1) as f64 * self.spacing_m / 2.0,
            0.0,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MARKER: &str = include_str!("../catalog/led-board-5x5-marker.yaml");

    #[test]
    fn catalog_board_loads() {
        let b = Board::from_yaml(MARKER, Path::new("b.yaml")).expect("loads");
        assert_eq!((b.rows, b.cols), (5, 5));
        assert_eq!(b.led_hz(0, 0), 500.0);
        assert_eq!(b.led_hz(2, 3), 1000.0);
        assert!((b.led_position(1, 3) - Vector3::new(0.15, 0.05, 0.0)).norm() < 1e-12);
        assert_eq!(b.leds().count(), 25);
        let back = Board::from_yaml(&b.to_yaml(), Path::new("x")).expect("round trip");
        assert_eq!(back, b);
    }

    #[test]
    fn rejects_impossible_values() {
        let p = Path::new("b.yaml");
        let e = |t: String| Board::from_yaml(&t, p).expect_err("rejected").to_string();
        assert!(
            e(MARKER.replace("spacing_m: 0.05", "spacing_m: -0.05")).contains("board.spacing_m")
        );
        assert!(e(MARKER.replace("{row: 0, col: 0,", "{row: 5, col: 0,")).contains("outside"));
        assert!(
            e(MARKER.replace("blink_hz: 1000", "blink_hz: 1000\n  flavour: mint"))
                .contains("flavour")
        );
        assert!(e(MARKER.replace("  rows: 5\n", "")).contains("rows"));
        assert!(e(MARKER.replace("blink_hz: 500", "blink_hz: 1010")).contains("too close"));
        assert!(e(MARKER.replace("board:\n", "board:\n  type: laser\n")).contains("board.type"));
    }

    #[test]
    fn checkerboards_and_typed_led_boards_load() {
        let p = Path::new("c.yaml");
        let text = "board: {type: checkerboard, rows: 4, cols: 8, square_m: 0.055}\n";
        let BoardSpec::Checkerboard(c) = BoardSpec::from_yaml(text, p).expect("loads") else {
            panic!("not a checkerboard");
        };
        assert_eq!((c.rows, c.cols, c.flicker_hz), (4, 8, None));
        let corners = c.corners();
        assert_eq!(corners.len(), 32);
        assert!((corners[9] - Vector3::new(0.055, 0.055, 0.0)).norm() < 1e-12);
        assert!(Board::from_yaml(text, p).is_err());
        let with_type = MARKER.replace("board:\n", "board:\n  type: led\n");
        assert_eq!(
            BoardSpec::from_yaml(&with_type, p).expect("led"),
            BoardSpec::Led(Board::from_yaml(MARKER, p).expect("led"))
        );
        for bad in [
            "board: {type: checkerboard, rows: 4, cols: 4, square_m: 0.055}",
            "board: {type: checkerboard, rows: 4, cols: 8, square_m: -1}",
            "board: {type: checkerboard, rows: 4, cols: 8, square_m: 0.05, flicker_hz: .nan}",
            "board: {type: checkerboard, rows: 4, cols: 8, square_m: 0.05, spacing_m: 0.05}",
        ] {
            assert!(BoardSpec::from_yaml(bad, p).is_err(), "{bad}");
        }
    }
}
