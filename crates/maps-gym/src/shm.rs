//! Frames in shared memory: the worker writes them into a file both processes map, so that a
//! step's frame crosses no pipe (docs/gym-bridge.md, "transport").

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Where workers create their frame files: `/dev/shm` (memory) when it exists, else the temp
/// directory. Names are unique per process and call.
pub(crate) fn frame_file_path() -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let shm = Path::new("/dev/shm");
    let dir = if shm.is_dir() {
        shm.to_path_buf()
    } else {
        std::env::temp_dir()
    };
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    dir.join(format!(
        "maps-gym-{}-{}-{nanos:08x}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ))
}

#[cfg(not(unix))]
pub(crate) use fallback::SharedFrames;

#[cfg(unix)]
pub(crate) use mapped::SharedFrames;

#[cfg(unix)]
mod mapped {
    use std::io;
    use std::path::Path;

    /// A read-only mapping of a worker's two frame slots.
    ///
    /// Invariant (the protocol's): the worker writes a slot only between receiving a request and
    /// sending its reply, and this side reads slots only between receiving a reply and sending
    /// the next request. The pipe's write and read order the two, so reads never race writes.
    pub(crate) struct SharedFrames {
        ptr: *mut libc::c_void,
        len: usize,
        frame: usize,
    }

    // The mapping is plain memory owned by this value; moving it between threads is fine.
    unsafe impl Send for SharedFrames {}

    impl SharedFrames {
        /// Maps the file the worker created at `path` (two slots of `frame` bytes) and unlinks it,
        /// so that nothing is left behind however either process ends.
        pub fn open(path: &Path, frame: usize) -> io::Result<SharedFrames> {
            let file = std::fs::File::open(path);
            // Unlinked in every case: the mapping (or the error) no longer needs the name.
            let _ = std::fs::remove_file(path);
            let file = file?;
            let len = 2 * frame;
            let actual = file.metadata()?.len();
            if actual != len as u64 {
                return Err(io::Error::other(format!(
                    "frame file has {actual} bytes, expected {len}"
                )));
            }
            use std::os::fd::AsRawFd;
            // SAFETY: a fresh shared read-only mapping of a file of exactly `len` bytes; the
            // result is checked before use and unmapped in Drop.
            let ptr = unsafe {
                libc::mmap(
                    std::ptr::null_mut(),
                    len,
                    libc::PROT_READ,
                    libc::MAP_SHARED,
                    file.as_raw_fd(),
                    0,
                )
            };
            if ptr == libc::MAP_FAILED {
                return Err(io::Error::last_os_error());
            }
            Ok(SharedFrames { ptr, len, frame })
        }

        /// Slot `k` (0 or 1), valid until the next request is sent.
        pub fn slot(&self, k: usize) -> &[u8] {
            assert!(k < 2);
            // SAFETY: inside the mapping; see the type's invariant for why it is not written now.
            unsafe {
                std::slice::from_raw_parts((self.ptr as *const u8).add(k * self.frame), self.frame)
            }
        }
    }

    impl Drop for SharedFrames {
        fn drop(&mut self) {
            // SAFETY: `ptr` and `len` are the mapping made in `open`, unmapped once.
            unsafe {
                libc::munmap(self.ptr, self.len);
            }
        }
    }
}

#[cfg(not(unix))]
mod fallback {
    use std::io;
    use std::path::Path;

    /// Without mmap support frames always travel through the pipe.
    pub(crate) struct SharedFrames;

    impl SharedFrames {
        pub fn open(_path: &Path, _frame: usize) -> io::Result<SharedFrames> {
            Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "shared memory needs a Unix system",
            ))
        }

        pub fn slot(&self, _k: usize) -> &[u8] {
            unreachable!("never constructed")
        }
    }
}
