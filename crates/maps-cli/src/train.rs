//! `maps train`: train a DreamerV2 agent on one task in a run directory; re-running the same
//! command resumes it.

use clap::Args;
use maps_config::Config;
use maps_env::{ActionSpace, Env, ObservationSpace};

use crate::config::resolve_or_usage;
use crate::runner::{announce, build_agent, default_run_dir, run_phase, Job, RunArgs};
use crate::tasks::make_env;

#[derive(Args)]
pub struct TrainArgs {
    /// The task to train on (sets `env.task`), e.g. `--task microgrid` or
    /// `--task gym:ALE/SpaceInvaders-v5`.
    #[arg(long)]
    task: Option<String>,
    /// Agent steps in total (sets `train.steps`), e.g. `--steps 50000`. Raising it on a
    /// finished run extends the run.
    #[arg(long)]
    steps: Option<u64>,
    #[command(flatten)]
    run: RunArgs,
}

/// Runs `maps train …`.
pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    // The flags are shorthands for `--set`, applied after the explicit ones.
    let mut sets = args.run.sets();
    if let Some(task) = &args.task {
        sets.push(format!("env.task={}", toml::Value::String(task.clone())));
    }
    if let Some(steps) = args.steps {
        sets.push(format!("train.steps={steps}"));
    }
    let config = resolve_or_usage(&args.run.preset, &sets)?;
    let run_dir =
        args.run.run_dir.clone().unwrap_or_else(|| {
            default_run_dir("", &args.run.preset, &config.env.task, config.seed)
        });

    let (obs_space, action_space) = spaces(&config)?;
    let (mut agent, device) = build_agent(&config, obs_space, action_space)?;
    let what = format!("{}, {} steps", config.env.task, config.train.steps);
    run_phase(
        &config,
        &run_dir,
        agent.as_mut(),
        &device,
        Job::Train,
        &mut |run| {
            announce(run, &what, &device);
            Ok(())
        },
    )
}

/// The spaces of `task`, from one environment made for the purpose.
pub fn spaces_of(config: &Config, task: &str) -> anyhow::Result<(ObservationSpace, ActionSpace)> {
    let env = make_env(&config.env, task, config.seed)?;
    Ok((env.observation_space(), env.action_space()))
}

/// The run task's spaces.
pub fn spaces(config: &Config) -> anyhow::Result<(ObservationSpace, ActionSpace)> {
    spaces_of(config, &config.env.task)
}

#[cfg(test)]
mod tests {
    use crate::test_support::parse;

    /// The whole command with the real agent at smoke-test scale: train (with one open-loop
    /// image of DreamerV2's world model in the TensorBoard file), re-run (a finished run does
    /// nothing more), a changed configuration refused as a usage error, then eval.
    #[test]
    fn train_resume_refuse_and_eval_at_tiny_scale() {
        let dir = std::env::temp_dir().join(format!("maps-cli-train-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let d = dir.to_str().unwrap();
        // Evaluation is exercised by `maps eval` below; episodes of an untrained agent run to
        // the 250-step limit, so the run itself skips them to stay fast.
        let args = [
            "--preset",
            "microgrid,tiny",
            "--steps",
            "150",
            "--set",
            "train.eval_every=0",
            "--set",
            "train.video_every=120",
            "--run-dir",
            d,
        ];
        super::run(parse(&args)).unwrap();
        // One image event (at step 120): the tag once, and a PNG.
        let events = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.to_string_lossy().contains("events.out.tfevents."))
            .unwrap();
        let bytes = std::fs::read(events).unwrap();
        let count = |needle: &[u8]| bytes.windows(needle.len()).filter(|w| *w == needle).count();
        let tag = maps_experiment::reconstruction::OPEN_LOOP_TAG;
        assert_eq!(count(tag.as_bytes()), 1);
        assert_eq!(count(b"\x89PNG\r\n"), 1);
        for f in [
            "config.toml",
            "run.json",
            "metrics.jsonl",
            "episodes.csv",
            "log.txt",
            "checkpoint/state.json",
        ] {
            assert!(dir.join(f).exists(), "{f} missing");
        }
        let metrics = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
        assert!(metrics.contains("\"train/model_loss\""), "{metrics}");

        super::run(parse(&args)).unwrap();
        assert!(std::fs::read_to_string(dir.join("log.txt"))
            .unwrap()
            .contains("resumed at step 150"));

        let mut changed = args.to_vec();
        changed.extend(["--set", "train.batch=8"]);
        let e = super::run(parse(&changed)).unwrap_err();
        let usage = crate::usage::usage_text(&e).expect("a usage error");
        assert!(usage.contains("train.batch: 4 -> 8"), "{usage}");

        crate::eval::run(parse(&["--run-dir", d, "--episodes", "1"])).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// True when the Gymnasium bridge can start Space Invaders. Otherwise the calling test is
    /// skipped with a printed reason, unless `MAPS_REQUIRE_ALE=1` (CI) makes it a failure.
    fn ale_available() -> bool {
        let config = maps_gym::AtariConfig::default();
        match maps_gym::GymEnv::new("gym:ALE/SpaceInvaders-v5", &config, 0) {
            Ok(_) => true,
            Err(e) if e.is_missing_dependency() => {
                if std::env::var("MAPS_REQUIRE_ALE").as_deref() == Ok("1") {
                    panic!("MAPS_REQUIRE_ALE=1 but {e}");
                }
                eprintln!("skipped: {e}");
                false
            }
            Err(e) => panic!("{e}"),
        }
    }

    /// `maps train --preset atari,tiny` on Space Invaders: two worker processes stepped
    /// together, a few hundred agent steps with updates, evaluations and checkpoints, then an
    /// extension that resumes by replaying both running episodes through the pool. The
    /// `[env.atari]` frame limit makes episodes end within the run (400 frames: at most 100
    /// agent steps).
    #[test]
    fn atari_training_smoke_run() {
        if !ale_available() {
            return;
        }
        let dir = std::env::temp_dir().join(format!("maps-cli-atari-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let d = dir.to_str().unwrap();
        let mut args = vec![
            "--preset",
            "atari,tiny",
            "--task",
            "gym:ALE/SpaceInvaders-v5",
            "--set",
            "train.envs=2",
            "--set",
            "env.atari.max_frames=400",
            "--set",
            "train.eval_episodes=1",
            // One libtorch thread: the workers need the other cores.
            "--set",
            "agent.threads=1",
            "--run-dir",
            d,
        ];
        super::run(parse(&args)).unwrap();

        let read = |name: &str| std::fs::read_to_string(dir.join(name)).unwrap();
        assert!(read("config.toml").contains("max_frames = 400"));
        let metrics: Vec<serde_json::Value> = read("metrics.jsonl")
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        // tiny: 300 steps, a line every 50, 1 pretrain update at the end of the 100-step
        // prefill and one every 20 steps after it.
        let logged: Vec<(u64, f64)> = metrics
            .iter()
            .filter_map(|m| Some((m["step"].as_u64()?, m.get("progress/updates")?.as_f64()?)))
            .collect();
        let steps: Vec<u64> = logged.iter().map(|l| l.0).collect();
        assert_eq!(steps, [50, 100, 150, 200, 250, 300]);
        assert_eq!(logged.last().unwrap().1, 11.0);
        assert!(metrics.iter().any(|m| m.get("train/model_loss").is_some()));
        let eval_steps: Vec<u64> = metrics
            .iter()
            .filter(|m| m.get("eval/return_mean").is_some())
            .map(|m| m["step"].as_u64().unwrap())
            .collect();
        assert_eq!(eval_steps, [0, 150, 300]);

        let episodes = read("episodes.csv");
        let train: Vec<Vec<&str>> = episodes
            .lines()
            .filter(|l| l.contains(",train,"))
            .map(|l| l.split(',').collect())
            .collect();
        // Each environment ran 150 steps: one whole episode of at most 100 steps each.
        assert_eq!(train.len(), 2, "{episodes}");
        for e in &train {
            let length: u64 = e[3].parse().unwrap();
            assert!((90..=100).contains(&length), "{episodes}");
            assert_eq!(e[4], "gym:ALE/SpaceInvaders-v5");
        }
        let state: serde_json::Value =
            serde_json::from_str(&read("checkpoint/state.json")).unwrap();
        assert_eq!(state["step"], 300);
        assert_eq!(state["drivers"][0]["slots"].as_array().unwrap().len(), 2);

        // Extending the run replays both running episodes (ALE is deterministic given the
        // episode's seed) and goes on.
        args.extend(["--steps", "340"]);
        super::run(parse(&args)).unwrap();
        let log = read("log.txt");
        assert!(log.contains("resumed at step 300"), "{log}");
        assert!(!log.contains("did not replay"), "{log}");
        assert!(log.contains("finished: 340 steps"), "{log}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
