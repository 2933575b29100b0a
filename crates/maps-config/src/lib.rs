//! Typed configuration of `maps` runs.
//!
//! A run's configuration is `configs/defaults.toml`, then presets merged on top from left to
//! right (`--preset macrogrid,cpu`), then `--set key.path=value` overrides, deserialised into
//! [`Config`]. The default file lists every key, so an unknown key anywhere is an error that
//! names the key, its section and the nearest known key. The config files are compiled into
//! the library, so the `maps` binary works from any directory.
//!
//! This crate knows nothing about environments or networks; it only reads text (and preset
//! files that a user names by path). The agent's components ([`Component`]) are config values
//! like the other enums here: `[finetune]` holds them typed.

mod component;
pub mod config;
pub mod diff;
pub mod error;
pub mod presets;
pub mod resolve;
mod suggest;

pub use component::{Component, UnknownComponent};
pub use config::{
    ActorAlignment, ActorGrad, AgentConfig, AtariConfig, BehaviorConfig, Config, DecoderConfig,
    Device, EncoderConfig, EncoderKind, EnvConfig, FinetuneConfig, HeadsConfig, LossConfig,
    OptimConfig, Precision, PretrainCollect, PretrainConfig, PretrainMethod, ReptileConfig,
    RewardTransform, RssmConfig, TrainConfig, WeightDecayKind,
};
pub use diff::{diff, Difference};
pub use error::ConfigError;
pub use presets::{preset_names, preset_text, DEFAULTS_TOML};
pub use resolve::{parse_config_toml, parse_set, resolve, resolve_over, to_toml_string};
