//! DreamerV2 on libtorch (through `tch`): world model, actor-critic, optimizers, checkpoints
//! and component transfer. This is the only crate of the workspace that knows the
//! neural-network framework.

pub mod device;
