//! The crate links libtorch and its test binaries find it without `LD_LIBRARY_PATH`; the CUDA
//! backend loads exactly when its libraries are installed; a request for CUDA says whether a
//! GPU can be used, and on a machine without one `auto` falls back to the CPU.

use std::path::Path;

use maps_agent::device::{
    load_cuda_backend, select_device, DeviceError, DeviceRequest, TORCH_LIB_DIR,
};
use tch::{Device, Kind, Tensor};

#[test]
fn tiny_tensor_runs_on_libtorch() {
    let t = Tensor::from_slice(&[1.0f32, 2.0, 3.0]);
    let s = (&t * 2.0).sum(Kind::Float).double_value(&[]);
    assert_eq!(s, 12.0);
}

/// Whether the CUDA libraries of the PyPI wheel are installed beside torch: cuBLAS stands for
/// them (the full `python/install_torch.sh` has it, `--cpu-only` does not). Its folder depends
/// on the CUDA version: `nvidia/cublas/lib/` for CUDA 12 wheels, `nvidia/cu13/lib/` for CUDA
/// 13. `None` when there is no `nvidia/` beside torch at all (a libtorch that is not a PyPI
/// wheel), where nothing says what should load.
fn cuda_libraries_installed() -> Option<bool> {
    fn has_cublas(dir: &Path, depth: usize) -> bool {
        std::fs::read_dir(dir)
            .into_iter()
            .flatten()
            .flatten()
            .any(|entry| {
                let path = entry.path();
                entry
                    .file_name()
                    .to_string_lossy()
                    .starts_with("libcublas.so")
                    || (depth > 0 && path.is_dir() && has_cublas(&path, depth - 1))
            })
    }
    let nvidia = Path::new(TORCH_LIB_DIR).join("../../nvidia");
    nvidia.is_dir().then(|| has_cublas(&nvidia, 2))
}

#[test]
fn cuda_backend_loads_exactly_when_its_libraries_are_installed() {
    let loaded = load_cuda_backend();
    match cuda_libraries_installed() {
        Some(installed) => assert_eq!(
            loaded.is_ok(),
            installed,
            "CUDA libraries beside {TORCH_LIB_DIR}: {installed}; loading the backend: {loaded:?}"
        ),
        None => eprintln!(
            "not checked against the install: {TORCH_LIB_DIR} is not a PyPI torch (no nvidia/ \
             beside it); loading the backend: {loaded:?}"
        ),
    }
    if let Err(message) = &loaded {
        assert!(
            message.contains("libtorch_cuda.so"),
            "the loader's message names the library: {message}"
        );
    }
}

#[test]
fn a_cuda_request_says_whether_a_gpu_can_be_used() {
    let cuda = select_device(DeviceRequest::Cuda);
    let auto = select_device(DeviceRequest::Auto).expect("auto never fails");
    // Asked after the request, which has loaded the backend if it can be loaded.
    if tch::Cuda::is_available() {
        assert_eq!(cuda.expect("a GPU is there"), Device::Cuda(0));
        assert_eq!(auto, Device::Cuda(0));
        let t = Tensor::from_slice(&[1.0f32, 2.0, 3.0]).to_device(Device::Cuda(0));
        assert_eq!((&t * 2.0).sum(Kind::Float).double_value(&[]), 12.0);
        return;
    }
    eprintln!("no GPU can be used here: checking the CPU fall-back");
    let reason = match cuda {
        Err(DeviceError::CudaUnavailable { reason }) => reason,
        Ok(device) => panic!("a CUDA request without a GPU must fail, got {device:?}"),
    };
    match load_cuda_backend() {
        // The backend is there and says there is no GPU.
        Ok(()) => assert!(reason.contains("sees no GPU"), "{reason}"),
        // The backend is not: the reason is the loader's message.
        Err(message) => assert_eq!(reason, message),
    }
    assert_eq!(auto, Device::Cpu);
    assert_eq!(
        select_device(DeviceRequest::Cpu).expect("the CPU is always there"),
        Device::Cpu
    );
}
