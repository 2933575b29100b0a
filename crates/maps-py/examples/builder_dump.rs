//! The Rust side of the Python package's augmentation test (tests/test_augment.py): records
//! `--rows` episodes of a task in Rust and prints them, then the MAPS batch builder's
//! augmentation of them, as one JSON object on stdout.
//!
//! ```sh
//! cargo run -p maps-py --example builder_dump -- --task macrogrid --augment P+D+S \
//!     --seed 5 --batch 2 --rows 3 --length 20 --env-seed 11 [--identity-weight 0]
//! ```
//!
//! Row `b` is `--length` steps of the task made with seed `env-seed + b` from its first
//! reset, with uniformly random actions from `Rng::new(env-seed + b)`, in the builder's step
//! conventions (an ended episode's next step is the reset, `is_first`, action and reward 0).
//! It is augmented by `MapsBatchBuilder::augment_with` on the row generator
//! `row_rng(batch, b)` of a builder of seed `--seed`. Only maps-augment, maps-env and
//! maps-replay are used — none of maps-py's own code — so that the test compares the Python
//! package with the builder, not with itself.

use maps_augment::{
    make_task, AugmentParams, AugmentationSet, MapsBatchBuilder, SequenceWorkspace, TaskInfo,
};
use maps_env::Env;
use maps_replay::{Rng, Sequence};
use serde_json::json;

fn main() {
    let mut task = String::from("microgrid");
    let mut spec = String::from("P+D+S");
    let (mut seed, mut batch, mut rows, mut length, mut env_seed) =
        (0u64, 0u64, 2usize, 16usize, 0u64);
    let mut identity_weight: Option<f64> = None;
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let value = args
            .next()
            .unwrap_or_else(|| usage(&format!("{flag} needs a value")));
        match flag.as_str() {
            "--task" => task = value,
            "--augment" => spec = value,
            "--seed" => seed = parse(&flag, &value),
            "--batch" => batch = parse(&flag, &value),
            "--rows" => rows = parse(&flag, &value),
            "--length" => length = parse(&flag, &value),
            "--env-seed" => env_seed = parse(&flag, &value),
            "--identity-weight" => identity_weight = Some(parse(&flag, &value)),
            _ => usage(&format!("unknown flag {flag}")),
        }
    }
    let probe = make_task(&task, 0).unwrap_or_else(|e| usage(&e.to_string()));
    let info = TaskInfo::of_env(probe.as_ref());
    let space = probe.observation_space();
    let aux_len = probe.aux().map_or(0, |a| a.len());
    let mut set = AugmentationSet::parse(&spec, &info, &AugmentParams::default())
        .unwrap_or_else(|e| usage(&e.to_string()));
    if let Some(w) = identity_weight {
        set = set.with_identity_weight(w);
    }
    let builder = MapsBatchBuilder::new(vec![info], vec![set], seed);
    let mut ws = SequenceWorkspace::default();
    let (mut input, mut output, mut labels) = (Vec::new(), Vec::new(), Vec::new());
    for b in 0..rows {
        let s = env_seed + b as u64;
        let mut seq = record(
            make_task(&task, s).expect("made above").as_mut(),
            s,
            length,
            aux_len,
        );
        assert_eq!(seq.obs.len(), length * space.len());
        input.push(to_json(&seq));
        let mut rng = builder.row_rng(batch, b);
        let label = builder
            .augment_with(0, &mut rng, &mut seq, &mut ws)
            .unwrap_or_else(|e| panic!("row {b}: {e}"));
        labels.push(label);
        output.push(to_json(&seq));
    }
    println!(
        "{}",
        json!({"task": task, "obs_shape": space.shape, "aux_len": aux_len,
               "input": input, "output": output, "labels": labels})
    );
}

/// `length` steps of `env` from its first reset, random actions from `Rng::new(seed)`.
fn record(env: &mut dyn Env, seed: u64, length: usize, aux_len: usize) -> Sequence {
    let space = env.observation_space();
    let mut seq = Sequence::zeros(length, space.kind, space.shape, aux_len);
    let mut rng = Rng::new(seed);
    let n = space.len();
    let mut obs = env.reset(None).expect("a native env resets");
    let mut ended = false;
    for t in 0..length {
        if t > 0 {
            if ended {
                obs = env.reset(None).expect("a native env resets");
                seq.is_first[t] = true;
                ended = false;
            } else {
                let a = rng.index(env.action_space().n);
                let step = env.step(a).expect("a native env steps");
                seq.action[t] = a as u32;
                seq.reward[t] = step.reward as f32;
                seq.is_last[t] = step.done();
                seq.is_terminal[t] = step.terminated;
                ended = step.done();
                obs = step.obs;
            }
        } else {
            seq.is_first[0] = true;
        }
        seq.obs[t * n..(t + 1) * n].copy_from_slice(&obs.data);
        if let Some(aux) = env.aux() {
            seq.aux[t * aux_len..(t + 1) * aux_len].copy_from_slice(&aux);
        }
    }
    seq
}

fn to_json(seq: &Sequence) -> serde_json::Value {
    let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
    json!({
        "obs": hex(&seq.obs), "action": seq.action, "reward": seq.reward,
        "is_first": seq.is_first, "is_last": seq.is_last, "is_terminal": seq.is_terminal,
        "aux": hex(&seq.aux),
    })
}

fn parse<T: std::str::FromStr>(flag: &str, value: &str) -> T {
    value
        .parse()
        .unwrap_or_else(|_| usage(&format!("bad value `{value}` for {flag}")))
}

fn usage(why: &str) -> ! {
    eprintln!("builder_dump: {why}\nusage: builder_dump --task ID --augment SPEC --seed S --batch K --rows B --length T --env-seed E [--identity-weight W]");
    std::process::exit(2)
}
