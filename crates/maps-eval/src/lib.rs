//! Evaluation of runs from their directories alone (no agent, no tensors): readers of the
//! files the training loop writes, run discovery and grouping by (task, method, seed),
//! learning curves aligned across seeds, the Taylor & Stone transfer metrics, Student-t and
//! stratified-bootstrap intervals, rliable's aggregates (IQM, mean, median, optimality gap,
//! probability of improvement, performance profiles), pairwise P(A > B) per task, the training
//! settings of each method, and the report's tables and figures.
//! docs/report.md defines every number.

pub mod aggregate;
pub mod analysis;
pub mod bootstrap;
pub mod curve;
pub mod discover;
pub mod error;
pub mod pairwise;
pub mod plot;
pub mod report;
pub mod rng;
pub mod run;
pub mod scores;
pub mod settings;
pub mod stats;
pub mod transfer;

pub use analysis::{Analysis, AnalysisOptions, Thresholds};
pub use discover::{discover, Discovery, Groups};
pub use error::EvalError;
pub use run::Run;
