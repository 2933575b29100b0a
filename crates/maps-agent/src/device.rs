//! Choosing the device, and loading libtorch's CUDA backend when a GPU can be used.
//!
//! The PyPI torch wheel is a CUDA build, but the linker (`--as-needed`) drops
//! `libtorch_cuda.so` from our binaries because no symbol of it is referenced directly. That is
//! what we want: a binary that loads with only `libtorch_cpu.so` and its two small CUDA runtime
//! libraries (`python/install_torch.sh --cpu-only`). When the configuration asks for CUDA (or
//! `auto`), we `dlopen` the CUDA backend at run time; its static initialisers register the CUDA
//! kernels with libtorch, after which `tch::Cuda::is_available()` tells the truth.

use std::ffi::CString;
use std::sync::OnceLock;

/// Which device the configuration asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeviceRequest {
    /// The first CUDA GPU when one can be used, else the CPU.
    Auto,
    Cpu,
    Cuda,
}

/// Errors choosing a device.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    #[error("device \"cuda\" was requested but no CUDA GPU can be used ({reason})")]
    CudaUnavailable { reason: String },
}

/// A device that is not there is the configuration's to change (exit code 2).
impl maps_error::Diagnostic for DeviceError {
    fn hint(&self) -> Option<String> {
        match self {
            DeviceError::CudaUnavailable { .. } => Some(
                "install the full torch stack with python/install_torch.sh (not --cpu-only) on a \
                 machine with an NVIDIA driver, or set agent.device = \"cpu\""
                    .into(),
            ),
        }
    }

    fn exit_class(&self) -> maps_error::ExitClass {
        maps_error::ExitClass::Usage
    }
}

/// libtorch's `lib` directory, as found at build time (see build.rs).
pub const TORCH_LIB_DIR: &str = env!("MAPS_TORCH_LIB_DIR");

/// The directory this process loaded `libtorch_cpu.so` from, read from `/proc/self/maps`.
///
/// It is [`TORCH_LIB_DIR`] unless the binary runs against another torch than the one it was
/// built with: a binary built here and carried to a GPU machine finds that machine's torch
/// through its rpath or `LD_LIBRARY_PATH` (scripts/build_gpu.sh, docs/gpu.md). The CUDA backend
/// must come from the same torch as the CPU library already loaded.
fn loaded_torch_lib_dir() -> Option<String> {
    let maps = std::fs::read_to_string("/proc/self/maps").ok()?;
    maps.lines().find_map(|line| {
        // The path is the last field; the fields before it hold no '/'.
        let path = &line[line.find('/')?..];
        path.strip_suffix("/libtorch_cpu.so").map(str::to_owned)
    })
}

/// Loads `libtorch_cuda.so` once per process, from the directory `libtorch_cpu.so` was loaded
/// from (else [`TORCH_LIB_DIR`]). `Err` carries the loader's message (typically a missing CUDA
/// library after a `--cpu-only` install).
pub fn load_cuda_backend() -> Result<(), String> {
    static LOADED: OnceLock<Result<(), String>> = OnceLock::new();
    LOADED
        .get_or_init(|| {
            let dir = loaded_torch_lib_dir().unwrap_or_else(|| TORCH_LIB_DIR.to_owned());
            let path = format!("{dir}/libtorch_cuda.so");
            let c_path = CString::new(path.clone()).map_err(|e| e.to_string())?;
            // SAFETY: dlopen with a valid NUL-terminated path; the handle is deliberately
            // never closed, the library stays loaded for the life of the process.
            let handle =
                unsafe { libc::dlopen(c_path.as_ptr(), libc::RTLD_NOW | libc::RTLD_GLOBAL) };
            if handle.is_null() {
                // SAFETY: dlerror returns a thread-local C string or null.
                let err = unsafe { libc::dlerror() };
                let msg = if err.is_null() {
                    "unknown dlopen error".to_owned()
                } else {
                    unsafe { std::ffi::CStr::from_ptr(err) }
                        .to_string_lossy()
                        .into_owned()
                };
                return Err(format!("cannot load {path}: {msg}"));
            }
            Ok(())
        })
        .clone()
}

/// Resolves a request to a concrete device.
pub fn select_device(request: DeviceRequest) -> Result<tch::Device, DeviceError> {
    match request {
        DeviceRequest::Cpu => Ok(tch::Device::Cpu),
        DeviceRequest::Auto => Ok(match cuda_status() {
            Ok(()) => tch::Device::Cuda(0),
            Err(_) => tch::Device::Cpu,
        }),
        DeviceRequest::Cuda => match cuda_status() {
            Ok(()) => Ok(tch::Device::Cuda(0)),
            Err(reason) => Err(DeviceError::CudaUnavailable { reason }),
        },
    }
}

fn cuda_status() -> Result<(), String> {
    load_cuda_backend()?;
    if tch::Cuda::is_available() {
        Ok(())
    } else {
        Err("libtorch's CUDA backend loaded, but it sees no GPU".to_owned())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn libtorch_is_found_where_it_was_loaded_from() {
        // Any tensor operation has loaded libtorch_cpu.so by now; with the normal build it is
        // the library found at build time.
        let _ = tch::Tensor::zeros([1], (tch::Kind::Float, tch::Device::Cpu));
        let dir = loaded_torch_lib_dir().expect("libtorch_cpu.so in /proc/self/maps");
        assert!(
            std::path::Path::new(&dir).join("libtorch_cpu.so").exists(),
            "{dir}"
        );
    }

    #[test]
    fn cpu_is_always_available_and_auto_never_fails() {
        assert_eq!(select_device(DeviceRequest::Cpu).unwrap(), tch::Device::Cpu);
        let auto = select_device(DeviceRequest::Auto).unwrap();
        assert_eq!(auto.is_cuda(), select_device(DeviceRequest::Cuda).is_ok());
    }
}
