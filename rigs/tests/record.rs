//! The stereo recorder against scripted DVS128 peers: request order, the shared timestamp
//! reset, dropping pre-reset events, the slave fallback, and an unplugged camera.

use std::collections::VecDeque;
use std::fs::File;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use evade_rigs::dvs128::decode::{RESET_WORD, encode_event_word};
use evade_rigs::dvs128::protocol::{
    REQUEST_BIASES, REQUEST_RESET_TIMESTAMPS, REQUEST_START, REQUEST_STOP, REQUEST_TIMESTAMP_MASTER,
};
use evade_rigs::dvs128::record::{Channel, RecordOptions, record};
use evade_rigs::dvs128::{Camera, Role, Transport, UsbError, VendorRequest};
use evade_rigs::recording::{self, WriteOptions, aedat2};
use evade_rigs::{EventBatch, Polarity};

enum Step {
    Data(Vec<u8>),
    /// Nothing arrives for this long.
    Pause(Duration),
    Unplug,
}

type Log = Arc<Mutex<Vec<(String, u8, u16)>>>;
type Queue = Arc<Mutex<VecDeque<Step>>>;

/// A scripted DVS128: answers requests, replays transfers, and on a timestamp reset injects
/// the reset marker into its own stream and into the streams linked to it (the sync cable).
struct Scripted {
    serial: String,
    log: Log,
    queue: Queue,
    after_reset: Vec<Step>,
    linked: Vec<(Queue, Vec<Step>)>,
}

impl Transport for Scripted {
    fn control_out(&mut self, r: &VendorRequest) -> Result<(), UsbError> {
        self.log
            .lock()
            .expect("log")
            .push((self.serial.clone(), r.request, r.value));
        if r.request == REQUEST_BIASES {
            assert_eq!(r.data.len(), 36);
        }
        if r.request == REQUEST_RESET_TIMESTAMPS {
            let mut q = self.queue.lock().expect("q");
            q.push_back(Step::Data(RESET_WORD.to_vec()));
            q.extend(self.after_reset.drain(..));
            for (other, steps) in &mut self.linked {
                let mut o = other.lock().expect("o");
                o.push_back(Step::Data(RESET_WORD.to_vec()));
                o.extend(steps.drain(..));
            }
        }
        Ok(())
    }

    fn start_transfers(&mut self) -> Result<(), UsbError> {
        Ok(())
    }

    fn read(&mut self, out: &mut Vec<u8>, timeout: Duration) -> Result<bool, UsbError> {
        let step = self.queue.lock().expect("q").pop_front();
        match step {
            Some(Step::Data(d)) => {
                out.extend_from_slice(&d);
                Ok(true)
            }
            Some(Step::Pause(d)) => {
                std::thread::sleep(d);
                Ok(false)
            }
            Some(Step::Unplug) => Err(UsbError::Disconnected {
                serial: self.serial.clone(),
            }),
            None => {
                std::thread::sleep(timeout.min(Duration::from_millis(2)));
                Ok(false)
            }
        }
    }

    fn stop_transfers(&mut self) {}

    fn serial(&self) -> &str {
        &self.serial
    }
}

fn words(xs: &[(u16, u16)], t0: u16) -> Vec<u8> {
    let mut v = Vec::new();
    for (i, &(x, y)) in xs.iter().enumerate() {
        v.extend_from_slice(&encode_event_word(x, y, Polarity::On, t0 + i as u16));
    }
    v
}

/// A master (left) and slave (right) channel recording to `lp` and `rp`.
fn stereo(
    left: Scripted,
    right: Scripted,
    lp: &Path,
    rp: &Path,
) -> Vec<Channel<Scripted, aedat2::Writer<File>>> {
    vec![
        Channel {
            camera: Camera::new(left),
            role: Role::Master,
            writer: writer(lp),
        },
        Channel {
            camera: Camera::new(right),
            role: Role::Slave,
            writer: writer(rp),
        },
    ]
}

fn writer(path: &Path) -> aedat2::Writer<File> {
    aedat2::Writer::new(
        File::create(path).expect("create"),
        path,
        &WriteOptions::default(),
    )
    .expect("writer")
}

fn read(path: &Path) -> EventBatch {
    let mut r = recording::open(path).expect("open");
    let mut all = EventBatch::default();
    let mut b = EventBatch::default();
    while r.read_batch(&mut b).expect("read") {
        all.events.extend_from_slice(&b.events);
    }
    all
}

fn queue(steps: Vec<Step>) -> Queue {
    Arc::new(Mutex::new(steps.into()))
}

#[test]
fn stereo_resets_together_and_survives_an_unplugged_slave() {
    let dir = tempfile::tempdir().expect("tempdir");
    let log: Log = Arc::default();
    let left_q = queue(vec![Step::Data(words(&[(1, 1), (2, 2)], 100))]);
    let right_q = queue(vec![Step::Data(words(&[(9, 9)], 50))]);
    let left = Scripted {
        serial: "0273".into(),
        log: Arc::clone(&log),
        queue: Arc::clone(&left_q),
        after_reset: vec![Step::Data(words(&[(10, 11), (12, 13), (14, 15)], 5))],
        linked: vec![(
            Arc::clone(&right_q),
            // The slave unplugs a while after the reset: its failure stops the master too, so
            // without the pause a loaded machine could stop the master before it read its
            // post-reset transfer (seen once in CI).
            vec![
                Step::Data(words(&[(20, 21), (22, 23)], 7)),
                Step::Pause(Duration::from_millis(300)),
                Step::Unplug,
            ],
        )],
    };
    let right = Scripted {
        serial: "0272".into(),
        log: Arc::clone(&log),
        queue: right_q,
        after_reset: vec![],
        linked: vec![],
    };
    let (lp, rp) = (
        dir.path().join("left.aedat"),
        dir.path().join("right.aedat"),
    );
    let reports = record(
        stereo(left, right, &lp, &rp),
        &RecordOptions {
            duration: Some(Duration::from_secs(5)),
            ..RecordOptions::default()
        },
        Arc::new(AtomicBool::new(false)),
    );
    // The unplugged slave ends the recording with an error; the master stops cleanly.
    assert!(matches!(
        reports[1].error,
        Some(evade_rigs::Error::Usb(UsbError::Disconnected { .. }))
    ));
    assert!(reports[0].error.is_none(), "{:?}", reports[0].error);
    assert!(!reports[1].reset_directly);
    // Only post-reset events are kept, on the shared clock.
    let l = read(&lp);
    let r = read(&rp);
    let xy = |b: &EventBatch| {
        b.events
            .iter()
            .map(|e| (e.x, e.y, e.t_us))
            .collect::<Vec<_>>()
    };
    assert_eq!(xy(&l), vec![(10, 11, 5), (12, 13, 6), (14, 15, 7)]);
    assert_eq!(xy(&r), vec![(20, 21, 7), (22, 23, 8)]);
    assert_eq!((reports[0].events, reports[1].events), (3, 2));
    // Requests: slave configured and started first, then master, then the master's reset.
    let log = log.lock().expect("log").clone();
    let pos = |serial: &str, req: u8| {
        log.iter()
            .position(|(s, r, _)| s == serial && *r == req)
            .unwrap_or_else(|| panic!("{serial} never got 0x{req:02X}: {log:?}"))
    };
    assert_eq!(log[pos("0272", REQUEST_TIMESTAMP_MASTER)].2, 0);
    assert_eq!(log[pos("0273", REQUEST_TIMESTAMP_MASTER)].2, 1);
    assert!(pos("0272", REQUEST_BIASES) < pos("0273", REQUEST_TIMESTAMP_MASTER));
    assert!(pos("0272", REQUEST_START) < pos("0273", REQUEST_RESET_TIMESTAMPS));
    assert!(pos("0273", REQUEST_START) < pos("0273", REQUEST_RESET_TIMESTAMPS));
    assert!(
        !log.iter()
            .any(|(s, r, _)| s == "0272" && *r == REQUEST_RESET_TIMESTAMPS)
    );
    pos("0273", REQUEST_STOP);
}

#[test]
fn slave_without_sync_cable_is_reset_directly() {
    let dir = tempfile::tempdir().expect("tempdir");
    let log: Log = Arc::default();
    let left = Scripted {
        serial: "L".into(),
        log: Arc::clone(&log),
        queue: queue(vec![]),
        after_reset: vec![Step::Data(words(&[(1, 2)], 3))],
        linked: vec![],
    };
    let right = Scripted {
        serial: "R".into(),
        log: Arc::clone(&log),
        queue: queue(vec![Step::Data(words(&[(5, 5)], 9))]),
        after_reset: vec![Step::Data(words(&[(6, 7)], 4))],
        linked: vec![],
    };
    let (lp, rp) = (dir.path().join("l.aedat"), dir.path().join("r.aedat"));
    let reports = record(
        stereo(left, right, &lp, &rp),
        &RecordOptions {
            duration: Some(Duration::from_millis(300)),
            slave_reset_wait: Duration::from_millis(50),
            ..RecordOptions::default()
        },
        Arc::new(AtomicBool::new(false)),
    );
    assert!(reports.iter().all(|r| r.error.is_none()), "{reports:?}");
    assert!(reports[1].reset_directly);
    assert_eq!(read(&rp).events.len(), 1);
    assert_eq!(read(&rp).events[0].x, 6);
    assert_eq!(read(&lp).events.len(), 1);
    assert!(
        log.lock()
            .expect("log")
            .iter()
            .any(|(s, r, _)| s == "R" && *r == REQUEST_RESET_TIMESTAMPS)
    );
}

/// The live pair (what `run --live` and `calib --live` read): both cameras' post-reset batches
/// arrive on the channel tagged 0 (left) and 1 (right), and the recorded files hold the same
/// events.
#[test]
fn live_stereo_hands_both_streams_to_the_channel_and_records_them() {
    use evade_rigs::dvs128::stereo::LiveStereo;
    let dir = tempfile::tempdir().expect("tempdir");
    let log: Log = Arc::default();
    let right_q = queue(vec![Step::Data(words(&[(9, 9)], 50))]);
    let left = Scripted {
        serial: "0273".into(),
        log: Arc::clone(&log),
        queue: queue(vec![Step::Data(words(&[(1, 1)], 100))]),
        after_reset: vec![Step::Data(words(&[(10, 11), (12, 13)], 5))],
        linked: vec![(
            Arc::clone(&right_q),
            vec![Step::Data(words(&[(20, 21)], 7))],
        )],
    };
    let right = Scripted {
        serial: "0272".into(),
        log,
        queue: right_q,
        after_reset: vec![],
        linked: vec![],
    };
    let stop = Arc::new(AtomicBool::new(false));
    let live = LiveStereo::from_cameras(
        [Camera::new(left), Camera::new(right)],
        Some(dir.path()),
        Arc::clone(&stop),
    )
    .expect("starts");
    let mut got: [Vec<(u16, u16, i64)>; 2] = Default::default();
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while got[0].len() < 2 || got[1].is_empty() {
        assert!(std::time::Instant::now() < deadline, "only {got:?}");
        if let Ok((k, events)) = live.rx.recv_timeout(Duration::from_millis(100)) {
            got[k].extend(events.iter().map(|e| (e.x, e.y, e.t_us)));
        }
    }
    let reports = live.finish().expect("no panic");
    assert!(reports.iter().all(|r| r.error.is_none()), "{reports:?}");
    assert_eq!(got[0], vec![(10, 11, 5), (12, 13, 6)]);
    assert_eq!(got[1], vec![(20, 21, 7)]);
    let xy = |b: EventBatch| {
        b.events
            .iter()
            .map(|e| (e.x, e.y, e.t_us))
            .collect::<Vec<_>>()
    };
    assert_eq!(xy(read(&dir.path().join("left.aedat"))), got[0]);
    assert_eq!(xy(read(&dir.path().join("right.aedat"))), got[1]);
}

#[test]
fn live_stereo_refuses_one_camera_as_both_sides() {
    let err = evade_rigs::dvs128::stereo::LiveStereo::start(
        "0273",
        "0273",
        None,
        Arc::new(AtomicBool::new(false)),
    )
    .err()
    .expect("refused");
    assert!(
        matches!(
            err,
            evade_rigs::Error::Usb(UsbError::SameCamera { ref serial }) if serial == "0273"
        ),
        "{err}"
    );
}
