//! The shared real recordings decode exactly (they need ../shared/realdata, and fail without it).

mod common;

use common::{realdata, stats_of};
use evade_rigs::recording::{self, Format, Geometry};

#[test]
fn ouyang_dvs128_aedat2_without_end_line() {
    let path = realdata("ouyang_alex_walking_again.aedat");
    assert_eq!(recording::detect(&path).expect("detects"), Format::Aedat2);
    let r = recording::aedat2::Reader::new(std::fs::File::open(&path).expect("open"), &path)
        .expect("header");
    assert!(!r.header().has_end_line);
    assert_eq!(
        r.header().chip.as_deref(),
        Some("ch.unizh.ini.jaer.chip.retina.DVS128")
    );
    let s = stats_of(&path);
    assert_eq!(s.events, 19_182);
    assert_eq!(s.special, 0);
    assert!((s.duration_s() - 6.89).abs() < 0.01, "{}", s.duration_s());
    assert!(s.monotonic());
    assert_eq!((s.max_x_plus_one, s.max_y_plus_one), (128, 128));
}

#[test]
fn eber_lapiseira_negative_monotonic_timestamps() {
    let path = realdata("eber_Lapiseira.aedat");
    let s = stats_of(&path);
    assert_eq!(s.events, 126_164);
    assert!(s.t_first_us.expect("first") < 0 && s.t_last_us.expect("last") < 0);
    assert_eq!(s.t_first_us, Some(-495_322_561));
    assert_eq!(s.t_last_us, Some(-476_814_908));
    assert!(s.monotonic());
    assert!((s.duration_s() - 18.5).abs() < 0.05);
}

#[test]
fn eber_pendulum_decodes() {
    let path = realdata("eber_pendulo2.aedat");
    let s = stats_of(&path);
    assert_eq!(s.events, 160_245);
    assert!((s.duration_s() - 12.1).abs() < 0.06, "{}", s.duration_s());
}

#[test]
fn redpob_dvs128_aedat4() {
    let path = realdata("redpob_dvSave-2024_06_13_16_16_25.aedat4");
    let r = recording::open(&path).expect("opens");
    assert_eq!(r.info().format, Format::Aedat4);
    assert_eq!(r.info().geometry, Some(Geometry::DVS128));
    assert_eq!(r.info().source.as_deref(), Some("DVS128_0279"));
    let s = stats_of(&path);
    assert_eq!(s.events, 18_342);
    assert!((s.duration_s() - 5.46).abs() < 0.01, "{}", s.duration_s());
    assert!(s.max_x_plus_one <= 128 && s.max_y_plus_one <= 128);
}

#[test]
fn tonic_dvxplorer_aedat4() {
    let path = realdata("tonic_sample.aedat4");
    let r = recording::open(&path).expect("opens");
    assert_eq!(
        r.info().geometry,
        Some(Geometry {
            width: 320,
            height: 240
        })
    );
    assert_eq!(r.info().source.as_deref(), Some("DVXplorer_DXB00010"));
    let s = stats_of(&path);
    assert_eq!(s.events, 111_954);
    assert!((s.duration_s() - 0.59).abs() < 0.01, "{}", s.duration_s());
}
