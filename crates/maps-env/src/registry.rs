//! The one registry of native environment ids.
//!
//! Higher layers add composite ids on top of this one (augmented tasks such as
//! `microgrid+hflip`, Gymnasium tasks `gym:<id>`); this registry knows the native worlds only.

use maps_error::{Diagnostic, ExitClass};

use crate::doorkey::{DoorKey, DoorKeyConfig, GridObs};
use crate::env::Env;
use crate::suggest::closest;
use crate::wrappers::Checked;

/// One registered environment.
#[derive(Clone, Copy, Debug)]
pub struct EnvSpec {
    pub id: &'static str,
    pub description: &'static str,
    /// DoorKey grid size (all native worlds are DoorKey variants today).
    size: usize,
    obs: GridObs,
}

impl EnvSpec {
    /// The episode step limit with the defaults: MiniGrid's `10 * size²`.
    pub fn max_steps(&self) -> usize {
        10 * self.size * self.size
    }
}

/// Every native id, in the order `maps envs list` shows them.
pub const SPECS: &[EnvSpec] = &[
    EnvSpec {
        id: "microgrid",
        description: "MicroGrid: DoorKey 5x5, symbolic 7x7x3 agent view (thesis MicroGrid)",
        size: 5,
        obs: GridObs::Symbolic,
    },
    EnvSpec {
        id: "macrogrid",
        description:
            "MacroGrid: DoorKey 8x8, full grid rendered RGB 64x64, highlight on (thesis MacroGrid)",
        size: 8,
        obs: GridObs::Rgb,
    },
    EnvSpec {
        id: "macrogrid-6x6",
        description: "MacroGrid on DoorKey 6x6: full grid rendered RGB 48x48, highlight on",
        size: 6,
        obs: GridObs::Rgb,
    },
    EnvSpec {
        id: "macrogrid-5x5",
        description: "MacroGrid on DoorKey 5x5: full grid rendered RGB 40x40, highlight on",
        size: 5,
        obs: GridObs::Rgb,
    },
    EnvSpec {
        id: "MiniGrid-DoorKey-5x5-v0",
        description: "MiniGrid DoorKey 5x5, symbolic 7x7x3 agent view",
        size: 5,
        obs: GridObs::Symbolic,
    },
    EnvSpec {
        id: "MiniGrid-DoorKey-6x6-v0",
        description: "MiniGrid DoorKey 6x6, symbolic 7x7x3 agent view",
        size: 6,
        obs: GridObs::Symbolic,
    },
    EnvSpec {
        id: "MiniGrid-DoorKey-8x8-v0",
        description: "MiniGrid DoorKey 8x8, symbolic 7x7x3 agent view",
        size: 8,
        obs: GridObs::Symbolic,
    },
    EnvSpec {
        id: "MiniGrid-DoorKey-16x16-v0",
        description: "MiniGrid DoorKey 16x16, symbolic 7x7x3 agent view",
        size: 16,
        obs: GridObs::Symbolic,
    },
];

/// Overrides of a registered environment's defaults.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EnvOptions {
    /// Which observation the environment returns (default: the id's).
    pub obs: Option<GridObs>,
    /// RGB tile size in pixels (default 8).
    pub tile_size: Option<usize>,
    /// Whether RGB renders highlight the agent's visible cells (default true).
    pub highlight: Option<bool>,
    /// Episode step limit (default MiniGrid's `10 * size²`).
    pub max_steps: Option<usize>,
}

/// Errors from [`make`].
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum RegistryError {
    #[error("unknown environment id `{id}`")]
    UnknownId {
        id: String,
        suggestion: Option<String>,
    },
    #[error("tile size {0} is invalid")]
    BadTileSize(usize),
    #[error("max_steps must be at least 1")]
    BadMaxSteps,
}

/// Every registry error is the caller's to fix (exit code 2).
impl Diagnostic for RegistryError {
    fn hint(&self) -> Option<String> {
        Some(match self {
            RegistryError::UnknownId { suggestion, .. } => hint_for(suggestion),
            RegistryError::BadTileSize(_) => {
                "use a tile size between 1 and 256 pixels, e.g. 8".into()
            }
            RegistryError::BadMaxSteps => "leave it unset to use MiniGrid's 10 * size^2".into(),
        })
    }

    fn exit_class(&self) -> ExitClass {
        ExitClass::Usage
    }
}

fn hint_for(suggestion: &Option<String>) -> String {
    let all = ids().join(", ");
    match suggestion {
        Some(s) => format!("did you mean `{s}`? Known ids: {all}"),
        None => format!("known ids: {all} (`maps envs list` describes them)"),
    }
}

/// All registered ids.
pub fn ids() -> Vec<&'static str> {
    SPECS.iter().map(|s| s.id).collect()
}

/// The spec registered under `id`.
pub fn spec(id: &str) -> Result<&'static EnvSpec, RegistryError> {
    SPECS
        .iter()
        .find(|s| s.id == id)
        .ok_or_else(|| RegistryError::UnknownId {
            id: id.to_string(),
            suggestion: closest(id, ids()).map(str::to_string),
        })
}

/// Builds the environment registered under `id`, seeded with `seed`, with its defaults.
pub fn make(id: &str, seed: u64) -> Result<Box<dyn Env>, RegistryError> {
    make_with(id, seed, EnvOptions::default())
}

/// Builds the environment registered under `id` with some defaults overridden.
pub fn make_with(id: &str, seed: u64, options: EnvOptions) -> Result<Box<dyn Env>, RegistryError> {
    let spec = spec(id)?;
    let tile_size = options.tile_size.unwrap_or(8);
    if tile_size == 0 || tile_size > 256 {
        return Err(RegistryError::BadTileSize(tile_size));
    }
    if options.max_steps == Some(0) {
        return Err(RegistryError::BadMaxSteps);
    }
    let config = DoorKeyConfig {
        size: spec.size,
        obs: options.obs.unwrap_or(spec.obs),
        max_steps: options.max_steps,
        tile_size,
        highlight: options.highlight.unwrap_or(true),
        agent_view_size: 7,
    };
    Ok(Box::new(Checked::new(
        DoorKey::new(config, seed).with_id(spec.id),
    )))
}
