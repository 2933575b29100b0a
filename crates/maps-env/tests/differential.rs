//! Differential test: the native DoorKey against dumps of the real Python `minigrid` 3.2.0.
//!
//! Every episode in `tests/fixtures/minigrid_*.jsonl` (written by `python/minigrid_dump.py`;
//! the command is in that script's docstring) is replayed on [`DoorKey`] and every recorded
//! field is compared: the layout (`pprint_grid`), the symbolic view, the fully observed
//! encoding, the agent's pose, what it carries, the reward's exact f64 bits, both episode
//! flags, and for sampled steps the full-grid and agent-view RGB frames.
//!
//! Set `MAPS_MINIGRID_LIVE=/path/to/dump.jsonl` to also check a fresh dump (CI does, on new
//! random seeds every run):
//!
//! ```text
//! python3 python/minigrid_dump.py --out /tmp/mg.jsonl --episodes 240 --seed-base $RANDOM --sizes 5,6,8,16
//! MAPS_MINIGRID_LIVE=/tmp/mg.jsonl cargo test -p maps-env --test differential -- --nocapture
//! ```

use std::path::{Path, PathBuf};

use maps_env::doorkey::{DoorKey, DoorKeyConfig, GridObs};
use maps_env::{Env, Object, Observation};
use serde_json::Value;

/// The four observation modes, stepped in lockstep so each mode's dispatch is checked too.
struct Lockstep {
    envs: [DoorKey; 4],
}

const MODES: [GridObs; 4] = [
    GridObs::Symbolic,
    GridObs::Full,
    GridObs::Rgb,
    GridObs::RgbPartial,
];

/// What one reset or step returned, from every mode.
struct Outcome {
    obs: [Observation; 4],
    step: Option<(f64, bool, bool)>,
}

impl Lockstep {
    fn new(size: usize, max_steps: usize, view: usize, seed: u64) -> Self {
        let env = |obs| {
            let mut c = DoorKeyConfig::new(size, obs);
            c.max_steps = Some(max_steps);
            c.agent_view_size = view;
            DoorKey::new(c, seed)
        };
        Lockstep {
            envs: MODES.map(env),
        }
    }

    fn reset(&mut self, seed: Option<u64>) -> Outcome {
        Outcome {
            obs: self
                .envs
                .each_mut()
                .map(|e| e.reset(seed).expect("a native reset cannot fail")),
            step: None,
        }
    }

    fn step(&mut self, action: usize) -> Result<Outcome, String> {
        let mut steps = Vec::with_capacity(4);
        for e in &mut self.envs {
            steps.push(e.step(action).map_err(|e| e.to_string())?);
        }
        let first = (steps[0].reward, steps[0].terminated, steps[0].truncated);
        for (m, s) in steps.iter().enumerate() {
            if (s.reward.to_bits(), s.terminated, s.truncated)
                != (first.0.to_bits(), first.1, first.2)
            {
                return Err(format!(
                    "mode {:?} disagrees with Symbolic on reward/flags",
                    MODES[m]
                ));
            }
        }
        let mut it = steps.into_iter().map(|s| s.obs);
        let obs = [(); 4].map(|_| it.next().unwrap());
        Ok(Outcome {
            obs,
            step: Some(first),
        })
    }

    fn env(&self) -> &DoorKey {
        &self.envs[0]
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    assert!(s.len().is_multiple_of(2), "odd-length hex");
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex"))
        .collect()
}

/// The dump script's frame digest: `sum(byte_i * P^i) mod 2^64`, P odd (see `digest` there).
fn digest(bytes: &[u8]) -> String {
    const P: u64 = 0x0000_0100_0000_01b3;
    let (mut h, mut pw) = (0u64, 1u64);
    for &b in bytes {
        h = h.wrapping_add((b as u64).wrapping_mul(pw));
        pw = pw.wrapping_mul(P);
    }
    format!("poly:{h:016x}")
}

/// Describes the first byte where two `[x][y][c]` encodings differ.
fn first_cell_diff(expected: &[u8], got: &[u8], height: usize) -> String {
    if expected.len() != got.len() {
        return format!(
            "lengths differ: python {} bytes, rust {}",
            expected.len(),
            got.len()
        );
    }
    match expected.iter().zip(got).position(|(a, b)| a != b) {
        None => "equal".into(),
        Some(i) => {
            let (cell, c) = (i / 3, i % 3);
            let (x, y) = (cell / height, cell % height);
            let e = &expected[cell * 3..cell * 3 + 3];
            let g = &got[cell * 3..cell * 3 + 3];
            format!("first difference at cell ({x}, {y}) channel {c}: python {e:?}, rust {g:?}")
        }
    }
}

/// Compares one reset/step record with what Rust produced; `full` carries the reconstructed
/// Python full-grid encoding across `full_diff` records.
fn check_record(
    rec: &Value,
    out: &Outcome,
    env: &DoorKey,
    full: &mut Vec<u8>,
) -> Result<(), String> {
    // Symbolic view.
    let sym = rec["symbolic"].as_str().ok_or("record has no symbolic")?;
    let got = &out.obs[0];
    if sym != got.to_hex() {
        let n = got.shape[1];
        return Err(format!(
            "symbolic: {}",
            first_cell_diff(&unhex(sym), &got.data, n)
        ));
    }
    // Fully observed grid.
    if let Some(h) = rec["full"].as_str() {
        *full = unhex(h);
    } else if let Some(diff) = rec["full_diff"].as_array() {
        for d in diff {
            let i = d[0].as_u64().ok_or("bad full_diff")? as usize;
            full[i] = d[1].as_u64().ok_or("bad full_diff")? as u8;
        }
    } else {
        return Err("record has neither full nor full_diff".into());
    }
    if *full != out.obs[1].data {
        return Err(format!(
            "full: {}",
            first_cell_diff(full, &out.obs[1].data, env.size())
        ));
    }
    // Agent pose and carried object.
    let agent: Vec<u64> = rec["agent"]
        .as_array()
        .ok_or("no agent")?
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    let (x, y) = env.agent_pos();
    let mine = vec![x as u64, y as u64, env.agent_dir() as u64];
    if agent != mine {
        return Err(format!(
            "agent [x, y, dir]: python {agent:?}, rust {mine:?}"
        ));
    }
    let carrying = match &rec["carrying"] {
        Value::Null => None,
        v => Some(
            v.as_array()
                .ok_or("bad carrying")?
                .iter()
                .filter_map(Value::as_u64)
                .map(|c| c as u8)
                .collect::<Vec<_>>(),
        ),
    };
    let mine = env.carrying().map(|o: Object| o.encode().to_vec());
    if carrying != mine {
        return Err(format!("carrying: python {carrying:?}, rust {mine:?}"));
    }
    // RGB frames, where sampled.
    for (field, obs) in [("rgb", &out.obs[2]), ("rgb_partial", &out.obs[3])] {
        if let Some(want) = rec[field].as_str() {
            let got = if want.starts_with("poly:") {
                digest(&obs.data)
            } else {
                hex(&obs.data)
            };
            if want != got {
                let shown = |s: &str| {
                    if s.len() > 40 {
                        format!("{}… ({} chars)", &s[..40], s.len())
                    } else {
                        s.to_string()
                    }
                };
                return Err(format!(
                    "{field} (shape {:?}): python {}, rust {}",
                    obs.shape,
                    shown(want),
                    shown(&got)
                ));
            }
        }
    }
    // Reward and flags.
    if let Some((reward, terminated, truncated)) = out.step {
        let want = rec["reward"].as_str().ok_or("no reward")?;
        let bytes = unhex(want);
        let py = f64::from_le_bytes(bytes.try_into().map_err(|_| "reward is not 8 bytes")?);
        if py.to_bits() != reward.to_bits() {
            return Err(format!("reward: python {py:?} ({want}), rust {reward:?}"));
        }
        let flags = (rec["terminated"].as_bool(), rec["truncated"].as_bool());
        if flags != (Some(terminated), Some(truncated)) {
            return Err(format!(
                "flags (terminated, truncated): python {flags:?}, rust ({terminated}, {truncated})"
            ));
        }
    }
    Ok(())
}

/// Replays one instance line; returns the number of steps checked.
fn replay_instance(line: &Value) -> Result<usize, String> {
    let size = line["size"].as_u64().ok_or("no size")? as usize;
    let max_steps = line["max_steps"].as_u64().ok_or("no max_steps")? as usize;
    let view = line["agent_view_size"].as_u64().unwrap_or(7) as usize;
    let episodes = line["episodes"].as_array().ok_or("no episodes")?;
    let first_seed = episodes
        .first()
        .and_then(|e| e["seed"].as_u64())
        .ok_or("first episode must be seeded")?;
    let mut envs = Lockstep::new(size, max_steps, view, first_seed);
    let mut full = Vec::new();
    let mut steps_checked = 0;
    for (ei, ep) in episodes.iter().enumerate() {
        let seed = ep["seed"].as_u64();
        let ctx = |what: &str, e: String, env: &DoorKey| {
            format!(
                "episode {ei} (seed {seed:?}, policy {}) {what}: {e}\nrust grid now:\n{}",
                ep["policy"],
                env.ascii()
            )
        };
        let out = envs.reset(seed);
        let want_ascii = ep["ascii"].as_str().ok_or("no ascii")?;
        if envs.env().ascii() != want_ascii {
            return Err(ctx(
                "reset",
                format!("layout differs; python:\n{want_ascii}"),
                envs.env(),
            ));
        }
        check_record(&ep["reset"], &out, envs.env(), &mut full)
            .map_err(|e| ctx("reset", e, envs.env()))?;
        for (si, st) in ep["steps"].as_array().ok_or("no steps")?.iter().enumerate() {
            let action = st["action"].as_u64().ok_or("no action")? as usize;
            let what = format!("step {} (action {action})", si + 1);
            let out = envs.step(action).map_err(|e| ctx(&what, e, envs.env()))?;
            check_record(st, &out, envs.env(), &mut full).map_err(|e| ctx(&what, e, envs.env()))?;
            steps_checked += 1;
        }
    }
    Ok(steps_checked)
}

/// Replays every instance of a dump; panics with the first mismatches.
fn replay_file(path: &Path) -> (usize, usize) {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    let mut failures = Vec::new();
    let (mut episodes, mut steps) = (0, 0);
    for (i, raw) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let line: Value = serde_json::from_str(raw)
            .unwrap_or_else(|e| panic!("{}:{}: {e}", path.display(), i + 1));
        match replay_instance(&line) {
            Ok(n) => {
                steps += n;
                episodes += line["episodes"].as_array().map_or(0, Vec::len);
            }
            Err(e) => failures.push(format!(
                "{}:{} ({}): {e}",
                path.display(),
                i + 1,
                line["env_id"]
            )),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of the instances in {} differ from Python minigrid:\n\n{}",
        failures.len(),
        path.display(),
        failures
            .iter()
            .take(5)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n\n")
    );
    (episodes, steps)
}

fn fixtures() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("reading {}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            name.starts_with("minigrid_") && name.ends_with(".jsonl")
        })
        .collect();
    files.sort();
    files
}

#[test]
fn digest_matches_the_dump_script() {
    // python3 -c "import sys, numpy as np; sys.path.insert(0, 'python'); import minigrid_dump as m; print(m.digest(np.arange(10, dtype=np.uint8)))"
    assert_eq!(
        digest(&(0..10).collect::<Vec<u8>>()),
        "poly:90b350823b842b3f"
    );
}

#[test]
fn committed_fixtures_match_python_minigrid() {
    let files = fixtures();
    assert!(
        !files.is_empty(),
        "no tests/fixtures/minigrid_*.jsonl; regenerate with python/minigrid_dump.py"
    );
    let (mut episodes, mut steps) = (0, 0);
    for f in &files {
        let (e, s) = replay_file(f);
        episodes += e;
        steps += s;
    }
    // The fixtures cover every registered size with a few dozen episodes.
    assert!(
        episodes >= 40 && steps >= 500,
        "fixtures too small: {episodes} episodes, {steps} steps"
    );
}

#[test]
fn live_dump_matches_python_minigrid() {
    let Some(path) = std::env::var_os("MAPS_MINIGRID_LIVE") else {
        eprintln!("MAPS_MINIGRID_LIVE not set: no live dump to check (see this file's docs)");
        return;
    };
    let (episodes, steps) = replay_file(Path::new(&path));
    eprintln!(
        "live dump {}: {episodes} episodes, {steps} steps equal to Python",
        Path::new(&path).display()
    );
    assert!(episodes > 0, "the live dump holds no episodes");
}
