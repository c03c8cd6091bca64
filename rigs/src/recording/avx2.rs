//! What the AVX2 kernels of the readers (EVT 2.0, DAT, AEDAT 2.0) and of the stream
//! statistics share: the run-time check, and the store of four events assembled in lanes (in
//! the layout of an [`Event`] that `event.rs` asserts).
//!
//! Unsafe code, allowed here alone: the store writes through a raw pointer.
#![allow(unsafe_code)]

use std::arch::x86_64::*;

use crate::event::Event;

/// Whether this CPU runs the AVX2 kernels (cached by std after the first call).
#[inline]
pub(crate) fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

/// Stores four events at `dst`: 64-bit lane `i` of `t` is event `i`'s time, of `f` its
/// `x | y << 16 | polarity << 32` (the bytes after the time, padding zero).
///
/// # Safety
///
/// The processor has AVX2, and `dst` points to four writable event slots.
#[target_feature(enable = "avx2")]
#[inline]
pub(super) unsafe fn store_four(dst: *mut Event, t: __m256i, f: __m256i) {
    let e02 = _mm256_unpacklo_epi64(t, f);
    let e13 = _mm256_unpackhi_epi64(t, f);
    let o = dst.cast::<__m256i>();
    // SAFETY: the caller's: four slots of 16 bytes at `dst`.
    unsafe {
        _mm256_storeu_si256(o, _mm256_permute2x128_si256(e02, e13, 0x20));
        _mm256_storeu_si256(o.add(1), _mm256_permute2x128_si256(e02, e13, 0x31));
    }
}

/// `x | y << 16 | p << 32` per 64-bit lane: the bytes of an event after its time.
#[target_feature(enable = "avx2")]
#[inline]
pub(super) fn fields(x: __m256i, y: __m256i, p: __m256i) -> __m256i {
    _mm256_or_si256(
        _mm256_or_si256(x, _mm256_slli_epi64(y, 16)),
        _mm256_slli_epi64(p, 32),
    )
}

#[cfg(test)]
mod tests {
    /// The AVX2 kernels are what the EVT 2.0, DAT and AEDAT 2.0 readers run here, so their
    /// property tests check them against the plain loops; a processor without AVX2 fails this
    /// rather than letting those tests pass on the plain paths alone.
    #[test]
    fn the_avx2_kernels_are_exercised() {
        assert!(
            super::available(),
            "the EVT 2.0, DAT and AEDAT 2.0 kernel tests need a processor with AVX2"
        );
    }
}
