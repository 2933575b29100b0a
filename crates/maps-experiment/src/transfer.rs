//! Component transfer (spec §6): a fine-tuning run takes some [`Component`]s of a source
//! run's last checkpoint into a fresh agent and trains it with the DreamerV2 loop
//! ([`crate::train()`]) on the downstream task, from an empty replay.
//!
//! [`Source::open`] reads the source run (any `maps train`, `pretrain` or `finetune` run
//! directory). [`Transfer::prepare`] is the one step that makes a fine-tuning run ready, in
//! the one order that is right: the run's configuration (the source's, with the presets and
//! `--set`s on top, its architecture kept, `[finetune]` holding the components typed), the
//! caller's fresh agent for it, the space check that refuses a component that cannot read the
//! downstream task, the frozen components frozen, and the components loaded unless the run
//! resumes. The [`Ready`] value it returns writes `transfer.json` once the run directory is
//! open ([`Start::record`]). [`Source::check_spaces`] is the one check of a source's spaces against a task, for
//! fine-tuning and for `maps reconstruct` alike.

use std::path::{Path, PathBuf};

use maps_config::{
    resolve, resolve_over, to_toml_string, Component, Config, ConfigError, FinetuneConfig,
    UnknownComponent,
};
use maps_env::{ActionSpace, ObservationSpace};
use maps_error::{Diagnostic, DynError, ExitClass};
use serde_json::json;

use crate::checkpoint::{self, agent_dir};
use crate::component::{LoadReport, Transferable};
use crate::error::ExperimentError;
use crate::run_dir::RunDir;
use crate::state::LoopState;

/// `transfer.json` in the fine-tuning run directory: what was loaded from where.
pub const TRANSFER_JSON: &str = "transfer.json";

/// What an agent reads: its observations' kind and shape and its number of actions.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Spaces {
    /// [`maps_env::ObsKind::name`]: `symbolic`, `rgb` or `gray`.
    pub obs_kind: String,
    pub obs_shape: [usize; 3],
    pub actions: usize,
}

impl Spaces {
    /// A task's spaces.
    pub fn of_task(obs: &ObservationSpace, actions: &ActionSpace) -> Spaces {
        Spaces {
            obs_kind: obs.kind.name().to_string(),
            obs_shape: obs.shape,
            actions: actions.n,
        }
    }

    /// The spaces of the tasks a checkpoint's run collected on.
    pub fn of_state(state: &LoopState) -> Spaces {
        Spaces {
            obs_kind: state.obs_kind.clone(),
            obs_shape: state.obs_shape,
            actions: state.actions,
        }
    }
}

/// Who reads a task with a source's parameters, for [`Source::check_spaces`].
#[derive(Clone, Copy, Debug)]
pub enum Reader<'a> {
    /// A fine-tuning run that takes these components.
    Transfer(&'a [Component]),
    /// `maps reconstruct`: the whole world model, of the run labelled so.
    Reconstruct { label: &'a str },
}

/// A source run: its directory, configuration, and newest readable checkpoint with its loop
/// state.
#[derive(Clone, Debug)]
pub struct Source {
    pub dir: PathBuf,
    pub config: Config,
    /// The checkpoint directory (`checkpoint/`, or `checkpoint.prev/` when the newest failed
    /// verification).
    pub checkpoint: PathBuf,
    pub state: LoopState,
    /// One line per checkpoint that failed verification on the way to `checkpoint`.
    pub warnings: Vec<String>,
}

impl Source {
    /// Reads the run directory `dir` without changing anything in it (it may still be
    /// running): its `config.toml`, its newest checkpoint that verifies, and that checkpoint's
    /// loop state.
    pub fn open(dir: &Path) -> Result<Source, ExperimentError> {
        let (config, _) = RunDir::read_config(dir)?;
        let found = checkpoint::readable(dir)?;
        let state = LoopState::read(&found.dir)?;
        Ok(Source {
            dir: dir.to_path_buf(),
            config,
            checkpoint: found.dir,
            state,
            warnings: found.warnings,
        })
    }

    /// The agent's files in the source's checkpoint (what [`crate::Agent::load`] reads).
    pub fn agent_dir(&self) -> PathBuf {
        agent_dir(&self.checkpoint)
    }

    /// The spaces the source's agent was built for.
    pub fn spaces(&self) -> Spaces {
        Spaces::of_state(&self.state)
    }

    /// Whether the source's parameters can read `task`, whose spaces are `to`, for `reader`:
    /// a component that reads observations (or actions) needs the source's observation kind
    /// and shape (or action count). The error names the component (or the run) and both
    /// spaces.
    pub fn check_spaces(
        &self,
        task: &str,
        to: &Spaces,
        reader: Reader<'_>,
    ) -> Result<(), TransferError> {
        let from = self.spaces();
        let components = match reader {
            Reader::Transfer(components) => components,
            Reader::Reconstruct { .. } => &Component::WORLD_MODEL[..],
        };
        let observations = from.obs_kind != to.obs_kind || from.obs_shape != to.obs_shape;
        let actions = from.actions != to.actions;
        let misfit = components.iter().find_map(|&c| {
            if c.reads_observations() && observations {
                Some((c, Misfit::Observations))
            } else if c.reads_actions() && actions {
                Some((c, Misfit::Actions))
            } else {
                None
            }
        });
        let Some((component, misfit)) = misfit else {
            return Ok(());
        };
        let (run, task) = (self.dir.clone(), task.to_string());
        let (from, to) = (from, to.clone());
        Err(match reader {
            Reader::Reconstruct { label } => TransferError::WorldModelSpaces {
                run,
                label: label.to_string(),
                task,
                from,
                to,
            },
            Reader::Transfer(_) => TransferError::ComponentSpaces {
                component,
                misfit,
                run,
                task,
                from,
                to,
            },
        })
    }
}

/// Which of a task's spaces a component cannot read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Misfit {
    Observations,
    Actions,
}

/// What a fine-tuning run asks for besides its source (the flags of `maps finetune`).
#[derive(Clone, Debug, Default)]
pub struct Request {
    /// The components loaded from the source, as written (`S+P`, `world-model`, `none`, …).
    pub components: Vec<String>,
    /// The components that are not trained, in the same form.
    pub freeze: Vec<String>,
    /// The downstream task (sets `env.task`).
    pub task: String,
    /// Agent steps of fine-tuning (sets `train.steps`), when given.
    pub steps: Option<u64>,
    /// Presets laid over the source's configuration, left to right.
    pub presets: Vec<String>,
    /// `key=value` overrides after the presets (the request's own keys come after them).
    pub sets: Vec<String>,
}

/// A fine-tuning run's transfer: its source and its configuration, whose `[finetune]` holds
/// the components it takes and those it freezes.
#[derive(Clone, Debug)]
pub struct Transfer {
    source: Source,
    config: Config,
}

/// What the caller of [`Transfer::prepare`] makes for the fine-tuning run's configuration: a
/// fresh agent built for it, the spaces of the task it was built for (they are checked against
/// the source's before anything is loaded), and the run directory.
#[derive(Debug)]
pub struct Fresh<A> {
    pub agent: A,
    pub spaces: Spaces,
    pub run_dir: PathBuf,
}

/// A fine-tuning run ready to train (see [`Transfer::prepare`]): its agent, with the frozen
/// components frozen and, unless the run resumes, the source's components loaded; and how the
/// run starts.
#[derive(Debug)]
pub struct Ready<A> {
    pub agent: A,
    pub start: Start,
}

/// How a prepared fine-tuning run starts: its transfer, its run directory, and what this start
/// loaded into the agent (nothing when the run resumes).
#[derive(Debug)]
pub struct Start {
    pub transfer: Transfer,
    pub run_dir: PathBuf,
    loaded: Option<LoadReport>,
}

impl Start {
    /// The fine-tuning run's configuration.
    pub fn config(&self) -> &Config {
        self.transfer.config()
    }

    /// What this start loaded; `None` when the run resumes (its own checkpoint has
    /// everything).
    pub fn loaded(&self) -> Option<&LoadReport> {
        self.loaded.as_ref()
    }

    /// Once the run directory `run` is open: writes `transfer.json` when this start loaded the
    /// components, and returns the line that says what was loaded (`None` when the run
    /// resumes and nothing was).
    pub fn record(&self, run: &RunDir) -> Result<Option<String>, TransferError> {
        let Some(report) = &self.loaded else {
            return Ok(None);
        };
        self.transfer.record(run.root(), report)?;
        Ok(Some(self.transfer.summary(report)))
    }
}

impl Transfer {
    /// Makes a fine-tuning run ready, in the one right order: parses the request's components
    /// and makes the run's configuration (the source run's, with the presets and `--set`s on
    /// top, a fresh `[pretrain]` and label, `[finetune]` from the request; a configuration that
    /// changes the source's architecture is refused); asks `make` for a fresh agent for it, the
    /// task's spaces and the run directory; refuses a component that cannot read the task's
    /// spaces; freezes the frozen components; and loads the components into the agent unless
    /// the run directory has a checkpoint of its own (a run that resumes has everything in it,
    /// and one killed before its first checkpoint starts from the source again). Nothing is
    /// written: [`Start::record`] writes `transfer.json` once the run directory is open.
    pub fn prepare<A, E>(
        source: Source,
        request: &Request,
        make: impl FnOnce(&Transfer) -> Result<Fresh<A>, E>,
    ) -> Result<Ready<A>, E>
    where
        A: Transferable,
        E: From<TransferError>,
    {
        let transfer = Transfer::new(source, request)?;
        let Fresh {
            mut agent,
            spaces,
            run_dir,
        } = make(&transfer)?;
        transfer.check_spaces(&spaces)?;
        agent.freeze_components(transfer.frozen());
        let loaded = transfer.load(&run_dir, &mut agent)?;
        Ok(Ready {
            agent,
            start: Start {
                transfer,
                run_dir,
                loaded,
            },
        })
    }

    /// The transfer of `request` from `source`: its configuration (see [`Transfer::prepare`]).
    fn new(source: Source, request: &Request) -> Result<Transfer, TransferError> {
        let components = Component::parse_list(&request.components)?;
        let freeze = Component::parse_list(&request.freeze)?;
        let config = fine_tuning_config(&source, request, components, freeze)?;
        Ok(Transfer { source, config })
    }

    pub fn source(&self) -> &Source {
        &self.source
    }

    /// The fine-tuning run's configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The components loaded from the source (`finetune.components`), in the order of
    /// [`Component::ALL`].
    pub fn components(&self) -> &[Component] {
        &self.config.finetune.components
    }

    /// The components that are not trained (`finetune.freeze`).
    pub fn frozen(&self) -> &[Component] {
        &self.config.finetune.freeze
    }

    /// The run's name in a default run directory: `<task>-<components joined by +>`.
    pub fn run_name(&self) -> String {
        format!(
            "{}-{}",
            self.config.env.task,
            Component::labels(self.components()).join("+")
        )
    }

    /// What the run does, for the line that announces it.
    pub fn description(&self) -> String {
        format!(
            "fine-tuning on {} from {} ({}), {} steps",
            self.config.env.task,
            self.source.dir.display(),
            Component::describe(self.components()),
            self.config.train.steps
        )
    }

    /// [`Source::check_spaces`] of the components against the downstream task's spaces.
    fn check_spaces(&self, to: &Spaces) -> Result<(), TransferError> {
        let reader = Reader::Transfer(self.components());
        self.source.check_spaces(&self.config.env.task, to, reader)
    }

    /// Loads the components into the fresh `agent`, unless the run directory `run_dir` has a
    /// checkpoint of its own. `None` when nothing was loaded.
    fn load(
        &self,
        run_dir: &Path,
        agent: &mut impl Transferable,
    ) -> Result<Option<LoadReport>, TransferError> {
        if checkpoint::locate(run_dir).is_some() {
            return Ok(None);
        }
        let dir = self.source.agent_dir();
        match agent.take_components(&dir, self.components()) {
            Ok(report) => Ok(Some(report)),
            Err(source) => Err(TransferError::Load { dir, source }),
        }
    }

    /// Writes `transfer.json` into the run directory `run`: the source (its canonical path,
    /// phase, tasks, step and updates), the components taken and frozen, and the parameters
    /// loaded and left fresh.
    fn record(&self, run: &Path, report: &LoadReport) -> Result<(), TransferError> {
        let state = &self.source.state;
        let summary = json!({
            "source_run": canonical(&self.source.dir).display().to_string(),
            "source_phase": state.phase,
            "source_tasks": state.tasks,
            "source_step": state.step,
            "source_updates": state.updates,
            "components": Component::labels(self.components()),
            "frozen": Component::labels(self.frozen()),
            "loaded": report.loaded,
            "fresh": report.fresh,
        });
        let text = serde_json::to_string_pretty(&summary).expect("the summary serialises") + "\n";
        checkpoint::write_atomic(&run.join(TRANSFER_JSON), text.as_bytes())?;
        Ok(())
    }

    /// One line on what [`Transfer::load`] did, for the log of the command.
    fn summary(&self, report: &LoadReport) -> String {
        let state = &self.source.state;
        format!(
            "transfer: {} from {} (its step {}, {} updates): {} tensors loaded, {} left fresh; frozen: {}",
            Component::describe(self.components()),
            self.source.dir.display(),
            state.step,
            state.updates,
            report.loaded.len(),
            report.fresh.len(),
            Component::describe(self.frozen()),
        )
    }
}

/// The fine-tuning configuration (see [`Transfer::prepare`]): the request's keys after its
/// `--set`s, and `[finetune]` set typed from the request (after everything else, so that no
/// `--set` changes what the request asks for).
fn fine_tuning_config(
    source: &Source,
    request: &Request,
    components: Vec<Component>,
    freeze: Vec<Component>,
) -> Result<Config, TransferError> {
    let defaults = resolve(&[], &[]).expect("the defaults resolve").0;
    let mut base = source.config.clone();
    base.label = String::new();
    base.pretrain = defaults.pretrain;
    base.finetune = defaults.finetune;
    let mut sets = request.sets.clone();
    sets.push(format!(
        "env.task={}",
        toml::Value::String(request.task.clone())
    ));
    if let Some(steps) = request.steps {
        sets.push(format!("train.steps={steps}"));
    }
    let presets: Vec<&str> = request.presets.iter().map(String::as_str).collect();
    let (mut config, _) = resolve_over(
        &to_toml_string(&base),
        "the source run's config.toml",
        &presets,
        &sets,
    )?;
    config.finetune = FinetuneConfig {
        from: canonical(&source.dir).display().to_string(),
        components,
        freeze,
    };
    let (a, s) = (&config.agent, &source.config.agent);
    let changed: Vec<&'static str> = [
        ("agent.rssm", a.rssm != s.rssm),
        ("agent.encoder", a.encoder != s.encoder),
        ("agent.decoder", a.decoder != s.decoder),
        ("agent.heads", a.heads != s.heads),
    ]
    .into_iter()
    .filter_map(|(k, differs)| differs.then_some(k))
    .collect();
    if !changed.is_empty() {
        return Err(TransferError::Architecture { changed });
    }
    Ok(config)
}

/// `dir` made absolute, or as it is where it cannot be.
fn canonical(dir: &Path) -> PathBuf {
    std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf())
}

/// Why a transfer cannot be made. The message leaves each cause to the error chain.
#[derive(Debug, thiserror::Error)]
pub enum TransferError {
    /// The source run, or the fine-tuning run's directory, could not be read or written.
    #[error(transparent)]
    Run(#[from] ExperimentError),

    /// A component name that is not one.
    #[error(transparent)]
    Component(#[from] UnknownComponent),

    /// The presets or `--set`s do not make a configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),

    /// The fine-tuning configuration changes the source's architecture.
    #[error("the fine-tuning run would change the architecture of the source run ({})", .changed.join(", "))]
    Architecture { changed: Vec<&'static str> },

    /// A component that reads what the downstream task gives otherwise than the source's.
    #[error("{}", component_spaces(*.component, *.misfit, .run, .task, .from, .to))]
    ComponentSpaces {
        component: Component,
        misfit: Misfit,
        run: PathBuf,
        task: String,
        from: Spaces,
        to: Spaces,
    },

    /// A run whose world model cannot read the task (`maps reconstruct`).
    #[error("the world model of {} (`{label}`) reads {} observations {:?} and {} actions; `{task}` has {} {:?} and {}", .run.display(), .from.obs_kind, .from.obs_shape, .from.actions, .to.obs_kind, .to.obs_shape, .to.actions)]
    WorldModelSpaces {
        run: PathBuf,
        label: String,
        task: String,
        from: Spaces,
        to: Spaces,
    },

    /// The agent could not take the components from the source checkpoint's agent files in
    /// `dir` (the agent's own error is the source).
    #[error("cannot transfer from {}", .dir.display())]
    Load {
        dir: PathBuf,
        #[source]
        source: DynError,
    },
}

fn component_spaces(
    component: Component,
    misfit: Misfit,
    run: &Path,
    task: &str,
    from: &Spaces,
    to: &Spaces,
) -> String {
    let (c, run) = (component.label(), run.display());
    match misfit {
        Misfit::Observations => format!(
            "component {c} cannot transfer from {run} to `{task}`: the source saw {} observations of shape {:?}, `{task}` gives {} {:?}, so its {} layers have other shapes",
            from.obs_kind,
            from.obs_shape,
            to.obs_kind,
            to.obs_shape,
            if component == Component::Decoder { "output" } else { "input" },
        ),
        Misfit::Actions => format!(
            "component {c} cannot transfer from {run} to `{task}`: the source has {} actions, `{task}` {}, and the {} has one input or output per action",
            from.actions,
            to.actions,
            if component == Component::Actor { "actor" } else { "transition's input layer" },
        ),
    }
}

/// Mismatched architectures and spaces are the user's to fix (exit code 2); the wrapped
/// errors keep their own hint and class.
impl Diagnostic for TransferError {
    fn hint(&self) -> Option<String> {
        match self {
            TransferError::Run(e) => e.hint(),
            TransferError::Component(e) => e.hint(),
            TransferError::Config(e) => e.hint(),
            TransferError::Architecture { .. } => Some(
                "the architecture comes from the source run; drop the presets or --set values \
                 that change these sections"
                    .into(),
            ),
            TransferError::ComponentSpaces {
                misfit: Misfit::Observations,
                ..
            } => Some(
                "transfer only components that do not read observations (P, R, discount, actor, \
                 critic), or fine-tune on a task with the source's observations"
                    .into(),
            ),
            TransferError::ComponentSpaces {
                misfit: Misfit::Actions,
                ..
            } => Some(
                "transfer only components that do not read actions (S, R, decoder, discount, \
                 critic), or use a task with the same action set (env.atari.full_action_space = \
                 true gives every Atari game 18)"
                    .into(),
            ),
            TransferError::WorldModelSpaces { .. } => Some(
                "compare runs whose observations and actions are the task's (`maps envs list` \
                 shows each task's)"
                    .into(),
            ),
            TransferError::Load { source, .. } => source.hint(),
        }
    }

    fn exit_class(&self) -> ExitClass {
        match self {
            TransferError::Run(e) => e.exit_class(),
            TransferError::Component(e) => e.exit_class(),
            TransferError::Config(e) => e.exit_class(),
            TransferError::Load { source, .. } => source.exit_class(),
            TransferError::Architecture { .. }
            | TransferError::ComponentSpaces { .. }
            | TransferError::WorldModelSpaces { .. } => ExitClass::Usage,
        }
    }
}
