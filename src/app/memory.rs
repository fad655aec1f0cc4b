//! Process-wide memory tuning for the use cases: freed memory kept for reuse
//! ([`keep_freed_memory`]) and the heap's pages faulted in ahead of a stage that needs them, on a
//! core that would otherwise wait ([`prefault_heap`]).
//!
//! # Conventions
//! Sizes in bytes. Only glibc has these knobs; elsewhere the functions do nothing and say so.

#[cfg(all(target_os = "linux", target_env = "gnu"))]
extern "C" {
    /// glibc `mallopt(3)`: set a malloc parameter; 1 on success, 0 on error.
    fn mallopt(param: std::ffi::c_int, value: std::ffi::c_int) -> std::ffi::c_int;
}

/// `M_TRIM_THRESHOLD` and `M_MMAP_THRESHOLD` of glibc's `<malloc.h>`.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const M_TRIM_THRESHOLD: std::ffi::c_int = -1;
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const M_MMAP_THRESHOLD: std::ffi::c_int = -3;
/// Blocks up to this size come from the heap instead of their own `mmap`: glibc's largest
/// (`DEFAULT_MMAP_THRESHOLD_MAX`, 32 MiB on 64-bit), above a 1080p photo's buffers (6 MB RGB,
/// a frame's rectangle of linear RGBA).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const KEEP_IN_HEAP_BYTES: std::ffi::c_int = 32 << 20;
/// Free memory at a heap's top up to this size stays with the process instead of going back to
/// the kernel (glibc's default is 128 KiB, adjusted up to 64 MiB): a batch's next photo reuses
/// the same buffers without the kernel faulting in and zeroing fresh pages.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const KEEP_FREED_BYTES: std::ffi::c_int = 1 << 30;

/// Keep the memory a stage frees for the next one (glibc: no `mmap` per large buffer, no
/// trimming of the heaps), so that buffers are not page-faulted and zeroed anew: a 50-photo 1080p
/// batch took half as many page faults (476 k → 243 k) and 0.9 → 0.55 s of system time. Whether
/// it was set (only glibc has these parameters).
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only reads its two integer arguments and changes malloc's tuning.
        unsafe {
            mallopt(M_MMAP_THRESHOLD, KEEP_IN_HEAP_BYTES) == 1
                && mallopt(M_TRIM_THRESHOLD, KEEP_FREED_BYTES) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

/// Working set of the detector's first call, rounded up: on a 1920×1080 photo it faults in
/// 26–27 k pages (~105 MB: NanoDet's three-view strip and MoveNet's crops), where a second call on
/// the same photo faults ~1.6 k (docs/speed.md "The whole command against its floor", seventh pass).
pub const DETECTION_WORKING_SET_BYTES: usize = 128 << 20;
/// The blocks [`prefault_heap`] touches: under glibc's largest mmap threshold
/// (`KEEP_IN_HEAP_BYTES`), so that they come from the heap, where the next stage's blocks reuse
/// their pages.
const PREFAULT_BLOCK_BYTES: usize = 16 << 20;

/// Fault `bytes` of this thread's heap in and free them again, kept ([`keep_freed_memory`]), so
/// that a later stage on this thread allocates pages that are already there instead of having
/// the kernel zero and map them one fault at a time (~3 µs a 4 kB page on a 2-core VM). Worth
/// it only on a core that would otherwise wait: the single command does it while libtorch loads
/// (its `dlopen` holds the dynamic loader's lock, so nothing else runs beside it). Whether the
/// memory could be kept (glibc only; elsewhere nothing is touched).
pub fn prefault_heap(bytes: usize) -> bool {
    if !keep_freed_memory() {
        return false;
    }
    let blocks: Vec<Vec<u8>> = (0..bytes.div_ceil(PREFAULT_BLOCK_BYTES))
        .map(|_| vec![1u8; PREFAULT_BLOCK_BYTES])
        .collect();
    drop(blocks);
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Minor page faults of the calling thread so far (`/proc/thread-self/stat`, field 10).
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn thread_minor_faults() -> u64 {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap();
        // fields after the command name, which is in parentheses: state is field 3
        let rest = stat.rsplit(')').next().unwrap();
        rest.split_whitespace().nth(7).unwrap().parse().unwrap()
    }

    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    fn a_prefaulted_heap_serves_the_next_blocks_without_faults() {
        // on a thread of its own (its own arena, no other test's allocations in it)
        std::thread::spawn(|| {
            let touch = |n: usize| {
                let before = thread_minor_faults();
                let blocks: Vec<Vec<u8>> = (0..n).map(|_| vec![7u8; 8 << 20]).collect();
                let faults = thread_minor_faults() - before;
                drop(blocks);
                faults
            };
            assert!(prefault_heap(48 << 20));
            // 32 MiB of new blocks: 8192 pages had they come fresh from the kernel
            let faults = touch(4);
            assert!(
                faults < 1024,
                "{faults} page faults after the heap was faulted in"
            );
        })
        .join()
        .unwrap();
    }
}
