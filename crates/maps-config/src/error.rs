//! Errors of configuration resolution; each says where the problem came from and how to fix it.

use std::path::PathBuf;

/// Where a piece of configuration came from, for error messages.
pub(crate) fn origin_of_set(arg: &str) -> String {
    format!("--set {arg}")
}

/// Everything that can go wrong while resolving a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A preset name that is neither built in nor a path to a TOML file.
    #[error("unknown preset `{name}`{}\nhint: the built-in presets are {}; a path to a .toml file works too", did_you_mean(.suggestion), .available.join(", "))]
    UnknownPreset {
        name: String,
        suggestion: Option<String>,
        available: Vec<String>,
    },

    /// A preset file named by path could not be read.
    #[error("cannot read preset file {}: {source}\nhint: check the path, or name a built-in preset", .path.display())]
    PresetFile {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// A file or a `--set` value is not valid TOML.
    #[error("{origin} is not valid TOML: {message}")]
    Parse { origin: String, message: String },

    /// A `--set` argument without `=` or without a key.
    #[error("bad override `--set {arg}`: {reason}\nhint: write --set section.key=value, e.g. --set train.steps=10000")]
    BadSet { arg: String, reason: String },

    /// A key that `configs/defaults.toml` does not have.
    #[error("unknown key `{key}` in {section} (from {origin}){}\nhint: `maps config show` lists every key; configs/defaults.toml explains them", did_you_mean(.suggestion))]
    UnknownKey {
        /// Full dotted path of the key.
        key: String,
        /// "section [train]" or "the top level".
        section: String,
        origin: String,
        suggestion: Option<String>,
    },

    /// A value of the wrong TOML type.
    #[error(
        "`{key}` expects {expected}, but {origin} gives {found}\nhint: the default is {key} = {example}"
    )]
    TypeMismatch {
        key: String,
        expected: String,
        found: String,
        origin: String,
        example: String,
    },

    /// A value of the right type that is not allowed (an unknown variant, a value out of range).
    #[error(
        "`{key}` {message}\nhint: configs/defaults.toml explains the key and its allowed values"
    )]
    InvalidValue { key: String, message: String },

    /// A stored configuration (a run directory's config.toml) that does not describe a run.
    #[error("{origin} is not a maps configuration: {message}\nhint: it should be a config.toml written by `maps train`")]
    NotAConfig { origin: String, message: String },
}

fn did_you_mean(suggestion: &Option<String>) -> String {
    match suggestion {
        Some(s) => format!("; did you mean `{s}`?"),
        None => String::new(),
    }
}
