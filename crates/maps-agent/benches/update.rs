//! Times one DreamerV2 update at the thesis' sizes: the world-model update, the imagination
//! and actor-critic update, and the full training update.
//!
//! `cargo bench -p maps-agent --bench update` runs every case and prints a table;
//! `-- --case microgrid --precision bf16 --iters 5 --json` runs one case and prints one JSON
//! line with its peak RSS (bench/agent_bench.py calls it that way to compare with PyTorch);
//! `--set agent.behavior.starts=512` (repeatable) overrides a key of the case's preset;
//! `--part wm|behavior|train` times that part alone (bench/kernels.py profiles it so).
//! `--set agent.device="cuda"` times it on a GPU (each timing waits for the GPU to finish;
//! bench/gpu_check.sh runs it so, with the `atari` case, which only runs when named).

use std::time::Instant;

use maps_agent::agent::Dreamer;
use maps_env::{ActionSpace, ObsKind, ObservationSpace};
use maps_experiment::{Agent, UpdateKind};
use maps_replay::SequenceBatch;

struct Case {
    name: &'static str,
    preset: &'static str,
    /// Overrides of the preset that make the case the same maths as bench/agent_bench.py's.
    sets: &'static [&'static str],
    batch: usize,
    length: usize,
    obs: ObservationSpace,
    actions: usize,
    /// Run by `--case NAME` only, not with every case (too slow for a CPU).
    on_request: bool,
}

/// The cases of bench/README.md; bench/agent_bench.py mirrors them.
fn cases() -> Vec<Case> {
    let symbolic = ObservationSpace {
        kind: ObsKind::Symbolic,
        shape: [7, 7, 3],
        high: 255,
    };
    let rgb = ObservationSpace {
        kind: ObsKind::Rgb,
        shape: [64, 64, 3],
        high: 255,
    };
    vec![
        // The CPU preset: RSSM 64/64/8×8, encoder 1×50, decoder 1×100, heads 1×100.
        Case {
            name: "microgrid-cpu",
            preset: "microgrid-cpu",
            // Every posterior state starts an imagination, as in the PyTorch reference (the
            // preset draws 392: `--set agent.behavior.starts=392`).
            sets: &["agent.behavior.starts=0"],
            batch: 32,
            length: 50,
            obs: symbolic,
            actions: 7,
            on_request: false,
        },
        // Thesis Table C.2 MicroGrid: RSSM 600/600/32×32, FC encoder 1×50, decoder 1×100, heads 1×100.
        Case {
            name: "microgrid",
            sets: &[],
            preset: "microgrid",
            batch: 50,
            length: 50,
            obs: symbolic,
            actions: 7,
            on_request: false,
        },
        // The release code's MiniGrid sizes: RSSM 200/200/8×8, a single Linear decoder.
        Case {
            name: "release",
            sets: &[],
            preset: "microgrid-release",
            batch: 25,
            length: 50,
            obs: symbolic,
            actions: 7,
            on_request: false,
        },
        // MacroGrid's Atari-sized network (conv 48, heads 4×400) at a reduced batch of 4×50
        // (a full 50×50 conv update takes minutes on two CPU cores).
        Case {
            name: "macrogrid",
            sets: &[],
            preset: "macrogrid",
            batch: 4,
            length: 50,
            obs: rgb,
            actions: 7,
            on_request: false,
        },
        // The MacroGrid CPU preset at its own batch of 16×50: tile-sized convolutions (kernel and
        // stride 8), RSSM 64/64/8×8, heads 1×100. Every posterior state starts an imagination,
        // as in the PyTorch reference (the preset draws 400: `--set agent.behavior.starts=400`).
        Case {
            name: "macrogrid-cpu",
            preset: "macrogrid-cpu",
            sets: &["agent.behavior.starts=0"],
            batch: 16,
            length: 50,
            obs: rgb,
            actions: 7,
            on_request: false,
        },
        // The same network at the preset's own task, DoorKey-5x5 in MacroGrid's render: 40×40
        // frames, 25 tiles (the decoder's start, 5×5, derived from the image).
        Case {
            name: "macrogrid-cpu-5x5",
            preset: "macrogrid-cpu",
            sets: &["agent.behavior.starts=0"],
            batch: 16,
            length: 50,
            obs: ObservationSpace {
                kind: ObsKind::Rgb,
                shape: [40, 40, 3],
                high: 255,
            },
            actions: 7,
            on_request: false,
        },
        // The Atari preset at its own batch of 50×50 (thesis Table C.1: conv 48, RSSM
        // 600/600/32×32, heads 4×400) and ALE's full action set of 18: a GPU's case.
        Case {
            name: "atari",
            sets: &[],
            preset: "atari",
            batch: 50,
            length: 50,
            obs: rgb,
            actions: 18,
            on_request: true,
        },
    ]
}

fn batch(case: &Case, salt: u64) -> SequenceBatch {
    let mut x = 0x9E37_79B9u64 ^ salt;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let (b, t) = (case.batch, case.length);
    let steps = b * t;
    let obs_len = case.obs.len();
    let mut is_first = vec![false; steps];
    for i in 0..b {
        is_first[i * t] = true;
    }
    SequenceBatch {
        batch: b,
        length: t,
        obs_kind: case.obs.kind,
        obs_shape: case.obs.shape,
        obs: (0..steps * obs_len).map(|_| (next() % 256) as u8).collect(),
        action: (0..steps)
            .map(|_| (next() % case.actions as u64) as u32)
            .collect(),
        reward: (0..steps).map(|_| (next() % 3) as f32 * 0.5).collect(),
        is_terminal: (0..steps).map(|_| next() % 50 == 0).collect(),
        is_first,
        is_last: vec![false; steps],
        task: vec![0; b],
    }
}

/// Peak resident set size of this process in MiB (Linux `VmHWM`).
fn peak_rss_mib() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

struct Timing {
    wm_ms: f64,
    behavior_ms: f64,
    train_ms: f64,
}

/// The best of the repetitions: on a shared machine the minimum is the least disturbed.
fn best(v: Vec<f64>) -> f64 {
    v.into_iter().fold(f64::INFINITY, f64::min)
}

fn run(
    case: &Case,
    precision: &str,
    threads: usize,
    warmup: usize,
    iters: usize,
    extra: &[String],
    part: Option<&str>,
) -> Timing {
    let mut sets = vec![
        "agent.device=\"cpu\"".to_string(),
        format!("agent.precision=\"{precision}\""),
        format!("agent.threads={threads}"),
    ];
    sets.extend(case.sets.iter().map(|s| s.to_string()));
    sets.extend(extra.iter().cloned());
    let config = maps_config::resolve(&[case.preset], &sets)
        .expect("bench config")
        .0
        .agent;
    let mut agent =
        Dreamer::new(&config, &case.obs, &ActionSpace { n: case.actions }, 0).expect("agent");
    let data = batch(case, 0);
    // The CUDA backend is only loaded when the agent asked for a GPU: then a timing includes
    // waiting for the GPU's queue to drain.
    let cuda = tch::Cuda::is_available();
    let sync = || {
        if cuda {
            tch::Cuda::synchronize(0);
        }
    };
    let time = |f: &mut dyn FnMut()| {
        for _ in 0..warmup {
            f();
        }
        sync();
        best(
            (0..iters)
                .map(|_| {
                    let t0 = Instant::now();
                    f();
                    sync();
                    t0.elapsed().as_secs_f64() * 1e3
                })
                .collect(),
        )
    };
    let model = agent.update_world_model(&data);
    let (start, start_terminal) = (model.start, model.start_terminal);
    // A part left out by `--part` reads NaN.
    let part_ms = |name: &str, f: &mut dyn FnMut()| {
        if part.is_none_or(|q| q == name) {
            time(f)
        } else {
            f64::NAN
        }
    };
    let wm_ms = part_ms("wm", &mut || {
        let _ = agent.update_world_model(&data);
    });
    let behavior_ms = part_ms("behavior", &mut || {
        agent.update_behavior(&start, &start_terminal);
    });
    let train_ms = part_ms("train", &mut || {
        agent.update(&data, UpdateKind::Full);
    });
    Timing {
        wm_ms,
        behavior_ms,
        train_ms,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let threads: usize = value("--threads").map_or(2, |v| v.parse().expect("--threads N"));
    let iters: usize = value("--iters").map_or(5, |v| v.parse().expect("--iters N"));
    let warmup: usize = value("--warmup").map_or(2, |v| v.parse().expect("--warmup N"));
    let json = args.iter().any(|a| a == "--json");
    // `--set agent.KEY=VALUE` (repeatable): overrides on top of the case's preset.
    let sets: Vec<String> = args
        .windows(2)
        .filter(|w| w[0] == "--set")
        .map(|w| w[1].clone())
        .collect();
    let only = value("--case");
    // `--part wm|behavior|train`: time only that part (for profiling one part at a time).
    let part = value("--part");
    let precisions: Vec<String> = match value("--precision") {
        Some(p) => vec![p],
        None => vec!["f32".into(), "bf16".into()],
    };
    if !json {
        println!(
            "{:<10} {:<5} {:>10} {:>12} {:>10}",
            "case", "prec", "wm ms", "behavior ms", "train ms"
        );
    }
    for case in cases().iter().filter(|c| match only.as_deref() {
        Some(o) => o == c.name,
        None => !c.on_request,
    }) {
        for precision in &precisions {
            let t = run(
                case,
                precision,
                threads,
                warmup,
                iters,
                &sets,
                part.as_deref(),
            );
            if json {
                println!(
                    "{{\"impl\": \"rust\", \"case\": \"{}\", \"precision\": \"{}\", \"wm_ms\": {:.3}, \"behavior_ms\": {:.3}, \"train_ms\": {:.3}, \"peak_rss_mib\": {:.1}}}",
                    case.name, precision, t.wm_ms, t.behavior_ms, t.train_ms, peak_rss_mib()
                );
            } else {
                println!(
                    "{:<10} {:<5} {:>10.1} {:>12.1} {:>10.1}",
                    case.name, precision, t.wm_ms, t.behavior_ms, t.train_ms
                );
            }
        }
    }
}
