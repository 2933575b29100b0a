//! The bridge against ale-py itself and against an independent Python reference of the
//! DreamerV2 pipeline (python/atari_reference.py). Needs Python with gymnasium and ale-py;
//! skipped with a reason otherwise, a failure with MAPS_REQUIRE_ALE=1.

mod common;

use common::{actions, ale_available, assert_same, bridge, reference};
use maps_env::{Env, ObsKind};
use maps_gym::{AtariConfig, GymEnv, Transport, VecEnv};

/// An identity pipeline (one frame per step, no no-ops, native size) equals stepping the
/// Gymnasium ALE env directly: rewards, flags, lives and full frames, sticky actions included.
///
/// One documented difference: like Gymnasium's AtariPreprocessing (and so DreamerV2), the
/// step that ends an episode does not capture the screen, so its frame is the previous one.
#[test]
fn identity_pipeline_equals_direct_ale_stepping() {
    if !ale_available() {
        return;
    }
    let config = AtariConfig {
        frameskip: 1,
        noops: 0,
        size: [210, 160],
        max_frames: 400,
        ..AtariConfig::default()
    };
    // Rewards at steps 268, 314 and 360; truncation at 400.
    let acts = actions(18, 420, 3);
    let ours = bridge(
        "gym:ALE/SpaceInvaders-v5",
        11,
        &acts,
        &config,
        Transport::Pipe,
    );
    let mut theirs = reference("ALE/SpaceInvaders-v5", 11, &acts, &config, "direct");
    for i in 1..theirs.len() {
        if theirs[i].terminated || theirs[i].truncated {
            theirs[i].frame = theirs[i - 1].frame.clone();
        }
    }
    assert_same(&ours, &theirs);
    // The 400-frame limit must have truncated an episode, or the flags went untested.
    assert!(
        ours.iter().any(|r| r.truncated),
        "no truncation in the rollout"
    );
    assert!(
        ours.iter().any(|r| r.reward > 0.0),
        "no reward in the rollout"
    );
}

/// The default (thesis) pipeline: RGB, full action set, 64×64, sticky actions, no-op starts.
#[test]
fn default_pipeline_equals_the_python_reference() {
    if !ale_available() {
        return;
    }
    let config = AtariConfig::default();
    let acts = actions(18, 300, 2);
    let ours = bridge(
        "gym:ALE/SpaceInvaders-v5",
        3,
        &acts,
        &config,
        Transport::SharedMemory,
    );
    let theirs = reference("ALE/SpaceInvaders-v5", 3, &acts, &config, "pipeline");
    assert_same(&ours, &theirs);
    assert!(
        ours.iter().any(|r| r.reward > 0.0),
        "no reward in the rollout"
    );
}

/// Grayscale, minimal actions, terminal on life loss and a short frame limit, so that both
/// flags and several resets occur.
#[test]
fn variant_pipeline_equals_the_python_reference() {
    if !ale_available() {
        return;
    }
    let config = AtariConfig {
        grayscale: true,
        full_action_space: false,
        life_loss_terminal: true,
        max_frames: 1200,
        frameskip: 3,
        ..AtariConfig::default()
    };
    // A life is lost at step 273 and the next episode is truncated at step 671.
    let acts = actions(6, 700, 3);
    let theirs = reference("ALE/SpaceInvaders-v5", 4, &acts, &config, "pipeline");
    let ours = bridge(
        "gym:ALE/SpaceInvaders-v5",
        4,
        &acts,
        &config,
        Transport::SharedMemory,
    );
    assert_same(&ours, &theirs);
    assert!(
        ours.iter().any(|r| r.terminated),
        "no life lost in the rollout"
    );
    assert!(
        ours.iter().any(|r| r.truncated),
        "no truncation in the rollout"
    );
}

#[test]
fn spaces_and_seeding() {
    if !ale_available() {
        return;
    }
    let gray = AtariConfig {
        grayscale: true,
        full_action_space: false,
        ..AtariConfig::default()
    };
    let mut env = GymEnv::new("gym:ALE/SpaceInvaders-v5", &gray, 5).unwrap();
    assert_eq!(env.id(), "gym:ALE/SpaceInvaders-v5");
    assert_eq!(env.observation_space().kind, ObsKind::Gray);
    assert_eq!(env.observation_space().shape, [64, 64, 1]);
    assert_eq!(env.action_space().n, 6);
    assert_eq!(
        env.action_meanings().unwrap()[..2],
        ["NOOP".to_string(), "FIRE".to_string()]
    );
    assert_eq!(env.handshake().game.as_deref(), Some("space_invaders"));
    // Built with seed 5: the first reset(None) is reset(Some(5)).
    let first = env.reset(None).unwrap();
    assert!(env.observation_space().contains(&first));
    let again = GymEnv::new("gym:ALE/SpaceInvaders-v5", &gray, 0)
        .unwrap()
        .reset(Some(5))
        .unwrap();
    assert_eq!(first, again);
    // Misuse is an EnvError, not a Python exception.
    assert!(env.step(6).is_err());
}

/// Auto-reset: every environment of a vector behaves like a lone environment with the same
/// seed that is reset by hand after each episode, and `reset_obs` appears exactly at ends.
#[test]
fn vec_env_steps_like_single_envs_with_auto_reset() {
    if !ale_available() {
        return;
    }
    for transport in [Transport::SharedMemory, Transport::Pipe] {
        vec_env_auto_reset(transport);
    }
}

fn vec_env_auto_reset(transport: Transport) {
    let config = AtariConfig {
        max_frames: 80,
        ..AtariConfig::default()
    };
    let tasks = vec!["gym:ALE/SpaceInvaders-v5".to_string(); 2];
    let mut vec = VecEnv::with_transport(&tasks, &config, 42, transport).unwrap();
    assert!(vec.envs().iter().all(|e| e.transport() == transport));
    let first = vec.reset(None).unwrap();
    let per_env: Vec<Vec<usize>> = (0..2).map(|i| actions(18, 30, 10 + i as u64)).collect();
    let mut singles: Vec<GymEnv> = (0..2)
        .map(|i| {
            let seed = maps_gym::env_seed(42, i);
            GymEnv::with_transport("gym:ALE/SpaceInvaders-v5", &config, seed, transport).unwrap()
        })
        .collect();
    for (i, env) in singles.iter_mut().enumerate() {
        assert_eq!(env.try_reset(None).unwrap(), first[i]);
    }
    let mut resets = 0;
    for t in 0..30 {
        let acts: Vec<usize> = per_env.iter().map(|a| a[t]).collect();
        let steps = vec.step(&acts).unwrap();
        for (i, s) in steps.iter().enumerate() {
            let lone = singles[i].try_step(acts[i]).unwrap();
            assert_eq!(s.step, lone, "env {i} step {t}");
            assert_eq!(s.reset_obs.is_some(), lone.done(), "env {i} step {t}");
            if lone.done() {
                resets += 1;
                assert_eq!(
                    s.reset_obs.as_ref().unwrap(),
                    &singles[i].try_reset(None).unwrap()
                );
            }
        }
    }
    // 80 frames = 20 steps minus the no-op frames: each env truncated at least once.
    assert!(resets >= 2, "only {resets} resets");
}

/// `reset_some` and `step_some` (no auto-reset, every episode seeded by the caller, a subset
/// of environments per call) equal lone environments driven the same way, and misuse is an
/// error, not a desynchronised worker.
#[test]
fn vec_env_steps_subsets_without_auto_reset() {
    if !ale_available() {
        return;
    }
    let config = AtariConfig {
        max_frames: 80,
        ..AtariConfig::default()
    };
    let task = "gym:ALE/SpaceInvaders-v5";
    let tasks = vec![task.to_string(); 3];
    let mut vec = VecEnv::with_seeds(&tasks, &config, &[5, 6, 7], Transport::default()).unwrap();
    let mut singles: Vec<GymEnv> = [5, 6, 7]
        .iter()
        .map(|&s| GymEnv::new(task, &config, s).unwrap())
        .collect();
    let episode_seed = |i: usize, episode: u64| 1000 * i as u64 + episode;
    let first = vec
        .reset_some(&[(2, Some(episode_seed(2, 0))), (0, Some(episode_seed(0, 0)))])
        .unwrap();
    assert_eq!(
        first[0],
        singles[2].try_reset(Some(episode_seed(2, 0))).unwrap()
    );
    assert_eq!(
        first[1],
        singles[0].try_reset(Some(episode_seed(0, 0))).unwrap()
    );
    // Environment 1 was never reset: stepping it is refused before anything is sent.
    assert!(matches!(
        vec.step_some(&[(0, 1), (1, 1)]),
        Err(maps_gym::GymError::NotReset { .. })
    ));
    assert!(vec.step_some(&[(0, 1), (0, 1)]).is_err());
    assert!(vec.step_some(&[(3, 1)]).is_err());

    let mut episodes = [0u64; 3];
    let mut ends = 0;
    let per_env: Vec<Vec<usize>> = (0..3).map(|i| actions(18, 40, 20 + i as u64)).collect();
    for t in 0..40 {
        let acts = [(0, per_env[0][t]), (2, per_env[2][t])];
        let steps = vec.step_some(&acts).unwrap();
        let mut resets = Vec::new();
        for (&(i, a), s) in acts.iter().zip(&steps) {
            assert_eq!(s, &singles[i].try_step(a).unwrap(), "env {i} step {t}");
            if s.done() {
                ends += 1;
                episodes[i] += 1;
                resets.push((i, Some(episode_seed(i, episodes[i]))));
            }
        }
        // Without a reset, a finished environment refuses its next step.
        if let Some(&(i, _)) = resets.first() {
            assert!(vec.step_some(&[(i, 0)]).is_err());
        }
        for ((i, seed), obs) in resets.iter().zip(vec.reset_some(&resets).unwrap()) {
            assert_eq!(obs, singles[*i].try_reset(*seed).unwrap(), "env {i} reset");
        }
    }
    // 80 frames = 20 steps minus the no-op frames: each stepped env truncated at least once.
    assert!(ends >= 2, "only {ends} episode ends");
}

/// The ROMs of the target and of the substitute pre-training games are bundled.
#[test]
fn task_group_games_start() {
    if !ale_available() {
        return;
    }
    let mut tasks = maps_gym::task_group("atari-similar-multi").unwrap();
    tasks.extend(maps_gym::task_group("atari-target").unwrap());
    let mut vec = VecEnv::with_tasks(&tasks, &AtariConfig::default(), 0).unwrap();
    let obs = vec.reset(None).unwrap();
    assert_eq!(obs.len(), 4);
    let games: Vec<_> = vec
        .envs()
        .iter()
        .map(|e| e.handshake().game.clone().unwrap())
        .collect();
    assert_eq!(
        games,
        ["galaxian", "phoenix", "demon_attack", "space_invaders"]
    );
    vec.step(&[1, 1, 1, 1]).unwrap();
}
