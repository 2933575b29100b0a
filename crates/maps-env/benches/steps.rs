//! Steps per second of the native DoorKey on one core, against Python MiniGrid when it is
//! installed.
//!
//! ```text
//! cargo bench -p maps-env --bench steps            # MAPS_BENCH_SECS=2 per case by default
//! MAPS_BENCH_NO_PYTHON=1 cargo bench -p maps-env --bench steps   # Rust only
//! ```
//!
//! The loop is the same on both sides: uniform random actions, reset when an episode ends,
//! the observation computed every step. Cases: symbolic 7×7×3 views on 5×5 and 8×8, and the
//! MacroGrid observation (8×8 full grid rendered RGB at tile 8 = 64×64, highlight on).

use std::hint::black_box;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use maps_env::doorkey::{DoorKey, DoorKeyConfig, GridObs};
use maps_env::Env;

/// The cases, named as the Python bench names them.
const CASES: [(usize, GridObs, &str); 3] = [
    (5, GridObs::Symbolic, "symbolic"),
    (8, GridObs::Symbolic, "symbolic"),
    (8, GridObs::Rgb, "rgb"),
];

fn bench(size: usize, obs: GridObs, seconds: f64) -> f64 {
    let mut env = DoorKey::new(DoorKeyConfig::new(size, obs), 0);
    env.reset(None).unwrap();
    // The project's generator for the actions: cheap and deterministic.
    let mut rng = maps_env::seed::Rng::new(0);
    let mut next_action = move || rng.index(7);
    // Warm up (tile caches, page faults).
    for _ in 0..10_000 {
        if env.step(next_action()).unwrap().done() {
            env.reset(None).unwrap();
        }
    }
    let budget = Duration::from_secs_f64(seconds);
    let start = Instant::now();
    let mut steps = 0u64;
    loop {
        for _ in 0..1000 {
            let s = env.step(next_action()).unwrap();
            let done = s.done();
            black_box(s.obs);
            if done {
                black_box(env.reset(None).unwrap());
            }
        }
        steps += 1000;
        let t = start.elapsed();
        if t >= budget {
            return steps as f64 / t.as_secs_f64();
        }
    }
}

/// Runs `python/bench_minigrid.py --json` if Python MiniGrid is importable; returns
/// `(env, obs, steps_per_s)` rows.
fn python_rates(seconds: f64) -> Option<Vec<(String, String, f64)>> {
    if std::env::var_os("MAPS_BENCH_NO_PYTHON").is_some() {
        return None;
    }
    let ok = Command::new("python3")
        .args(["-c", "import minigrid"])
        .output()
        .ok()?
        .status
        .success();
    if !ok {
        eprintln!("python3 cannot import minigrid: Rust figures only (pip install -r python/requirements-minigrid.txt)");
        return None;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../python/bench_minigrid.py");
    let out = Command::new("python3")
        .arg(&script)
        .args(["--json", "--seconds", &seconds.to_string()])
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!(
            "{} failed:\n{}",
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        return None;
    }
    let rows = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).ok()?;
            Some((
                v["env"].as_str()?.to_string(),
                v["obs"].as_str()?.to_string(),
                v["steps_per_s"].as_f64()?,
            ))
        })
        .collect();
    Some(rows)
}

fn main() {
    // `cargo bench` passes `--bench`; there are no other options.
    let seconds: f64 = std::env::var("MAPS_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2.0);
    let rust: Vec<(String, &str, f64)> = CASES
        .iter()
        .map(|&(size, obs, name)| {
            (
                format!("MiniGrid-DoorKey-{size}x{size}-v0"),
                name,
                bench(size, obs, seconds),
            )
        })
        .collect();
    let python = python_rates(seconds);

    println!(
        "{:<28} {:<9} {:>14} {:>14} {:>8}",
        "env", "obs", "rust steps/s", "python steps/s", "ratio"
    );
    for (env, obs, r) in &rust {
        let p = python.as_ref().and_then(|rows| {
            rows.iter()
                .find(|(e, o, _)| e == env && o == obs)
                .map(|row| row.2)
        });
        match p {
            Some(p) => println!("{env:<28} {obs:<9} {r:>14.0} {p:>14.0} {:>7.0}x", r / p),
            None => println!("{env:<28} {obs:<9} {r:>14.0} {:>14} {:>8}", "-", "-"),
        }
    }
}
