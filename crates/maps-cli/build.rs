//! Embeds libtorch's `lib` directory as an rpath into the `maps` binary (and this package's
//! tests), so that it runs without `LD_LIBRARY_PATH`. maps-agent's build script reports the
//! directory through its `links` metadata.

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_MAPS_AGENT_TORCH_LIBTORCH_LIB");
    let lib = std::env::var("DEP_MAPS_AGENT_TORCH_LIBTORCH_LIB")
        .expect("maps-agent did not report libtorch's lib directory");
    println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
}
