//! The ROS 1 event messages, decoded from their serialised bytes (little-endian; a string or
//! array is a u32 length then its elements; `time` is u32 sec, u32 nsec).
//!
//! - `dvs_msgs/EventArray` (rpg_dvs_ros; `prophesee_event_msgs/EventArray` has the same
//!   layout): `Header header, uint32 height, uint32 width, Event[] events` with
//!   `Event = uint16 x, uint16 y, time ts, bool polarity` (13 bytes). Each event carries its
//!   own ROS time, which becomes its timestamp.
//! - `event_camera_msgs/EventPacket` (metavision_driver, libcaer_driver): `Header header,
//!   uint32 height, uint32 width, uint64 seq, uint64 time_base, string encoding,
//!   bool is_bigendian, uint8[] events`. By encoding, as the ROS event-camera drivers define
//!   it: `evt3` and `evt2` are the camera's raw words (sensor time comes from decoding them,
//!   `time_base` is unused; the decoder state runs on from packet to packet); `mono` is one
//!   u64 per event (bit 63 polarity, bits 62..48 y, 47..32 x, 31..0 dt) and `trigger` one u64
//!   per edge (bit 63 rising, 31..0 dt), with sensor time `time_base + dt` in ns. The
//!   timestamps evade keeps are sensor time in µs, the clock the camera's events share.

use super::{Geometry, evt2, evt3};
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
    /// The type a bag connection's `type` names, if evade reads events from it.
    pub fn from_ros_type(t: &str) -> Option<Self> {
        match t {
            "dvs_msgs/EventArray" | "prophesee_event_msgs/EventArray" => {
                Some(EventMsgType::DvsEventArray)
            }
            "event_camera_msgs/EventPacket" => Some(EventMsgType::EventPacket),
            _ => None,
        }
    }
}

/// A little-endian cursor over one message; every read is bounds-checked.
struct Cur<'a> {
    b: &'a [u8],
    at: usize,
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
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let s = self.take(4, what)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn u64(&mut self, what: &str) -> Result<u64, String> {
        let s = self.take(8, what)?;
        Ok(u64::from_le_bytes([
            s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7],
        ]))
    }
    fn bytes(&mut self, what: &str) -> Result<&'a [u8], String> {
        let n = self.u32(what)? as usize;
        self.take(n, what)
    }
}

/// A message header's stamp, ns.
fn header(c: &mut Cur<'_>) -> Result<u64, String> {
    c.u32("header.seq")?;
    let sec = c.u32("header.stamp")? as u64;
    let nsec = c.u32("header.stamp")? as u64;
    c.bytes("header.frame_id")?;
    Ok(sec * 1_000_000_000 + nsec)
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
    evt3: Option<evt3::Decoder>,
    evt2: Option<evt2::Decoder>,
    /// The sensor size the first message gave.
    pub geometry: Option<Geometry>,
    /// Stamp of the first message's header, ns.
    pub first_stamp_ns: Option<u64>,
}

impl MessageDecoder {
    /// A decoder for messages of `kind`.
    pub fn new(kind: EventMsgType) -> Self {
        MessageDecoder {
            kind,
            evt3: None,
            evt2: None,
            geometry: None,
            first_stamp_ns: None,
        }
    }

    /// Appends the events of one message to `out`.
    pub fn decode(&mut self, msg: &[u8], out: &mut EventBatch) -> Result<(), String> {
        let mut c = Cur { b: msg, at: 0 };
        let stamp = header(&mut c)?;
        self.first_stamp_ns.get_or_insert(stamp);
        let height = c.u32("height")?;
        let width = c.u32("width")?;
        if self.geometry.is_none() {
            self.geometry = geometry(width, height);
        }
        match self.kind {
            EventMsgType::DvsEventArray => {
                let n = c.u32("events")? as usize;
                let body = c.take(n.checked_mul(13).ok_or("event count overflows")?, "events")?;
                out.events.reserve(n);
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
            EventMsgType::EventPacket => {
                c.u64("seq")?;
                let time_base = c.u64("time_base")?;
                let encoding = c.bytes("encoding")?;
                let big = c.take(1, "is_bigendian")?[0];
                let events = c.bytes("events")?;
                self.decode_packet(encoding, big != 0, time_base, events, out)?;
            }
        }
        if c.at != msg.len() {
            return Err(format!(
                "{} bytes after the message's last field",
                msg.len() - c.at
            ));
        }
        Ok(())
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
}
