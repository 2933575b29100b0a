//! Atari throughput: the bridge against ale-py in the same run (docs/atari.md).
//!
//! ```text
//! cargo run --release -p maps-gym --example bench_gym -- [--steps 4000] [--game space_invaders] [--repeats 3]
//! ```
//!
//! Prints a markdown table of agent steps per second (one step = 4 emulator frames, thesis
//! settings: RGB 64×64, full action set, sticky actions, no-op starts):
//! - one core (everything pinned to CPU 0 with `taskset`): one bridge env against `raw`
//!   ale-py (the same emulator work in-process, no pipes, no resize), and the overhead;
//! - 1, 2, 4 bridge workers in a `VecEnv` against ale-py's C++ `AtariVectorEnv` with as many
//!   threads.
//!
//! Every figure is the median of `--repeats` runs, alternating bridge and ale-py runs so that
//! load from other processes hits both alike. Besides wall-clock steps per second it reports
//! CPU microseconds per agent step (this process and its workers, from /proc/PID/schedstat;
//! ale-py: `time.process_time`): on a machine shared with other work, a pinned bridge also
//! waits for the core at every hand-over between its two processes, so the CPU figure is the
//! one that says what a dedicated core would do.

use std::process::Command;
use std::time::Instant;

use maps_gym::{AtariConfig, GymEnv, VecEnv};

struct Args {
    steps: usize,
    game: String,
    repeats: usize,
    child: bool,
}

fn parse() -> Args {
    let mut a = Args {
        steps: 4000,
        game: "space_invaders".into(),
        repeats: 3,
        child: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        match flag.as_str() {
            "--steps" => a.steps = it.next().and_then(|v| v.parse().ok()).expect("--steps N"),
            "--game" => a.game = it.next().expect("--game NAME"),
            "--repeats" => a.repeats = it.next().and_then(|v| v.parse().ok()).expect("--repeats N"),
            "--one-env-child" => a.child = true,
            other => panic!("unknown flag {other}"),
        }
    }
    a
}

fn task(game: &str) -> String {
    let name: String = game
        .split('_')
        .map(|w| {
            let mut c = w.chars();
            c.next()
                .map(|f| f.to_uppercase().chain(c).collect::<String>())
                .unwrap_or_default()
        })
        .collect();
    format!("gym:ALE/{name}-v5")
}

fn lcg(state: &mut u64) -> usize {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 33) % 18) as usize
}

/// CPU time a process (its main thread) has run, from Linux's schedstat; 0 elsewhere.
fn cpu_ns(pid: &str) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/schedstat"))
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

/// A measurement: wall-clock agent steps per second, CPU µs per agent step (this process
/// and the workers together).
struct Rate {
    steps_per_s: f64,
    cpu_us: f64,
}

fn bench_one(task: &str, steps: usize) -> Rate {
    let mut env = GymEnv::new(task, &AtariConfig::default(), 0).expect("bridge env");
    env.try_reset(None).unwrap();
    let worker = env.worker_pid().to_string();
    let mut s = 1;
    let (start, cpu) = (Instant::now(), cpu_ns("self") + cpu_ns(&worker));
    for _ in 0..steps {
        if env.try_step(lcg(&mut s)).unwrap().done() {
            env.try_reset(None).unwrap();
        }
    }
    let cpu = cpu_ns("self") + cpu_ns(&worker) - cpu;
    Rate {
        steps_per_s: steps as f64 / start.elapsed().as_secs_f64(),
        cpu_us: cpu as f64 / 1e3 / steps as f64,
    }
}

fn bench_vec(task: &str, n: usize, steps: usize) -> Rate {
    let mut vec = VecEnv::new(task, &AtariConfig::default(), n, 0).expect("bridge vector");
    vec.reset(None).unwrap();
    let pids: Vec<String> = vec
        .envs()
        .iter()
        .map(|e| e.worker_pid().to_string())
        .collect();
    let total = || cpu_ns("self") + pids.iter().map(|p| cpu_ns(p)).sum::<u64>();
    let rounds = (steps / n).max(1);
    let mut s = 1;
    let (start, cpu) = (Instant::now(), total());
    for _ in 0..rounds {
        let actions: Vec<usize> = (0..n).map(|_| lcg(&mut s)).collect();
        vec.step(&actions).unwrap();
    }
    let cpu = total() - cpu;
    let done = (rounds * n) as f64;
    Rate {
        steps_per_s: done / start.elapsed().as_secs_f64(),
        cpu_us: cpu as f64 / 1e3 / done,
    }
}

fn pinned(program: &str) -> Command {
    if Command::new("taskset").arg("--version").output().is_ok() {
        let mut c = Command::new("taskset");
        c.args(["-c", "0", program]);
        c
    } else {
        eprintln!("taskset not found: the one-core figures are not pinned");
        Command::new(program)
    }
}

/// Runs python/bench_atari.py and returns its rows.
fn python_bench(mut cmd: Command, args: &[&str]) -> Vec<Rate> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../python/bench_atari.py");
    let out = cmd
        .arg(script)
        .args(args)
        .output()
        .expect("run python/bench_atari.py");
    assert!(
        out.status.success(),
        "bench_atari.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            Rate {
                steps_per_s: v["steps_per_s"].as_f64().unwrap(),
                cpu_us: v["cpu_us_per_step"].as_f64().unwrap(),
            }
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() {
    let args = parse();
    let task = task(&args.game);
    if args.child {
        let r = bench_one(&task, args.steps);
        println!("{} {}", r.steps_per_s, r.cpu_us);
        return;
    }
    let python = maps_gym::python_interpreter();
    let exe = std::env::current_exe().unwrap();
    let steps = args.steps.to_string();
    let (mut one_bridge, mut one_raw) = (Vec::new(), Vec::new());
    let mut vec_bridge: Vec<Vec<Rate>> = (0..3).map(|_| Vec::new()).collect();
    let mut vec_ale: Vec<Vec<Rate>> = (0..3).map(|_| Vec::new()).collect();
    for _ in 0..args.repeats {
        let out = pinned(exe.to_str().unwrap())
            .args(["--one-env-child", "--steps", &steps, "--game", &args.game])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout);
        let mut it = text.split_whitespace().map(|v| v.parse::<f64>().unwrap());
        one_bridge.push(Rate {
            steps_per_s: it.next().unwrap(),
            cpu_us: it.next().unwrap(),
        });
        let raw = python_bench(
            pinned(&python),
            &["--only", "raw", "--steps", &steps, "--game", &args.game],
        );
        one_raw.extend(raw);
        for (k, n) in [1usize, 2, 4].into_iter().enumerate() {
            vec_bridge[k].push(bench_vec(&task, n, args.steps));
            let ale = python_bench(
                Command::new(&python),
                &[
                    "--only",
                    "vector",
                    "--envs",
                    &n.to_string(),
                    "--steps",
                    &steps,
                    "--game",
                    &args.game,
                ],
            );
            vec_ale[k].extend(ale);
        }
    }
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    println!(
        "{task}, {} agent steps per figure, median of {} runs, {cores} cores\n",
        args.steps, args.repeats
    );
    println!("| setting | bridge steps/s | ale-py steps/s | bridge CPU µs/step | ale-py CPU µs/step | CPU overhead |");
    println!("|---|---|---|---|---|---|");
    let row = |name: String, b: &[Rate], a: &[Rate]| {
        let (bs, as_) = (
            median(b.iter().map(|r| r.steps_per_s).collect()),
            median(a.iter().map(|r| r.steps_per_s).collect()),
        );
        let (bc, ac) = (
            median(b.iter().map(|r| r.cpu_us).collect()),
            median(a.iter().map(|r| r.cpu_us).collect()),
        );
        println!(
            "| {name} | {bs:.0} | {as_:.0} | {bc:.0} | {ac:.0} | {:+.1}% |",
            100.0 * (bc / ac - 1.0)
        );
    };
    row(
        "one core: 1 env vs raw in-process ALE loop".into(),
        &one_bridge,
        &one_raw,
    );
    for (k, n) in [1usize, 2, 4].into_iter().enumerate() {
        row(
            format!("{n} workers vs AtariVectorEnv({n} envs, {n} threads)"),
            &vec_bridge[k],
            &vec_ale[k],
        );
    }
}
