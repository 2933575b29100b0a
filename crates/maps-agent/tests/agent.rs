//! The `Dreamer` agent end to end on tiny networks: acting, updating, determinism, exact
//! resume from a checkpoint, checkpoint errors and component transfer.

use maps_agent::agent::Dreamer;
use maps_agent::checkpoint::{CheckpointError, ComponentPrefixes};
use maps_config::Component;
use maps_env::{ActionSpace, ObsKind, Observation, ObservationSpace};
use maps_experiment::{ActMode, Agent};
use maps_replay::SequenceBatch;
use tch::Tensor;

fn config(sets: &[&str]) -> maps_config::AgentConfig {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    maps_config::resolve(&["microgrid,tiny"], &sets)
        .unwrap()
        .0
        .agent
}

fn space() -> ObservationSpace {
    ObservationSpace {
        kind: ObsKind::Symbolic,
        shape: [7, 7, 3],
        high: 255,
    }
}

/// A deterministic pseudo-random batch with an episode boundary inside a sequence.
fn batch(b: usize, t: usize, salt: u64) -> SequenceBatch {
    let mut x = 0x1234_5678u64 ^ salt;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let steps = b * t;
    let mut is_first = vec![false; steps];
    for i in 0..b {
        is_first[i * t] = true;
    }
    is_first[t / 2] = true;
    let mut is_terminal = vec![false; steps];
    is_terminal[t / 2 - 1] = true;
    SequenceBatch {
        batch: b,
        length: t,
        obs_kind: ObsKind::Symbolic,
        obs_shape: [7, 7, 3],
        obs: (0..steps * 147).map(|_| (next() % 11) as u8).collect(),
        action: (0..steps)
            .map(|i| if is_first[i] { 0 } else { (next() % 7) as u32 })
            .collect(),
        reward: (0..steps)
            .map(|i| {
                if is_first[i] {
                    0.0
                } else {
                    (next() % 3) as f32 * 0.5
                }
            })
            .collect(),
        is_first,
        is_last: vec![false; steps],
        is_terminal,
        task: vec![0; b],
    }
}

fn obs(v: u8) -> Observation {
    Observation::new(ObsKind::Symbolic, [7, 7, 3], vec![v; 147])
}

/// libtorch's generator is global and the agent seeds it before each act and update: tests
/// that compare two runs take turns, so that a test on another thread (under `cargo test`; each
/// test of `cargo nextest` has its own process) cannot draw in between.
static SEED: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn turn() -> std::sync::MutexGuard<'static, ()> {
    SEED.lock().unwrap_or_else(|e| e.into_inner())
}

fn agent(sets: &[&str], seed: u64) -> Dreamer {
    Dreamer::new(&config(sets), &space(), &ActionSpace { n: 7 }, seed).unwrap()
}

fn params_equal(a: &Dreamer, b: &Dreamer, prefix: &str) -> bool {
    let (va, vb) = (a.vs.variables(), b.vs.variables());
    va.iter()
        .filter(|(n, _)| n.starts_with(prefix))
        .all(|(n, t)| t.equal(&vb[n]))
}

#[test]
fn acts_and_trains_with_finite_metrics() {
    let _turn = turn();
    let mut a = agent(&[], 0);
    let acts = a.act(
        ActMode::Train,
        &[obs(1), obs(2), obs(3)],
        &[true, true, true],
    );
    assert_eq!(acts.len(), 3);
    assert!(acts.iter().all(|&x| x < 7));
    let eval = a.act(ActMode::Eval, &[obs(1)], &[true]);
    assert!(eval[0] < 7);
    let before = a.vs.variables()["world_model.rssm.gru.linear.weight"].copy();
    let metrics = a.train_step(&batch(4, 8, 0));
    assert!(metrics.iter().all(|(_, v)| v.is_finite()), "{metrics:?}");
    let names: Vec<&str> = metrics.iter().map(|(n, _)| n.as_str()).collect();
    for key in [
        "model_loss",
        "model_kl",
        "actor_loss",
        "critic_loss",
        "actor_entropy",
    ] {
        assert!(names.contains(&key), "{key} missing from {names:?}");
    }
    assert!(!before.equal(&a.vs.variables()["world_model.rssm.gru.linear.weight"]));
    // The slow critic is copied from the critic on the first update.
    assert!(params_equal_prefix_pair(&a, "critic.", "slow_critic."));
}

fn params_equal_prefix_pair(a: &Dreamer, p: &str, q: &str) -> bool {
    let v = a.vs.variables();
    v.iter()
        .filter_map(|(n, t)| n.strip_prefix(p).map(|rest| (rest, t)))
        .all(|(rest, t)| t.equal(&v[&format!("{q}{rest}")]))
}

#[test]
fn same_seed_same_run_and_other_seed_other_run() {
    let _turn = turn();
    let run = |seed| {
        let mut a = agent(&[], seed);
        let acts = a.act(ActMode::Train, &[obs(4), obs(5)], &[true, true]);
        let m = a.train_step(&batch(4, 8, 1));
        (acts, m, a)
    };
    let (acts1, m1, a1) = run(3);
    let (acts2, m2, a2) = run(3);
    assert_eq!(acts1, acts2);
    assert_eq!(m1, m2);
    assert!(params_equal(&a1, &a2, ""));
    let (_, m3, _) = run(4);
    assert_ne!(m1, m3);
}

#[test]
fn resume_from_a_checkpoint_continues_exactly() {
    let _turn = turn();
    let dir = std::env::temp_dir().join(format!("maps-agent-resume-{}", std::process::id()));
    let mut a = agent(&[], 5);
    a.act(ActMode::Train, &[obs(1), obs(2)], &[true, true]);
    a.train_step(&batch(4, 8, 2));
    a.save(&dir).unwrap();
    let acts_a = a.act(ActMode::Train, &[obs(3), obs(4)], &[false, false]);
    let m_a = a.train_step(&batch(4, 8, 3));

    let mut b = agent(&[], 99); // other seed and init: everything must come from the file
    b.load(&dir).unwrap();
    let acts_b = b.act(ActMode::Train, &[obs(3), obs(4)], &[false, false]);
    let m_b = b.train_step(&batch(4, 8, 3));
    assert_eq!(acts_a, acts_b);
    assert_eq!(m_a, m_b);
    assert!(params_equal(&a, &b, ""));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn loading_a_checkpoint_of_another_architecture_names_the_tensor_and_both_shapes() {
    let _turn = turn();
    let dir = std::env::temp_dir().join(format!("maps-agent-shape-{}", std::process::id()));
    agent(&[], 0).save(&dir).unwrap();
    let mut other = agent(&["agent.rssm.deter=24"], 0);
    let err = other.load_from(&dir).unwrap_err();
    match &err {
        CheckpointError::Shape {
            name,
            expected,
            found,
            ..
        } => {
            assert!(name.starts_with("param."), "{name}");
            assert_ne!(expected, found);
        }
        e => panic!("expected a shape error, got {e}"),
    }
    assert!(maps_error::Diagnostic::hint(&err).is_some_and(|h| h.contains("architecture")));
    let err = other.load_from(&dir.join("nowhere")).unwrap_err();
    assert!(matches!(err, CheckpointError::Io { .. }), "{err}");
    assert!(
        maps_error::Diagnostic::is_usage(&err),
        "a missing file is the user's to fix"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A save on a full disk (`/dev/full` where the checkpoint's temporary file goes: every write
/// fails with ENOSPC) is the write's I/O error with the full-disk hint and a failure's class,
/// not a checkpoint that does not load ("is this a maps agent checkpoint?").
#[cfg(target_os = "linux")]
#[test]
fn a_save_on_a_full_disk_is_an_io_error_of_the_write() {
    let _turn = turn();
    use maps_error::{Diagnostic, ExitClass};
    let dir = std::env::temp_dir().join(format!("maps-agent-full-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::os::unix::fs::symlink("/dev/full", dir.join("agent.safetensors.tmp")).unwrap();
    let err = agent(&[], 0).save_to(&dir).unwrap_err();
    match &err {
        CheckpointError::Io { action, source, .. } => {
            assert_eq!(*action, "write");
            assert_eq!(source.kind(), std::io::ErrorKind::StorageFull);
        }
        e => panic!("expected the write's I/O error, got {e:?}"),
    }
    assert_eq!(
        err.to_string(),
        format!(
            "cannot write {}",
            dir.join("agent.safetensors.tmp").display()
        )
    );
    assert_eq!(
        err.hint().as_deref(),
        Some("the disk is full: free space on it")
    );
    assert_eq!(err.exit_class(), ExitClass::Failure);
    // Through the `Agent` trait: the same error, whole.
    let dynamic = Agent::save(&agent(&[], 0), &dir).unwrap_err();
    assert!(
        matches!(dynamic.downcast_ref(), Some(CheckpointError::Io { .. })),
        "{dynamic}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn component_transfer_loads_only_the_chosen_prefixes() {
    let _turn = turn();
    let dir = std::env::temp_dir().join(format!("maps-agent-transfer-{}", std::process::id()));
    let mut source = agent(&[], 1);
    source.train_step(&batch(4, 8, 4));
    source.save(&dir).unwrap();
    let fresh = agent(&[], 2);
    let mut target = agent(&[], 2);
    let mut prefixes: Vec<&str> = Component::Transition.prefixes().to_vec();
    prefixes.extend(Component::Reward.prefixes());
    let report = target.load_components(&dir, &prefixes).unwrap();
    assert!(report
        .loaded
        .iter()
        .all(|n| prefixes.iter().any(|p| n.starts_with(p))));
    assert!(report
        .loaded
        .contains(&"world_model.rssm.gru.norm.weight".to_string()));
    assert!(report
        .fresh
        .contains(&"world_model.encoder.layers.0.weight".to_string()));
    assert!(report.fresh.contains(&"actor.out.weight".to_string()));
    assert_eq!(
        report.loaded.len() + report.fresh.len(),
        target.vs.variables().len()
    );
    for p in &prefixes {
        assert!(params_equal(&target, &source, p));
    }
    assert!(params_equal(&target, &fresh, "world_model.encoder."));
    assert!(params_equal(&target, &fresh, "actor."));
    let err = target
        .load_components(&dir, &["world_model.nothing."])
        .unwrap_err();
    assert!(matches!(err, CheckpointError::UnknownPrefix { .. }));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn frozen_components_stay_fixed_while_the_rest_trains() {
    let _turn = turn();
    let mut a = agent(&[], 3);
    let before = agent(&[], 3);
    let frozen = Component::Transition.prefixes();
    a.freeze(frozen);
    a.train_step(&batch(4, 8, 5));
    a.train_step(&batch(4, 8, 6));
    for p in frozen {
        assert!(params_equal(&a, &before, p), "{p} changed while frozen");
    }
    assert!(!params_equal(&a, &before, "world_model.encoder."));
    assert!(!params_equal(&a, &before, "actor."));
    assert!(!params_equal(&a, &before, "critic."));
}

#[test]
fn tensors_are_plain_f32_on_the_cpu_by_default() {
    let _turn = turn();
    let a = agent(&[], 0);
    let w = &a.vs.variables()["world_model.rssm.img_in.weight"];
    assert_eq!(w.kind(), tch::Kind::Float);
    assert_eq!(w.device(), tch::Device::Cpu);
    // Glorot-uniform bound sqrt(6 / (fan_in + fan_out)), zero bias.
    let size = w.size();
    let bound = (6.0 / (size[0] + size[1]) as f64).sqrt();
    assert!(w.abs().max().double_value(&[]) <= bound);
    assert!(
        a.vs.variables()["world_model.rssm.img_in.bias"].equal(&Tensor::zeros(
            [size[0]],
            (tch::Kind::Float, tch::Device::Cpu)
        ))
    );
}
