//! Experiments: the [`Agent`] trait, run directories, metrics files, checkpoints and the
//! DreamerV2 training loop ([`train()`]) with resume by re-running the same command.
//!
//! Nothing here knows the neural-network framework: the agent is a trait object, so the loop
//! is tested with a fake agent in milliseconds.

pub mod agent;
pub mod checkpoint;
pub mod clock;
pub mod crc32c;
pub mod driver;
pub mod error;
pub mod eval;
pub mod metrics;
pub mod pool;
pub mod replay_log;
pub mod run_dir;
pub mod tensorboard;
pub mod time;
pub mod train;

pub use agent::{ActMode, Agent};
pub use error::ExperimentError;
pub use eval::{evaluate, ReturnStats};
pub use pool::{EnvFactory, EnvPool, SerialPool};
pub use run_dir::{Provenance, RunDir, RunStart};
pub use train::{train, MakeEnv, Phase, Progress, TrainHooks, TrainSummary};
