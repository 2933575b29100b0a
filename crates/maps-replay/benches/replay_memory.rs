//! Measures what a full replay of 2e5 steps of 64×64×3 frames costs in memory (the issue's
//! bound: at most ~1.1× the raw observation bytes) and how fast it samples 50 × 50 batches.
//!
//! Run: `cargo bench -p maps-replay --bench replay_memory` (allocates ~2.5 GB).
//! `MAPS_REPLAY_STEPS=20000` measures a smaller buffer.

use std::time::Instant;

use maps_env::{ObsKind, ObservationSpace};
use maps_replay::{Replay, ReplayConfig, Rng, StepRecord, StreamKey};

/// Resident set size of this process in bytes, from /proc (Linux only; 0 elsewhere).
fn rss_bytes() -> usize {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<usize>().ok())
        .map_or(0, |kb| kb * 1024)
}

fn main() {
    let steps: usize = std::env::var("MAPS_REPLAY_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200_000);
    let space = ObservationSpace {
        kind: ObsKind::Rgb,
        shape: [64, 64, 3],
        high: 255,
    };
    let raw = steps * space.len();
    let before = rss_bytes();
    let mut replay = Replay::new(
        ReplayConfig {
            capacity: steps,
            ..Default::default()
        },
        space,
        0,
        vec!["t".into()],
    )
    .expect("valid config");
    let mut rng = Rng::new(0);
    // Non-constant bytes so no page stays shared with the zero page.
    let mut obs = vec![0u8; space.len()];
    let t0 = Instant::now();
    for t in 0..steps {
        obs[t % space.len()] = rng.next_u64() as u8;
        obs[0] = t as u8;
        let rec = StepRecord {
            obs: &obs,
            action: (t % 18) as u32,
            reward: 0.0,
            is_first: t % 500 == 0,
            is_last: t % 500 == 499,
            is_terminal: false,
            aux: None,
        };
        replay.add(StreamKey::task(0), &rec).expect("add");
    }
    let fill_s = t0.elapsed().as_secs_f64();
    let after = rss_bytes();
    println!(
        "steps: {steps} of 64x64x3 ({:.3} GB raw observation bytes)",
        raw as f64 / 1e9
    );
    println!(
        "allocated by the replay: {} bytes = {:.4}x raw",
        replay.memory_bytes(),
        replay.memory_bytes() as f64 / raw as f64
    );
    println!(
        "process RSS growth:      {} bytes = {:.4}x raw",
        after - before,
        (after - before) as f64 / raw as f64
    );
    println!("fill: {:.0} steps/s", steps as f64 / fill_s);

    let t1 = Instant::now();
    let n = 20;
    for _ in 0..n {
        let batch = replay.sample_batch(50, 50, &mut rng).expect("sample");
        std::hint::black_box(&batch);
    }
    let per = t1.elapsed().as_secs_f64() / n as f64;
    println!(
        "sample_batch(50, 50): {:.2} ms = {:.0} sequences/s",
        per * 1e3,
        50.0 / per
    );
}
