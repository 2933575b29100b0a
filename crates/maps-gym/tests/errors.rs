//! Error cases and user-registered environments. These need environment variables
//! (MAPS_PYTHON, PYTHONPATH) for the workers, so they run one after another in a single test
//! of this binary; other test binaries are separate processes and unaffected.

mod common;

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::Command;

use common::{ale_available, temp_path};
use maps_env::{Env, EnvError, ObsKind};
use maps_error::Diagnostic;
use maps_gym::{AtariConfig, GymEnv, GymError};

/// A user package with a generic image env and two ALE subclasses, one with a ROM ALE lacks.
const USER_MODULE: &str = r#"
import gymnasium as gym
import numpy as np
from ale_py.env import AtariEnv


class Blink(gym.Env):
    """A 6x8 RGB frame filled with the step counter; reward = action; ends every 5 steps."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(0, 255, (6, 8, 3), np.uint8)
        self.action_space = gym.spaces.Discrete(3)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = int(self.np_random.integers(0, 100)) * 5
        return self.obs(), {}

    def obs(self):
        return np.full((6, 8, 3), self.t % 256, np.uint8)

    def step(self, action):
        self.t += 1
        return self.obs(), float(action), self.t % 5 == 0, False, {}


class MyInvaders(AtariEnv):
    pass


gym.register("MapsUser/Blink-v0", entry_point=Blink)
gym.register("MapsUser/MyInvaders-v0", entry_point=MyInvaders, kwargs=dict(game="space_invaders"))
gym.register("MapsUser/Pepsi-v0", entry_point=MyInvaders, kwargs=dict(game="pepsi_invaders"))
"#;

fn wrapper(name: &str, body: &str) -> String {
    let path = root().join(name);
    std::fs::write(&path, format!("#!/bin/sh\n{body}\n")).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    path.to_string_lossy().into_owned()
}

/// This test's scratch folder, removed at its end.
fn root() -> std::path::PathBuf {
    let root = temp_path("errors");
    std::fs::create_dir_all(&root).unwrap();
    root
}

fn real_python() -> String {
    let out = Command::new(maps_gym::python_interpreter())
        .args(["-c", "import sys; print(sys.executable)"])
        .output()
        .unwrap();
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

fn kill(pid: u32) {
    let killed = Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
}

fn make_err(task: &str) -> GymError {
    GymEnv::new(task, &AtariConfig::default(), 0).expect_err("expected an error")
}

#[test]
fn error_cases_and_user_environments() {
    if !ale_available() {
        return;
    }
    let python = real_python();
    let saved = std::env::var_os("MAPS_PYTHON");

    // No interpreter.
    std::env::set_var("MAPS_PYTHON", "/nonexistent/python3");
    let e = make_err("gym:ALE/Pong-v5");
    assert!(matches!(e, GymError::PythonNotFound { .. }), "{e}");
    assert!(e.hint().unwrap().contains("MAPS_PYTHON"), "{e}");

    // No gymnasium: -S hides site-packages.
    std::env::set_var(
        "MAPS_PYTHON",
        wrapper("py-nosite", &format!("exec {python} -S \"$@\"")),
    );
    let e = make_err("gym:ALE/Pong-v5");
    assert!(
        matches!(&e, GymError::MissingPackage { package, .. } if package == "gymnasium"),
        "{e}"
    );
    assert!(
        e.hint()
            .unwrap()
            .contains("pip install gymnasium==1.4.0 ale-py==0.12.1"),
        "{e}"
    );

    // gymnasium without ale-py.
    let no_ale = "import sys, runpy; sys.modules['ale_py'] = None; sys.argv = sys.argv[1:]; \
                  runpy.run_path(sys.argv[0], run_name='__main__')";
    std::env::set_var(
        "MAPS_PYTHON",
        wrapper("py-noale", &format!("exec {python} -c \"{no_ale}\" \"$@\"")),
    );
    let e = make_err("gym:ALE/Pong-v5");
    assert!(
        matches!(&e, GymError::MissingPackage { package, .. } if package == "ale-py"),
        "{e}"
    );

    // A worker that dies at once: its exit status and stderr reach the error.
    std::env::set_var(
        "MAPS_PYTHON",
        wrapper("py-dies", "echo 'custom failure text' >&2; exit 3"),
    );
    let e = make_err("gym:ALE/Pong-v5");
    match &e {
        GymError::WorkerCrashed {
            status,
            stderr_tail,
            ..
        } => {
            assert!(status.contains('3'), "{e}");
            assert!(stderr_tail.contains("custom failure text"), "{e}");
        }
        other => panic!("expected a crash, got {other}"),
    }
    match saved {
        Some(v) => std::env::set_var("MAPS_PYTHON", v),
        None => std::env::remove_var("MAPS_PYTHON"),
    }

    // Unknown ids get close suggestions.
    let e = make_err("gym:ALE/SpaceInvader-v5");
    assert!(
        matches!(&e, GymError::UnknownId { suggestions, .. } if suggestions.contains(&"ALE/SpaceInvaders-v5".to_string())),
        "{e}"
    );
    assert!(
        e.hint()
            .unwrap()
            .contains("did you mean gym:ALE/SpaceInvaders-v5"),
        "{e}"
    );
    let e = make_err("gym:no_such_module_xyz:Foo-v0");
    assert!(
        matches!(&e, GymError::MissingPackage { package, .. } if package == "no_such_module_xyz"),
        "{e}"
    );

    // Spaces the bridge cannot carry.
    let e = make_err("gym:CartPole-v1");
    assert!(matches!(e, GymError::UnsupportedSpace { .. }), "{e}");

    // A worker killed in the middle of an episode.
    let mut env = GymEnv::new("gym:ALE/Pong-v5", &AtariConfig::default(), 0).unwrap();
    env.try_reset(None).unwrap();
    env.try_step(0).unwrap();
    kill(env.worker_pid());
    let e = env.try_step(0).unwrap_err();
    assert!(
        matches!(&e, GymError::WorkerCrashed { status, .. } if status.contains("signal: 9")),
        "{e}"
    );

    // Through the `Env` trait: errors with the cause and the worker's stderr tail (ALE's
    // banner, the last thing it printed), never a panic, on every later call too.
    let mut gym = GymEnv::new("gym:ALE/Pong-v5", &AtariConfig::default(), 0).unwrap();
    let kill_at = gym.worker_pid();
    let env: &mut dyn Env = &mut gym;
    env.reset(None).unwrap();
    env.step(1).unwrap();
    kill(kill_at);
    for (what, e) in [
        ("step", env.step(0).unwrap_err()),
        ("reset", env.reset(Some(3)).unwrap_err()),
        ("step after the failure", env.step(0).unwrap_err()),
    ] {
        match &e {
            EnvError::Failed {
                id,
                cause,
                stderr_tail,
                hint,
            } => {
                assert_eq!(id, "gym:ALE/Pong-v5", "{what}");
                assert!(cause.contains("died (signal: 9"), "{what}: {e}");
                assert!(
                    stderr_tail.as_deref().unwrap_or("").contains("A.L.E"),
                    "{what}: {e}"
                );
                assert!(hint.contains("python3 -c"), "{what}: {e}");
            }
            other => panic!("{what}: expected a failure, got {other:?}"),
        }
        assert!(
            e.to_string().contains("the end of its stderr:\n  | A.L.E"),
            "{e}"
        );
    }
    // Refused calls stay refused calls.
    let mut env = GymEnv::new("gym:ALE/Pong-v5", &AtariConfig::default(), 0).unwrap();
    assert_eq!(Env::step(&mut env, 0), Err(EnvError::NotReset));
    Env::reset(&mut env, None).unwrap();
    assert_eq!(
        Env::step(&mut env, 99),
        Err(EnvError::InvalidAction { action: 99, n: 18 })
    );

    // User packages, imported through the `module:` part of the id.
    let dir = root().join("user");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("maps_user_envs.py"), USER_MODULE).unwrap();
    std::env::set_var("PYTHONPATH", &dir);
    user_environments(&dir);
    std::env::remove_var("PYTHONPATH");
    let _ = std::fs::remove_dir_all(root());
}

fn user_environments(_dir: &Path) {
    // A generic env: frames resized (area, so a constant frame stays constant) and grayed.
    let config = AtariConfig {
        size: [12, 16],
        grayscale: true,
        ..AtariConfig::default()
    };
    let mut env = GymEnv::new("gym:maps_user_envs:MapsUser/Blink-v0", &config, 1).unwrap();
    assert_eq!(env.handshake().pipeline, "generic");
    assert_eq!(env.observation_space().shape, [12, 16, 1]);
    assert_eq!(env.observation_space().kind, ObsKind::Gray);
    let first = env.reset(None).unwrap();
    let t0 = first.data[0] as usize;
    assert!(first.data.iter().all(|&v| v as usize == t0));
    for k in 1..=5 {
        let s = env.step(2).unwrap();
        assert_eq!(s.reward, 2.0);
        assert!(s.obs.data.iter().all(|&v| v as usize == (t0 + k) % 256));
        assert_eq!(s.terminated, k == 5);
    }
    assert!(
        env.step(0).is_err(),
        "stepping a finished episode must be refused"
    );

    // A subclass of ale-py's AtariEnv gets the ALE pipeline.
    let env = GymEnv::new(
        "gym:maps_user_envs:MapsUser/MyInvaders-v0",
        &AtariConfig::default(),
        0,
    )
    .unwrap();
    assert_eq!(env.handshake().pipeline, "ale");
    assert_eq!(env.handshake().game.as_deref(), Some("space_invaders"));

    // A ROM ALE does not know is refused before ALE could end the process.
    let e = make_err("gym:maps_user_envs:MapsUser/Pepsi-v0");
    assert!(
        matches!(&e, GymError::RomUnavailable { game, .. } if game == "pepsi_invaders"),
        "{e}"
    );
}
