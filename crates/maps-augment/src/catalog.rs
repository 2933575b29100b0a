//! The catalog: every augmentation's stable id, kind and what it can be applied to.

use maps_env::ObsKind;

use crate::error::AugmentError;

/// The three classes of transferable features (thesis §4.1–4.3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    /// Changes how a state looks.
    Perceptual,
    /// Changes how actions act.
    Dynamical,
    /// Changes what things are, or hides them.
    Semantic,
}

impl Kind {
    /// `P`, `D` or `S`.
    pub fn letter(self) -> char {
        match self {
            Kind::Perceptual => 'P',
            Kind::Dynamical => 'D',
            Kind::Semantic => 'S',
        }
    }
}

/// A family of augmentations ([`AugId::family`]): one change at different draw schedules.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Family {
    /// The outer walls' colour: `exterior-color-swap` (once per sequence) and
    /// `exterior-noisy-color-swap` (every step).
    Exterior,
    /// The permutation of object colours: `color-static` (once) and `color-every-step`.
    ObjectColors,
    /// An augmentation that is a family of its own.
    Only(AugId),
}

impl Family {
    /// The family's name in messages and docs: `exterior`, `object-colors`, or the id of a
    /// one-member family.
    pub fn name(self) -> &'static str {
        match self {
            Family::Exterior => "exterior",
            Family::ObjectColors => "object-colors",
            Family::Only(id) => id.name(),
        }
    }
}

/// Every augmentation of spec §4, by stable id.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum AugId {
    ColorStatic,
    ColorEveryStep,
    ExteriorColorSwap,
    ExteriorNoisyColorSwap,
    FloorNoise,
    HFlip,
    RandomNoop,
    SwapActions,
    RandomAction,
    BlackFlicker,
    Occlusion,
    SpriteSwap,
    SpriteSet,
    Invert,
    ChannelShuffle,
    ColorJitter,
    GaussianNoise,
}

/// What an augmentation is applied to: an observation layout and whether the grid world's
/// auxiliary record (`maps_env::grid_aux`) comes with it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Target {
    pub kind: ObsKind,
    /// Steps carry a `GridAux` record (MicroGrid, MacroGrid); false for Atari and other images.
    pub grid_aux: bool,
}

impl Target {
    /// Short description for messages: "symbolic grid", "grid RGB", "image (rgb)".
    pub fn describe(self) -> String {
        match (self.kind, self.grid_aux) {
            (ObsKind::Symbolic, true) => "symbolic grid view with grid aux".into(),
            (ObsKind::Symbolic, false) => "symbolic grid view without grid aux".into(),
            (k, true) => format!("grid {} frame with grid aux", k.name()),
            (k, false) => format!("{} image without grid aux", k.name()),
        }
    }
}

impl AugId {
    /// Every augmentation, in catalog order.
    pub const ALL: [AugId; 17] = [
        AugId::ColorStatic,
        AugId::ColorEveryStep,
        AugId::ExteriorColorSwap,
        AugId::ExteriorNoisyColorSwap,
        AugId::FloorNoise,
        AugId::HFlip,
        AugId::RandomNoop,
        AugId::SwapActions,
        AugId::RandomAction,
        AugId::BlackFlicker,
        AugId::Occlusion,
        AugId::SpriteSwap,
        AugId::SpriteSet,
        AugId::Invert,
        AugId::ChannelShuffle,
        AugId::ColorJitter,
        AugId::GaussianNoise,
    ];

    /// The stable id used in task ids, configs and metrics.
    pub fn name(self) -> &'static str {
        match self {
            AugId::ColorStatic => "color-static",
            AugId::ColorEveryStep => "color-every-step",
            AugId::ExteriorColorSwap => "exterior-color-swap",
            AugId::ExteriorNoisyColorSwap => "exterior-noisy-color-swap",
            AugId::FloorNoise => "floor-noise",
            AugId::HFlip => "hflip",
            AugId::RandomNoop => "random-noop",
            AugId::SwapActions => "swap-actions",
            AugId::RandomAction => "random-action",
            AugId::BlackFlicker => "black-flicker",
            AugId::Occlusion => "occlusion",
            AugId::SpriteSwap => "sprite-swap",
            AugId::SpriteSet => "sprite-set",
            AugId::Invert => "invert",
            AugId::ChannelShuffle => "channel-shuffle",
            AugId::ColorJitter => "color-jitter",
            AugId::GaussianNoise => "gaussian-noise",
        }
    }

    pub fn kind(self) -> Kind {
        match self {
            AugId::RandomNoop | AugId::SwapActions | AugId::RandomAction => Kind::Dynamical,
            AugId::BlackFlicker | AugId::Occlusion | AugId::SpriteSwap | AugId::SpriteSet => {
                Kind::Semantic
            }
            _ => Kind::Perceptual,
        }
    }

    /// One line on what it does (for `maps augment list` and docs).
    pub fn summary(self) -> &'static str {
        match self {
            AugId::ColorStatic => {
                "a fixed random permutation of the object colours for the sequence/episode"
            }
            AugId::ColorEveryStep => "a fresh random permutation of the object colours every step",
            AugId::ExteriorColorSwap => "the outer walls take one random non-grey colour",
            AugId::ExteriorNoisyColorSwap => {
                "the outer walls take a random non-grey colour drawn anew every step"
            }
            AugId::FloorNoise => "per-step random noise on empty cells",
            AugId::HFlip => "horizontal mirror of the observation",
            AugId::RandomNoop => {
                "with probability p the action is ignored (sequence form: inserts a repeated frame)"
            }
            AugId::SwapActions => "a fixed random permutation of the action meanings",
            AugId::RandomAction => {
                "with probability p a uniformly random action is executed instead"
            }
            AugId::BlackFlicker => {
                "with probability p the whole observation is blacked out for the step"
            }
            AugId::Occlusion => "a random rectangle of the image (or of view cells) is blacked out",
            AugId::SpriteSwap => {
                "the sprites of agent, key and door are permuted; mechanics unchanged"
            }
            AugId::SpriteSet => "a different sprite set for the agent, key, door and goal",
            AugId::Invert => "image colour inversion",
            AugId::ChannelShuffle => "a random permutation of the RGB channels",
            AugId::ColorJitter => "random brightness, contrast, saturation and hue",
            AugId::GaussianNoise => "additive per-pixel noise, drawn anew every step",
        }
    }

    /// True for augmentations whose observation change is drawn anew every step (from the
    /// per-sequence seed); false when parameters hold for the whole sequence.
    pub fn per_step(self) -> bool {
        matches!(
            self,
            AugId::ColorEveryStep
                | AugId::ExteriorNoisyColorSwap
                | AugId::FloorNoise
                | AugId::RandomNoop
                | AugId::RandomAction
                | AugId::BlackFlicker
                | AugId::GaussianNoise
        )
    }

    /// True for the augmentations designed for arbitrary images (thesis Fig. B.3, Atari):
    /// groups leave them out on grid worlds, where they can still be named explicitly.
    pub fn image_family(self) -> bool {
        matches!(
            self,
            AugId::Invert | AugId::ChannelShuffle | AugId::ColorJitter | AugId::GaussianNoise
        )
    }

    /// Whether the groups (`P`, `D`, `S`, `P+D+S`, …) draw this augmentation on `target`;
    /// it can always be named by id. Left out of groups:
    ///
    /// - on grid worlds, the image family (thesis Fig. B.3 used it on Atari only);
    /// - on grid worlds, `black-flicker`: a downstream task of the thesis (§5.1), not one of its
    ///   pre-training augmentations (App. B.1 lists image occlusion as the semantic one);
    /// - on symbolic grid views (MicroGrid), `sprite-swap` and `sprite-set`: the thesis uses
    ///   sprite augmentations "only in MacroGrid" (§5.1, App. B.1), whose rendered frames draw
    ///   sprites; a symbolic view has object codes, not sprites.
    ///
    /// So MicroGrid's `S` group is `occlusion` alone and MacroGrid's is `occlusion`,
    /// `sprite-swap` and `sprite-set` (spec §4).
    pub fn in_groups(self, target: Target) -> bool {
        match self {
            _ if self.image_family() => !target.grid_aux,
            AugId::BlackFlicker => !target.grid_aux,
            AugId::SpriteSwap | AugId::SpriteSet => target.kind != ObsKind::Symbolic,
            _ => true,
        }
    }

    /// The augmentation's family: the augmentations that make the same change to the same
    /// part of the observation (or to the actions) and differ only in how often it is drawn —
    /// once per sequence or every step. `holdout` removes a named augmentation's whole family
    /// (spec §5), so that pre-training never sees the downstream change under another draw
    /// schedule. docs/augmentations.md gives each family and why the near neighbours
    /// (colour permutations and exterior walls, random no-op and random action, occlusion and
    /// black flicker, sprite swap and sprite set) are kept apart.
    pub fn family(self) -> Family {
        match self {
            AugId::ExteriorColorSwap | AugId::ExteriorNoisyColorSwap => Family::Exterior,
            AugId::ColorStatic | AugId::ColorEveryStep => Family::ObjectColors,
            other => Family::Only(other),
        }
    }

    /// The members of this augmentation's family, in catalog order (itself included).
    #[cfg(test)]
    pub(crate) fn family_members(self) -> Vec<AugId> {
        AugId::ALL
            .iter()
            .copied()
            .filter(|a| a.family() == self.family())
            .collect()
    }

    /// True when the augmentation changes actions (the dynamical ones), false when it only
    /// changes observations.
    pub fn changes_actions(self) -> bool {
        self.kind() == Kind::Dynamical
    }

    /// Whether the augmentation needs the grid world's auxiliary record on `target`.
    pub fn needs_aux(self, target: Target) -> bool {
        match self {
            AugId::ExteriorColorSwap | AugId::ExteriorNoisyColorSwap => true,
            AugId::ColorStatic
            | AugId::ColorEveryStep
            | AugId::FloorNoise
            | AugId::SpriteSwap
            | AugId::SpriteSet => target.kind != ObsKind::Symbolic,
            _ => false,
        }
    }

    /// `Ok` when the augmentation can be applied to `target`, else why not.
    pub fn check(self, target: Target) -> Result<(), AugmentError> {
        let why = match self {
            AugId::HFlip
            | AugId::RandomNoop
            | AugId::SwapActions
            | AugId::RandomAction
            | AugId::BlackFlicker
            | AugId::Occlusion => None,
            AugId::Invert | AugId::ColorJitter | AugId::GaussianNoise => {
                (target.kind == ObsKind::Symbolic).then_some("it changes pixel values; symbolic codes are not pixels")
            }
            AugId::ChannelShuffle => (target.kind != ObsKind::Rgb).then_some("it needs three colour channels"),
            _ if self.needs_aux(target) && !target.grid_aux => {
                Some("it needs to know which cells hold which objects, and only grid worlds (microgrid, macrogrid) record that")
            }
            AugId::ColorStatic
            | AugId::ColorEveryStep
            | AugId::FloorNoise
            | AugId::SpriteSwap
            | AugId::SpriteSet
            | AugId::ExteriorColorSwap
            | AugId::ExteriorNoisyColorSwap => {
                (target.kind == ObsKind::Gray).then_some("grid worlds are not rendered in grayscale")
            }
        };
        match why {
            None => Ok(()),
            Some(reason) => Err(AugmentError::Unsupported {
                aug: self.name(),
                target: target.describe(),
                reason,
            }),
        }
    }

    /// The augmentation with this id; unknown ids get a "did you mean".
    pub fn parse(name: &str) -> Result<AugId, AugmentError> {
        AugId::ALL
            .iter()
            .copied()
            .find(|a| a.name() == name)
            .ok_or_else(|| AugmentError::UnknownAugmentation {
                name: name.to_string(),
                suggestion: maps_env::suggest::closest(name, AugId::ALL.iter().map(|a| a.name())),
                known: AugId::ALL.map(|a| a.name()).to_vec(),
            })
    }
}

impl std::fmt::Display for AugId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for AugId {
    type Err = AugmentError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        AugId::parse(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maps_error::Diagnostic;

    #[test]
    fn ids_are_unique_and_parse_back() {
        for a in AugId::ALL {
            assert_eq!(AugId::parse(a.name()).unwrap(), a);
        }
        let mut names: Vec<_> = AugId::ALL.iter().map(|a| a.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), AugId::ALL.len());
    }

    #[test]
    fn unknown_ids_suggest_the_closest() {
        let e = AugId::parse("exterior-noisy-colour-swap").unwrap_err();
        assert!(
            e.to_string()
                .contains("did you mean `exterior-noisy-color-swap`"),
            "{e}"
        );
        assert!(e
            .hint()
            .is_some_and(|h| h.starts_with("known augmentations: ")));
    }

    #[test]
    fn kinds_follow_the_spec_table() {
        let count = |k| AugId::ALL.iter().filter(|a| a.kind() == k).count();
        assert_eq!(
            (
                count(Kind::Perceptual),
                count(Kind::Dynamical),
                count(Kind::Semantic)
            ),
            (10, 3, 4)
        );
    }

    /// The families of docs/augmentations.md: the two exterior-wall recolourings, the two
    /// object-colour permutations, every other augmentation alone.
    #[test]
    fn families_pair_the_once_and_every_step_forms_of_one_change() {
        use AugId::*;
        assert_eq!(
            ExteriorNoisyColorSwap.family_members(),
            [ExteriorColorSwap, ExteriorNoisyColorSwap]
        );
        assert_eq!(ExteriorColorSwap.family(), Family::Exterior);
        assert_eq!(
            ColorEveryStep.family_members(),
            [ColorStatic, ColorEveryStep]
        );
        assert_eq!(ColorStatic.family().name(), "object-colors");
        assert_eq!(Family::Exterior.name(), "exterior");
        for alone in [
            FloorNoise,
            HFlip,
            RandomNoop,
            SwapActions,
            RandomAction,
            BlackFlicker,
            Occlusion,
            SpriteSwap,
            SpriteSet,
            Invert,
            ChannelShuffle,
            ColorJitter,
            GaussianNoise,
        ] {
            assert_eq!(alone.family_members(), [alone], "{alone}");
            assert_eq!(alone.family().name(), alone.name());
        }
    }

    /// Groups on MicroGrid (symbolic view), MacroGrid (rendered frames) and Atari-like images.
    #[test]
    fn groups_leave_out_what_the_thesis_does_not_pre_train_with() {
        let micro = Target {
            kind: ObsKind::Symbolic,
            grid_aux: true,
        };
        let macro_ = Target {
            kind: ObsKind::Rgb,
            grid_aux: true,
        };
        let atari = Target {
            kind: ObsKind::Rgb,
            grid_aux: false,
        };
        let out = |t: Target| -> Vec<AugId> {
            AugId::ALL.into_iter().filter(|a| !a.in_groups(t)).collect()
        };
        use AugId::*;
        assert_eq!(
            out(micro),
            [
                BlackFlicker,
                SpriteSwap,
                SpriteSet,
                Invert,
                ChannelShuffle,
                ColorJitter,
                GaussianNoise
            ]
        );
        assert_eq!(
            out(macro_),
            [
                BlackFlicker,
                Invert,
                ChannelShuffle,
                ColorJitter,
                GaussianNoise
            ]
        );
        assert_eq!(out(atari), [] as [AugId; 0]);
    }

    #[test]
    fn support_depends_on_target() {
        let atari = Target {
            kind: ObsKind::Rgb,
            grid_aux: false,
        };
        let macro_ = Target {
            kind: ObsKind::Rgb,
            grid_aux: true,
        };
        let micro = Target {
            kind: ObsKind::Symbolic,
            grid_aux: true,
        };
        assert!(AugId::SpriteSet.check(atari).is_err());
        assert!(AugId::SpriteSet.check(macro_).is_ok());
        assert!(AugId::Invert.check(micro).is_err());
        assert!(AugId::Invert.check(atari).is_ok());
        assert!(AugId::ColorStatic
            .check(Target {
                kind: ObsKind::Symbolic,
                grid_aux: false
            })
            .is_ok());
        assert!(AugId::ExteriorColorSwap
            .check(Target {
                kind: ObsKind::Symbolic,
                grid_aux: false
            })
            .is_err());
        assert!(AugId::ChannelShuffle
            .check(Target {
                kind: ObsKind::Gray,
                grid_aux: false
            })
            .is_err());
    }
}
