//! Shared helpers of the tests that need Python with gymnasium and ale-py.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

use maps_gym::{python_interpreter, AtariConfig, GymEnv, Transport};

/// True when Python, gymnasium and ale-py can be imported. Otherwise the calling test is
/// skipped with a printed reason, unless `MAPS_REQUIRE_ALE=1` (set in CI) makes it a failure.
pub fn ale_available() -> bool {
    static AVAILABLE: OnceLock<Result<(), String>> = OnceLock::new();
    let result = AVAILABLE.get_or_init(|| {
        let python = python_interpreter();
        match Command::new(&python)
            .args(["-c", "import gymnasium, ale_py"])
            .output()
        {
            Ok(o) if o.status.success() => Ok(()),
            Ok(o) => Err(format!(
                "`{python}` cannot import gymnasium and ale_py: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            )),
            Err(e) => Err(format!("cannot run `{python}`: {e}")),
        }
    });
    match result {
        Ok(()) => true,
        Err(reason) if std::env::var("MAPS_REQUIRE_ALE").as_deref() == Ok("1") => {
            panic!("MAPS_REQUIRE_ALE=1 but {reason}\nhint: pip install -r python/requirements-atari.txt")
        }
        Err(reason) => {
            eprintln!("skipped: {reason} (pip install -r python/requirements-atari.txt)");
            false
        }
    }
}

pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A path under the temp directory, unique to this test process and `name`; the caller
/// removes what it creates there.
pub fn temp_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("maps-gym-test-{}-{name}", std::process::id()))
}

/// Deterministic actions in `0..n` (a 64-bit LCG; the tests pin behaviour, not randomness).
pub fn actions(n: usize, count: usize, seed: u64) -> Vec<usize> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..count)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) % n as u64) as usize
        })
        .collect()
}

/// One reset or step, as python/atari_reference.py writes it.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    pub kind: u8,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    pub lives: i32,
    pub frame: Vec<u8>,
}

/// Runs python/atari_reference.py and parses its records.
pub fn reference(
    id: &str,
    seed: u64,
    actions: &[usize],
    config: &AtariConfig,
    mode: &str,
) -> Vec<Record> {
    let out = temp_path(&format!(
        "ref-{}-{seed}-{mode}-{}.bin",
        id.replace('/', "_"),
        actions.len()
    ));
    let list: Vec<String> = actions.iter().map(|a| a.to_string()).collect();
    let status = Command::new(python_interpreter())
        .arg(repo_root().join("python/atari_reference.py"))
        .args(["--id", id, "--seed", &seed.to_string(), "--mode", mode])
        .args(["--actions", &list.join(",")])
        .args(["--config", &serde_json::to_string(config).unwrap()])
        .arg("--out")
        .arg(&out)
        .status()
        .expect("run atari_reference.py");
    assert!(status.success(), "atari_reference.py failed");
    let bytes = std::fs::read(&out).unwrap();
    let _ = std::fs::remove_file(&out);
    let mut records = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let h = &bytes[at..at + 19];
        let len = u32::from_le_bytes(h[15..19].try_into().unwrap()) as usize;
        records.push(Record {
            kind: h[0],
            reward: f64::from_le_bytes(h[1..9].try_into().unwrap()),
            terminated: h[9] != 0,
            truncated: h[10] != 0,
            lives: i32::from_le_bytes(h[11..15].try_into().unwrap()),
            frame: bytes[at + 19..at + 19 + len].to_vec(),
        });
        at += 19 + len;
    }
    records
}

/// The same rollout through the bridge: reset with `seed`, then the actions, resetting (no
/// seed) after every episode end.
pub fn bridge(
    task: &str,
    seed: u64,
    actions: &[usize],
    config: &AtariConfig,
    transport: Transport,
) -> Vec<Record> {
    let mut env = GymEnv::with_transport(task, config, 999, transport).expect("bridge env");
    assert_eq!(env.transport(), transport);
    let obs = env.try_reset(Some(seed)).unwrap();
    let mut records = vec![Record {
        kind: 0,
        reward: 0.0,
        terminated: false,
        truncated: false,
        lives: env.lives(),
        frame: obs.data,
    }];
    for &a in actions {
        let s = env.try_step(a).unwrap();
        let done = s.done();
        records.push(Record {
            kind: 1,
            reward: s.reward,
            terminated: s.terminated,
            truncated: s.truncated,
            lives: env.lives(),
            frame: s.obs.data,
        });
        if done {
            let obs = env.try_reset(None).unwrap();
            records.push(Record {
                kind: 0,
                reward: 0.0,
                terminated: false,
                truncated: false,
                lives: env.lives(),
                frame: obs.data,
            });
        }
    }
    records
}

/// Asserts two rollouts are identical, naming the first record that differs.
pub fn assert_same(ours: &[Record], reference: &[Record]) {
    for (i, (a, b)) in ours.iter().zip(reference).enumerate() {
        let what = if a.kind == 0 { "reset" } else { "step" };
        assert_eq!(
            (a.kind, a.reward, a.terminated, a.truncated, a.lives),
            (b.kind, b.reward, b.terminated, b.truncated, b.lives),
            "record {i} ({what})"
        );
        assert_eq!(
            a.frame.len(),
            b.frame.len(),
            "record {i} ({what}) frame size"
        );
        if a.frame != b.frame {
            let diff = a.frame.iter().zip(&b.frame).filter(|(x, y)| x != y).count();
            let max = a
                .frame
                .iter()
                .zip(&b.frame)
                .map(|(&x, &y)| (x as i32 - y as i32).abs())
                .max()
                .unwrap();
            panic!(
                "record {i} ({what}): {diff} of {} bytes differ, by up to {max}",
                a.frame.len()
            );
        }
    }
    assert_eq!(ours.len(), reference.len(), "number of records");
}
