//! Experiments: the [`Agent`] trait, run directories, metrics files, checkpoints, and the
//! phases — DreamerV2 training ([`train()`], also fine-tuning) and pre-training for transfer
//! ([`pretrain()`]: MAPS, naive, Reptile) — on one loop core ([`Session`]), each resumed by
//! re-running the same command.
//!
//! Nothing here knows the neural-network framework: the agent is a trait object, so the loop
//! is tested with a fake agent in milliseconds.

pub mod agent;
pub mod batches;
pub mod checkpoint;
pub mod clock;
pub mod component;
pub mod crc32c;
pub mod driver;
pub mod error;
pub mod eval;
pub mod lock;
mod meter;
pub mod metrics;
pub mod pool;
pub mod pretrain;
pub mod reconstruction;
pub mod replay_log;
pub mod run_dir;
pub mod session;
pub mod state;
pub mod sweep;
pub mod tensorboard;
pub mod time;
pub mod train;
pub mod transfer;

pub use agent::{ActMode, Agent, UpdateKind, UpdateReport};
pub use component::{LoadReport, Transferable};
pub use error::ExperimentError;
pub use eval::{evaluate, ReturnStats};
pub use pool::{EnvFactory, EnvPool, PoolError, SerialPool};
pub use pretrain::pretrain;
pub use run_dir::{Build, Provenance, RunDir, RunStart};
pub use session::{Hooks, Phase, Progress, Session, Summary, Unit};
pub use state::LoopState;
pub use train::train;
pub use transfer::{Fresh, Ready, Source, Start, Transfer, TransferError};
