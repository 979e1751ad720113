//! Fetching memory ahead of its use, for the phases that visit thousands of
//! robots in turn.
//!
//! A large swarm's robot states (16 KiB each in the simulator, 160 MB at
//! 10 000 robots) are far more than any cache holds, and in a round of the
//! exchange each robot that hears a frame reads a dozen lines of its own
//! state (its link's peer table, its candidates) that were evicted since its
//! last turn. Walked in turn, each robot's misses follow one another; asked
//! for one robot ahead, they overlap with the work on the robot before. A
//! prefetch changes no value, only when memory arrives, so every output is
//! the same with it or without it.

/// The bytes of one cache line on the hosts this runs on (x86-64, Apple
/// and most Arm cores have 64 or a multiple of it).
const LINE_BYTES: usize = 64;

/// Asks for every cache line of each region (address, bytes) to be fetched
/// into the caches, without waiting for any. A no-op on hosts without the
/// instruction in stable Rust.
pub fn regions(regions: &[(*const u8, usize)]) {
    for &(start, bytes) in regions {
        region(start, bytes);
    }
}

/// [`regions`] for one region.
pub fn region(start: *const u8, bytes: usize) {
    for line in lines(start as usize, bytes) {
        line_at(line);
    }
}

/// The address of each cache line that the `bytes` from `start` lie on.
fn lines(start: usize, bytes: usize) -> impl Iterator<Item = usize> {
    let first = start & !(LINE_BYTES - 1);
    let last = start.saturating_add(bytes.saturating_sub(1)) & !(LINE_BYTES - 1);
    (first..=last)
        .step_by(LINE_BYTES)
        .take(if bytes == 0 { 0 } else { usize::MAX })
}

#[cfg(target_arch = "x86_64")]
fn line_at(address: usize) {
    use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
    // SAFETY: a prefetch is a hint that reads nothing a program can see and
    // never faults, whatever the address (Intel SDM, PREFETCHh); SSE, which
    // it needs, is in every x86-64 processor.
    unsafe { _mm_prefetch::<_MM_HINT_T0>(address as *const i8) }
}

#[cfg(not(target_arch = "x86_64"))]
fn line_at(_address: usize) {}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every line a region's bytes lie on is asked for, and no other: a
    /// region that straddles a boundary spans two lines, an aligned one its
    /// size over the line, and an empty one none.
    #[test]
    fn test_a_region_covers_the_lines_its_bytes_lie_on() {
        let of = |start, bytes| lines(start, bytes).collect::<Vec<_>>();
        assert_eq!(of(0, 64), [0]);
        assert_eq!(of(64, 1), [64]);
        assert_eq!(of(60, 8), [0, 64]);
        assert_eq!(of(127, 2), [64, 128]);
        assert_eq!(of(128, 512), (0..8).map(|k| 128 + 64 * k).collect::<Vec<_>>());
        assert_eq!(of(7, 0), Vec::<usize>::new());
        assert_eq!(of(usize::MAX, 1), [usize::MAX & !63]);
    }

    /// Asking touches nothing: any address, even null or the top of the
    /// address space, is only a hint.
    #[test]
    fn test_any_address_may_be_asked_for() {
        let data = [0u8; 300];
        region(data.as_ptr(), data.len());
        region(std::ptr::null(), 64);
        region(usize::MAX as *const u8, 1);
        regions(&[(data.as_ptr(), 0), (data.as_ptr().wrapping_add(200), 100)]);
        assert_eq!(data, [0u8; 300]);
    }
}
