//! MAPS batch-build throughput: 50 × 50 sequences of 64×64×3 MacroGrid frames, augmented,
//! in sequences per second, for the whole P+D+S set and for each augmentation alone.
//!
//! Run: `cargo bench -p maps-augment --bench batch_build`. `MAPS_BENCH_BATCHES=N` changes the
//! number of timed batches (default 20), `MAPS_BENCH_THREADS=N` the builder's threads (1).

use std::time::Instant;

use maps_augment::{AugId, AugmentParams, AugmentationSet, MapsBatchBuilder, Rng, TaskInfo};
use maps_env::doorkey::{DoorKey, DoorKeyConfig, GridObs};
use maps_env::Env;
use maps_replay::{Replay, ReplayConfig, StepRecord, StreamKey};

fn main() {
    let batches: usize = std::env::var("MAPS_BENCH_BATCHES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let mut env = DoorKey::new(DoorKeyConfig::new(8, GridObs::Rgb), 0);
    let aux_len = {
        env.reset(Some(0)).unwrap();
        env.aux().map_or(0, |a| a.len())
    };
    let steps = 20_000;
    let mut replay = Replay::new(
        ReplayConfig {
            capacity: steps,
            ..Default::default()
        },
        env.observation_space(),
        aux_len,
        vec!["macrogrid".into()],
    )
    .expect("replay");
    let mut rng = Rng::new(1);
    let obs = env.reset(Some(1)).unwrap();
    replay
        .add(
            StreamKey::task(0),
            &StepRecord::first(&obs.data, env.aux().as_deref()),
        )
        .expect("add");
    let t0 = Instant::now();
    for _ in 1..steps {
        let a = rng.index(7);
        let step = env.step(a).expect("step");
        replay
            .add(
                StreamKey::task(0),
                &StepRecord::from_step(a, &step, env.aux().as_deref()),
            )
            .expect("add");
        if step.done() {
            let obs = env.reset(None).unwrap();
            replay
                .add(
                    StreamKey::task(0),
                    &StepRecord::first(&obs.data, env.aux().as_deref()),
                )
                .expect("add");
        }
    }
    println!(
        "prefill: {steps} MacroGrid steps with aux in {:.2} s",
        t0.elapsed().as_secs_f64()
    );

    let info = TaskInfo::of_env(&env);
    let params = AugmentParams::default();
    let threads: usize = std::env::var("MAPS_BENCH_THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let run = |spec: &str| {
        let set = AugmentationSet::parse(spec, &info, &params).expect("set");
        let set = if spec == "none" {
            set
        } else {
            set.with_identity_weight(if spec.contains('+') { 1.0 } else { 0.0 })
        };
        let mut b = MapsBatchBuilder::new(vec![info.clone()], vec![set], 3).with_threads(threads);
        b.build(&replay, 50, 50).expect("warm-up");
        let t = Instant::now();
        for _ in 0..batches {
            std::hint::black_box(b.build(&replay, 50, 50).expect("build"));
        }
        let per = t.elapsed().as_secs_f64() / batches as f64;
        println!(
            "{spec:>26}: {:7.1} ms/batch  {:8.0} sequences/s",
            per * 1e3,
            50.0 / per
        );
    };
    println!("batch 50 x 50 steps of 64x64x3, {batches} batches each, {threads} thread(s):");
    run("none");
    run("P+D+S");
    for id in AugId::ALL {
        run(id.name());
    }
}
