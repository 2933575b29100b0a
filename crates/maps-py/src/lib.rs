//! The Python package `maps-rl` (import name `maps`, docs/python.md): the native environments
//! as Gymnasium environments (`maps.make`, ids also registered as `maps/DoorKey-5x5-v0` …), a
//! Gymnasium vector environment stepped here with the GIL released (`maps.make_vec`), and the
//! MAPS augmentations applied to numpy sequences by the batch builder's own step
//! (`maps.augment`).
//!
//! The crate is plain Rust — task ids as the CLI takes them ([`task`]), the vector env's
//! stepping and autoreset ([`vec_env`]), augmentations on given rows ([`augment`]) and the
//! errors with the Python exception each raises ([`error`]) — and its `python` feature adds the
//! pyo3 module `maps._native` over them (`python.rs`). Only maturin enables that feature
//! (`pyproject.toml`), so `cargo test --workspace` builds and tests this crate without
//! libpython. The Python side of the package is in `python/maps/`, its tests in `tests/`
//! (pytest). Nothing here re-implements an environment or an augmentation.

pub mod augment;
pub mod error;
pub mod task;
pub mod vec_env;

#[cfg(feature = "python")]
mod python;

/// The hash of the sources the module was built from (`scripts/setup.sh` sets it at build time
/// and rebuilds the wheel only when the sources' hash differs).
pub const SOURCE_HASH: Option<&str> = option_env!("MAPS_PY_SOURCE_HASH");
