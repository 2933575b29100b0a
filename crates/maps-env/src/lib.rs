//! Environments for maps: one Gymnasium-shaped [`Env`] interface, observation and action
//! spaces, wrappers, one registry of ids, and the native MiniGrid DoorKey worlds
//! (MicroGrid = 5×5 symbolic, MacroGrid = 8×8 RGB) that behave exactly like Farama `minigrid`.
//!
//! This crate does no IO and knows no neural-network framework.

pub mod conformance;
pub mod doorkey;
pub mod env;
pub mod fuzz;
pub mod grid;
pub mod grid_aux;
pub mod observation;
pub mod registry;
pub mod render;
pub mod rng;
pub mod seed;
pub mod space;
pub mod suggest;
pub mod wrappers;

pub use env::{Action, Env, EnvError, Step};
pub use grid::{Color, DoorState, Grid, Object};
pub use observation::{ObsKind, Observation};
pub use space::{ActionSpace, ObservationSpace};
