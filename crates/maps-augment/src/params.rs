//! Every augmentation's parameters, typed, with defaults, deserialisable from TOML tables keyed
//! by augmentation id (kebab-case keys as the ids; unknown keys are errors), as `maps augment
//! gallery --params '…'` takes them. Runs use the defaults: there is no `[augment]` section in
//! the run configuration yet.
//!
//! Augmentations without a field here have no parameters. Defaults marked **Decision** are
//! this project's where the thesis gives none; docs/augmentations.md lists them all.

use serde::{Deserialize, Serialize};

use crate::error::AugmentError;

/// `random-noop`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomNoopParams {
    /// Probability that a step's action is ignored (spec default 0.25).
    pub p: f64,
    /// The action executed instead; `None` = MiniGrid's `done` (6) for 7-action grids, ALE's
    /// NOOP (0) otherwise.
    pub noop_action: Option<usize>,
}

impl Default for RandomNoopParams {
    fn default() -> Self {
        RandomNoopParams {
            p: 0.25,
            noop_action: None,
        }
    }
}

/// `swap-actions`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SwapActionsParams {
    /// The actions whose meanings are permuted among themselves; `None` = all of them.
    /// (MiniGrid: `[0, 1, 2]` permutes only the moves.)
    pub actions: Option<Vec<usize>>,
}

/// `random-action`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomActionParams {
    /// Probability that a uniformly random action replaces the agent's (**Decision**: 0.25,
    /// like random-noop).
    pub p: f64,
}

impl Default for RandomActionParams {
    fn default() -> Self {
        RandomActionParams { p: 0.25 }
    }
}

/// `black-flicker`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BlackFlickerParams {
    /// Probability that a step's observation is blacked out (spec default 0.2).
    pub p: f64,
}

impl Default for BlackFlickerParams {
    fn default() -> Self {
        BlackFlickerParams { p: 0.2 }
    }
}

/// `occlusion`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OcclusionParams {
    /// Smallest rectangle side, as a fraction of the observation's side (**Decision**: 0.2).
    pub min_size: f64,
    /// Largest rectangle side, as a fraction (**Decision**: 0.5). 0 disables the occlusion.
    pub max_size: f64,
    /// Draw a new rectangle every step instead of once per sequence (**Decision**: false).
    pub every_step: bool,
}

impl Default for OcclusionParams {
    fn default() -> Self {
        OcclusionParams {
            min_size: 0.2,
            max_size: 0.5,
            every_step: false,
        }
    }
}

/// `floor-noise`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FloorNoiseParams {
    /// RGB: each channel of each pixel of an empty cell gets `+U[0, amplitude]`, drawn every
    /// step (**Decision**: 80). Symbolic: empty cells get a random colour code when > 0.
    pub amplitude: u8,
}

impl Default for FloorNoiseParams {
    fn default() -> Self {
        FloorNoiseParams { amplitude: 80 }
    }
}

/// `sprite-set`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpriteSetParams {
    /// Which alternative set (1 or 2); `None` draws one per sequence/episode.
    pub set: Option<u8>,
}

/// `color-jitter`: each factor is drawn once per sequence (**Decision**: torchvision's
/// customary strengths).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ColorJitterParams {
    /// Brightness factor drawn from `[1 − b, 1 + b]` (0.4).
    pub brightness: f64,
    /// Contrast factor drawn from `[1 − c, 1 + c]` (0.4).
    pub contrast: f64,
    /// Saturation factor drawn from `[1 − s, 1 + s]` (0.4).
    pub saturation: f64,
    /// Hue rotation drawn from `[−h, h]` turns (0.1).
    pub hue: f64,
}

impl Default for ColorJitterParams {
    fn default() -> Self {
        ColorJitterParams {
            brightness: 0.4,
            contrast: 0.4,
            saturation: 0.4,
            hue: 0.1,
        }
    }
}

/// `gaussian-noise`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GaussianNoiseParams {
    /// Standard deviation in pixel units of 0..255 (**Decision**: 8).
    pub sigma: f64,
}

impl Default for GaussianNoiseParams {
    fn default() -> Self {
        GaussianNoiseParams { sigma: 8.0 }
    }
}

/// Parameters of every augmentation (a TOML table keyed by augmentation id).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct AugmentParams {
    pub random_noop: RandomNoopParams,
    pub swap_actions: SwapActionsParams,
    pub random_action: RandomActionParams,
    pub black_flicker: BlackFlickerParams,
    pub occlusion: OcclusionParams,
    pub floor_noise: FloorNoiseParams,
    pub sprite_set: SpriteSetParams,
    pub color_jitter: ColorJitterParams,
    pub gaussian_noise: GaussianNoiseParams,
}

fn prob(aug: &'static str, param: &'static str, p: f64) -> Result<(), AugmentError> {
    if (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(AugmentError::BadParam {
            aug,
            param,
            value: p.to_string(),
            reason: "a probability must be in [0, 1]",
        })
    }
}

fn nonneg(aug: &'static str, param: &'static str, v: f64) -> Result<(), AugmentError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(AugmentError::BadParam {
            aug,
            param,
            value: v.to_string(),
            reason: "must be finite and >= 0",
        })
    }
}

impl AugmentParams {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), AugmentError> {
        prob("random-noop", "p", self.random_noop.p)?;
        prob("random-action", "p", self.random_action.p)?;
        prob("black-flicker", "p", self.black_flicker.p)?;
        prob("occlusion", "min_size", self.occlusion.min_size)?;
        prob("occlusion", "max_size", self.occlusion.max_size)?;
        if self.occlusion.min_size > self.occlusion.max_size && self.occlusion.max_size > 0.0 {
            return Err(AugmentError::BadParam {
                aug: "occlusion",
                param: "min_size",
                value: self.occlusion.min_size.to_string(),
                reason: "min_size must not exceed max_size",
            });
        }
        if let Some(s) = self.sprite_set.set {
            if !(1..=crate::sprites::ALT_SETS).contains(&s) {
                return Err(AugmentError::BadParam {
                    aug: "sprite-set",
                    param: "set",
                    value: s.to_string(),
                    reason: "there are two alternative sprite sets, 1 and 2",
                });
            }
        }
        nonneg("color-jitter", "brightness", self.color_jitter.brightness)?;
        nonneg("color-jitter", "contrast", self.color_jitter.contrast)?;
        nonneg("color-jitter", "saturation", self.color_jitter.saturation)?;
        nonneg("color-jitter", "hue", self.color_jitter.hue)?;
        nonneg("gaussian-noise", "sigma", self.gaussian_noise.sigma)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deserialises_kebab_case_tables_with_defaults() {
        let p: AugmentParams =
            toml::from_str("[random-noop]\np = 0.5\n[black-flicker]\np = 0.1\n").unwrap();
        assert_eq!(p.random_noop.p, 0.5);
        assert_eq!(p.random_noop.noop_action, None);
        assert_eq!(p.black_flicker.p, 0.1);
        assert_eq!(p.occlusion, OcclusionParams::default());
        assert!(p.validate().is_ok());
    }

    #[test]
    fn unknown_keys_and_bad_ranges_are_errors() {
        assert!(toml::from_str::<AugmentParams>("[random-noop]\nprob = 0.5\n").is_err());
        assert!(toml::from_str::<AugmentParams>("[no-such-aug]\n").is_err());
        let mut p = AugmentParams::default();
        p.black_flicker.p = 1.5;
        let e = p.validate().unwrap_err();
        assert!(e.to_string().contains("black-flicker.p"), "{e}");
    }

    #[test]
    fn defaults_are_the_documented_ones() {
        let p = AugmentParams::default();
        assert_eq!(
            (p.random_noop.p, p.black_flicker.p, p.random_action.p),
            (0.25, 0.2, 0.25)
        );
    }
}
