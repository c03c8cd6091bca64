//! The ROS event messages, decoded from their serialised bytes in either wire format
//! ([`Wire`]): ROS 1's (little-endian, packed; a string or array is a u32 length then its
//! elements; `time` is u32 sec, u32 nsec; a `Header` starts with a u32 seq) or ROS 2's CDR
//! (a 4-byte encapsulation header, then fields aligned to their size from the end of it;
//! a string's u32 length counts its NUL; `builtin_interfaces/Time` is int32 sec, uint32
//! nanosec; a `Header` has no seq). One decoder reads both: only the cursor differs.
//!
//! - `dvs_msgs/EventArray` (rpg_dvs_ros; `prophesee_event_msgs/EventArray` has the same
//!   layout; ROS 2: `dvs_msgs/msg/EventArray`): `Header header, uint32 height, uint32 width,
//!   Event[] events` with `Event = uint16 x, uint16 y, time ts, bool polarity` (13 bytes in
//!   ROS 1; aligned in CDR). Each event carries its own ROS time, which becomes its timestamp.
//! - `event_camera_msgs/EventPacket` (metavision_driver, libcaer_driver; ROS 2:
//!   `event_camera_msgs/msg/EventPacket`): `Header header, uint32 height, uint32 width,
//!   uint64 seq, uint64 time_base, string encoding, bool is_bigendian, uint8[] events`. By
//!   encoding, as the ROS event-camera drivers define it: `evt3` and `evt2` are the camera's
//!   raw words (sensor time comes from decoding them, `time_base` is unused; the decoder
//!   state runs on from packet to packet); `mono` is one u64 per event (bit 63 polarity,
//!   bits 62..48 y, 47..32 x, 31..0 dt) and `trigger` one u64 per edge (bit 63 rising,
//!   31..0 dt), with sensor time `time_base + dt` in ns. The timestamps evade keeps are
//!   sensor time in µs, the clock the camera's events share.

use super::{Geometry, PacketTime, evt2, evt3};
use crate::event::{Event, EventBatch, Polarity, SpecialEvent, SpecialKind};

/// The message types evade reads events from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EventMsgType {
    /// `dvs_msgs/EventArray` (also `prophesee_event_msgs/EventArray`).
    DvsEventArray,
    /// `event_camera_msgs/EventPacket`.
    EventPacket,
}

impl EventMsgType {
    /// The type a bag connection's `type` (or an MCAP schema's name) names, if evade reads
    /// events from it: the ROS 1 names and the ROS 2 ones (`dvs_msgs/msg/EventArray`,
    /// `event_camera_msgs/msg/EventPacket`).
    pub fn from_ros_type(t: &str) -> Option<Self> {
        match t {
            "dvs_msgs/EventArray"
            | "prophesee_event_msgs/EventArray"
            | "dvs_msgs/msg/EventArray" => Some(EventMsgType::DvsEventArray),
            "event_camera_msgs/EventPacket" | "event_camera_msgs/msg/EventPacket" => {
                Some(EventMsgType::EventPacket)
            }
            _ => None,
        }
    }
}

/// How a message's bytes are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wire {
    /// ROS 1 serialisation (bags; MCAP channels with message encoding `ros1`).
    Ros1,
    /// ROS 2's CDR (XCDR1, either byte order, told by the encapsulation header; MCAP channels
    /// with message encoding `cdr`).
    Cdr,
}

/// A cursor over one message; every read is bounds-checked. In CDR, a read first skips the
/// padding that aligns it to its size (relative to `origin`, the end of the encapsulation
/// header) and honours the byte order.
struct Cur<'a> {
    b: &'a [u8],
    at: usize,
    origin: usize,
    cdr: bool,
    big: bool,
}

impl<'a> Cur<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.b.len());
        match end {
            Some(end) => {
                let s = &self.b[self.at..end];
                self.at = end;
                Ok(s)
            }
            None => Err(format!(
                "{what} at byte {} needs {n} bytes, the message has {}",
                self.at,
                self.b.len()
            )),
        }
    }
    /// Takes `N` bytes, aligned to `N` in CDR.
    fn prim<const N: usize>(&mut self, what: &str) -> Result<[u8; N], String> {
        if self.cdr {
            let pad = (N - (self.at - self.origin) % N) % N;
            self.take(pad, what)?;
        }
        let s = self.take(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if self.big {
            a.reverse();
        }
        Ok(a)
    }
    fn u8(&mut self, what: &str) -> Result<u8, String> {
        Ok(self.prim::<1>(what)?[0])
    }
    fn u16(&mut self, what: &str) -> Result<u16, String> {
        self.prim(what).map(u16::from_le_bytes)
    }
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        self.prim(what).map(u32::from_le_bytes)
    }
    fn u64(&mut self, what: &str) -> Result<u64, String> {
        self.prim(what).map(u64::from_le_bytes)
    }
    /// A `uint8[]`: u32 count, then the bytes.
    fn bytes(&mut self, what: &str) -> Result<&'a [u8], String> {
        let n = self.u32(what)? as usize;
        self.take(n, what)
    }
    /// A `string`: in CDR its length counts a trailing NUL, which is dropped.
    fn string(&mut self, what: &str) -> Result<&'a [u8], String> {
        let s = self.bytes(what)?;
        if !self.cdr || s.is_empty() {
            return Ok(s);
        }
        match s.split_last() {
            Some((0, body)) => Ok(body),
            _ => Err(format!("{what}: a CDR string without its terminating NUL")),
        }
    }
    /// A `time` (ROS 1: u32 sec, u32 nsec) or `builtin_interfaces/Time` (CDR: int32 sec,
    /// uint32 nanosec), as (sec, nsec).
    fn time(&mut self, what: &str) -> Result<(i64, u32), String> {
        let sec = self.u32(what)?;
        let sec = if self.cdr {
            sec as i32 as i64
        } else {
            sec as i64
        };
        Ok((sec, self.u32(what)?))
    }
    fn bool(&mut self, what: &str) -> Result<bool, String> {
        match self.u8(what)? {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(format!("{what}: bool byte {b} is not 0 or 1")),
        }
    }
}

/// A message header's stamp, ns (a negative ROS 2 stamp counts as 0).
fn header(c: &mut Cur<'_>) -> Result<u64, String> {
    if !c.cdr {
        c.u32("header.seq")?;
    }
    let (sec, nsec) = c.time("header.stamp")?;
    c.string("header.frame_id")?;
    Ok((sec * 1_000_000_000 + nsec as i64).max(0) as u64)
}

/// The byte order a CDR message's 4-byte encapsulation header announces (true: big-endian).
fn encapsulation(msg: &[u8]) -> Result<bool, String> {
    let Some(h) = msg.get(..4) else {
        return Err(format!(
            "a CDR message of {} bytes has no 4-byte encapsulation header",
            msg.len()
        ));
    };
    match (h[0], h[1]) {
        (0, 1) => Ok(false),
        (0, 0) => Ok(true),
        (0, 2) | (0, 3) => Err(
            "the CDR encapsulation PL_CDR (parameter lists) is not read \
                                (plain CDR is)"
                .into(),
        ),
        (0, 6..=0x0b) => Err(format!(
            "the CDR encapsulation 0x{:02x}{:02x} (XCDR2) is not read (plain CDR, XCDR1, is)",
            h[0], h[1]
        )),
        _ => Err(format!(
            "unknown CDR encapsulation 0x{:02x}{:02x} (plain CDR is 0x0001 little-endian or \
             0x0000 big-endian)",
            h[0], h[1]
        )),
    }
}

fn geometry(width: u32, height: u32) -> Option<Geometry> {
    match (u16::try_from(width), u16::try_from(height)) {
        (Ok(width), Ok(height)) if width > 0 && height > 0 => Some(Geometry { width, height }),
        _ => None,
    }
}

/// Decodes the messages of one topic, keeping the state a packet stream needs.
#[derive(Debug)]
pub struct MessageDecoder {
    kind: EventMsgType,
    wire: Wire,
    evt3: Option<evt3::Decoder>,
    evt2: Option<evt2::Decoder>,
    /// The sensor size the first message gave.
    pub geometry: Option<Geometry>,
    /// Stamp of the first message's header, ns.
    pub first_stamp_ns: Option<u64>,
    /// The clock `EventPacket` events are given on.
    pub packet_time: PacketTime,
    /// For [`PacketTime::Ros`]: ROS time minus sensor time, µs, from the first packet.
    ros_offset_us: Option<i64>,
}

impl MessageDecoder {
    /// A decoder for ROS 1 messages of `kind`.
    pub fn new(kind: EventMsgType) -> Self {
        Self::with_wire(kind, Wire::Ros1)
    }

    /// A decoder for messages of `kind` serialised as `wire`, giving `EventPacket` events on the
    /// process's [`super::packet_time`] clock.
    pub fn with_wire(kind: EventMsgType, wire: Wire) -> Self {
        MessageDecoder {
            kind,
            wire,
            evt3: None,
            evt2: None,
            geometry: None,
            first_stamp_ns: None,
            packet_time: super::packet_time(),
            ros_offset_us: None,
        }
    }

    /// Appends the events of one message to `out`.
    pub fn decode(&mut self, msg: &[u8], out: &mut EventBatch) -> Result<(), String> {
        let (cdr, big, origin) = match self.wire {
            Wire::Ros1 => (false, false, 0),
            Wire::Cdr => (true, encapsulation(msg)?, 4),
        };
        let mut c = Cur {
            b: msg,
            at: origin,
            origin,
            cdr,
            big,
        };
        let stamp = header(&mut c)?;
        self.first_stamp_ns.get_or_insert(stamp);
        let height = c.u32("height")?;
        let width = c.u32("width")?;
        if self.geometry.is_none() {
            self.geometry = geometry(width, height);
        }
        match self.kind {
            EventMsgType::DvsEventArray if !cdr => {
                let n = c.u32("events")? as usize;
                let body = c.take(n.checked_mul(13).ok_or("event count overflows")?, "events")?;
                super::bulk::reserve(&mut out.events, n);
                for (i, e) in body.chunks_exact(13).enumerate() {
                    let x = u16::from_le_bytes([e[0], e[1]]);
                    let y = u16::from_le_bytes([e[2], e[3]]);
                    let sec = u32::from_le_bytes([e[4], e[5], e[6], e[7]]) as i64;
                    let nsec = u32::from_le_bytes([e[8], e[9], e[10], e[11]]) as i64;
                    if nsec >= 1_000_000_000 {
                        return Err(format!("event {i}: ts.nsec {nsec} is not below 1e9"));
                    }
                    let on = match e[12] {
                        0 => false,
                        1 => true,
                        p => return Err(format!("event {i}: polarity byte {p} is not 0 or 1")),
                    };
                    out.events.push(Event::new(
                        sec * 1_000_000 + nsec / 1000,
                        x,
                        y,
                        Polarity::from_on(on),
                    ));
                }
            }
            EventMsgType::DvsEventArray => {
                let n = c.u32("events")? as usize;
                // An aligned event takes 13 bytes at least: a count the rest cannot hold is
                // refused before anything is reserved for it.
                if n > (msg.len() - c.at) / 13 {
                    return Err(format!(
                        "{n} events declared but only {} bytes follow",
                        msg.len() - c.at
                    ));
                }
                super::bulk::reserve(&mut out.events, n);
                let mut i = 0;
                // Once an event's x falls 2 bytes past a 4-byte boundary, every event is 16
                // bytes (x, y, 2 of padding, sec, nanosec, polarity, 1 of padding; the last
                // without its padding): little-endian messages take that stride directly.
                while i < n && !big && (c.at - c.origin + 1) & !1 & 3 != 2 {
                    i += 1;
                    self.cdr_event(&mut c, i - 1, out)?;
                }
                if i < n && !big {
                    // The padding that aligns x, then the rest of the events.
                    c.take((c.at - c.origin) & 1, "events")?;
                    let body = c.take((n - i) * 16 - 1, "events")?;
                    for (k, e) in body.chunks(16).enumerate() {
                        let nsec = u32::from_le_bytes([e[10], e[11], e[12], e[13]]);
                        if nsec >= 1_000_000_000 {
                            return Err(format!(
                                "event {}: ts.nanosec {nsec} is not below 1e9",
                                i + k
                            ));
                        }
                        let sec = i32::from_le_bytes([e[6], e[7], e[8], e[9]]) as i64;
                        let on = match e[14] {
                            0 => false,
                            1 => true,
                            p => {
                                return Err(format!(
                                    "event {}: polarity: bool byte {p} is not 0 or 1",
                                    i + k
                                ));
                            }
                        };
                        out.events.push(Event::new(
                            sec * 1_000_000 + nsec as i64 / 1000,
                            u16::from_le_bytes([e[0], e[1]]),
                            u16::from_le_bytes([e[2], e[3]]),
                            Polarity::from_on(on),
                        ));
                    }
                    i = n;
                }
                for i in i..n {
                    self.cdr_event(&mut c, i, out)?;
                }
            }
            EventMsgType::EventPacket => {
                c.u64("seq")?;
                let time_base = c.u64("time_base")?;
                let encoding = c.string("encoding")?;
                let big = c.u8("is_bigendian")?;
                let events = c.bytes("events")?;
                let (e0, s0) = (out.events.len(), out.specials.len());
                self.decode_packet(encoding, big != 0, time_base, events, out)?;
                if self.packet_time == PacketTime::Ros {
                    let mono = matches!(encoding, b"mono" | b"trigger");
                    self.shift_to_ros_time(stamp, mono.then_some(time_base), e0, s0, out);
                }
            }
        }
        // CDR may pad the end to a multiple of 4.
        let slack = if cdr { 3 } else { 0 };
        if msg.len() - c.at > slack {
            return Err(format!(
                "{} bytes after the message's last field",
                msg.len() - c.at
            ));
        }
        Ok(())
    }

    /// Decodes CDR event `i` of a `dvs_msgs/msg/EventArray` field by field.
    fn cdr_event(&self, c: &mut Cur<'_>, i: usize, out: &mut EventBatch) -> Result<(), String> {
        let mut one = || -> Result<_, String> {
            let x = c.u16("x")?;
            let y = c.u16("y")?;
            let (sec, nsec) = c.time("ts")?;
            if nsec >= 1_000_000_000 {
                return Err(format!("ts.nanosec {nsec} is not below 1e9"));
            }
            Ok((x, y, sec, nsec, c.bool("polarity")?))
        };
        let (x, y, sec, nsec, on) = one().map_err(|e| format!("event {i}: {e}"))?;
        out.events.push(Event::new(
            sec * 1_000_000 + nsec as i64 / 1000,
            x,
            y,
            Polarity::from_on(on),
        ));
        Ok(())
    }

    /// Moves the events and specials a packet appended (from `e0` and `s0`) from sensor to
    /// ROS time. The drivers stamp a packet with the ROS time of its start: of `time_base` for
    /// mono and trigger packets (given), of the first event or trigger for EVT ones. The first
    /// packet's stamp anchors the sensor clock for the whole topic; later stamps are not used,
    /// as they carry the transport's jitter (pairs of packets 22 µs apart in stamp and 4 ms in
    /// sensor time on the shared evt3 bag) where the sensor's clock is exact. Drift between the
    /// two clocks over a long recording is not corrected.
    fn shift_to_ros_time(
        &mut self,
        stamp_ns: u64,
        time_base_ns: Option<u64>,
        e0: usize,
        s0: usize,
        out: &mut EventBatch,
    ) {
        if self.ros_offset_us.is_none() {
            let start_us = match time_base_ns {
                Some(base) => Some((base / 1000) as i64),
                None => match (out.events.get(e0), out.specials.get(s0)) {
                    (Some(e), Some(s)) => Some(e.t_us.min(s.t_us)),
                    (Some(e), None) => Some(e.t_us),
                    (None, Some(s)) => Some(s.t_us),
                    (None, None) => None,
                },
            };
            self.ros_offset_us = start_us.map(|t| (stamp_ns / 1000) as i64 - t);
        }
        let Some(shift) = self.ros_offset_us else {
            return;
        };
        for e in &mut out.events[e0..] {
            e.t_us += shift;
        }
        for s in &mut out.specials[s0..] {
            s.t_us += shift;
        }
    }

    fn decode_packet(
        &mut self,
        encoding: &[u8],
        big_endian: bool,
        time_base_ns: u64,
        events: &[u8],
        out: &mut EventBatch,
    ) -> Result<(), String> {
        let g = self.geometry;
        match encoding {
            b"evt3" => {
                if events.len() % 2 != 0 {
                    return Err(format!(
                        "evt3 payload of {} bytes is not whole words",
                        events.len()
                    ));
                }
                let d = self.evt3.get_or_insert_with(|| evt3::Decoder::new(g));
                d.decode(events, out, usize::MAX)
                    .map_err(|(at, r)| format!("events byte {at}: {r}"))?;
            }
            b"evt2" => {
                if events.len() % 4 != 0 {
                    return Err(format!(
                        "evt2 payload of {} bytes is not whole words",
                        events.len()
                    ));
                }
                let d = self.evt2.get_or_insert_with(|| evt2::Decoder::new(g));
                d.decode(events, out, usize::MAX)
                    .map_err(|(at, r)| format!("events byte {at}: {r}"))?;
            }
            b"mono" | b"trigger" => {
                if big_endian {
                    return Err("big-endian mono/trigger packets are not supported".into());
                }
                if events.len() % 8 != 0 {
                    return Err(format!(
                        "payload of {} bytes is not whole u64 words",
                        events.len()
                    ));
                }
                let mono = encoding == b"mono";
                for w in events.chunks_exact(8) {
                    let w = u64::from_le_bytes([w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]]);
                    let t_us = (time_base_ns.saturating_add(w & 0xFFFF_FFFF) / 1000) as i64;
                    let on = w >> 63 == 1;
                    if mono {
                        out.events.push(Event::new(
                            t_us,
                            ((w >> 32) & 0xFFFF) as u16,
                            ((w >> 48) & 0x7FFF) as u16,
                            Polarity::from_on(on),
                        ));
                    } else {
                        out.specials.push(SpecialEvent {
                            t_us,
                            kind: SpecialKind::Trigger {
                                source: if on { 1 } else { 2 },
                            },
                        });
                    }
                }
            }
            other => {
                return Err(format!(
                    "the EventPacket encoding '{}' is not supported (evt3, evt2, mono, trigger are)",
                    String::from_utf8_lossy(other)
                ));
            }
        }
        Ok(())
    }
}

/// Serialises a `dvs_msgs/EventArray` with `seq`, the stamp of the last event and the given
/// size, appending to `out`. Timestamps must be non-negative (ROS time is unsigned).
pub fn encode_event_array(
    seq: u32,
    geometry: Option<Geometry>,
    events: &[Event],
    out: &mut Vec<u8>,
) -> Result<(), (usize, String)> {
    let ros_time = |t_us: i64, i: usize| -> Result<(u32, u32), (usize, String)> {
        let sec = u32::try_from(t_us.div_euclid(1_000_000)).map_err(|_| {
            (
                i,
                format!("timestamp {t_us} us is outside ROS time (use --rebase for negative ones)"),
            )
        })?;
        Ok((sec, (t_us.rem_euclid(1_000_000) * 1000) as u32))
    };
    let stamp = ros_time(
        events.last().map_or(0, |e| e.t_us),
        events.len().saturating_sub(1),
    )?;
    out.extend_from_slice(&seq.to_le_bytes());
    out.extend_from_slice(&stamp.0.to_le_bytes());
    out.extend_from_slice(&stamp.1.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes()); // frame_id ""
    let g = geometry.unwrap_or(Geometry {
        width: 0,
        height: 0,
    });
    out.extend_from_slice(&(g.height as u32).to_le_bytes());
    out.extend_from_slice(&(g.width as u32).to_le_bytes());
    out.extend_from_slice(&(events.len() as u32).to_le_bytes());
    for (i, e) in events.iter().enumerate() {
        let (sec, nsec) = ros_time(e.t_us, i)?;
        out.extend_from_slice(&e.x.to_le_bytes());
        out.extend_from_slice(&e.y.to_le_bytes());
        out.extend_from_slice(&sec.to_le_bytes());
        out.extend_from_slice(&nsec.to_le_bytes());
        out.push(e.polarity as u8);
    }
    Ok(())
}

/// Serialises a ROS 2 `dvs_msgs/msg/EventArray` as little-endian CDR (encapsulation header
/// `00 01 00 00` included) with the stamp of the last event and the given size, appending to
/// `out`. A timestamp's seconds must fit `builtin_interfaces/Time`'s int32.
pub fn encode_event_array_cdr(
    geometry: Option<Geometry>,
    events: &[Event],
    out: &mut Vec<u8>,
) -> Result<(), (usize, String)> {
    let ros_time = |t_us: i64, i: usize| -> Result<(i32, u32), (usize, String)> {
        let sec = i32::try_from(t_us.div_euclid(1_000_000)).map_err(|_| {
            (
                i,
                format!("timestamp {t_us} us is outside ROS 2 time (int32 seconds)"),
            )
        })?;
        Ok((sec, (t_us.rem_euclid(1_000_000) * 1000) as u32))
    };
    let origin = out.len() + 4;
    let align = |out: &mut Vec<u8>, n: usize| {
        while (out.len() - origin) % n != 0 {
            out.push(0);
        }
    };
    out.extend_from_slice(&[0, 1, 0, 0]);
    let stamp = ros_time(
        events.last().map_or(0, |e| e.t_us),
        events.len().saturating_sub(1),
    )?;
    out.extend_from_slice(&stamp.0.to_le_bytes());
    out.extend_from_slice(&stamp.1.to_le_bytes());
    out.extend_from_slice(&1u32.to_le_bytes()); // frame_id "" (its NUL)
    out.push(0);
    align(out, 4);
    let g = geometry.unwrap_or(Geometry {
        width: 0,
        height: 0,
    });
    out.extend_from_slice(&(g.height as u32).to_le_bytes());
    out.extend_from_slice(&(g.width as u32).to_le_bytes());
    out.extend_from_slice(&(events.len() as u32).to_le_bytes());
    out.reserve(events.len() * 16);
    for (i, e) in events.iter().enumerate() {
        let (sec, nsec) = ros_time(e.t_us, i)?;
        align(out, 2);
        out.extend_from_slice(&e.x.to_le_bytes());
        out.extend_from_slice(&e.y.to_le_bytes());
        align(out, 4);
        out.extend_from_slice(&sec.to_le_bytes());
        out.extend_from_slice(&nsec.to_le_bytes());
        out.push(e.polarity as u8);
    }
    Ok(())
}

/// The stamp [`encode_event_array`] gives a message, ns.
pub fn stamp_ns(events: &[Event]) -> u64 {
    events.last().map_or(0, |e| e.t_us.max(0) as u64 * 1000)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn packet(encoding: &str, time_base: u64, events: &[u8]) -> Vec<u8> {
        let mut m = Vec::new();
        for v in [7u32, 10, 500, 0, 480, 640] {
            m.extend_from_slice(&v.to_le_bytes());
        }
        m.extend_from_slice(&3u64.to_le_bytes());
        m.extend_from_slice(&time_base.to_le_bytes());
        m.extend_from_slice(&(encoding.len() as u32).to_le_bytes());
        m.extend_from_slice(encoding.as_bytes());
        m.push(0);
        m.extend_from_slice(&(events.len() as u32).to_le_bytes());
        m.extend_from_slice(events);
        m
    }

    #[test]
    fn mono_and_trigger_use_time_base_plus_dt() {
        let w: u64 = 1 << 63 | 17 << 48 | 300 << 32 | 2500;
        let mut out = EventBatch::default();
        let mut d = MessageDecoder::new(EventMsgType::EventPacket);
        d.decode(&packet("mono", 1_000_000, &w.to_le_bytes()), &mut out)
            .expect("mono");
        assert_eq!(out.events, vec![Event::new(1002, 300, 17, Polarity::On)]);
        assert_eq!(
            d.geometry,
            Some(Geometry {
                width: 640,
                height: 480
            })
        );
        let t: u64 = 7000;
        d.decode(&packet("trigger", 2_000_000, &t.to_le_bytes()), &mut out)
            .expect("trigger");
        assert_eq!(
            out.specials,
            vec![SpecialEvent {
                t_us: 2007,
                kind: SpecialKind::Trigger { source: 2 }
            }]
        );
    }

    /// `--packet-time ros`: the first packet's header stamp (10 s + 500 ns in `packet`) is the
    /// ROS time of its start (its time base, for mono), and anchors the sensor clock for every
    /// later packet, whatever their stamps.
    #[test]
    fn ros_time_is_anchored_by_the_first_stamp() {
        let mono: u64 = 1 << 63 | 17 << 48 | 300 << 32 | 2500;
        // EVT 2.0: TIME_HIGH 1000 (64,000 us), CD_ON at +5 us (10, 20), CD_OFF at +9 us (11, 21).
        let evt2: Vec<u8> = [
            0x8u32 << 28 | 1000,
            0x1 << 28 | 5 << 22 | 10 << 11 | 20,
            9 << 22 | 11 << 11 | 21,
        ]
        .iter()
        .flat_map(|w| w.to_le_bytes())
        .collect();
        // The same stream in a packet whose stamp says nothing of its time.
        let mut late = packet("evt2", 0, &evt2[4..]);
        late[4..8].copy_from_slice(&99u32.to_le_bytes());
        for (time, first, want) in [
            (
                PacketTime::Sensor,
                "mono",
                vec![1002, 64_005, 64_009, 64_005, 64_009],
            ),
            (
                PacketTime::Ros,
                "mono",
                vec![10_000_002, 10_063_005, 10_063_009, 10_063_005, 10_063_009],
            ),
            (
                PacketTime::Ros,
                "evt2",
                vec![10_000_000, 10_000_004, 10_000_000, 10_000_004],
            ),
        ] {
            let mut out = EventBatch::default();
            let mut d = MessageDecoder::new(EventMsgType::EventPacket);
            d.packet_time = time;
            if first == "mono" {
                d.decode(&packet("mono", 1_000_000, &mono.to_le_bytes()), &mut out)
                    .expect("mono");
            }
            d.decode(&packet("evt2", 0, &evt2), &mut out).expect("evt2");
            d.decode(&late, &mut out).expect("evt2 again");
            let times: Vec<i64> = out.events.iter().map(|e| e.t_us).collect();
            assert_eq!(times, want, "{time:?} after {first}");
        }
    }

    #[test]
    fn unknown_encoding_is_named() {
        let mut out = EventBatch::default();
        let e = MessageDecoder::new(EventMsgType::EventPacket)
            .decode(&packet("libcaer_cmp", 0, &[]), &mut out)
            .expect_err("unsupported");
        assert!(e.contains("libcaer_cmp"), "{e}");
    }

    #[test]
    fn event_array_round_trips() {
        let events = vec![
            Event::new(1_500_000, 3, 4, Polarity::On),
            Event::new(2_000_001, 345, 259, Polarity::Off),
        ];
        let g = Some(Geometry {
            width: 346,
            height: 260,
        });
        let mut m = Vec::new();
        encode_event_array(0, g, &events, &mut m).expect("encodes");
        let mut out = EventBatch::default();
        let mut d = MessageDecoder::new(EventMsgType::DvsEventArray);
        d.decode(&m, &mut out).expect("decodes");
        assert_eq!(out.events, events);
        assert_eq!(d.geometry, g);
        assert_eq!(d.first_stamp_ns, Some(stamp_ns(&events)));
        let mut short = m.clone();
        short.pop();
        assert!(d.decode(&short, &mut out).is_err());
    }

    /// A ROS 2 `event_camera_msgs/msg/EventPacket` in little-endian CDR, written out by hand:
    /// frame_id "camera" makes height take 1 byte of padding, seq 4 and the events' count 2.
    const CDR_PACKET: [u8; 84] = [
        0x00, 0x01, 0x00, 0x00, // encapsulation: CDR little-endian
        0x0a, 0x00, 0x00, 0x00, // stamp.sec 10
        0xf4, 0x01, 0x00, 0x00, // stamp.nanosec 500
        0x07, 0x00, 0x00, 0x00, b'c', b'a', b'm', b'e', b'r', b'a', 0x00, // frame_id
        0x00, // padding to 4
        0xe0, 0x01, 0x00, 0x00, // height 480
        0x80, 0x02, 0x00, 0x00, // width 640
        0x00, 0x00, 0x00, 0x00, // padding to 8
        0x03, 0, 0, 0, 0, 0, 0, 0, // seq 3
        0x40, 0x42, 0x0f, 0, 0, 0, 0, 0, // time_base 1,000,000 ns
        0x05, 0x00, 0x00, 0x00, b'm', b'o', b'n', b'o', 0x00, // encoding "mono"
        0x00, // is_bigendian
        0x00, 0x00, // padding to 4
        0x10, 0x00, 0x00, 0x00, // 16 bytes of events
        // on, y 17, x 300, dt 2500: 0x8011_012c_0000_09c4
        0xc4, 0x09, 0x00, 0x00, 0x2c, 0x01, 0x11, 0x80,
        // off, y 5, x 7, dt 999,999: 0x0005_0007_000f_423f
        0x3f, 0x42, 0x0f, 0x00, 0x07, 0x00, 0x05, 0x00,
    ];

    /// A ROS 2 `dvs_msgs/msg/EventArray` in little-endian CDR, by hand: the second event's x
    /// is padded by 1 byte and its ts by 2.
    const CDR_ARRAY: [u8; 61] = [
        0x00, 0x01, 0x00, 0x00, // encapsulation
        0x02, 0x00, 0x00, 0x00, // stamp.sec 2
        0xe8, 0x03, 0x00, 0x00, // stamp.nanosec 1000
        0x01, 0x00, 0x00, 0x00, 0x00, // frame_id "" (its NUL)
        0x00, 0x00, 0x00, // padding to 4
        0x04, 0x01, 0x00, 0x00, // height 260
        0x5a, 0x01, 0x00, 0x00, // width 346
        0x02, 0x00, 0x00, 0x00, // 2 events
        0x03, 0x00, 0x04, 0x00, // x 3, y 4
        0x01, 0x00, 0x00, 0x00, 0x00, 0x65, 0xcd, 0x1d, // ts 1 s 500,000,000 ns
        0x01, // on
        0x00, // padding to 2
        0x59, 0x01, 0x03, 0x01, // x 345, y 259
        0x00, 0x00, // padding to 4
        0x02, 0x00, 0x00, 0x00, 0xe8, 0x03, 0x00, 0x00, // ts 2 s 1000 ns
        0x00, // off
    ];

    fn array_events() -> Vec<Event> {
        vec![
            Event::new(1_500_000, 3, 4, Polarity::On),
            Event::new(2_000_001, 345, 259, Polarity::Off),
        ]
    }

    #[test]
    fn hand_built_cdr_packet_decodes() {
        let mut out = EventBatch::default();
        let mut d = MessageDecoder::with_wire(EventMsgType::EventPacket, Wire::Cdr);
        d.decode(&CDR_PACKET, &mut out).expect("decodes");
        assert_eq!(
            out.events,
            vec![
                Event::new(1002, 300, 17, Polarity::On),
                Event::new(1999, 7, 5, Polarity::Off)
            ]
        );
        assert_eq!(
            d.geometry,
            Some(Geometry {
                width: 640,
                height: 480
            })
        );
        assert_eq!(d.first_stamp_ns, Some(10_000_000_500));
        // Every cut is an error, never a panic; so is a byte after the padding slack.
        for n in 0..CDR_PACKET.len() {
            let r = MessageDecoder::with_wire(EventMsgType::EventPacket, Wire::Cdr)
                .decode(&CDR_PACKET[..n], &mut EventBatch::default());
            assert!(r.is_err(), "cut at {n}");
        }
        let mut long = CDR_PACKET.to_vec();
        long.extend_from_slice(&[0; 4]);
        assert!(d.decode(&long, &mut out).is_err());
    }

    #[test]
    fn hand_built_cdr_array_decodes_in_both_byte_orders() {
        let mut out = EventBatch::default();
        let mut d = MessageDecoder::with_wire(EventMsgType::DvsEventArray, Wire::Cdr);
        d.decode(&CDR_ARRAY, &mut out).expect("decodes");
        assert_eq!(out.events, array_events());
        assert_eq!(
            d.geometry,
            Some(Geometry {
                width: 346,
                height: 260
            })
        );
        assert_eq!(d.first_stamp_ns, Some(2_000_001_000));
        // The same message big-endian (encapsulation 00 00), by hand.
        let be: [u8; 61] = [
            0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x03, 0xe8, 0x00, 0x00,
            0x00, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x04, 0x00, 0x00, 0x01, 0x5a,
            0x00, 0x00, 0x00, 0x02, 0x00, 0x03, 0x00, 0x04, 0x00, 0x00, 0x00, 0x01, 0x1d, 0xcd,
            0x65, 0x00, 0x01, 0x00, 0x01, 0x59, 0x01, 0x03, 0x00, 0x00, 0x00, 0x00, 0x00, 0x02,
            0x00, 0x00, 0x03, 0xe8, 0x00,
        ];
        let mut out = EventBatch::default();
        MessageDecoder::with_wire(EventMsgType::DvsEventArray, Wire::Cdr)
            .decode(&be, &mut out)
            .expect("big-endian decodes");
        assert_eq!(out.events, array_events());
        for n in 0..CDR_ARRAY.len() {
            let r = MessageDecoder::with_wire(EventMsgType::DvsEventArray, Wire::Cdr)
                .decode(&CDR_ARRAY[..n], &mut EventBatch::default());
            assert!(r.is_err(), "cut at {n}");
        }
    }

    #[test]
    fn cdr_encoder_writes_the_hand_built_bytes() {
        let g = Some(Geometry {
            width: 346,
            height: 260,
        });
        let mut m = vec![0xAA]; // appending: alignment counts from this message's own start
        encode_event_array_cdr(g, &array_events(), &mut m).expect("encodes");
        assert_eq!(&m[1..], &CDR_ARRAY[..]);
        let e = encode_event_array_cdr(
            g,
            &[Event::new(
                i64::from(i32::MAX) * 1_000_000 + 1_000_000,
                0,
                0,
                Polarity::On,
            )],
            &mut Vec::new(),
        )
        .expect_err("past int32 seconds");
        assert_eq!(e.0, 0);
    }

    #[test]
    fn cdr_refuses_other_encapsulations_by_name() {
        let mut m = CDR_ARRAY;
        m[1] = 0x07;
        let e = MessageDecoder::with_wire(EventMsgType::DvsEventArray, Wire::Cdr)
            .decode(&m, &mut EventBatch::default())
            .expect_err("XCDR2");
        assert!(e.contains("XCDR2"), "{e}");
        m[1] = 0x03;
        let e = MessageDecoder::with_wire(EventMsgType::DvsEventArray, Wire::Cdr)
            .decode(&m, &mut EventBatch::default())
            .expect_err("PL_CDR");
        assert!(e.contains("PL_CDR"), "{e}");
        let mut m = CDR_ARRAY;
        m[44] = 2; // the first event's polarity
        let e = MessageDecoder::with_wire(EventMsgType::DvsEventArray, Wire::Cdr)
            .decode(&m, &mut EventBatch::default())
            .expect_err("bool 2");
        assert!(e.contains("event 0"), "{e}");
        // The second event is read at the 16-byte stride: its checks hold there too.
        let mut m = CDR_ARRAY;
        m[60] = 2;
        let e = MessageDecoder::with_wire(EventMsgType::DvsEventArray, Wire::Cdr)
            .decode(&m, &mut EventBatch::default())
            .expect_err("bool 2");
        assert!(e.contains("event 1") && e.contains("bool byte 2"), "{e}");
        let mut m = CDR_ARRAY;
        m[56..60].copy_from_slice(&1_000_000_000u32.to_le_bytes());
        let e = MessageDecoder::with_wire(EventMsgType::DvsEventArray, Wire::Cdr)
            .decode(&m, &mut EventBatch::default())
            .expect_err("nanosec 1e9");
        assert!(e.contains("event 1") && e.contains("nanosec"), "{e}");
    }
}
