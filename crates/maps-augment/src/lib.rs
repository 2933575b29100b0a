//! The MAPS augmentation catalog (spec §4, thesis §4–5 and Appendix B).
//!
//! Every augmentation has a stable id and a kind — perceptual (P), dynamical (D) or semantic
//! (S) — and two forms built on one definition:
//!
//! - an **environment wrapper** ([`AugmentedEnv`], made from task ids like
//!   `microgrid+exterior-noisy-color-swap` by [`make_task`]) that defines a downstream task;
//! - a **sequence transform** ([`apply_to_sequence`]) applied to a replay sequence during
//!   pre-training, with parameters drawn once per sequence.
//!
//! [`AugmentationSet`] selects groups (`P`, `D`, `S`, `P+D`, `P+D+S`) or weighted mixes, and
//! [`MapsBatchBuilder`] builds MAPS training batches from them.
//!
//! This crate does no IO and knows no neural-network framework.

pub mod augmentation;
pub mod builder;
pub mod catalog;
pub mod error;
pub mod gallery;
pub mod gridframe;
pub mod image;
pub mod params;
pub mod picture;
pub mod seqform;
pub mod set;
pub mod sprites;
pub mod symbolic;
pub mod task;
pub mod wrapper;

pub use augmentation::{apply_obs_chain, Augmentation, Draw, Drawn, TaskInfo, Workspace};
pub use builder::{AugmentCounts, MapsBatchBuilder, Plan, IDENTITY};
pub use catalog::{AugId, Family, Kind, Target};
pub use error::AugmentError;
pub use params::AugmentParams;
pub use seqform::{apply_to_sequence, SequenceWorkspace};
pub use set::AugmentationSet;
pub use task::{augmented_ids, make_task, make_task_with, wrap_task, TaskError, TaskId};
pub use wrapper::AugmentedEnv;

/// The replay's generator, re-exported: augmentations draw from it too.
pub use maps_replay::Rng;
