//! Embeds libtorch's `lib` directory as an rpath into the `maps` binary (and this package's
//! tests), so that it runs without `LD_LIBRARY_PATH`. maps-agent's build script reports the
//! directory through its `links` metadata. Also records the commit the binary is built from
//! and whether its tracked files differ from it (`MAPS_GIT_COMMIT`, `MAPS_GIT_DIRTY`, empty
//! outside a git checkout), which every run's `run.json` names.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// The commit and the dirty flag, and the files whose change must run this script again: the
/// checkout's `HEAD`, the branch it points to, the index, and every tracked file.
fn source() -> (String, String) {
    let Some(commit) = git(&["rev-parse", "HEAD"]) else {
        return (String::new(), String::new());
    };
    let mut watch = vec!["HEAD".to_string(), "index".into(), "packed-refs".into()];
    if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
        watch.push(branch);
    }
    for name in watch {
        if let Some(path) = git(&["rev-parse", "--git-path", &name]) {
            println!("cargo:rerun-if-changed={path}");
        }
    }
    let top = git(&["rev-parse", "--show-toplevel"]).unwrap_or_default();
    for file in git(&["ls-files", "--full-name"])
        .unwrap_or_default()
        .lines()
    {
        println!("cargo:rerun-if-changed={top}/{file}");
    }
    let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
        .map(|s| (!s.is_empty()).to_string())
        .unwrap_or_default();
    (commit, dirty)
}

fn main() {
    let (commit, dirty) = source();
    println!("cargo:rustc-env=MAPS_GIT_COMMIT={commit}");
    println!("cargo:rustc-env=MAPS_GIT_DIRTY={dirty}");
    println!("cargo:rerun-if-env-changed=DEP_MAPS_AGENT_TORCH_LIBTORCH_LIB");
    let lib = std::env::var("DEP_MAPS_AGENT_TORCH_LIBTORCH_LIB")
        .expect("maps-agent did not report libtorch's lib directory");
    println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    // As in maps-agent: a CPU-only torch install (python/install_torch.sh --cpu-only) leaves the
    // CUDA libraries that libtorch_cuda.so names absent; they are only loaded on a GPU.
    println!("cargo:rustc-link-arg=-Wl,--allow-shlib-undefined");
}
