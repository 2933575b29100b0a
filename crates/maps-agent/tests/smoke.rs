//! The crate links libtorch and its test binaries find it without `LD_LIBRARY_PATH`.

#[test]
fn tiny_tensor_runs_on_libtorch() {
    let t = tch::Tensor::from_slice(&[1.0f32, 2.0, 3.0]);
    let s = (&t * 2.0).sum(tch::Kind::Float).double_value(&[]);
    assert_eq!(s, 12.0);
}

#[test]
fn cuda_backend_loads_when_the_full_stack_is_installed() {
    // With `python/install_torch.sh --cpu-only` the CUDA libraries are absent and loading fails
    // with the loader's message; with the full install it must load even without a GPU.
    let full = std::path::Path::new(maps_agent::device::TORCH_LIB_DIR)
        .join("../../nvidia/cublas")
        .exists();
    let loaded = maps_agent::device::load_cuda_backend();
    if full {
        loaded.clone().unwrap();
    }
    eprintln!(
        "cuda backend: {loaded:?}, gpu: {}",
        tch::Cuda::is_available()
    );
}
