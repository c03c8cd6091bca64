//! The events of one decoded unit (a bag chunk, an MCAP record) handed out batch by batch,
//! shared by the ROS readers.

use crate::error::Result;
use crate::event::EventBatch;

/// A reader that decodes its file one unit at a time into a [`Pending`].
pub(crate) trait Units {
    /// The decoded unit's events waiting to be handed out.
    fn pending(&mut self) -> &mut Pending;
    /// Decodes the next unit into [`Units::pending`]; false at the end of the stream.
    fn refill(&mut self) -> Result<bool>;
}

/// [`crate::recording::EventReader::read_batch`] for a [`Units`] reader: fills `batch` with
/// up to [`EventBatch::DEFAULT_CAPACITY`] events, unit after unit.
pub(crate) fn read_batch(r: &mut impl Units, batch: &mut EventBatch) -> Result<bool> {
    batch.clear();
    let max = EventBatch::DEFAULT_CAPACITY;
    while batch.events.len() < max {
        if r.pending().is_drained() && !r.refill()? {
            break;
        }
        r.pending().drain_into(batch, max);
    }
    Ok(!batch.is_empty())
}

/// Decoded events waiting to be handed out, pixel events in order with the special events
/// merged in by timestamp.
#[derive(Default)]
pub(crate) struct Pending {
    /// The decoded events; readers decode into it after [`Pending::clear`].
    pub(crate) batch: EventBatch,
    at: usize,
    specials_at: usize,
}

impl Pending {
    /// Empties it for the next unit.
    pub(crate) fn clear(&mut self) {
        self.batch.clear();
        self.at = 0;
        self.specials_at = 0;
    }

    /// Whether every event has been handed out.
    pub(crate) fn is_drained(&self) -> bool {
        self.at >= self.batch.events.len() && self.specials_at >= self.batch.specials.len()
    }

    /// Moves pixel events into `out` until it holds `max`, and the special events up to the
    /// last pixel event moved (all of them once the pixel events are gone).
    pub(crate) fn drain_into(&mut self, out: &mut EventBatch, max: usize) {
        let events = &self.batch.events;
        let take = max
            .saturating_sub(out.events.len())
            .min(events.len() - self.at);
        let end = self.at + take;
        out.events.extend_from_slice(&events[self.at..end]);
        self.at = end;
        let until = if self.at >= events.len() {
            i64::MAX
        } else {
            events[self.at - 1].t_us
        };
        while let Some(s) = self.batch.specials.get(self.specials_at)
            && s.t_us <= until
        {
            out.specials.push(*s);
            self.specials_at += 1;
        }
    }
}
