//! The environment fuzz at full size: 10⁶ random steps (valid and out-of-range actions, steps
//! past episode ends; resets come on top) spread evenly over every native id and every
//! augmented task id (`maps_env::fuzz`, `maps_augment::augmented_ids`). scripts/test.sh runs it
//! in release:
//!
//! ```sh
//! cargo run --release -p maps-augment --example env_fuzz -- [--steps 1000000] [--seed 0]
//! ```
//!
//! One line per id on stderr, a summary on stdout; exit code 1 on the first broken promise or
//! panic, naming the id.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::process::ExitCode;
use std::time::Instant;

use maps_augment::{augmented_ids, make_task, TaskId};
use maps_env::fuzz::{fuzz, FuzzReport};
use maps_env::registry;

fn main() -> ExitCode {
    let mut steps: u64 = 1_000_000;
    let mut seed: u64 = 0;
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let value = args.next().and_then(|v| v.parse().ok());
        match (flag.as_str(), value) {
            ("--steps", Some(v)) => steps = v,
            ("--seed", Some(v)) => seed = v,
            _ => {
                eprintln!("usage: env_fuzz [--steps N] [--seed S]");
                return ExitCode::from(2);
            }
        }
    }
    let mut ids: Vec<String> = registry::ids().into_iter().map(String::from).collect();
    for base in registry::ids() {
        ids.extend(augmented_ids(base).expect("a registered base"));
    }
    let per_id = steps.div_ceil(ids.len() as u64);
    let start = Instant::now();
    let mut total = FuzzReport::default();
    for (k, id) in ids.iter().enumerate() {
        let t = Instant::now();
        let make = |s| make_task(id, s).expect("a listed id");
        let run = catch_unwind(AssertUnwindSafe(|| {
            fuzz(&make, seed.wrapping_add(k as u64), per_id, 10_000)
        }));
        let report = match run {
            Ok(Ok(report)) => report,
            Ok(Err(e)) => {
                eprintln!("FAILED {e}");
                return ExitCode::FAILURE;
            }
            Err(_) => {
                eprintln!("FAILED {id}: panicked (message above)");
                return ExitCode::FAILURE;
            }
        };
        // Augmentations never move the end of an episode: truncations come at the base's limit.
        let base = TaskId::parse(id).expect("a listed id").base;
        let limit = registry::spec(&base).expect("a native base").max_steps() as u64;
        if report.truncation_lengths.iter().any(|&l| l != limit) {
            eprintln!(
                "FAILED {id}: truncated at {:?}, the limit is {limit}",
                report.truncation_lengths
            );
            return ExitCode::FAILURE;
        }
        eprintln!(
            "{id}: {} steps, {} out-of-range actions, {} resets, {} terminated, {} truncated at {:?} in {:.2} s",
            report.steps,
            report.invalid_actions,
            report.resets,
            report.terminated,
            report.truncated,
            report.truncation_lengths,
            t.elapsed().as_secs_f64()
        );
        total.add(&report);
    }
    println!(
        "env fuzz: {} ids, {} random steps ({} carried out, {} out-of-range actions refused, {} refused past an episode's end), {} resets; {} episodes terminated, {} truncated; seed {seed}, {:.1} s",
        ids.len(),
        total.step_calls(),
        total.steps,
        total.invalid_actions,
        total.refused_after_end,
        total.resets,
        total.terminated,
        total.truncated,
        start.elapsed().as_secs_f64()
    );
    ExitCode::SUCCESS
}
