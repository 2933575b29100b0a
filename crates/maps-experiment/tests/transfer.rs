//! Component transfer with a fake agent: the fine-tuning configuration, the architecture and
//! space checks (fine-tuning's and reconstruction's, one check), `transfer.json`, components
//! loaded exactly once (a resumed run does not load them again) and frozen before, exact step
//! and update counts, and a killed fine-tuning run that resumes to the same run.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use maps_config::{Component, Config};
use maps_env::{Action, Observation};
use maps_error::{Diagnostic, DynError, ExitClass};
use maps_experiment::transfer::{Reader, Request, Spaces, TRANSFER_JSON};
use maps_experiment::{
    train, ActMode, Agent, ExperimentError, Fresh, Hooks, LoadReport, Ready, RunDir, Source,
    Summary, Transfer, TransferError, Transferable, UpdateKind, UpdateReport,
};
use maps_replay::SequenceBatch;

/// The counting agent as a fine-tuning target. Its "parameters" are one per component
/// (`param.<label>`); taking components reads the source's `agent.json` and remembers how
/// many updates the source had made.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct Fine {
    inner: CountingAgent,
    /// Every call of `take_components`: the labels asked for.
    taken: Vec<Vec<String>>,
    /// The source agent's update count, read from its file.
    source_updates: Option<u64>,
    frozen: Vec<String>,
    /// Fails `take_components` for this component (as a checkpoint without it would).
    #[serde(skip)]
    missing: Option<Component>,
    /// Calls of `take_components` by this process (not saved, kept by `load`).
    #[serde(skip)]
    calls: u64,
}

impl Fine {
    fn new() -> Self {
        Fine {
            inner: CountingAgent::new(),
            taken: Vec::new(),
            source_updates: None,
            frozen: Vec::new(),
            missing: None,
            calls: 0,
        }
    }
}

fn names(components: &[Component]) -> Vec<String> {
    components.iter().map(|c| c.label().to_string()).collect()
}

impl Transferable for Fine {
    fn take_components(
        &mut self,
        dir: &Path,
        components: &[Component],
    ) -> Result<LoadReport, DynError> {
        self.calls += 1;
        self.taken.push(names(components));
        if let Some(c) = self.missing.filter(|c| components.contains(c)) {
            return Err(fake(std::io::Error::other(format!("no {}", c.label()))));
        }
        let bytes = std::fs::read(dir.join("agent.json")).map_err(fake)?;
        let source: CountingAgent = serde_json::from_slice(&bytes).map_err(fake)?;
        self.source_updates = Some(source.train_calls);
        let (loaded, fresh) = Component::ALL
            .iter()
            .partition::<Vec<Component>, _>(|c| components.contains(c));
        let param = |c: &[Component]| names(c).iter().map(|l| format!("param.{l}")).collect();
        Ok(LoadReport {
            loaded: param(&loaded),
            fresh: param(&fresh),
        })
    }

    fn freeze_components(&mut self, components: &[Component]) {
        self.frozen = names(components);
    }
}

impl Agent for Fine {
    fn act(&mut self, mode: ActMode, obs: &[Observation], is_first: &[bool]) -> Vec<Action> {
        self.inner.act(mode, obs, is_first)
    }
    fn update(&mut self, batch: &SequenceBatch, kind: UpdateKind) -> UpdateReport {
        self.inner.update(batch, kind)
    }
    fn save(&self, dir: &Path) -> Result<(), DynError> {
        let bytes = serde_json::to_vec(self).map_err(fake)?;
        std::fs::write(dir.join("fine.json"), bytes).map_err(fake)
    }
    fn load(&mut self, dir: &Path) -> Result<(), DynError> {
        let bytes = std::fs::read(dir.join("fine.json")).map_err(fake)?;
        let (kill_at, missing, calls) = (self.inner.kill_at, self.missing, self.calls);
        *self = serde_json::from_slice(&bytes).map_err(fake)?;
        (self.inner.kill_at, self.missing, self.calls) = (kill_at, missing, calls);
        Ok(())
    }
    fn snapshot(&mut self, kind: UpdateKind) {
        self.inner.snapshot(kind);
    }
    fn interpolate(&mut self, epsilon: f64) -> Result<(), DynError> {
        self.inner.interpolate(epsilon)
    }
}

/// A finished source run: 1000 steps on the corridor (181 updates), labelled, with a
/// non-default pre-training setting.
fn source_run(name: &str) -> PathBuf {
    let dir = temp_dir(name);
    let c = config(&["label=\"src\"", "pretrain.updates=7"]);
    run(&c, &dir, &mut CountingAgent::new()).unwrap();
    dir
}

/// `maps finetune --from source --components S+P,R --freeze S --task corridor --steps 300
/// --seed 1` with extra `sets`.
fn request(sets: &[&str]) -> Request {
    let mut all = vec!["seed=1".to_string()];
    all.extend(sets.iter().map(|s| s.to_string()));
    Request {
        components: vec!["S+P".into(), "R".into()],
        freeze: vec!["S".into()],
        task: "corridor".into(),
        steps: Some(300),
        presets: vec![],
        sets: all,
    }
}

fn corridor_spaces() -> Spaces {
    let env = make_env("corridor", 0).unwrap();
    Spaces::of_task(&env.observation_space(), &env.action_space())
}

/// [`Transfer::prepare`] of `request` from `source` into the run directory `dir`, with the
/// lent fake `agent` built for the corridor.
fn prepare<'a>(
    source: &Path,
    request: &Request,
    dir: &Path,
    agent: &'a mut Fine,
) -> Result<Ready<&'a mut Fine>, TransferError> {
    Transfer::prepare(Source::open(source)?, request, |_| {
        Ok::<_, TransferError>(Fresh {
            agent,
            spaces: corridor_spaces(),
            run_dir: dir.to_path_buf(),
        })
    })
}

/// What `maps finetune` does, with the fake agent: the transfer prepared (the spaces checked,
/// the agent frozen, the components loaded unless the run resumes), `transfer.json`, training.
fn finetune(
    source: &Path,
    request: &Request,
    dir: &Path,
    agent: &mut Fine,
) -> Result<Summary, TransferError> {
    let Ready { agent, start } = prepare(source, request, dir, agent)?;
    let config = start.config();
    let run = RunDir::open(&start.run_dir, config, &provenance())?;
    let line = start.record(&run)?;
    assert_eq!(line.is_some(), start.loaded().is_some());
    Ok(train(config, &run, agent, &make_env, Hooks::default())?)
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn the_fine_tuning_config_is_the_sources_with_the_request_on_top() {
    let src = source_run("transfer-config");
    let dir = temp_dir("transfer-config-run");
    let mut agent = Fine::new();
    let ready = prepare(&src, &request(&[]), &dir, &mut agent).unwrap();
    let transfer = &ready.start.transfer;
    let c: &Config = transfer.config();
    let source_config = &transfer.source().config;
    assert_eq!(source_config.label, "src");
    assert_eq!(source_config.pretrain.updates, 7);
    // The source's label and [pretrain] do not carry over; the request sets the rest.
    assert_eq!(c.label, "");
    assert_eq!(c.pretrain, config(&[]).pretrain);
    assert_eq!((c.seed, c.train.steps), (1, 300));
    assert_eq!(c.env.task, "corridor");
    // What is not requested stays the source's.
    assert_eq!(c.train.prefill, source_config.train.prefill);
    assert_eq!(c.agent, source_config.agent);
    let canonical = std::fs::canonicalize(&src).unwrap();
    assert_eq!(c.finetune.from, canonical.display().to_string());
    // Parsed once, typed in the configuration; the transfer hands out its lists.
    assert_eq!(
        c.finetune.components,
        [
            Component::Representation,
            Component::Transition,
            Component::Reward
        ]
    );
    assert_eq!(c.finetune.freeze, [Component::Representation]);
    assert_eq!(
        transfer.components(),
        [
            Component::Representation,
            Component::Transition,
            Component::Reward
        ]
    );
    assert_eq!(transfer.frozen(), [Component::Representation]);
    assert_eq!(transfer.run_name(), "corridor-S+P+R");
    assert_eq!(
        transfer.description(),
        format!(
            "fine-tuning on corridor from {} (S+P+R), 300 steps",
            src.display()
        )
    );
    // Prepared in the one order: frozen, then loaded; nothing written yet.
    let loaded = &ready.start.loaded().unwrap().loaded;
    assert_eq!(loaded, &["param.S", "param.P", "param.R"]);
    drop(ready);
    assert_eq!(agent.frozen, ["S"]);
    assert_eq!(agent.taken, [["S", "P", "R"]]);
    assert!(!dir.exists());
    std::fs::remove_dir_all(&src).unwrap();
}

#[test]
fn a_changed_architecture_or_an_unknown_component_is_a_usage_error() {
    let src = source_run("transfer-refusals");
    let dir = temp_dir("transfer-refusals-run");
    let mut agent = Fine::new();
    let mut refused = |request: &Request| {
        prepare(&src, request, &dir, &mut agent)
            .map(|_| ())
            .unwrap_err()
    };
    let e = refused(&request(&["agent.rssm.deter=8", "agent.heads.units=50"]));
    assert!(matches!(e, TransferError::Architecture { .. }), "{e:?}");
    assert_eq!(
        e.to_string(),
        "the fine-tuning run would change the architecture of the source run (agent.rssm, \
         agent.heads)"
    );
    assert_eq!(
        e.hint().as_deref(),
        Some(
            "the architecture comes from the source run; drop the presets or --set values that \
             change these sections"
        )
    );
    assert_eq!(e.exit_class(), ExitClass::Usage);

    let mut bad = request(&[]);
    bad.freeze = vec!["S+Q".into()];
    let e = refused(&bad);
    assert_eq!(e.to_string(), "unknown component `Q`");
    assert!(e
        .hint()
        .unwrap()
        .starts_with("components are S (representation)"));
    assert_eq!(e.exit_class(), ExitClass::Usage);
    // Refused before the agent was asked for.
    assert!(agent.frozen.is_empty() && agent.taken.is_empty());

    // A source that is no run, or a run without a checkpoint.
    let missing = src.join("nothing");
    let e = Source::open(&missing).unwrap_err();
    assert!(matches!(e, ExperimentError::NoRunDir { .. }), "{e:?}");
    let empty = temp_dir("transfer-no-checkpoint");
    RunDir::open(&empty, &config(&[]), &provenance()).unwrap();
    let e = Source::open(&empty).unwrap_err();
    assert!(matches!(e, ExperimentError::NoCheckpoint { .. }), "{e:?}");
    assert_eq!(e.exit_class(), ExitClass::Usage);
    std::fs::remove_dir_all(&src).unwrap();
    std::fs::remove_dir_all(&empty).unwrap();
}

/// One check for fine-tuning and reconstruction: a component that reads observations needs
/// the source's kind and shape, one that reads actions the source's count; the world model
/// (reconstruction) reads both.
#[test]
fn components_that_cannot_read_the_task_are_refused_by_name() {
    let src = source_run("transfer-spaces");
    let source = Source::open(&src).unwrap();
    let same = corridor_spaces();
    assert_eq!(
        same,
        Spaces {
            obs_kind: "symbolic".into(),
            obs_shape: [1, LEN, 1],
            actions: 3
        }
    );
    let wider = Spaces {
        obs_shape: [1, 7, 1],
        ..same.clone()
    };
    let more = Spaces {
        actions: 4,
        ..same.clone()
    };
    let check = |to: &Spaces, labels: &str| {
        let components = Component::parse_list(&[labels]).unwrap();
        source.check_spaces("t", to, Reader::Transfer(&components))
    };
    for labels in ["all", "none"] {
        check(&same, labels).unwrap();
    }
    check(&wider, "P+R+discount+actor+critic").unwrap();
    check(&more, "S+R+decoder+discount+critic").unwrap();
    let dir = src.display();
    let cases = [
        (&wider, "R+S", format!("component S cannot transfer from {dir} to `t`: the source saw symbolic observations of shape [1, 6, 1], `t` gives symbolic [1, 7, 1], so its input layers have other shapes")),
        (&wider, "decoder", format!("component decoder cannot transfer from {dir} to `t`: the source saw symbolic observations of shape [1, 6, 1], `t` gives symbolic [1, 7, 1], so its output layers have other shapes")),
        (&more, "R+P", format!("component P cannot transfer from {dir} to `t`: the source has 3 actions, `t` 4, and the transition's input layer has one input or output per action")),
        (&more, "actor", format!("component actor cannot transfer from {dir} to `t`: the source has 3 actions, `t` 4, and the actor has one input or output per action")),
    ];
    for (to, labels, message) in cases {
        let e = check(to, labels).unwrap_err();
        assert_eq!(e.to_string(), message);
        assert_eq!(e.exit_class(), ExitClass::Usage);
        assert!(e
            .hint()
            .unwrap()
            .starts_with("transfer only components that do not read"));
    }

    // Preparing a fine-tuning run checks the agent's spaces before it freezes or loads.
    let mut agent = Fine::new();
    let e = Transfer::prepare(source.clone(), &request(&[]), |_| {
        Ok::<_, TransferError>(Fresh {
            agent: &mut agent,
            spaces: wider.clone(),
            run_dir: src.join("never"),
        })
    })
    .map(|_| ())
    .unwrap_err();
    assert!(matches!(e, TransferError::ComponentSpaces { .. }), "{e:?}");
    assert!(agent.frozen.is_empty() && agent.taken.is_empty());

    let reconstruct =
        |to: &Spaces| source.check_spaces("t", to, Reader::Reconstruct { label: "a" });
    reconstruct(&same).unwrap();
    for to in [&wider, &more] {
        let e = reconstruct(to).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "the world model of {dir} (`a`) reads symbolic observations [1, 6, 1] and 3 \
                 actions; `t` has symbolic {:?} and {}",
                to.obs_shape, to.actions
            )
        );
        assert_eq!(e.exit_class(), ExitClass::Usage);
    }
    std::fs::remove_dir_all(&src).unwrap();
}

/// The whole fine-tuning run on the fake agent: the components frozen and loaded once, from
/// the source's checkpoint, `transfer.json` as `maps finetune` writes it, the training loop's
/// exact counts, and a replay holding the run's own steps only.
#[test]
fn a_fine_tuning_run_loads_once_records_the_transfer_and_trains() {
    let src = source_run("transfer-run-source");
    let dir = temp_dir("transfer-run");
    let mut agent = Fine::new();
    let s = finetune(&src, &request(&[]), &dir, &mut agent).unwrap();

    assert_eq!(agent.frozen, ["S"]);
    assert_eq!(agent.calls, 1);
    assert_eq!(agent.taken, [["S", "P", "R"]]);
    assert_eq!(agent.source_updates, Some(181));
    // The train loop's counts: 300 steps, 1 update after the 100-step prefill, then 2 every
    // 10 steps.
    assert_eq!((s.step, s.updates), (300, 1 + (300 - 100) / 10 * 2));
    assert_eq!(agent.inner.train_calls, s.updates);
    assert_eq!(agent.inner.act_train, 200);

    let canonical = std::fs::canonicalize(&src).unwrap();
    assert_eq!(
        read_json(&dir.join(TRANSFER_JSON)),
        serde_json::json!({
            "source_run": canonical.display().to_string(),
            "source_phase": "train",
            "source_tasks": ["corridor"],
            "source_step": 1000,
            "source_updates": 181,
            "components": ["S", "P", "R"],
            "frozen": ["S"],
            "loaded": ["param.S", "param.P", "param.R"],
            "fresh": ["param.decoder", "param.discount", "param.actor", "param.critic"],
        })
    );
    let config = read(&dir, "config.toml");
    assert!(
        config.contains("components = [\"S\", \"P\", \"R\"]"),
        "{config}"
    );
    // No step of the source reaches the fine-tuning replay: the first observation, 300
    // steps, and the first observation of every episode after the first.
    let state = read_json(&dir.join("checkpoint/state.json"));
    assert_eq!(state["replay_added"], 301 + s.train_episodes);

    // Run again (finished) and extended: the run's own checkpoint has everything, so the
    // components are not loaded again and transfer.json stays as it was.
    let before = read(&dir, TRANSFER_JSON);
    let mut again = Fine::new();
    let longer = Request {
        steps: Some(400),
        ..request(&[])
    };
    let s = finetune(&src, &longer, &dir, &mut again).unwrap();
    assert_eq!(s.step, 400);
    assert_eq!(again.calls, 0);
    // Its state came back from the checkpoint: the components taken once, S frozen.
    assert_eq!(again.taken, [["S", "P", "R"]]);
    assert_eq!(again.frozen, ["S"]);
    assert_eq!(read(&dir, TRANSFER_JSON), before);
    std::fs::remove_dir_all(&src).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Killed after its checkpoint of step 200, the fine-tuning run resumes without loading the
/// components again and ends as an uninterrupted one; killed before its first checkpoint, it
/// starts from the source again.
#[test]
fn a_killed_fine_tuning_run_resumes_to_the_same_run() {
    quiet_kills();
    let src = source_run("transfer-kill-source");
    let whole = temp_dir("transfer-kill-whole");
    let mut a = Fine::new();
    finetune(&src, &request(&[]), &whole, &mut a).unwrap();

    let parts = temp_dir("transfer-kill-parts");
    let kill = |at: u64| {
        let mut killed = Fine::new();
        killed.inner.kill_at = Some(at);
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let _ = finetune(&src, &request(&[]), &parts, &mut killed);
        }));
        assert!(result.is_err(), "the run was not killed");
        killed.calls
    };
    // Acting starts after the 100-step prefill: the 50th action is at step 150 (no
    // checkpoint yet), so the next start loads the components again; the 150th at step 250
    // (after the checkpoint of step 200).
    assert_eq!(kill(50), 1);
    assert_eq!(kill(150), 1);
    let mut b = Fine::new();
    let s = finetune(&src, &request(&[]), &parts, &mut b).unwrap();
    assert_eq!(s.resumed_from, Some(200));
    // The resumed agent is the checkpoint's, which took the components before step 200.
    assert_eq!(b.calls, 0);
    assert_eq!(b.taken, [["S", "P", "R"]]);
    assert_eq!(
        (a.inner.train_calls, a.inner.act_train, a.inner.draws),
        (b.inner.train_calls, b.inner.act_train, b.inner.draws)
    );
    assert_eq!(read(&whole, "episodes.csv"), read(&parts, "episodes.csv"));
    assert_eq!(
        metrics_without_timing(&whole),
        metrics_without_timing(&parts)
    );
    assert_eq!(read(&whole, TRANSFER_JSON), read(&parts, TRANSFER_JSON));
    for d in [&src, &whole, &parts] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

/// The agent's error of taking the components is the cause of a transfer error that names
/// the source's agent files; its class and hint are the agent's.
#[test]
fn an_agent_that_cannot_take_a_component_fails_the_transfer_with_its_error() {
    let src = source_run("transfer-load-error");
    let dir = temp_dir("transfer-load-error-run");
    let mut agent = Fine::new();
    agent.missing = Some(Component::Reward);
    let e = finetune(&src, &request(&[]), &dir, &mut agent).unwrap_err();
    let agent_dir = src.join("checkpoint").join("agent");
    assert_eq!(
        e.to_string(),
        format!("cannot transfer from {}", agent_dir.display())
    );
    assert_eq!(
        maps_error::chain_message(&e),
        format!(
            "cannot transfer from {}: cannot access the fake agent's file: no R",
            agent_dir.display()
        )
    );
    assert_eq!(e.exit_class(), ExitClass::Failure);
    // Nothing was written: the run directory is not even made.
    assert!(!dir.exists());
    std::fs::remove_dir_all(&src).unwrap();
}
