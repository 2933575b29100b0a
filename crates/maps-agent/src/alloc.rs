//! Keeps freed tensor memory in the process instead of handing it back to the kernel.
//!
//! An update allocates and frees the same large tensors again and again (the imagined
//! features of a thesis-size MicroGrid update are ~220 MB). glibc serves blocks above its mmap
//! threshold with fresh `mmap`s, so every such tensor is page-faulted and zeroed by the kernel
//! anew: measured at ~12% of a CPU update. With mmap off and a high trim threshold the blocks
//! are reused from the heap; peak RSS stays the same (bench/README.md).

use std::sync::Once;

/// Sets glibc's `M_MMAP_MAX` to 0 and `M_TRIM_THRESHOLD` to its maximum (2 GiB), once per process.
/// `MAPS_KEEP_MALLOC=1` leaves glibc's defaults. A no-op on other C libraries.
pub fn keep_freed_memory() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("MAPS_KEEP_MALLOC").is_some_and(|v| v == "1") {
            return;
        }
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        // SAFETY: mallopt only changes allocator parameters; it is called before the agent
        // allocates its tensors and is safe to call at any time.
        unsafe {
            libc::mallopt(libc::M_MMAP_MAX, 0);
            libc::mallopt(libc::M_TRIM_THRESHOLD, libc::c_int::MAX);
        }
    });
}
