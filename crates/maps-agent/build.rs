//! Makes every binary that links libtorch find it without `LD_LIBRARY_PATH`.
//!
//! `torch-sys` tells its direct dependents where libtorch's `lib` directory is
//! (`DEP_TCH_LIBTORCH_LIB`, its `links` key is "tch"). We embed that directory as an rpath into this package's own
//! tests, benches and examples, export it at compile time (`MAPS_TORCH_LIB_DIR`, used to load
//! the CUDA backend at run time, see `device.rs`), and pass it on to crates that depend on us
//! through the `links` metadata (`DEP_MAPS_AGENT_TORCH_LIBTORCH_LIB`), because
//! `cargo:rustc-link-arg` never reaches a dependent's binaries by itself.

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    let lib = std::env::var("DEP_TCH_LIBTORCH_LIB")
        .expect("torch-sys did not report libtorch's lib directory");
    println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    // torch-sys links libtorch_cuda.so whenever the wheel has it. After
    // `install_torch.sh --cpu-only` its CUDA dependencies are absent and GNU ld would refuse the
    // link over their undefined symbols, although `--as-needed` drops libtorch_cuda from the
    // binary anyway (it is loaded at run time by device.rs when wanted).
    println!("cargo:rustc-link-arg=-Wl,--allow-shlib-undefined");
    println!("cargo:rustc-env=MAPS_TORCH_LIB_DIR={lib}");
    println!("cargo:libtorch_lib={lib}");
}
