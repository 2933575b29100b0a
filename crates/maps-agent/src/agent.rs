//! `Dreamer`: the DreamerV2 agent — acting with one recurrent state per environment, one
//! training update of world model and actor-critic, checkpoints and component transfer.

use std::collections::HashMap;
use std::path::Path;

use maps_config::AgentConfig;
use maps_env::{Action, ActionSpace, ObsKind, Observation, ObservationSpace};
use maps_error::{Diagnostic, DynError, ExitClass};
use maps_experiment::reconstruction::Reconstruction;
use maps_experiment::{ActMode, Agent, UpdateKind, UpdateReport};
use maps_replay::SequenceBatch;
use tch::nn::VarStore;
use tch::{Kind, Tensor};

use crate::behavior::{ActorCritic, ImagNoise};
use crate::beliefs;
use crate::checkpoint::{self, CheckpointError, LoadReport, PARAM_PREFIX};
use crate::device::{select_device, DeviceError, DeviceRequest};
use crate::dist::{mode_onehot, sample_onehot};
use crate::nets::Compute;
use crate::optim::{Adam, AdamConfig};
use crate::rssm::State;
use crate::world_model::{
    ObsLayout, WorldModel, WorldModelBatch, WorldModelConfig, WorldModelLossConfig,
};

/// File of [`Agent::save`] inside its directory.
pub const CHECKPOINT_FILE: &str = "agent.safetensors";

/// Errors building an agent, and Reptile's interpolation without a snapshot.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error(transparent)]
    Device(#[from] DeviceError),
    #[error("agent.encoder.kind = \"conv\" needs image observations, but this task's are {kind} {shape:?}")]
    ConvNeedsImages {
        kind: &'static str,
        shape: [usize; 3],
    },
    #[error("the conv encoder and decoder need square images, got {shape:?}")]
    ImageSize { shape: [usize; 3] },
    #[error("the conv layers do not fit this task's {shape:?} images: {reason}")]
    ConvGeometry { shape: [usize; 3], reason: String },
    #[error("a discrete action space with at least one action is needed, got n = {n}")]
    NoActions { n: usize },
    /// [`Agent::interpolate`] before [`Agent::snapshot`].
    #[error("there is no snapshot to interpolate from")]
    NoSnapshot,
}

/// A configuration the agent cannot be built from is the user's to fix (exit code 2); an
/// interpolation without a snapshot is a bug of the loop that called it (exit code 1).
impl Diagnostic for AgentError {
    fn hint(&self) -> Option<String> {
        match self {
            AgentError::Device(e) => e.hint(),
            AgentError::ConvNeedsImages { .. } => Some(
                "use agent.encoder.kind = \"mlp\" (preset microgrid) for symbolic observations"
                    .into(),
            ),
            AgentError::ImageSize { .. } => {
                Some("resize observations to 64×64 (the macrogrid and atari presets do)".into())
            }
            AgentError::ConvGeometry { .. } => Some(
                "set agent.encoder.conv_kernels / conv_strides and agent.decoder.conv_kernels / \
                 conv_strides / conv_start_size for this image side (configs/defaults.toml \
                 documents them; the macrogrid and atari presets fit 64×64)"
                    .into(),
            ),
            AgentError::NoActions { .. } => None,
            AgentError::NoSnapshot => Some("snapshot() must come first".into()),
        }
    }

    fn exit_class(&self) -> ExitClass {
        match self {
            AgentError::NoSnapshot => ExitClass::Failure,
            _ => ExitClass::Usage,
        }
    }
}

/// Seed purposes: every random stream derives from (run seed, purpose, index).
const PURPOSE_INIT: u64 = 1;
const PURPOSE_TRAIN: u64 = 2;
const PURPOSE_ACT: u64 = 3;
pub(crate) const PURPOSE_RECONSTRUCT: u64 = 4;

/// Factor applied to symbolic observations before `x / 255 − 0.5` (spec §3.1 decision, as the
/// thesis code): MiniGrid's codes (objects ≤ 10, colours ≤ 5, states ≤ 3) become 0…250, so
/// the network input spans [−0.5, 0.48] instead of [−0.5, −0.46]. Without it the observation
/// is nearly constant and the decoder loss carries almost no signal.
pub const SYMBOLIC_SCALE: u8 = 25;

/// The bytes of symbolic observations multiplied by [`SYMBOLIC_SCALE`] (saturating).
pub(crate) fn scale_symbolic(bytes: &mut [u8]) {
    for b in bytes {
        *b = b.saturating_mul(SYMBOLIC_SCALE);
    }
}

/// (seed, purpose, index) mixed into a non-negative libtorch seed with SplitMix64's mix. The
/// agent's purposes are numbers (its streams predate the named ones, and keep their values).
pub(crate) fn derive_seed(seed: u64, purpose: u64, index: u64) -> i64 {
    use maps_env::seed::{mix64, GOLDEN};
    let z = seed
        .wrapping_add(purpose.wrapping_mul(GOLDEN))
        .wrapping_add(index.wrapping_mul(0xD1B5_4A32_D192_ED03));
    (mix64(z) >> 1) as i64
}

/// The recurrent state of one acting mode: one row per environment.
#[derive(Debug)]
struct ActState {
    latent: State,
    /// `[E, A]` one-hot previous actions.
    action: Tensor,
}

/// The DreamerV2 agent.
///
/// Parameters live in one `VarStore` under `world_model.…`, `actor.…`, `critic.…` and
/// `slow_critic.…`. Randomness: libtorch's generator is reseeded from
/// (seed, purpose, counter) before each initialisation, update and action, so that a run is
/// reproducible and a checkpoint only needs the counters.
#[derive(Debug)]
pub struct Dreamer {
    pub config: AgentConfig,
    pub device: tch::Device,
    pub vs: VarStore,
    pub world_model: WorldModel,
    pub actor_critic: ActorCritic,
    pub model_opt: Adam,
    pub actor_opt: Adam,
    pub critic_opt: Adam,
    loss_config: WorldModelLossConfig,
    actions: i64,
    pub(crate) seed: u64,
    /// Training updates so far.
    pub updates: u64,
    /// Calls of `act` so far.
    pub act_calls: u64,
    act_state: HashMap<ActMode, ActState>,
    /// Whether observations are symbolic codes, scaled by [`SYMBOLIC_SCALE`] on the way in.
    pub(crate) symbolic: bool,
    /// Reptile's θ: copies of the parameters [`Agent::snapshot`] remembered.
    snapshot: Option<Vec<(Tensor, Tensor)>>,
}

/// What [`Dreamer::update_world_model`] did.
#[derive(Debug)]
pub struct ModelUpdate {
    /// Scalar metrics of the step.
    pub metrics: Vec<(String, f64)>,
    /// Each sequence's loss terms (see [`crate::world_model::WorldModelOutput::per_sequence`]).
    pub per_sequence: Vec<(String, Vec<f64>)>,
    /// The imagination start states: every posterior state but the last step's, `[N]`.
    pub start: State,
    /// Their `is_terminal` flags, `[N]`.
    pub start_terminal: Tensor,
}

/// `k` of the `N` imagination starts, drawn without replacement from libtorch's generator
/// (`agent.behavior.starts`), with their `is_terminal` flags; `None` when `k` is 0 or at least
/// `N` (every start is used).
pub fn pick_starts(start: &State, start_terminal: &Tensor, k: i64) -> Option<(State, Tensor)> {
    let all = start.deter.size()[0];
    if k <= 0 || k >= all {
        return None;
    }
    let pick = Tensor::randperm(all, (Kind::Int64, start.deter.device())).narrow(0, 0, k);
    Some((
        State {
            stoch: start.stoch.index_select(0, &pick),
            deter: start.deter.index_select(0, &pick),
        },
        start_terminal.index_select(0, &pick),
    ))
}

impl Dreamer {
    /// Builds a freshly initialised agent for the given spaces.
    pub fn new(
        config: &AgentConfig,
        obs_space: &ObservationSpace,
        action_space: &ActionSpace,
        seed: u64,
    ) -> Result<Self, AgentError> {
        if action_space.n == 0 {
            return Err(AgentError::NoActions { n: 0 });
        }
        let request = match config.device {
            maps_config::Device::Auto => DeviceRequest::Auto,
            maps_config::Device::Cpu => DeviceRequest::Cpu,
            maps_config::Device::Cuda => DeviceRequest::Cuda,
        };
        let device = select_device(request)?;
        crate::alloc::keep_freed_memory();
        if config.threads > 0 {
            tch::set_num_threads(config.threads as i32);
        }
        let compute = match config.precision {
            maps_config::Precision::F32 => Compute::F32,
            maps_config::Precision::Bf16 => Compute::Bf16,
        };
        let obs = obs_layout(config, obs_space)?;
        let actions = action_space.n as i64;
        let wm_config = WorldModelConfig {
            obs,
            actions,
            rssm: config.rssm.clone(),
            encoder: config.encoder.clone(),
            decoder: decoder_for(config, obs, obs_space.shape)?,
            heads: config.heads.clone(),
        };
        tch::manual_seed(derive_seed(seed, PURPOSE_INIT, 0));
        let vs = VarStore::new(device);
        let world_model = WorldModel::new(&(vs.root() / "world_model"), &wm_config, compute);
        let feat = world_model.rssm.sizes.feat();
        let actor_critic = ActorCritic::new(&vs.root(), feat, actions, &config.heads, compute);
        let o = &config.optim;
        let adam = |lr: f64, clip: f64| AdamConfig {
            lr,
            eps: o.eps,
            clip,
            weight_decay: o.weight_decay,
            weight_decay_kind: o.weight_decay_kind,
            beta1: 0.9,
            beta2: 0.999,
        };
        let group = |prefix: &str| -> Vec<(String, Tensor)> {
            vs.variables()
                .into_iter()
                .filter(|(n, _)| n.starts_with(prefix))
                .collect()
        };
        let model_opt = Adam::new(adam(o.model_lr, o.model_clip), group("world_model."));
        let actor_opt = Adam::new(adam(o.actor_lr, o.actor_clip), group("actor."));
        let critic_opt = Adam::new(adam(o.critic_lr, o.critic_clip), group("critic."));
        Ok(Dreamer {
            loss_config: WorldModelLossConfig {
                loss: config.loss.clone(),
                discount: config.behavior.discount,
            },
            config: config.clone(),
            device,
            vs,
            world_model,
            actor_critic,
            model_opt,
            actor_opt,
            critic_opt,
            actions,
            seed,
            updates: 0,
            act_calls: 0,
            act_state: HashMap::new(),
            symbolic: obs_space.kind == ObsKind::Symbolic,
            snapshot: None,
        })
    }

    /// Number of actions.
    pub fn actions(&self) -> i64 {
        self.actions
    }

    /// Number of trainable parameters (the slow critic excluded).
    pub fn parameter_count(&self) -> i64 {
        [&self.model_opt, &self.actor_opt, &self.critic_opt]
            .iter()
            .flat_map(|o| o.params.iter())
            .map(|(_, p)| p.numel() as i64)
            .sum()
    }

    /// The scalars of a full update ([`Agent::update`] with [`UpdateKind::Full`]).
    pub fn train_step(&mut self, batch: &SequenceBatch) -> Vec<(String, f64)> {
        self.update(batch, UpdateKind::Full).scalars
    }

    /// The world-model half of an update ([`Agent::update`]): one optimizer step on the model
    /// loss. Returns its metrics, each sequence's loss terms, and the imagination start states
    /// (every posterior state but the last step's, which could be terminal) with their
    /// `is_terminal` flags.
    pub fn update_world_model(&mut self, batch: &SequenceBatch) -> ModelUpdate {
        let scaled;
        let batch = if self.symbolic {
            let mut b = batch.clone();
            scale_symbolic(&mut b.obs);
            scaled = b;
            &scaled
        } else {
            batch
        };
        let data = WorldModelBatch::from_batch(batch, self.actions, self.device);
        let (b, t) = (batch.batch as i64, batch.length as i64);
        let sizes = self.world_model.rssm.sizes;
        let uniform = Tensor::rand([t, b, sizes.stoch], (Kind::Float, self.device));
        self.model_opt.zero_grad();
        let out = self.world_model.loss(&data, &uniform, &self.loss_config);
        self.world_model.backward(&out);
        let stats = self.model_opt.step();
        let n = b * (t - 1);
        let start = State {
            stoch: out
                .post
                .stoch
                .narrow(0, 0, t - 1)
                .transpose(0, 1)
                .reshape([n, -1])
                .detach(),
            deter: out
                .post
                .deter
                .narrow(0, 0, t - 1)
                .transpose(0, 1)
                .reshape([n, -1])
                .detach(),
        };
        let start_terminal = data.is_terminal.narrow(1, 0, t - 1).reshape([n]);
        let scalar = |t: &Tensor| t.double_value(&[]);
        let metrics: Vec<(String, f64)> = vec![
            ("model_loss".into(), scalar(&out.loss)),
            ("kl_loss".into(), scalar(&out.kl_loss)),
            ("model_kl".into(), scalar(&out.kl_value)),
            ("image_loss".into(), scalar(&out.image_loss)),
            ("reward_loss".into(), scalar(&out.reward_loss)),
            ("discount_loss".into(), scalar(&out.discount_loss)),
            ("model_grad_norm".into(), stats.grad_norm),
        ]
        .into_iter()
        .chain(beliefs::model_beliefs(
            batch,
            &out.reward_pred,
            &out.discount_prob,
            self.loss_config.loss.reward_transform,
        ))
        .collect();
        let per_sequence = out
            .per_sequence()
            .into_iter()
            .map(|(name, t)| {
                let values: Vec<f64> =
                    Vec::try_from(t.to_kind(Kind::Double).to_device(tch::Device::Cpu))
                        .expect("a [B] tensor of losses");
                (name.to_string(), values)
            })
            .collect();
        ModelUpdate {
            metrics,
            per_sequence,
            start,
            start_terminal,
        }
    }

    /// What the critic and the actor believe of the batch's real states before their step
    /// (`crate::beliefs::value_beliefs`); no gradients, no random draws.
    fn value_beliefs(&self, batch: &SequenceBatch, start: &State) -> Vec<(String, f64)> {
        let outcomes = beliefs::outcomes(
            batch,
            self.loss_config.discount,
            self.loss_config.loss.reward_transform,
        );
        tch::no_grad(|| {
            let feat = start.feat();
            let value = self.actor_critic.critic.forward(&feat).squeeze_dim(-1);
            let entropy = crate::dist::entropy(&self.actor_critic.actor.forward(&feat));
            beliefs::value_beliefs(&outcomes, batch.length, &value, &entropy)
        })
    }

    /// The behaviour half of a full update ([`Agent::update`]): imagination from `start` `[N]`
    /// with the world model frozen, one actor and one critic step, the slow-critic schedule.
    pub fn update_behavior(
        &mut self,
        start: &State,
        start_terminal: &Tensor,
    ) -> Vec<(String, f64)> {
        let picked;
        let (start, start_terminal) =
            match pick_starts(start, start_terminal, self.config.behavior.starts as i64) {
                Some(p) => {
                    picked = p;
                    (&picked.0, &picked.1)
                }
                None => (start, start_terminal),
            };
        let n = start.deter.size()[0];
        let horizon = self.config.behavior.horizon as i64;
        let noise = ImagNoise::rand(horizon, n, self.world_model.rssm.sizes.stoch, self.device);
        self.actor_opt.zero_grad();
        self.critic_opt.zero_grad();
        let mut cfg = self.config.behavior.clone();
        cfg.actor_entropy = cfg.actor_entropy_at(self.updates);
        let beh = self
            .actor_critic
            .losses(&self.world_model, start, start_terminal, &noise, &cfg);
        beh.actor_loss.backward();
        beh.critic_loss.backward();
        let actor_stats = self.actor_opt.step();
        let critic_stats = self.critic_opt.step();
        self.actor_critic
            .after_critic_step(self.config.behavior.slow_critic_update);
        let scalar = |t: &Tensor| t.double_value(&[]);
        vec![
            ("actor_loss".into(), scalar(&beh.actor_loss)),
            ("critic_loss".into(), scalar(&beh.critic_loss)),
            ("actor_grad_norm".into(), actor_stats.grad_norm),
            ("critic_grad_norm".into(), critic_stats.grad_norm),
            ("actor_entropy".into(), scalar(&beh.entropy)),
            ("actor_entropy_scale".into(), cfg.actor_entropy),
            ("imag_reward".into(), scalar(&beh.reward)),
            (
                "critic_target".into(),
                scalar(&beh.target.mean(Kind::Float)),
            ),
        ]
    }

    /// Every tensor a resume needs, by name.
    fn checkpoint_tensors(&self) -> Vec<(String, Tensor)> {
        let mut out: Vec<(String, Tensor)> = self
            .vs
            .variables()
            .into_iter()
            .map(|(n, t)| (format!("{PARAM_PREFIX}{n}"), t))
            .collect();
        for (group, opt) in [
            ("model", &self.model_opt),
            ("actor", &self.actor_opt),
            ("critic", &self.critic_opt),
        ] {
            for (i, (name, _)) in opt.params.iter().enumerate() {
                out.push((format!("optim.{group}.m.{name}"), opt.m[i].shallow_clone()));
                out.push((format!("optim.{group}.v.{name}"), opt.v[i].shallow_clone()));
            }
            out.push((
                format!("optim.{group}.step"),
                Tensor::from_slice(&[opt.step]),
            ));
        }
        let counters = [
            ("counter.updates", self.updates as i64),
            ("counter.act_calls", self.act_calls as i64),
            ("counter.slow_critic_updates", self.actor_critic.updates),
            ("rng.seed", self.seed as i64),
        ];
        for (name, value) in counters {
            out.push((name.into(), Tensor::from_slice(&[value])));
        }
        for (mode, label) in [(ActMode::Train, "train"), (ActMode::Eval, "eval")] {
            if let Some(s) = self.act_state.get(&mode) {
                out.push((format!("act.{label}.deter"), s.latent.deter.shallow_clone()));
                out.push((format!("act.{label}.stoch"), s.latent.stoch.shallow_clone()));
                out.push((format!("act.{label}.action"), s.action.shallow_clone()));
            }
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    /// Writes `dir/agent.safetensors` atomically.
    pub fn save_to(&self, dir: &Path) -> Result<(), CheckpointError> {
        std::fs::create_dir_all(dir).map_err(|source| CheckpointError::Io {
            action: "create",
            path: dir.to_owned(),
            source,
        })?;
        checkpoint::write_atomic(&dir.join(CHECKPOINT_FILE), &self.checkpoint_tensors())
    }

    /// Restores everything [`Self::save_to`] wrote. Every parameter and optimizer moment must
    /// be present with this agent's shape; an unknown tensor is refused too.
    pub fn load_from(&mut self, dir: &Path) -> Result<(), CheckpointError> {
        let path = dir.join(CHECKPOINT_FILE);
        let source = checkpoint::read(&path)?;
        let expected = self.checkpoint_tensors();
        let known: std::collections::HashSet<&str> =
            expected.iter().map(|(n, _)| n.as_str()).collect();
        if let Some(name) = source
            .keys()
            .find(|k| !known.contains(k.as_str()) && !k.starts_with("act."))
        {
            return Err(CheckpointError::Unexpected {
                path,
                name: name.clone(),
            });
        }
        // Parameters first, so that an architecture mismatch is reported on a parameter.
        let (mut fixed, rest): (Vec<_>, Vec<_>) = expected
            .into_iter()
            .filter(|(n, _)| !n.starts_with("act."))
            .partition(|(n, _)| n.starts_with(PARAM_PREFIX));
        fixed.extend(rest);
        checkpoint::copy_checked(&path, &source, "", &fixed)?;
        let int = |name: &str| source[name].int64_value(&[0]);
        self.updates = int("counter.updates") as u64;
        self.act_calls = int("counter.act_calls") as u64;
        self.actor_critic.updates = int("counter.slow_critic_updates");
        self.seed = int("rng.seed") as u64;
        for (group, opt) in [
            ("model", &mut self.model_opt),
            ("actor", &mut self.actor_opt),
            ("critic", &mut self.critic_opt),
        ] {
            opt.step = int(&format!("optim.{group}.step"));
        }
        self.act_state.clear();
        self.snapshot = None;
        for (mode, label) in [(ActMode::Train, "train"), (ActMode::Eval, "eval")] {
            let get = |k: &str| {
                source
                    .get(&format!("act.{label}.{k}"))
                    .map(|t| t.to_device(self.device))
            };
            if let (Some(deter), Some(stoch), Some(action)) =
                (get("deter"), get("stoch"), get("action"))
            {
                self.act_state.insert(
                    mode,
                    ActState {
                        latent: State { deter, stoch },
                        action,
                    },
                );
            }
        }
        Ok(())
    }

    /// Loads the parameters under `prefixes` (see [`checkpoint::ComponentPrefixes`]) from a
    /// checkpoint written by [`Self::save_to`] into this (fresh) agent; optimizer moments and
    /// counters stay fresh.
    pub fn load_components(
        &mut self,
        dir: &Path,
        prefixes: &[&str],
    ) -> Result<LoadReport, CheckpointError> {
        checkpoint::load_components(&dir.join(CHECKPOINT_FILE), &self.vs.variables(), prefixes)
    }

    /// The parameters an update of `kind` trains (the slow critic is a copy, not trained).
    fn trained(&self, kind: UpdateKind) -> Vec<(String, Tensor)> {
        let prefixes: &[&str] = match kind {
            UpdateKind::WorldModel => &["world_model."],
            UpdateKind::Full => &["world_model.", "actor.", "critic."],
        };
        let mut vars: Vec<(String, Tensor)> = self
            .vs
            .variables()
            .into_iter()
            .filter(|(n, _)| prefixes.iter().any(|p| n.starts_with(p)))
            .collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        vars
    }

    /// Stops training the parameters under `prefixes` (optional freezing of transferred
    /// components): they leave their optimizer (no moments, no weight decay) and compute no
    /// gradient.
    pub fn freeze(&mut self, prefixes: &[&str]) {
        for (name, p) in self.vs.variables() {
            if prefixes.iter().any(|pre| name.starts_with(pre)) {
                let _ = p.set_requires_grad(false);
            }
        }
        for opt in [
            &mut self.model_opt,
            &mut self.actor_opt,
            &mut self.critic_opt,
        ] {
            let keep: Vec<bool> = opt
                .params
                .iter()
                .map(|(n, _)| !prefixes.iter().any(|p| n.starts_with(p)))
                .collect();
            let mut i = 0;
            opt.params.retain(|_| {
                i += 1;
                keep[i - 1]
            });
            let mut i = 0;
            opt.m.retain(|_| {
                i += 1;
                keep[i - 1]
            });
            let mut i = 0;
            opt.v.retain(|_| {
                i += 1;
                keep[i - 1]
            });
        }
    }
}

/// The decoder's settings for these observations, the conv layers' geometry checked against
/// the image's side: `conv_start_size = 0` becomes the side the decoder's transposed
/// convolutions must start from to end at the image's (so one preset fits several grid sizes).
fn decoder_for(
    config: &AgentConfig,
    obs: ObsLayout,
    shape: [usize; 3],
) -> Result<maps_config::DecoderConfig, AgentError> {
    use crate::nets::conv::{check_geometry, layers, start_side};
    let mut dec = config.decoder.clone();
    let ObsLayout::Image { height: side, .. } = obs else {
        return Ok(dec);
    };
    let geometry = |reason| AgentError::ConvGeometry { shape, reason };
    let dec_layers = layers(&dec.conv_kernels, &dec.conv_strides);
    if dec.conv_start_size == 0 {
        let start = start_side(side, &dec_layers).ok_or_else(|| {
            geometry(format!(
                "no start size (agent.decoder.conv_start_size = 0 asks for one) makes the \
                 decoder's layers {dec_layers:?} (kernel, stride) end at {side}×{side}"
            ))
        })?;
        dec.conv_start_size = start as usize;
    }
    let enc = &config.encoder;
    check_geometry(
        side,
        &layers(&enc.conv_kernels, &enc.conv_strides),
        dec.conv_start_size as i64,
        &dec_layers,
    )
    .map_err(geometry)?;
    Ok(dec)
}

/// How this task's observations enter the networks.
fn obs_layout(config: &AgentConfig, space: &ObservationSpace) -> Result<ObsLayout, AgentError> {
    let [d0, d1, d2] = space.shape;
    match config.encoder.kind {
        maps_config::EncoderKind::Mlp => Ok(ObsLayout::Flat {
            len: space.len() as i64,
        }),
        maps_config::EncoderKind::Conv => match space.kind {
            ObsKind::Symbolic => Err(AgentError::ConvNeedsImages {
                kind: space.kind.name(),
                shape: space.shape,
            }),
            ObsKind::Rgb | ObsKind::Gray => {
                if d0 != d1 {
                    return Err(AgentError::ImageSize { shape: space.shape });
                }
                Ok(ObsLayout::Image {
                    height: d0 as i64,
                    width: d1 as i64,
                    channels: d2 as i64,
                })
            }
        },
    }
}

impl Agent for Dreamer {
    /// One action per environment, each with its own recurrent state (kept per [`ActMode`]).
    fn act(&mut self, mode: ActMode, obs: &[Observation], is_first: &[bool]) -> Vec<Action> {
        assert_eq!(
            obs.len(),
            is_first.len(),
            "one is_first flag per observation"
        );
        if obs.is_empty() {
            return vec![];
        }
        tch::manual_seed(derive_seed(self.seed, PURPOSE_ACT, self.act_calls));
        self.act_calls += 1;
        let e = obs.len() as i64;
        let sizes = self.world_model.rssm.sizes;
        let device = self.device;
        let actions = self.actions;
        let state = self
            .act_state
            .remove(&mode)
            .filter(|s| s.action.size()[0] == e)
            .unwrap_or_else(|| ActState {
                latent: State::zeros(e, &sizes, device),
                action: Tensor::zeros([e, actions], (Kind::Float, device)),
            });
        let next = tch::no_grad(|| {
            let [d0, d1, d2] = obs[0].shape.map(|d| d as i64);
            let mut bytes: Vec<u8> = obs.iter().flat_map(|o| o.data.iter().copied()).collect();
            if self.symbolic {
                scale_symbolic(&mut bytes);
            }
            let x = Tensor::from_slice(&bytes)
                .reshape([e, 1, d0, d1, d2])
                .to_device(device);
            let embed = self
                .world_model
                .encode(&self.world_model.preprocess(&x))
                .squeeze_dim(0);
            let flags: Vec<f32> = is_first
                .iter()
                .map(|&f| if f { 0.0 } else { 1.0 })
                .collect();
            let keep = Tensor::from_slice(&flags).to_device(device).unsqueeze(-1);
            let prev = State {
                deter: &state.latent.deter * &keep,
                stoch: &state.latent.stoch * &keep,
            };
            let prev_action = &state.action * &keep;
            let uniform = Tensor::rand([e, sizes.stoch], (Kind::Float, device));
            let (latent, _) = self
                .world_model
                .rssm
                .obs_step(&prev, &prev_action, &embed, &uniform);
            let logits = self.actor_critic.actor.forward(&latent.feat());
            let action = match mode {
                ActMode::Train => {
                    let u = Tensor::rand([e], (Kind::Float, device));
                    sample_onehot(&logits.softmax(-1, Kind::Float), &u)
                }
                ActMode::Eval => mode_onehot(&logits),
            };
            ActState {
                latent: latent.detach(),
                action,
            }
        });
        let index: Vec<i64> =
            Vec::try_from(next.action.argmax(-1, false).to_device(tch::Device::Cpu))
                .expect("action indices");
        self.act_state.insert(mode, next);
        index.into_iter().map(|a| a as Action).collect()
    }

    /// One update of `kind`: the world model on the batch, then (for [`UpdateKind::Full`]) the
    /// actor and critic in imagination from the batch's posterior states (taken before the
    /// model step, imagined with the updated model, as DreamerV2 does).
    fn update(&mut self, batch: &SequenceBatch, kind: UpdateKind) -> UpdateReport {
        tch::manual_seed(derive_seed(self.seed, PURPOSE_TRAIN, self.updates));
        let model = self.update_world_model(batch);
        let mut scalars = model.metrics;
        if kind == UpdateKind::Full {
            scalars.extend(self.value_beliefs(batch, &model.start));
            scalars.extend(self.update_behavior(&model.start, &model.start_terminal));
        }
        self.updates += 1;
        UpdateReport {
            scalars,
            per_sequence: model.per_sequence,
        }
    }

    fn save(&self, dir: &Path) -> Result<(), DynError> {
        self.save_to(dir).map_err(DynError::new)
    }

    fn load(&mut self, dir: &Path) -> Result<(), DynError> {
        self.load_from(dir).map_err(DynError::new)
    }

    /// Remembers a copy of the parameters an update of `kind` trains (Reptile's θ).
    fn snapshot(&mut self, kind: UpdateKind) {
        let pairs = tch::no_grad(|| {
            self.trained(kind)
                .into_iter()
                .map(|(_, p)| (p.copy(), p))
                .collect()
        });
        self.snapshot = Some(pairs);
    }

    fn reconstruct(&self, batch: &SequenceBatch, context: usize) -> Option<Vec<Reconstruction>> {
        Some(self.reconstructions(batch, context))
    }

    /// Reptile's outer step from the snapshot θ to the parameters now θ':
    /// `θ ← θ + ε (θ' − θ)`, in place; drops the snapshot.
    fn interpolate(&mut self, epsilon: f64) -> Result<(), DynError> {
        let Some(pairs) = self.snapshot.take() else {
            return Err(DynError::new(AgentError::NoSnapshot));
        };
        tch::no_grad(|| {
            for (theta, mut p) in pairs {
                // p = θ + ε (p − θ): a lerp from the snapshot towards the parameter.
                let moved = theta.lerp(&p, epsilon);
                p.copy_(&moved);
            }
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symbolic_codes_are_scaled_by_25_and_saturate() {
        let mut bytes = [0u8, 1, 5, 10, 11, 255];
        scale_symbolic(&mut bytes);
        assert_eq!(bytes, [0, 25, 125, 250, 255, 255]);
    }

    #[test]
    fn pick_starts_draws_distinct_rows_with_their_flags() {
        // Row i of every tensor holds i, so each picked row names where it came from.
        let n = 20i64;
        let rows = Tensor::arange(n, (Kind::Float, tch::Device::Cpu));
        let start = State {
            deter: rows.unsqueeze(1).repeat([1, 3]),
            stoch: (rows.unsqueeze(1) * 10.0).repeat([1, 4]),
        };
        let terminal = rows.shallow_clone();
        let (picked, flags) = pick_starts(&start, &terminal, 7).expect("7 of 20");
        let ids: Vec<f32> = Vec::try_from(picked.deter.select(1, 0)).unwrap();
        let mut sorted = ids.clone();
        sorted.sort_by(f32::total_cmp);
        sorted.dedup();
        assert_eq!(sorted.len(), 7, "distinct starts: {ids:?}");
        assert!(ids.iter().all(|&i| (0.0..20.0).contains(&i)));
        assert_eq!(Vec::<f32>::try_from(&flags).unwrap(), ids);
        assert_eq!(
            Vec::<f32>::try_from(picked.stoch.select(1, 3)).unwrap(),
            ids.iter().map(|i| i * 10.0).collect::<Vec<_>>()
        );
        assert!(pick_starts(&start, &terminal, 0).is_none());
        assert!(pick_starts(&start, &terminal, 20).is_none());
        assert!(pick_starts(&start, &terminal, 25).is_none());
    }

    /// `conv_start_size = 0` fits the tile decoder to each MacroGrid size; a side no start
    /// reaches is a geometry error naming the layers; a set start size is kept and checked.
    #[test]
    fn decoder_start_size_zero_is_derived_from_the_image() {
        let (mut config, _) = maps_config::resolve(&["macrogrid-cpu"], &[]).unwrap();
        config.agent.decoder.conv_start_size = 0;
        let image = |side: i64| ObsLayout::Image {
            height: side,
            width: side,
            channels: 3,
        };
        for (side, grid) in [(64, 8), (48, 6), (40, 5)] {
            let shape = [side as usize, side as usize, 3];
            let dec = decoder_for(&config.agent, image(side), shape).unwrap();
            assert_eq!(dec.conv_start_size, grid);
        }
        let e = decoder_for(&config.agent, image(44), [44, 44, 3]).unwrap_err();
        assert!(
            e.to_string().contains("no start size") && e.to_string().contains("(8, 8)"),
            "{e}"
        );
        config.agent.decoder.conv_start_size = 6;
        let e = decoder_for(&config.agent, image(40), [40, 40, 3]).unwrap_err();
        assert!(e.to_string().contains("makes 48×48 images"), "{e}");
        let flat = ObsLayout::Flat { len: 147 };
        assert_eq!(
            decoder_for(&config.agent, flat, [7, 7, 3])
                .unwrap()
                .conv_start_size,
            6
        );
    }
}
