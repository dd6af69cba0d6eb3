//! Software prefetch. A worker serving many subjects visits each subject's state once
//! per frame period, long enough for other work to push it out of the caches; asking
//! for the next subject's state while it computes the current one's lets those misses
//! overlap with the work instead of stalling it (`cargo bench --bench pipeline --
//! pipeline_subjects_cold`).

/// Bytes per cache line (x86-64).
const LINE: usize = 64;

/// Hints the CPU to bring `values`' cache lines into the L2 cache (not L1, which the
/// current subject's work is using). No effect on the values; none at all on other
/// architectures.
#[inline]
pub fn slice<T>(values: &[T]) {
    bytes(values.as_ptr().cast(), std::mem::size_of_val(values));
}

/// As [`slice`] for one value's own bytes (not what it points to).
#[inline]
pub fn value<T>(value: &T) {
    bytes((value as *const T).cast(), std::mem::size_of::<T>());
}

#[inline]
fn bytes(start: *const u8, len: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T1};
        let mut offset = 0;
        while offset < len {
            // SAFETY: a prefetch is a hint that never faults nor changes memory; the
            // address lies within the value.
            unsafe { _mm_prefetch::<_MM_HINT_T1>(start.wrapping_add(offset).cast()) };
            offset += LINE;
        }
        if len > 0 {
            // SAFETY: as above (the last byte, whose line the loop may have missed).
            unsafe { _mm_prefetch::<_MM_HINT_T1>(start.wrapping_add(len - 1).cast()) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (start, len);
}
