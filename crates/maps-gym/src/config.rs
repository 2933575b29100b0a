//! How Atari frames are preprocessed: the config section `[env.atari]`.
//!
//! The type, [`AtariConfig`], lives in maps-config with the rest of a run's configuration, so
//! that `--set env.atari.grayscale=true` works and `maps config show` prints it; it is
//! re-exported here for the bridge's users. This module checks it and writes it into a
//! worker's make request.

pub use maps_config::AtariConfig;

use crate::error::GymError;

/// Checks the values before any process is started.
///
/// maps-config refuses the same values when it resolves a run's configuration (naming the
/// key); this check covers configurations built in code.
pub fn validate(config: &AtariConfig) -> Result<(), GymError> {
    let fail = |detail: String| Err(GymError::InvalidConfig { detail });
    if config.frameskip == 0 {
        return fail("frameskip must be at least 1".into());
    }
    if !(0.0..=1.0).contains(&config.sticky) {
        return fail(format!(
            "sticky must be a probability in [0, 1], got {}",
            config.sticky
        ));
    }
    if config.size[0] == 0 || config.size[1] == 0 {
        return fail(format!("size must be positive, got {:?}", config.size));
    }
    Ok(())
}

/// Every field, under the names the worker's make request uses (docs/gym-bridge.md).
pub(crate) fn to_json(config: &AtariConfig) -> serde_json::Value {
    serde_json::to_value(config).expect("AtariConfig always serialises")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_thesis_settings() {
        let c = AtariConfig::default();
        assert_eq!(c.frameskip, 4);
        assert_eq!(c.sticky, 0.25);
        assert_eq!(c.noops, 30);
        assert_eq!(c.size, [64, 64]);
        assert!(!c.grayscale && c.full_action_space && !c.life_loss_terminal);
        assert_eq!(c.max_frames, 108_000);
        assert!(validate(&c).is_ok());
    }

    #[test]
    fn a_toml_section_overrides_only_what_it_names() {
        let c: AtariConfig = toml::from_str("grayscale = true\nsize = [84, 84]").unwrap();
        assert!(c.grayscale);
        assert_eq!(c.size, [84, 84]);
        assert_eq!(c.noops, 30);
    }

    #[test]
    fn unknown_keys_are_refused() {
        let e = toml::from_str::<AtariConfig>("frame_skip = 2").unwrap_err();
        assert!(e.to_string().contains("frame_skip"), "{e}");
    }

    #[test]
    fn the_make_request_names_every_field() {
        let json = to_json(&AtariConfig::default());
        let keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        for key in [
            "frameskip",
            "sticky",
            "noops",
            "size",
            "grayscale",
            "full_action_space",
            "life_loss_terminal",
            "max_frames",
        ] {
            assert!(keys.contains(&key), "{key} missing from {json}");
        }
        assert_eq!(json["size"], serde_json::json!([64, 64]));
    }

    #[test]
    fn bad_values_are_refused_with_the_value() {
        let c = AtariConfig {
            sticky: 1.5,
            ..AtariConfig::default()
        };
        let e = validate(&c).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("1.5"), "{msg}");
        assert!(maps_error::Diagnostic::hint(&e).is_some(), "{msg}");
        let c = AtariConfig {
            frameskip: 0,
            ..AtariConfig::default()
        };
        assert!(validate(&c).is_err());
        let c = AtariConfig {
            size: [0, 64],
            ..AtariConfig::default()
        };
        assert!(validate(&c).is_err());
    }
}
