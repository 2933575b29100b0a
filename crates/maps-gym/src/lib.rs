//! Bridge to Gymnasium environments, Atari through ale-py, for maps.
//!
//! Each environment runs in its own Python worker process (python/gym_worker.py, embedded in
//! this crate) that speaks a compact binary protocol over its stdin and stdout
//! (docs/gym-bridge.md): frames arrive as raw u8 bytes, never as per-step JSON. For ALE ids the
//! worker applies DreamerV2's Atari preprocessing ([`AtariConfig`], docs/atari.md) and this
//! side resizes the frames.
//!
//! - [`GymEnv`]: one environment, implementing [`maps_env::Env`]; task ids `gym:<id>`.
//! - [`VecEnv`]: `n` environments stepped concurrently, with auto-reset.
//! - [`task_group`]: the named Atari task sets (target, similar-single, similar-multi).
//!
//! The interpreter is `$MAPS_PYTHON` or `python3`; it needs `gymnasium` and, for `ALE/…`
//! ids, `ale-py` (python/requirements-atari.txt). Missing pieces are [`GymError`]s that say
//! what to install.

pub mod config;
pub mod error;
pub mod gym_env;
pub mod id;
pub mod protocol;
pub mod resize;
mod shm;
pub mod task;
pub mod vec_env;
mod worker;

pub use config::AtariConfig;
pub use error::GymError;
pub use gym_env::{GymEnv, Transport};
pub use id::TASK_PREFIX;
pub use resize::AreaResize;
pub use task::{gym_id, is_gym_task, make, task_group, TASK_GROUPS};
pub use vec_env::{env_seed, VecEnv, VecStep};
pub use worker::{list_ids, python_interpreter, WORKER_SCRIPT};
