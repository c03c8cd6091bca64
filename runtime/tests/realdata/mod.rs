//! The shared real recordings (`../shared/realdata`, see its SOURCES.md) for the tests that
//! replay them (`real_idle.rs`, `reference.rs`). A missing copy fails the test loudly, naming
//! the path: CI has it.

use std::path::{Path, PathBuf};

use evade_rigs::camera::Intrinsics;
use evade_rigs::recording::{self, Geometry};
use evade_rigs::{Event, EventBatch, Rig, catalog};
use nalgebra::Vector3;

/// The pendulum ball's depth at the median disparity (SOURCES.md: about 30 cm from the
/// rig), m.
pub const PENDULUM_DEPTH_M: f64 = 0.30;
/// The pendulum rig's safety radius, m (a desk rig's own extent: there is no vehicle).
pub const PENDULUM_SAFETY_RADIUS_M: f64 = 0.1;
/// DVS128 focal length (the paper's rig), px.
pub const DVS128_F_PX: f64 = 129.0;
/// The pendulum's figures by the independent estimate of `pendulum.rs` (from the raw events
/// of both cameras): the rows' offset between the cameras and the median disparity, px.
pub const PENDULUM_ROW_OFFSET_PX: f64 = 1.0;
pub const PENDULUM_MEDIAN_DISPARITY_PX: f64 = 23.5;

/// `../shared/realdata` (relative to the repository root); panics naming it when it is absent.
pub fn realdata() -> PathBuf {
    // The crate including this file is the runtime or the workspace root (the CLI's tests).
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let root = if manifest.join("Cargo.lock").exists() {
        manifest
    } else {
        manifest.parent().expect("workspace root")
    };
    let p = root.join("../shared/realdata");
    assert!(
        p.is_dir(),
        "{} is missing: this test needs the shared real recordings",
        p.display()
    );
    p
}

/// Every event of a recording, time-ordered (a reader's backwards steps dropped).
pub fn read_all(path: &Path) -> (Vec<Event>, Option<Geometry>) {
    let mut r = recording::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let geometry = r.info().geometry;
    let mut batch = EventBatch::default();
    let mut out: Vec<Event> = Vec::new();
    while r
        .read_batch(&mut batch)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    {
        for e in &batch.events {
            if out.last().is_none_or(|l| e.t_us >= l.t_us) {
                out.push(*e);
            }
        }
    }
    (out, geometry)
}

/// The DVS-sized recordings: the top-level AEDAT files whose array is 128 x 128, and each
/// camera of the stereo eDVS pendulum alone (text, 128 x 128 by its SOURCES.md).
pub fn recordings() -> Vec<(String, Vec<Event>)> {
    let dir = realdata();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("realdata")
        .map(|e| e.expect("entry").path())
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| e.starts_with("aedat"))
        })
        .collect();
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let (ev, g) = read_all(&f);
        let fits = match g {
            Some(g) => (g.width, g.height) == (128, 128),
            None => ev.iter().all(|e| e.x < 128 && e.y < 128),
        };
        if fits {
            out.push((file_name(&f), ev));
        }
    }
    for cam in ["left.txt", "right.txt"] {
        let f = dir.join("stereo-edvs-pendulum").join(cam);
        let (ev, _) = read_all(&f);
        assert!(ev.iter().all(|e| e.x < 128 && e.y < 128), "{}", f.display());
        out.push((format!("stereo-edvs-pendulum/{cam}"), ev));
    }
    assert!(
        out.len() >= 6,
        "expected 4 DVS128 files and 2 pendulum cameras"
    );
    out
}

pub fn file_name(p: &Path) -> String {
    p.file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("?")
        .to_string()
}

/// The stereo pendulum's calibration as `pendulum.rs` builds it (see its documentation): the
/// paper's DVS128 intrinsics, the right camera's principal point moved up by the rows'
/// offset between the cameras, the baseline that puts the ball at [`PENDULUM_DEPTH_M`] at
/// the median disparity, gravity along +y and a desk rig's safety radius.
pub fn pendulum_rig(row_offset_px: f64, median_disparity_px: f64) -> Rig {
    let mut rig = catalog::load_rig("paper").expect("paper rig");
    rig.name = "stereo-edvs-pendulum".into();
    let i = Intrinsics {
        fx: DVS128_F_PX,
        fy: DVS128_F_PX,
        cx: 63.5,
        cy: 63.5,
    };
    rig.left.intrinsics = i;
    // y_left - y_right = cy_left - cy_right for a point on both rectified rows.
    rig.right.intrinsics = Intrinsics {
        cy: i.cy - row_offset_px,
        ..i
    };
    let baseline_m = PENDULUM_DEPTH_M * median_disparity_px / DVS128_F_PX;
    rig.extrinsics.t = Vector3::new(-baseline_m, 0.0, 0.0);
    rig.gravity_left_mps2 = Vector3::new(0.0, 9.81, 0.0);
    rig.safety_radius_m = PENDULUM_SAFETY_RADIUS_M;
    rig
}
