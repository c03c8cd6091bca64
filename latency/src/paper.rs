//! The paper's Tables I and II: round-trip delays of an ASUS Xtion (30 Hz), a BlueFOX (40 Hz)
//! and a DVS, on a laptop and on an embedded computer, in milliseconds. These are the true
//! parameters of evade's simulated sensors.

/// One direction of one row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Delay {
    /// Mean of the Gaussian part, ms.
    pub mu_ms: f64,
    /// Its standard deviation, ms.
    pub sigma_ms: f64,
}

/// One row of Table I or II.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// `xtion`, `bluefox` or `dvs`.
    pub sensor: &'static str,
    /// `laptop` (Table I) or `embedded` (Table II).
    pub platform: &'static str,
    /// Switching the LED on.
    pub on: Delay,
    /// Switching it off.
    pub off: Delay,
    /// Frame period Δt, ms (the paper prints 33 for 1/30 s).
    pub dt_ms: f64,
}

const fn row(
    sensor: &'static str,
    platform: &'static str,
    on: (f64, f64),
    off: (f64, f64),
    dt_ms: f64,
) -> Row {
    Row {
        sensor,
        platform,
        on: Delay {
            mu_ms: on.0,
            sigma_ms: on.1,
        },
        off: Delay {
            mu_ms: off.0,
            sigma_ms: off.1,
        },
        dt_ms,
    }
}

/// Tables I (laptop) and II (embedded).
pub const TABLES: [Row; 6] = [
    row("xtion", "laptop", (28.0, 2.7), (50.3, 2.8), 1000.0 / 30.0),
    row("bluefox", "laptop", (14.5, 0.5), (18.0, 0.5), 25.0),
    row("dvs", "laptop", (2.8, 0.3), (2.8, 0.3), 0.0),
    row("xtion", "embedded", (45.0, 4.0), (67.3, 2.8), 1000.0 / 30.0),
    row("bluefox", "embedded", (19.9, 0.4), (20.5, 1.2), 25.0),
    row("dvs", "embedded", (4.5, 1.2), (4.2, 0.8), 0.0),
];

/// The row for `sensor` on `platform`.
pub fn lookup(sensor: &str, platform: &str) -> Option<Row> {
    TABLES
        .iter()
        .copied()
        .find(|r| r.sensor == sensor && r.platform == platform)
}
