//! The typed configuration: one struct per TOML section.
//!
//! Field docs are short; `configs/defaults.toml` explains every key next to its default value.

use serde::{Deserialize, Serialize};

use crate::component::Component;
use crate::error::ConfigError;

/// A whole run's configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Seed from which every random stream of the run is derived.
    pub seed: u64,
    /// The run's method as reports name it (`maps report` groups runs by task, label and
    /// seed); empty lets the report derive one.
    pub label: String,
    pub env: EnvConfig,
    pub train: TrainConfig,
    pub pretrain: PretrainConfig,
    pub finetune: FinetuneConfig,
    pub agent: AgentConfig,
}

/// `[env]`: which task to train on, and how its environments are built.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    /// A registered environment id.
    pub task: String,
    /// Preprocessing of Atari frames, for `gym:` tasks.
    pub atari: AtariConfig,
}

/// `[env.atari]`: DreamerV2's Atari preprocessing (spec §3.2), applied by the Gymnasium
/// bridge (maps-gym, which re-exports this type and checks it before starting a worker).
/// The defaults are the thesis' settings and equal `configs/defaults.toml`.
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

/// `[train]`: the training loop's budget and cadences, in agent steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Agent steps in total, the prefill included.
    pub steps: u64,
    /// Random-policy steps before the first update.
    pub prefill: u64,
    /// Updates made once right after the prefill (DreamerV2's `pretrain`; not MAPS
    /// pre-training, which is [`PretrainConfig`]).
    pub prefill_updates: u64,
    /// Agent steps between rounds of updates.
    pub train_every: u64,
    /// Updates per round.
    pub train_steps: u64,
    /// Sequences per batch.
    pub batch: usize,
    /// Steps per sequence.
    pub length: usize,
    /// Capacity of the replay in steps.
    pub replay_size: usize,
    /// Sample sequences ending at episode ends more often.
    pub prioritize_ends: bool,
    /// Agent steps between evaluations (0: never).
    pub eval_every: u64,
    /// Greedy episodes per evaluation.
    pub eval_episodes: u64,
    /// Agent steps between metric lines.
    pub log_every: u64,
    /// Agent steps between open-loop images in the TensorBoard file (0: none).
    pub video_every: u64,
    /// Agent steps between checkpoints (0: only at the end).
    pub save_every: u64,
    /// Environments stepped side by side.
    pub envs: usize,
}

/// How `maps pretrain` trains the world model (spec §5, §7).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PretrainMethod {
    /// MAPS: every sequence of a batch gets one augmentation drawn from the set.
    Maps,
    /// The same tasks without augmentation.
    Naive,
    /// First-order Reptile over (task, augmentation) pairs.
    Reptile,
}

/// Where pre-training data comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PretrainCollect {
    /// A fixed random-policy prefill of every task (thesis Algorithm 4.1).
    Prefill,
    /// After the prefill the agent keeps collecting on the tasks in turn, `train.train_every`
    /// agent steps between updates.
    Online,
}

/// `[pretrain]`: pre-training on one or several tasks, for transfer (`maps pretrain`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PretrainConfig {
    pub method: PretrainMethod,
    /// Pre-training task ids (groups such as `atari-similar-multi` expand to their members).
    pub tasks: Vec<String>,
    /// The augmentation set: groups (`P`, `P+D`, …), ids, `item:weight`, comma-separated.
    pub augment: String,
    /// Augmentation ids left out of the set.
    pub holdout: Vec<String>,
    /// The identity's weight relative to the mean augmentation weight.
    pub identity_weight: f64,
    /// Random-policy steps per task before the first update.
    pub prefill: u64,
    /// World-model updates in all (the budget every method gets).
    pub updates: u64,
    pub collect: PretrainCollect,
    /// Also train the actor-critic in imagination on every batch.
    pub behavior: bool,
    /// Updates between metric lines.
    pub log_every: u64,
    /// Updates between evaluations on the pre-training tasks (0: never).
    pub eval_every: u64,
    /// Updates between checkpoints (0: only after the prefill and at the end).
    pub save_every: u64,
    pub reptile: ReptileConfig,
}

/// `[pretrain.reptile]`: first-order Reptile (Nichol et al. 2018; spec §7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReptileConfig {
    /// Inner Adam updates on one (task, augmentation) before each outer step.
    pub inner_steps: u64,
    /// Outer step size ε at the first outer step (k = 0 of n), annealed linearly towards
    /// `epsilon_end`: step k takes `epsilon_start + (epsilon_end − epsilon_start)·k/n`, so
    /// `epsilon_end` itself is reached only after the last step.
    pub epsilon_start: f64,
    pub epsilon_end: f64,
}

/// `[finetune]`: where a fine-tuning run's agent comes from (`maps finetune` sets it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FinetuneConfig {
    /// The source run directory; empty for a run that starts from scratch.
    pub from: String,
    /// Components loaded from the source, in the order of [`Component::ALL`] (written as
    /// their labels, `S`, `P`, `R`, `decoder`, …; read as any list
    /// [`Component::parse_list`] takes).
    #[serde(deserialize_with = "crate::component::deserialize_list")]
    pub components: Vec<Component>,
    /// Components that are not trained, in the same form.
    #[serde(deserialize_with = "crate::component::deserialize_list")]
    pub freeze: Vec<Component>,
}

/// `[agent]`: DreamerV2's networks, losses and optimisers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentConfig {
    pub device: Device,
    pub precision: Precision,
    /// CPU threads of the network library (0: its default).
    pub threads: usize,
    pub rssm: RssmConfig,
    pub encoder: EncoderConfig,
    pub decoder: DecoderConfig,
    pub heads: HeadsConfig,
    pub loss: LossConfig,
    pub behavior: BehaviorConfig,
    pub optim: OptimConfig,
}

/// Where the networks run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Device {
    /// A GPU when one is present, else the CPU.
    Auto,
    Cpu,
    Cuda,
}

/// Number format of the networks' matrix products.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Precision {
    F32,
    Bf16,
}

/// `[agent.rssm]`: sizes of the recurrent state-space model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RssmConfig {
    pub hidden: usize,
    pub deter: usize,
    pub stoch: usize,
    pub classes: usize,
    pub layer_norm_eps: f64,
}

/// Encoder architecture; the decoder mirrors the encoder's kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EncoderKind {
    /// Flattened symbolic observations through an MLP.
    Mlp,
    /// 64×64 images through stride-2 convolutions.
    Conv,
}

/// `[agent.encoder]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderConfig {
    pub kind: EncoderKind,
    pub mlp_layers: usize,
    pub mlp_units: usize,
    /// Channels of the first conv layer, doubling at each layer.
    pub conv_depth: usize,
    /// Kernel size of each conv layer ("valid" padding).
    pub conv_kernels: Vec<usize>,
    /// Stride of each conv layer, one per kernel (DreamerV2: 2 everywhere).
    pub conv_strides: Vec<usize>,
}

/// `[agent.decoder]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DecoderConfig {
    /// Hidden layers of the MLP decoder; 0 means a single Linear layer.
    pub mlp_layers: usize,
    pub mlp_units: usize,
    /// Channels of the transposed convolutions: layer `i` of `L` has `depth · 2^(L−i−2)`, the
    /// last one the image's.
    pub conv_depth: usize,
    /// Kernel size of each transposed convolution.
    pub conv_kernels: Vec<usize>,
    /// Stride of each transposed convolution, one per kernel (DreamerV2: 2 everywhere).
    pub conv_strides: Vec<usize>,
    /// Side of the image the first linear layer makes (DreamerV2: 1, a 1×1 image); 0 means
    /// the side from which the transposed convolutions end at the observation's side.
    pub conv_start_size: usize,
    /// Channels of that image; 0 means `32 · conv_depth`, DreamerV2's.
    pub conv_start_channels: usize,
}

/// `[agent.heads]`: the reward, discount, actor and critic MLPs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadsConfig {
    pub layers: usize,
    pub units: usize,
}

/// How rewards are transformed before the reward head learns them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RewardTransform {
    Tanh,
    None,
}

/// `[agent.loss]`: world-model loss weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossConfig {
    pub kl_scale: f64,
    pub kl_balance: f64,
    pub kl_free: f64,
    pub image_scale: f64,
    pub reward_scale: f64,
    pub discount_scale: f64,
    pub reward_transform: RewardTransform,
}

/// Which actor-advantage alignment to use (spec §2, "Actor").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActorAlignment {
    /// The May 2021 release: online critic baseline, advantage at index t.
    Release,
    /// The later TF code: slow-critic baseline, `target[1:]`.
    Tf,
}

/// Gradient estimator of the actor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActorGrad {
    Reinforce,
}

/// `[agent.behavior]`: the actor-critic learned in imagination.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BehaviorConfig {
    pub horizon: usize,
    /// Imagination starts per update, drawn without replacement from the batch's posterior
    /// states; 0 starts from every one (DreamerV2).
    pub starts: usize,
    pub discount: f64,
    pub lambda: f64,
    pub actor_entropy: f64,
    /// With `actor_entropy_updates > 0`, the entropy weight goes linearly from
    /// `actor_entropy` to this over that many updates, then stays (DreamerV2's
    /// `linear(start, end, n)` schedule for `actor_ent`, counted in updates).
    pub actor_entropy_end: f64,
    pub actor_entropy_updates: u64,
    pub slow_critic_update: usize,
    pub actor_alignment: ActorAlignment,
    pub actor_grad: ActorGrad,
}

/// How weight decay is applied.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WeightDecayKind {
    /// `p -= wd · lr · p`, applied to the parameters before the Adam step adds its update
    /// (the release code's order).
    Decoupled,
    None,
}

/// `[agent.optim]`: the three Adam optimisers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimConfig {
    pub model_lr: f64,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub model_clip: f64,
    pub actor_clip: f64,
    pub critic_clip: f64,
    pub eps: f64,
    pub weight_decay: f64,
    pub weight_decay_kind: WeightDecayKind,
}

impl BehaviorConfig {
    /// The actor's entropy weight at update `update` (the schedule of `actor_entropy_end`).
    pub fn actor_entropy_at(&self, update: u64) -> f64 {
        if self.actor_entropy_updates == 0 {
            return self.actor_entropy;
        }
        let f = (update as f64 / self.actor_entropy_updates as f64).min(1.0);
        self.actor_entropy + f * (self.actor_entropy_end - self.actor_entropy)
    }
}

impl Config {
    /// Checks the relations between values that types cannot express.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let t = &self.train;
        let mut checks: Vec<(&str, bool, String)> = vec![
            ("env.task", !self.env.task.is_empty(), "must not be empty".into()),
            ("train.steps", t.steps >= 1, "must be at least 1".into()),
            ("train.train_every", t.train_every >= 1, "must be at least 1".into()),
            ("train.batch", t.batch >= 1, "must be at least 1".into()),
            ("train.length", t.length >= 2, "must be at least 2 (a sequence needs a transition)".into()),
            (
                "train.replay_size",
                t.replay_size >= t.length,
                format!("must be at least train.length ({})", t.length),
            ),
            ("train.log_every", t.log_every >= 1, "must be at least 1".into()),
            ("train.envs", t.envs >= 1, "must be at least 1".into()),
            (
                "train.eval_episodes",
                t.eval_every == 0 || t.eval_episodes >= 1,
                "must be at least 1 when train.eval_every > 0 (set eval_every = 0 to never evaluate)".into(),
            ),
        ];
        let a = &self.agent;
        let unit = |x: f64| (0.0..=1.0).contains(&x);
        checks.push((
            "agent.behavior.actor_entropy_end",
            a.behavior.actor_entropy_end.is_finite() && a.behavior.actor_entropy_end >= 0.0,
            "must be a finite weight >= 0".into(),
        ));
        let atari = &self.env.atari;
        let p = &self.pretrain;
        checks.extend([
            ("pretrain.tasks", !p.tasks.is_empty(), "must name at least one task".into()),
            ("pretrain.updates", p.updates >= 1, "must be at least 1".into()),
            ("pretrain.log_every", p.log_every >= 1, "must be at least 1".into()),
            (
                "pretrain.identity_weight",
                p.identity_weight.is_finite() && p.identity_weight >= 0.0,
                "must be a finite weight >= 0".into(),
            ),
            (
                "pretrain.behavior",
                p.behavior || p.collect != PretrainCollect::Online,
                "must be true when pretrain.collect = \"online\" (the agent's actor collects the data)".into(),
            ),
            (
                "pretrain.reptile.inner_steps",
                p.reptile.inner_steps >= 1,
                "must be at least 1".into(),
            ),
            (
                "pretrain.reptile.epsilon_start",
                p.reptile.epsilon_start.is_finite() && p.reptile.epsilon_start >= 0.0,
                "must be a finite step size >= 0".into(),
            ),
            (
                "pretrain.reptile.epsilon_end",
                p.reptile.epsilon_end.is_finite() && p.reptile.epsilon_end >= 0.0,
                "must be a finite step size >= 0".into(),
            ),
        ]);
        checks.extend([
            (
                "env.atari.frameskip",
                atari.frameskip >= 1,
                "must be at least 1".into(),
            ),
            (
                "env.atari.sticky",
                unit(atari.sticky),
                "must be a probability within [0, 1]".into(),
            ),
            (
                "env.atari.size",
                atari.size[0] >= 1 && atari.size[1] >= 1,
                "must be a positive [height, width]".into(),
            ),
        ]);
        checks.extend([
            (
                "agent.rssm.hidden",
                a.rssm.hidden >= 1,
                "must be at least 1".into(),
            ),
            (
                "agent.rssm.deter",
                a.rssm.deter >= 1,
                "must be at least 1".into(),
            ),
            (
                "agent.rssm.stoch",
                a.rssm.stoch >= 1,
                "must be at least 1".into(),
            ),
            (
                "agent.rssm.classes",
                a.rssm.classes >= 2,
                "must be at least 2".into(),
            ),
            (
                "agent.rssm.layer_norm_eps",
                a.rssm.layer_norm_eps > 0.0,
                "must be positive".into(),
            ),
            (
                "agent.loss.kl_balance",
                unit(a.loss.kl_balance),
                "must be within [0, 1]".into(),
            ),
            (
                "agent.behavior.discount",
                a.behavior.discount > 0.0 && a.behavior.discount <= 1.0,
                "must be within (0, 1]".into(),
            ),
            (
                "agent.behavior.lambda",
                unit(a.behavior.lambda),
                "must be within [0, 1]".into(),
            ),
            (
                "agent.behavior.horizon",
                a.behavior.horizon >= 1,
                "must be at least 1".into(),
            ),
            (
                "agent.behavior.slow_critic_update",
                a.behavior.slow_critic_update >= 1,
                "must be at least 1".into(),
            ),
            (
                "agent.encoder.conv_kernels",
                !a.encoder.conv_kernels.is_empty(),
                "must not be empty".into(),
            ),
            (
                "agent.decoder.conv_kernels",
                !a.decoder.conv_kernels.is_empty(),
                "must not be empty".into(),
            ),
            (
                "agent.optim.eps",
                a.optim.eps > 0.0,
                "must be positive".into(),
            ),
        ]);
        for (key, kernels, strides) in [
            (
                "agent.encoder.conv_strides",
                &a.encoder.conv_kernels,
                &a.encoder.conv_strides,
            ),
            (
                "agent.decoder.conv_strides",
                &a.decoder.conv_kernels,
                &a.decoder.conv_strides,
            ),
        ] {
            checks.push((
                key,
                strides.len() == kernels.len(),
                format!(
                    "needs one stride per kernel: {} kernels, {} strides",
                    kernels.len(),
                    strides.len()
                ),
            ));
            checks.push((
                key,
                strides.iter().chain(kernels).all(|&v| v >= 1),
                "strides and kernels must be at least 1".into(),
            ));
        }
        for (key, name, lr) in [
            ("agent.optim.model_lr", "model", a.optim.model_lr),
            ("agent.optim.actor_lr", "actor", a.optim.actor_lr),
            ("agent.optim.critic_lr", "critic", a.optim.critic_lr),
        ] {
            checks.push((
                key,
                lr >= 0.0,
                format!("the {name} learning rate must not be negative"),
            ));
        }
        for (key, ok, message) in checks {
            if !ok {
                return Err(ConfigError::InvalidValue {
                    key: key.to_string(),
                    message,
                });
            }
        }
        Ok(())
    }
}
