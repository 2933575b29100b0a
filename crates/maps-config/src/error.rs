//! Errors of configuration resolution; each says where the problem came from and how to fix it.

use std::path::PathBuf;

use maps_error::{Diagnostic, ExitClass};

/// Where a piece of configuration came from, for error messages.
pub(crate) fn origin_of_set(arg: &str) -> String {
    format!("--set {arg}")
}

/// Everything that can go wrong while resolving a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A preset name that is neither built in nor a path to a TOML file.
    #[error("unknown preset `{name}`{}", did_you_mean(.suggestion))]
    UnknownPreset {
        name: String,
        suggestion: Option<String>,
        available: Vec<String>,
    },

    /// A preset file named by path could not be read.
    #[error("cannot read preset file {}", .path.display())]
    PresetFile {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// A file or a `--set` value is not valid TOML.
    #[error("{origin} is not valid TOML: {message}")]
    Parse { origin: String, message: String },

    /// A `--set` argument without `=` or without a key.
    #[error("bad override `--set {arg}`: {reason}")]
    BadSet { arg: String, reason: String },

    /// A key that `configs/defaults.toml` does not have.
    #[error("unknown key `{key}` in {section} (from {origin}){}", did_you_mean(.suggestion))]
    UnknownKey {
        /// Full dotted path of the key.
        key: String,
        /// "section [train]" or "the top level".
        section: String,
        origin: String,
        suggestion: Option<String>,
    },

    /// A value of the wrong TOML type.
    #[error("`{key}` expects {expected}, but {origin} gives {found}")]
    TypeMismatch {
        key: String,
        expected: String,
        found: String,
        origin: String,
        example: String,
    },

    /// A value of the right type that is not allowed (an unknown variant, a value out of range).
    #[error("`{key}` {message}")]
    InvalidValue { key: String, message: String },

    /// A stored configuration (a run directory's config.toml) that does not describe a run.
    #[error("{origin} is not a maps configuration: {message}")]
    NotAConfig { origin: String, message: String },
}

/// Every configuration error is the user's to fix (exit code 2); a caller that reads a stored
/// configuration (a run directory's) decides for itself.
impl Diagnostic for ConfigError {
    fn hint(&self) -> Option<String> {
        match self {
            ConfigError::UnknownPreset { available, .. } => Some(format!(
                "the built-in presets are {}; a path to a .toml file works too",
                available.join(", ")
            )),
            ConfigError::PresetFile { .. } => {
                Some("check the path, or name a built-in preset".into())
            }
            ConfigError::Parse { .. } => None,
            ConfigError::BadSet { .. } => {
                Some("write --set section.key=value, e.g. --set train.steps=10000".into())
            }
            ConfigError::UnknownKey { .. } => Some(
                "`maps config show` lists every key; configs/defaults.toml explains them".into(),
            ),
            ConfigError::TypeMismatch { key, example, .. } => {
                Some(format!("the default is {key} = {example}"))
            }
            ConfigError::InvalidValue { .. } => {
                Some("configs/defaults.toml explains the key and its allowed values".into())
            }
            ConfigError::NotAConfig { .. } => {
                Some("it should be a config.toml written by `maps train`".into())
            }
        }
    }

    fn exit_class(&self) -> ExitClass {
        ExitClass::Usage
    }
}

fn did_you_mean(suggestion: &Option<String>) -> String {
    match suggestion {
        Some(s) => format!("; did you mean `{s}`?"),
        None => String::new(),
    }
}
