//! Sequence replay: steps stored compactly (observations as u8), fixed-length sequences
//! sampled for DreamerV2 and for the MAPS batch builder.
//!
//! This crate does no IO and knows no neural-network framework.

pub mod batch;
pub mod replay;
/// The seed and hash module lives at the bottom layer, in maps-env; replay users reach it here.
pub use maps_env::seed as rng;
pub mod sequence;
pub mod step;

pub use batch::SequenceBatch;
pub use replay::{Replay, ReplayConfig, ReplayError, StreamKey, TaskSampling, BLOCK_STEPS};
pub use rng::Rng;
pub use sequence::Sequence;
pub use step::StepRecord;
