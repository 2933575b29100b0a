//! Sequence replay: steps stored compactly (observations as u8), fixed-length sequences
//! sampled for DreamerV2 and for the MAPS batch builder.
//!
//! This crate does no IO and knows no neural-network framework.

pub mod batch;

pub use batch::SequenceBatch;
