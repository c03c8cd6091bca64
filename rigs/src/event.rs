//! Events and the batches that carry them.
//!
//! A pixel [`Event`] is a timestamp in microseconds, a pixel address in image coordinates
//! (origin top-left, x right, y down) and a [`Polarity`]. Everything else a sensor or a file
//! can say (a DVS128 sync pulse, a timestamp reset, an AEDAT 4 trigger) is a [`SpecialEvent`],
//! kept in its own list so that pixel consumers never have to filter it out.

/// The sign of a brightness change.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
#[repr(u8)]
pub enum Polarity {
    /// Brightness decreased.
    #[default]
    Off = 0,
    /// Brightness increased.
    On = 1,
}

impl Polarity {
    /// `On` for `true`, `Off` for `false`.
    #[inline]
    pub const fn from_on(on: bool) -> Self {
        if on { Polarity::On } else { Polarity::Off }
    }

    /// Whether this is `On`.
    #[inline]
    pub const fn is_on(self) -> bool {
        matches!(self, Polarity::On)
    }
}

/// One pixel event.
///
/// `#[repr(C)]` with natural alignment: 16 bytes, the timestamp first, so that four events share
/// a cache line and a field can be borrowed (unlike a packed layout).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[repr(C)]
pub struct Event {
    /// Timestamp in microseconds on the recording's clock.
    pub t_us: i64,
    /// Column, 0 at the left.
    pub x: u16,
    /// Row, 0 at the top.
    pub y: u16,
    /// Sign of the brightness change.
    pub polarity: Polarity,
}

// The AVX2 kernels (the readers' stores, the statistics' loads; `recording::avx2`) take an
// event as [t_us][x][y][polarity][3 bytes of padding].
const _: () = assert!(
    std::mem::size_of::<Event>() == 16
        && std::mem::offset_of!(Event, t_us) == 0
        && std::mem::offset_of!(Event, x) == 8
        && std::mem::offset_of!(Event, y) == 10
        && std::mem::offset_of!(Event, polarity) == 12
        && std::mem::size_of::<Polarity>() == 1
);

impl Event {
    /// An event at `t_us`, pixel `(x, y)`, with `polarity`.
    #[inline]
    pub const fn new(t_us: i64, x: u16, y: u16, polarity: Polarity) -> Self {
        Event {
            t_us,
            x,
            y,
            polarity,
        }
    }
}

/// What a [`SpecialEvent`] marks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SpecialKind {
    /// An edge on the DVS128's IN pin (sync input of a timestamp master).
    ExternalInput,
    /// The sensor's timestamp counter was reset; later timestamps restart near zero.
    TimestampReset,
    /// An AEDAT 4 trigger with its DV source code (0 timestamp reset, 1-3 external signal
    /// rising/falling/pulse, 4-5 external generator rising/falling, 6-9 frame/exposure
    /// begin/end).
    Trigger {
        /// The DV `TriggerSource` code.
        source: i8,
    },
}

/// A non-pixel event: a sync pulse, a timestamp reset or a trigger.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SpecialEvent {
    /// Timestamp in microseconds on the recording's clock.
    pub t_us: i64,
    /// What happened.
    pub kind: SpecialKind,
}

/// A reusable batch of events, the unit that readers fill and pipelines consume.
///
/// Layout: an array of [`Event`] structs (AoS) plus a separate, usually empty, list of
/// [`SpecialEvent`]s. Every consumer in evade (trackers, surfaces of active events, writers,
/// statistics) reads all four fields of each event together, so one 16-byte load per event beats
/// four parallel arrays; the layout also equals AEDAT 4's in-file event struct. A batch is
/// cleared and refilled in place: its vectors keep their capacity, so a steady stream allocates
/// nothing per event or per batch.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct EventBatch {
    /// Pixel events in stream order.
    pub events: Vec<Event>,
    /// Special events in stream order.
    pub specials: Vec<SpecialEvent>,
}

impl EventBatch {
    /// The number of pixel events a reader puts in one batch unless told otherwise.
    pub const DEFAULT_CAPACITY: usize = 1 << 16;

    /// An empty batch with room for `capacity` pixel events.
    pub fn with_capacity(capacity: usize) -> Self {
        EventBatch {
            events: Vec::with_capacity(capacity),
            specials: Vec::new(),
        }
    }

    /// Removes all events, keeping the allocations.
    #[inline]
    pub fn clear(&mut self) {
        self.events.clear();
        self.specials.clear();
    }

    /// Whether the batch holds no pixel and no special event.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.events.is_empty() && self.specials.is_empty()
    }

    /// The number of pixel events.
    #[inline]
    pub fn len(&self) -> usize {
        self.events.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn event_is_sixteen_bytes() {
        assert_eq!(std::mem::size_of::<Event>(), 16);
        assert_eq!(std::mem::align_of::<Event>(), 8);
    }

    #[test]
    fn clear_keeps_capacity() {
        let mut b = EventBatch::with_capacity(10);
        b.events.push(Event::new(1, 2, 3, Polarity::On));
        b.clear();
        assert!(b.is_empty());
        assert!(b.events.capacity() >= 10);
    }
}
