//! Embeds libtorch's `lib` directory as an rpath into the `maps` binary (and this package's
//! tests), so that it runs without `LD_LIBRARY_PATH`. maps-agent's build script reports the
//! directory through its `links` metadata.

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_MAPS_AGENT_TORCH_LIBTORCH_LIB");
    let lib = std::env::var("DEP_MAPS_AGENT_TORCH_LIBTORCH_LIB")
        .expect("maps-agent did not report libtorch's lib directory");
    println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    // As in maps-agent: a CPU-only torch install (python/install_torch.sh --cpu-only) leaves the
    // CUDA libraries that libtorch_cuda.so names absent; they are only loaded on a GPU.
    println!("cargo:rustc-link-arg=-Wl,--allow-shlib-undefined");
}
