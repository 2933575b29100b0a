//! DreamerV2 on libtorch (through `tch`): world model, actor-critic, optimizers, checkpoints
//! and component transfer. This is the only crate of the workspace that knows the
//! neural-network framework.

pub mod agent;
pub mod alloc;
pub mod behavior;
pub mod beliefs;
pub mod checkpoint;
pub mod device;
pub mod dist;
pub mod nets;
pub mod optim;
mod reconstruct;
pub mod rssm;
pub mod transfer;
pub mod world_model;
