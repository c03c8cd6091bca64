//! A MAVLink v2 link over any byte stream (a serial port, a pseudo-terminal): a reader thread
//! parses frames with the `mavlink` crate and hands them over with their arrival time; the
//! owner writes commands.

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};

use crate::clock::Clock;

/// A message and when it arrived (µs on the bench clock).
#[derive(Clone, Debug)]
pub struct Received {
    /// Arrival time.
    pub at_us: f64,
    /// Sender.
    pub header: MavHeader,
    /// The message.
    pub msg: MavMessage,
}

/// Why the link failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LinkError {
    /// The port closed or failed while reading.
    #[error("the serial link closed: {0}")]
    Closed(String),
    /// Writing failed.
    #[error("cannot write to the serial link: {0}")]
    Write(String),
}

enum Incoming {
    Msg(Box<Received>),
    Closed(String),
}

/// One end of a MAVLink conversation.
pub struct Link {
    writer: Box<dyn Write + Send>,
    rx: Receiver<Incoming>,
    backlog: VecDeque<Received>,
    seq: u8,
    system_id: u8,
    component_id: u8,
    closed: Option<String>,
    clock: Clock,
}

impl Link {
    /// Starts reading `reader` on a thread; `system_id`/`component_id` are ours.
    pub fn new(
        reader: Box<dyn Read + Send>,
        writer: Box<dyn Write + Send>,
        clock: Clock,
        system_id: u8,
        component_id: u8,
    ) -> Self {
        let (tx, rx) = channel();
        let c = clock.clone();
        std::thread::spawn(move || {
            let mut r = MavlinkReader::new(reader);
            loop {
                match r.read_any_message::<MavMessage>() {
                    Ok((header, msg)) => {
                        let m = Received {
                            at_us: c.now_us(),
                            header,
                            msg,
                        };
                        if tx.send(Incoming::Msg(Box::new(m))).is_err() {
                            return;
                        }
                    }
                    Err(mavlink::error::MessageReadError::Io(e))
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::TimedOut
                                | std::io::ErrorKind::WouldBlock
                                | std::io::ErrorKind::Interrupted
                        ) => {}
                    Err(mavlink::error::MessageReadError::Io(e)) => {
                        let _ = tx.send(Incoming::Closed(e.to_string()));
                        return;
                    }
                    Err(mavlink::error::MessageReadError::Parse(_)) => {}
                }
            }
        });
        Link {
            writer,
            rx,
            backlog: VecDeque::new(),
            seq: 0,
            system_id,
            component_id,
            closed: None,
            clock,
        }
    }

    /// The bench clock.
    pub fn clock(&self) -> &Clock {
        &self.clock
    }

    /// Sends `msg`; returns the send time (µs).
    pub fn send(&mut self, msg: &MavMessage) -> Result<f64, LinkError> {
        let header = MavHeader {
            system_id: self.system_id as u32,
            component_id: self.component_id,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let t = self.clock.now_us();
        mavlink::write_versioned_msg(&mut self.writer, MavlinkVersion::V2, header, msg)
            .map_err(|e| LinkError::Write(e.to_string()))?;
        self.writer
            .flush()
            .map_err(|e| LinkError::Write(e.to_string()))?;
        Ok(t)
    }

    /// Waits up to `timeout` (real time) for a message matching `want`; others stay queued
    /// for later calls. `Ok(None)` on timeout.
    pub fn wait_for(
        &mut self,
        timeout: Duration,
        mut want: impl FnMut(&Received) -> bool,
    ) -> Result<Option<Received>, LinkError> {
        if let Some(i) = self.backlog.iter().position(&mut want) {
            return Ok(self.backlog.remove(i));
        }
        if let Some(why) = &self.closed {
            return Err(LinkError::Closed(why.clone()));
        }
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(left) {
                Ok(Incoming::Msg(m)) => {
                    let m = *m;
                    if want(&m) {
                        return Ok(Some(m));
                    }
                    if self.backlog.len() > 1000 {
                        self.backlog.pop_front();
                    }
                    self.backlog.push_back(m);
                }
                Ok(Incoming::Closed(why)) => {
                    self.closed = Some(why.clone());
                    return Err(LinkError::Closed(why));
                }
                Err(RecvTimeoutError::Timeout) => return Ok(None),
                Err(RecvTimeoutError::Disconnected) => {
                    let why = "reader stopped".to_string();
                    self.closed = Some(why.clone());
                    return Err(LinkError::Closed(why));
                }
            }
        }
    }
}
