//! One augmentation: its parameters, the per-sequence draw, and what it does to an
//! observation or an action. The environment-wrapper form ([`crate::AugmentedEnv`]) and the
//! sequence form ([`crate::apply_to_sequence`]) both call these, so one definition serves both.
//!
//! Randomness: a draw starts from one seed (per episode in the wrapper, per sequence in
//! replay). The sequence-level parameters come first from `Rng::new(seed)`, then a
//! `step_seed`; anything drawn per step at time `t` comes from `Rng::derive(step_seed, "obs"
//! or "act", t)`, so step `t` of a wrapped episode and step `t` of a sequence taken from that
//! episode's start see the same draws.

use maps_env::grid::Color;
use maps_env::grid_aux::GridAux;
use maps_env::{Action, Env, ObsKind};
use maps_replay::Rng;

use crate::catalog::{AugId, Target};
use crate::error::AugmentError;
use crate::image::{self, FracRect, Jitter};
use crate::params::AugmentParams;
use crate::sprites::{FrameSpec, Painter, Role, ALT_SETS};
use crate::{gridframe, symbolic};

/// What the augmentations need to know about a task.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TaskInfo {
    /// The task id, for messages.
    pub id: String,
    pub n_actions: usize,
    pub obs_shape: [usize; 3],
    pub target: Target,
}

impl TaskInfo {
    /// What `env` offers. Asks for one auxiliary record to learn whether it is a grid world.
    pub fn of_env(env: &dyn Env) -> TaskInfo {
        let space = env.observation_space();
        let grid_aux = env.aux().is_some_and(|a| GridAux::decode(&a).is_ok());
        TaskInfo {
            id: env.id().to_string(),
            n_actions: env.action_space().n,
            obs_shape: space.shape,
            target: Target {
                kind: space.kind,
                grid_aux,
            },
        }
    }

    /// The action an ignored step executes: MiniGrid's `done` (6) on 7-action grids, ALE's
    /// NOOP (0) otherwise, unless configured.
    pub fn noop_action(&self, params: &AugmentParams) -> Action {
        params
            .random_noop
            .noop_action
            .unwrap_or(if self.n_actions == 7 { 6 } else { 0 })
    }
}

/// An augmentation with its parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Augmentation {
    pub id: AugId,
    pub params: AugmentParams,
}

/// Parameters drawn once per sequence (or episode).
#[derive(Clone, Debug, PartialEq)]
pub enum Drawn {
    /// Nothing beyond the step seed.
    Nothing,
    /// Colour index `c` is shown as `perm[c]`.
    Colors([u8; 6]),
    /// One colour index.
    Color(u8),
    /// Executed action = `forward[agent action]`; relabelling uses `inverse`.
    Actions {
        forward: Vec<Action>,
        inverse: Vec<Action>,
    },
    Rect(FracRect),
    /// The cell of role `r` shows role `roles[r]` (agent, key, door order).
    Roles([Role; 3]),
    SpriteSet(u8),
    Channels([usize; 3]),
    Jitter(Jitter),
}

/// One augmentation's draw for one sequence or episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Draw {
    pub id: AugId,
    pub value: Drawn,
    /// Seeds everything drawn per step.
    pub step_seed: u64,
}

impl Draw {
    /// The generator of step `t`'s observation draws.
    pub fn obs_rng(&self, t: u64) -> Rng {
        Rng::derive(self.step_seed, "obs", t)
    }

    /// The generator of step `t`'s action draws.
    pub fn act_rng(&self, t: u64) -> Rng {
        Rng::derive(self.step_seed, "act", t)
    }
}

/// The five colours other than grey (the exterior walls' own colour).
const NON_GREY: [u8; 5] = [0, 1, 2, 3, 4];

fn colour_perm(rng: &mut Rng) -> [u8; 6] {
    let p = rng.non_identity_permutation(6);
    std::array::from_fn(|i| p[i] as u8)
}

impl Augmentation {
    pub fn new(id: AugId, params: &AugmentParams) -> Self {
        Augmentation {
            id,
            params: params.clone(),
        }
    }

    /// The augmentations of the catalog that fit `task` with `params`, in catalog order.
    pub fn fitting(task: &TaskInfo, params: &AugmentParams) -> Vec<Augmentation> {
        AugId::ALL
            .into_iter()
            .map(|id| Augmentation::new(id, params))
            .filter(|aug| aug.check(task).is_ok())
            .collect()
    }

    /// Checks that the augmentation fits the task (observation layout, aux, action set).
    pub fn check(&self, task: &TaskInfo) -> Result<(), AugmentError> {
        self.id.check(task.target)?;
        if self.id == AugId::SwapActions {
            if let Some(a) = self
                .params
                .swap_actions
                .actions
                .as_ref()
                .and_then(|s| s.iter().find(|&&a| a >= task.n_actions))
            {
                return Err(AugmentError::BadParam {
                    aug: "swap-actions",
                    param: "actions",
                    value: a.to_string(),
                    reason: "an action id is not in the task's action set",
                });
            }
        }
        if self.id == AugId::RandomNoop && task.noop_action(&self.params) >= task.n_actions {
            return Err(AugmentError::BadParam {
                aug: "random-noop",
                param: "noop_action",
                value: task.noop_action(&self.params).to_string(),
                reason: "the no-op action is not in the task's action set",
            });
        }
        Ok(())
    }

    /// Draws the sequence-level parameters from `seed`.
    pub fn draw(&self, seed: u64, task: &TaskInfo) -> Draw {
        let mut rng = Rng::new(seed);
        let p = &self.params;
        let value = match self.id {
            AugId::ColorStatic => Drawn::Colors(colour_perm(&mut rng)),
            AugId::ExteriorColorSwap => Drawn::Color(NON_GREY[rng.index(NON_GREY.len())]),
            AugId::SwapActions => {
                let n = task.n_actions;
                let subset: Vec<Action> = match &p.swap_actions.actions {
                    Some(s) => s.clone(),
                    None => (0..n).collect(),
                };
                let shuffled = rng.non_identity_permutation(subset.len());
                let mut forward: Vec<Action> = (0..n).collect();
                for (i, &a) in subset.iter().enumerate() {
                    forward[a] = subset[shuffled[i]];
                }
                let mut inverse = vec![0; n];
                for (a, &b) in forward.iter().enumerate() {
                    inverse[b] = a;
                }
                Drawn::Actions { forward, inverse }
            }
            AugId::Occlusion if !p.occlusion.every_step => Drawn::Rect(FracRect::draw(
                &mut rng,
                p.occlusion.min_size,
                p.occlusion.max_size,
            )),
            AugId::SpriteSwap => {
                let perm = rng.non_identity_permutation(3);
                let roles = [Role::Agent, Role::Key, Role::Door];
                Drawn::Roles(std::array::from_fn(|i| roles[perm[i]]))
            }
            AugId::SpriteSet => Drawn::SpriteSet(
                p.sprite_set
                    .set
                    .unwrap_or_else(|| 1 + rng.index(ALT_SETS as usize) as u8),
            ),
            AugId::ChannelShuffle => {
                let perm = rng.non_identity_permutation(3);
                Drawn::Channels([perm[0], perm[1], perm[2]])
            }
            AugId::ColorJitter => {
                let j = &p.color_jitter;
                let mut f = |s: f64| rng.uniform((1.0 - s).max(0.0), 1.0 + s) as f32;
                let (brightness, contrast, saturation) =
                    (f(j.brightness), f(j.contrast), f(j.saturation));
                let hue = rng.uniform(-j.hue, j.hue) as f32;
                Drawn::Jitter(Jitter {
                    brightness,
                    contrast,
                    saturation,
                    hue,
                })
            }
            _ => Drawn::Nothing,
        };
        Draw {
            id: self.id,
            value,
            step_seed: rng.next_u64(),
        }
    }

    /// True when this augmentation redraws the frame from the world (or reads its layout), so
    /// it must run before anything that moves pixels (see [`apply_obs_chain`]).
    fn world_stage(&self) -> bool {
        matches!(
            self.id,
            AugId::ColorStatic
                | AugId::ColorEveryStep
                | AugId::ExteriorColorSwap
                | AugId::ExteriorNoisyColorSwap
                | AugId::FloorNoise
                | AugId::SpriteSwap
                | AugId::SpriteSet
        )
    }

    /// The action the environment executes at step `t` when the agent chose `action`
    /// (wrapper form of the dynamical augmentations; the others return `action`).
    pub fn env_action(&self, draw: &Draw, t: u64, action: Action, task: &TaskInfo) -> Action {
        match (&self.id, &draw.value) {
            (AugId::RandomNoop, _) => {
                if draw.act_rng(t).chance(self.params.random_noop.p) {
                    task.noop_action(&self.params)
                } else {
                    action
                }
            }
            (AugId::SwapActions, Drawn::Actions { forward, .. }) => {
                forward.get(action).copied().unwrap_or(action)
            }
            (AugId::RandomAction, _) => {
                let mut rng = draw.act_rng(t);
                if rng.chance(self.params.random_action.p) {
                    rng.index(task.n_actions)
                } else {
                    action
                }
            }
            _ => action,
        }
    }
}

/// Reusable state for applying augmentations: the tile painter's cache and the noise table.
#[derive(Debug, Default)]
pub struct Workspace {
    pub painter: Painter,
    noise: Option<image::NoiseTable>,
}

impl Workspace {
    fn noise_table(&mut self, sigma: f64) -> &image::NoiseTable {
        if self.noise.as_ref().is_none_or(|t| t.sigma != sigma) {
            self.noise = Some(image::NoiseTable::new(sigma));
        }
        self.noise.as_ref().expect("just built")
    }
}

/// Applies the observation part of a chain of augmentations to the frame of step `t`.
///
/// Augmentations that redraw from the world (colours, exterior, floor noise, sprites) run
/// first and, on RGB frames, share one redraw; pixel transforms (flip, blackout, occlusion,
/// value changes) follow in chain order. `aux` is the step's grid record when the target has
/// one; it is required by the augmentations for which [`AugId::needs_aux`] says so.
///
/// # Shapes
/// `data`: one observation of `shape` (unchanged).
pub fn apply_obs_chain(
    chain: &[(&Augmentation, &Draw)],
    t: u64,
    kind: ObsKind,
    shape: [usize; 3],
    data: &mut [u8],
    aux: Option<&GridAux>,
    ws: &mut Workspace,
) -> Result<(), AugmentError> {
    let world: Vec<&(&Augmentation, &Draw)> =
        chain.iter().filter(|(a, _)| a.world_stage()).collect();
    if !world.is_empty() {
        if kind == ObsKind::Symbolic {
            for (aug, draw) in &world {
                symbolic_world(aug, draw, t, shape, data, aux)?;
            }
        } else {
            let first = world[0].0.id.name();
            let aux = aux.ok_or(AugmentError::MissingAux { aug: first })?;
            let mut spec = FrameSpec::of_aux(aux).ok_or(AugmentError::MissingAux { aug: first })?;
            let mut repaint = false;
            for (aug, draw) in &world {
                repaint |= edit_spec(aug, draw, t, &mut spec, aux);
            }
            if spec.frame_len() != data.len() {
                return Err(AugmentError::MissingAux { aug: first });
            }
            if repaint {
                ws.painter.paint(&spec, data);
            }
            for (aug, draw) in &world {
                if aug.id == AugId::FloorNoise {
                    gridframe::floor_noise(
                        &spec,
                        aug.params.floor_noise.amplitude,
                        &mut draw.obs_rng(t),
                        data,
                    );
                }
            }
        }
    }
    for (aug, draw) in chain.iter().filter(|(a, _)| !a.world_stage()) {
        pixel_stage(aug, draw, t, kind, shape, data, ws);
    }
    Ok(())
}

fn symbolic_world(
    aug: &Augmentation,
    draw: &Draw,
    t: u64,
    shape: [usize; 3],
    data: &mut [u8],
    aux: Option<&GridAux>,
) -> Result<(), AugmentError> {
    match (&aug.id, &draw.value) {
        (AugId::ColorStatic, Drawn::Colors(perm)) => symbolic::permute_colors(perm, data),
        (AugId::ColorEveryStep, _) => {
            symbolic::permute_colors(&colour_perm(&mut draw.obs_rng(t)), data)
        }
        (AugId::ExteriorColorSwap, Drawn::Color(c)) => {
            let aux = aux.ok_or(AugmentError::MissingAux { aug: aug.id.name() })?;
            symbolic::exterior_color(aux, shape, *c, data);
        }
        (AugId::ExteriorNoisyColorSwap, _) => {
            let aux = aux.ok_or(AugmentError::MissingAux { aug: aug.id.name() })?;
            let c = NON_GREY[draw.obs_rng(t).index(NON_GREY.len())];
            symbolic::exterior_color(aux, shape, c, data);
        }
        (AugId::FloorNoise, _) if aug.params.floor_noise.amplitude > 0 => {
            symbolic::floor_noise(&mut draw.obs_rng(t), data)
        }
        (AugId::SpriteSwap, Drawn::Roles(roles)) => symbolic::swap_roles(roles, data),
        (AugId::SpriteSet, Drawn::SpriteSet(set)) => symbolic::sprite_set(*set, data),
        _ => {}
    }
    Ok(())
}

/// Edits the frame spec; true when the frame must be redrawn.
fn edit_spec(aug: &Augmentation, draw: &Draw, t: u64, spec: &mut FrameSpec, aux: &GridAux) -> bool {
    let color = |i: u8| Color::from_index(i).unwrap_or(Color::Red);
    match (&aug.id, &draw.value) {
        (AugId::ColorStatic, Drawn::Colors(perm)) => gridframe::permute_colors(spec, perm),
        (AugId::ColorEveryStep, _) => {
            gridframe::permute_colors(spec, &colour_perm(&mut draw.obs_rng(t)))
        }
        (AugId::ExteriorColorSwap, Drawn::Color(c)) => {
            gridframe::exterior_color(spec, aux, color(*c))
        }
        (AugId::ExteriorNoisyColorSwap, _) => {
            let c = NON_GREY[draw.obs_rng(t).index(NON_GREY.len())];
            gridframe::exterior_color(spec, aux, color(c));
        }
        (AugId::SpriteSwap, Drawn::Roles(roles)) => gridframe::swap_roles(spec, roles),
        (AugId::SpriteSet, Drawn::SpriteSet(set)) => gridframe::sprite_set(spec, *set),
        _ => return false,
    }
    true
}

fn pixel_stage(
    aug: &Augmentation,
    draw: &Draw,
    t: u64,
    kind: ObsKind,
    shape: [usize; 3],
    data: &mut [u8],
    ws: &mut Workspace,
) {
    let p = &aug.params;
    match (&aug.id, &draw.value) {
        (AugId::HFlip, _) => image::hflip(kind, shape, data),
        (AugId::BlackFlicker, _) if draw.obs_rng(t).chance(p.black_flicker.p) => {
            image::blackout(data)
        }
        (AugId::Occlusion, Drawn::Rect(r)) => image::occlude(shape, *r, data),
        (AugId::Occlusion, _) => {
            let r = FracRect::draw(
                &mut draw.obs_rng(t),
                p.occlusion.min_size,
                p.occlusion.max_size,
            );
            image::occlude(shape, r, data);
        }
        (AugId::Invert, _) => image::invert(data),
        (AugId::ChannelShuffle, Drawn::Channels(perm)) => image::channel_shuffle(*perm, data),
        (AugId::ColorJitter, Drawn::Jitter(j)) => image::color_jitter(kind, *j, data),
        (AugId::GaussianNoise, _) => {
            let table = ws.noise_table(p.gaussian_noise.sigma);
            image::gaussian_noise(table, &mut draw.obs_rng(t), data)
        }
        _ => {}
    }
}
