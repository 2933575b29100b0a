//! How Atari frames are preprocessed (the config section `[env.atari]`).

use serde::{Deserialize, Serialize};

use crate::error::GymError;

/// DreamerV2's Atari preprocessing (spec §3.2). The defaults are the thesis' settings.
///
/// For ids whose entry point is ale-py's `AtariEnv` (all `ALE/…` ids, and a user's own
/// subclass) every field applies. For other Gymnasium environments only `size` and
/// `grayscale` do (their frames are resized and converted), the others are the env's own
/// business. See docs/atari.md.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AtariConfig {
    /// Emulator frames per agent step (the action is repeated); the observation is the
    /// element-wise max of the last two of them.
    pub frameskip: usize,
    /// Probability that the emulator repeats the previous action instead of the new one,
    /// drawn on every emulator frame by ALE itself (Machado et al. 2018).
    pub sticky: f64,
    /// At reset, a uniform number in `1..=noops` of no-op frames is played (0 disables).
    pub noops: usize,
    /// Output frame `[height, width]`, reached by area averaging.
    pub size: [usize; 2],
    /// ALE's grayscale palette instead of RGB (observation kind `Gray` with one channel).
    pub grayscale: bool,
    /// All 18 joystick actions instead of the game's minimal set.
    pub full_action_space: bool,
    /// End the episode (as terminated) when a life is lost. DreamerV2 leaves this off.
    pub life_loss_terminal: bool,
    /// Truncate the episode after this many emulator frames (ALE's own counter, no-op starts
    /// included; 108,000 frames = 30 minutes = 27,000 agent steps). 0 disables the limit.
    pub max_frames: u64,
}

impl Default for AtariConfig {
    fn default() -> Self {
        AtariConfig {
            frameskip: 4,
            sticky: 0.25,
            noops: 30,
            size: [64, 64],
            // The thesis' port used RGB frames and the full action set.
            grayscale: false,
            full_action_space: true,
            life_loss_terminal: false,
            max_frames: 108_000,
        }
    }
}

impl AtariConfig {
    /// Checks the values before any process is started.
    pub fn validate(&self) -> Result<(), GymError> {
        let fail = |detail: String| Err(GymError::InvalidConfig { detail });
        if self.frameskip == 0 {
            return fail("frameskip must be at least 1".into());
        }
        if !(0.0..=1.0).contains(&self.sticky) {
            return fail(format!(
                "sticky must be a probability in [0, 1], got {}",
                self.sticky
            ));
        }
        if self.size[0] == 0 || self.size[1] == 0 {
            return fail(format!("size must be positive, got {:?}", self.size));
        }
        Ok(())
    }

    /// Every field, under the names the worker's make request uses (docs/gym-bridge.md).
    pub(crate) fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("AtariConfig always serialises")
    }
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
        assert!(c.validate().is_ok());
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
    fn bad_values_are_refused_with_the_value() {
        let c = AtariConfig {
            sticky: 1.5,
            ..AtariConfig::default()
        };
        let msg = c.validate().unwrap_err().to_string();
        assert!(msg.contains("1.5"), "{msg}");
        let c = AtariConfig {
            frameskip: 0,
            ..AtariConfig::default()
        };
        assert!(c.validate().is_err());
    }
}
