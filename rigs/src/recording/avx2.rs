//! What the AVX2 kernels of the EVT 2.0 and DAT readers share: the run-time check, and the
//! in-memory layout of an [`Event`] that their stores write.

use crate::event::Event;

// The kernels' stores write an event as [t_us][x][y][polarity][3 bytes of padding].
const _: () = assert!(
    std::mem::size_of::<Event>() == 16
        && std::mem::offset_of!(Event, t_us) == 0
        && std::mem::offset_of!(Event, x) == 8
        && std::mem::offset_of!(Event, y) == 10
        && std::mem::offset_of!(Event, polarity) == 12
);

/// Whether this CPU runs the AVX2 kernels (cached by std after the first call).
#[inline]
pub(super) fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

#[cfg(test)]
mod tests {
    /// The AVX2 kernels are what the EVT 2.0 and DAT readers run here, so their property
    /// tests check them against the plain loops; a processor without AVX2 fails this rather
    /// than letting those tests pass on the plain paths alone.
    #[test]
    fn the_avx2_kernels_are_exercised() {
        assert!(
            super::available(),
            "the EVT 2.0 and DAT kernel tests need a processor with AVX2"
        );
    }
}
