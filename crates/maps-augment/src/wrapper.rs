//! The environment-wrapper form: augmentations that turn a task into a new downstream task
//! (`microgrid+exterior-noisy-color-swap`, `macrogrid+sprite-set`).

use maps_env::grid_aux::GridAux;
use maps_env::{Action, ActionSpace, Env, EnvError, Observation, ObservationSpace, Step};
use maps_replay::rng::derive_seed;

use crate::augmentation::{apply_obs_chain, Augmentation, Draw, TaskInfo, Workspace};
use crate::error::AugmentError;

/// An environment seen through a chain of augmentations.
///
/// Every episode draws each augmentation's parameters from the episode seed
/// `derive_seed(seed, "augment-episode", episode)` (augmentation `i` of the chain from
/// `derive_seed(episode_seed, "chain", i)`), and per-step draws at episode step `t` (the
/// reset observation is step 0). `reset(Some(s))` reseeds the inner environment and restarts
/// this stream from `s`.
///
/// Dynamical augmentations change the executed action in chain order; observation
/// augmentations change every observation, the world-redrawing ones first.
/// [`Env::render`] and [`Env::aux`] show the inner, unaugmented world.
pub struct AugmentedEnv {
    inner: Box<dyn Env>,
    id: String,
    task: TaskInfo,
    chain: Vec<Augmentation>,
    seed: u64,
    episode: u64,
    t: u64,
    draws: Vec<Draw>,
    ws: Workspace,
    needs_aux: bool,
}

impl std::fmt::Debug for AugmentedEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AugmentedEnv")
            .field("id", &self.id)
            .field("episode", &self.episode)
            .finish_non_exhaustive()
    }
}

impl AugmentedEnv {
    /// Wraps `inner` (already built and seeded) with `chain`, reporting `id` as its id.
    pub fn new(
        inner: Box<dyn Env>,
        id: String,
        chain: Vec<Augmentation>,
        seed: u64,
    ) -> Result<Self, AugmentError> {
        let task = TaskInfo::of_env(inner.as_ref());
        for aug in &chain {
            aug.check(&task)?;
        }
        let needs_aux = chain.iter().any(|a| a.id.needs_aux(task.target));
        Ok(AugmentedEnv {
            inner,
            id,
            task,
            chain,
            seed: derive_seed(seed, "augment", 0),
            episode: 0,
            t: 0,
            draws: Vec::new(),
            ws: Workspace::default(),
            needs_aux,
        })
    }

    /// The seed of the current episode's draws (what [`crate::apply_to_sequence`] takes to
    /// reproduce augmentation `i` on a sequence recorded from this episode's start).
    pub fn draw_seed(&self, i: usize) -> u64 {
        derive_seed(self.episode_seed(), "chain", i as u64)
    }

    fn episode_seed(&self) -> u64 {
        derive_seed(self.seed, "augment-episode", self.episode)
    }

    /// The current episode's draws, one per augmentation in the chain.
    pub fn draws(&self) -> &[Draw] {
        &self.draws
    }

    pub fn chain(&self) -> &[Augmentation] {
        &self.chain
    }

    pub fn inner(&self) -> &dyn Env {
        self.inner.as_ref()
    }

    fn augment(&mut self, obs: &mut Observation) -> Result<(), EnvError> {
        let aux = if self.needs_aux {
            self.inner.aux().and_then(|a| GridAux::decode(&a).ok())
        } else {
            None
        };
        let pairs: Vec<(&Augmentation, &Draw)> = self.chain.iter().zip(&self.draws).collect();
        // `new` checked every augmentation against this environment, so a failure here is a
        // broken environment (its grid record missing mid-episode): the episode cannot go on
        // as the task defines it, so it fails rather than go on unaugmented.
        apply_obs_chain(
            &pairs,
            self.t,
            obs.kind,
            obs.shape,
            &mut obs.data,
            aux.as_ref(),
            &mut self.ws,
        )
        .map_err(|e| EnvError::Failed {
            id: self.id.clone(),
            cause: format!(
                "the augmentations of `{}` could not be applied at episode step {}: {e}",
                self.id, self.t
            ),
            stderr_tail: None,
            hint: "the augmentations were checked against the environment when the task was \
                   made, so its grid record went missing mid-episode: a bug in the base \
                   environment"
                .into(),
        })
    }
}

impl Env for AugmentedEnv {
    fn id(&self) -> &str {
        &self.id
    }

    fn observation_space(&self) -> ObservationSpace {
        self.inner.observation_space()
    }

    fn action_space(&self) -> ActionSpace {
        self.inner.action_space()
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Observation, EnvError> {
        match seed {
            Some(s) => {
                self.seed = derive_seed(s, "augment", 0);
                self.episode = 0;
            }
            None if !self.draws.is_empty() => self.episode += 1,
            None => {}
        }
        self.draws = (0..self.chain.len())
            .map(|i| self.chain[i].draw(self.draw_seed(i), &self.task))
            .collect();
        self.t = 0;
        let mut obs = self.inner.reset(seed)?;
        self.augment(&mut obs)?;
        Ok(obs)
    }

    fn step(&mut self, action: Action) -> Result<Step, EnvError> {
        let n = self.task.n_actions;
        if action >= n {
            return Err(EnvError::InvalidAction { action, n });
        }
        // The step counter moves only with a step the inner environment takes, so that a
        // refused step (before the first reset, past an episode's end) leaves no trace.
        let t = self.t + 1;
        let mut executed = action;
        for (aug, draw) in self.chain.iter().zip(&self.draws) {
            executed = aug.env_action(draw, t, executed, &self.task);
        }
        let mut step = self.inner.step(executed)?;
        self.t = t;
        self.augment(&mut step.obs)?;
        Ok(step)
    }

    fn render(&mut self) -> Option<Observation> {
        self.inner.render()
    }

    fn render_text(&self) -> Option<String> {
        self.inner.render_text()
    }

    fn aux(&self) -> Option<Vec<u8>> {
        self.inner.aux()
    }
}
