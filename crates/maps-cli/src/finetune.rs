//! `maps finetune`: component transfer (spec §6). A fresh agent with the source run's
//! architecture takes the chosen components' tensors from the source's last checkpoint and is
//! trained with the DreamerV2 loop on the downstream task, from an empty replay (no
//! pre-training data, augmented or not, reaches it). `transfer.json` records what was loaded.
//! Any `maps train` or `maps pretrain` run directory is a source. The command parses its
//! flags; the transfer itself is [`maps_experiment::transfer`].

use std::path::PathBuf;

use clap::Args;
use maps_experiment::transfer::{Request, Spaces};
use maps_experiment::{Fresh, Transfer};

use crate::runner::{announce, build_agent, default_run_dir, open_source, run_phase, Job, RunArgs};
use crate::train::spaces;

#[derive(Args)]
pub struct FinetuneArgs {
    /// The source run directory, written by `maps train` or `maps pretrain`, e.g.
    /// `--from runs/pretrain-microgrid-cpu-maps-microgrid-seed0`.
    #[arg(long)]
    from: PathBuf,
    /// The components loaded from the source: S (representation), P (transition), R (reward),
    /// decoder, discount, actor, critic, world-model (S+P+R+decoder+discount), all, none;
    /// joined by `+` or `,`, e.g. `--components S+P+R`.
    #[arg(long, value_delimiter = ',', required = true)]
    components: Vec<String>,
    /// Components that are not trained (no gradient, no optimizer state), in the same form,
    /// e.g. `--freeze S`.
    #[arg(long, value_delimiter = ',')]
    freeze: Vec<String>,
    /// The downstream task (sets `env.task`), e.g. `--task microgrid+exterior-noisy-color-swap`.
    #[arg(long)]
    task: String,
    /// Agent steps of fine-tuning (sets `train.steps`), e.g. `--steps 50000`.
    #[arg(long)]
    steps: Option<u64>,
    #[command(flatten)]
    run: RunArgs,
}

/// Runs `maps finetune …`.
pub fn run(args: FinetuneArgs) -> anyhow::Result<()> {
    let request = Request {
        components: args.components,
        freeze: args.freeze,
        task: args.task,
        steps: args.steps,
        presets: args.run.preset.clone(),
        sets: args.run.sets(),
    };
    // The transfer's one step: the run's configuration, a fresh agent for it (the spaces of
    // its task checked against the source's), frozen, and the source's components loaded
    // unless the run resumes from a checkpoint of its own.
    let mut device = String::new();
    let mut ready = Transfer::prepare(open_source(&args.from)?, &request, |transfer| {
        let config = transfer.config();
        let (obs_space, action_space) = spaces(config)?;
        let spaces = Spaces::of_task(&obs_space, &action_space);
        let agent;
        (agent, device) = build_agent(config, obs_space, action_space)?;
        let run_dir = args.run.run_dir.clone().unwrap_or_else(|| {
            default_run_dir(
                "finetune",
                &args.run.preset,
                &transfer.run_name(),
                config.seed,
            )
        });
        anyhow::Ok(Fresh {
            agent,
            spaces,
            run_dir,
        })
    })?;
    let (agent, start) = (ready.agent.as_mut(), &ready.start);
    let what = start.transfer.description();
    run_phase(
        start.config(),
        &start.run_dir,
        agent,
        &device,
        Job::Train,
        &mut |run| {
            announce(run, &what, &device);
            if let Some(line) = start.record(run)? {
                eprintln!("{line}");
            }
            Ok(())
        },
    )
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::path::Path;

    use crate::test_support::parse;
    use maps_agent::agent::CHECKPOINT_FILE;
    use tch::Tensor;

    fn params(run: &Path) -> BTreeMap<String, Tensor> {
        maps_agent::checkpoint::read_params(&run.join("checkpoint/agent").join(CHECKPOINT_FILE))
            .unwrap()
    }

    fn same(a: &Tensor, b: &Tensor) -> bool {
        a.size() == b.size() && a.equal(b)
    }

    /// Records in the run's replay chunks (header 36 bytes, trailer 16, records of 15 bytes +
    /// observation + aux).
    fn replay_records(run: &Path, record: usize) -> usize {
        std::fs::read_dir(run.join("replay"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "bin"))
            .map(|p| (std::fs::metadata(&p).unwrap().len() as usize - 36 - 16) / record)
            .sum()
    }

    /// `maps pretrain` → `maps finetune` → `maps eval` at smoke-test scale: run files,
    /// transfer.json, loaded tensors equal to the source's bit for bit and fresh ones not,
    /// frozen ones unmoved by fine-tuning, and a replay holding only fine-tuning steps.
    #[test]
    fn pretrain_finetune_and_eval_transfer_exactly_the_requested_tensors() {
        let root = std::env::temp_dir().join(format!("maps-cli-transfer-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let (pre, fine) = (root.join("pre"), root.join("fine"));
        crate::pretrain::run(parse(&[
            "--preset",
            "microgrid,tiny",
            "--task",
            "microgrid,microgrid+hflip",
            "--method",
            "maps",
            "--augment",
            "P+D",
            "--holdout",
            "hflip",
            "--updates",
            "12",
            "--set",
            "pretrain.prefill=60",
            "--set",
            "pretrain.save_every=5",
            "--run-dir",
            pre.to_str().unwrap(),
        ]))
        .unwrap();
        for f in [
            "config.toml",
            "run.json",
            "metrics.jsonl",
            "log.txt",
            "checkpoint/state.json",
        ] {
            assert!(pre.join(f).exists(), "{f} missing in the pre-training run");
        }
        let config = std::fs::read_to_string(pre.join("config.toml")).unwrap();
        assert!(config.contains("holdout = [\"hflip\"]"), "{config}");
        let metrics = std::fs::read_to_string(pre.join("metrics.jsonl")).unwrap();
        assert!(metrics.contains("\"aug/identity/image_loss\""), "{metrics}");
        assert!(
            !metrics.contains("aug/hflip/"),
            "hflip is held out: {metrics}"
        );
        let source = params(&pre);

        // Fine-tune with S+P+R, S frozen, for 60 steps: inside tiny's 100-step prefill, so no
        // update has run and the checkpoint holds the agent as the transfer left it.
        let mut args = vec![
            "--from",
            pre.to_str().unwrap(),
            "--components",
            "S+P,R",
            "--freeze",
            "S",
            "--task",
            "microgrid+exterior-noisy-color-swap",
            "--steps",
            "60",
            // Another seed than the source's: with the same one, components the source never
            // trained (its actor) would start from the very same initialisation.
            "--seed",
            "1",
            "--set",
            "train.eval_every=0",
            "--run-dir",
            fine.to_str().unwrap(),
        ];
        super::run(parse(&args)).unwrap();
        let transfer: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(fine.join(maps_experiment::transfer::TRANSFER_JSON)).unwrap(),
        )
        .unwrap();
        assert_eq!(transfer["components"], serde_json::json!(["S", "P", "R"]));
        assert_eq!(transfer["frozen"], serde_json::json!(["S"]));
        assert_eq!(transfer["source_updates"], 12);
        assert_eq!(transfer["source_phase"], "pretrain");
        let loaded: Vec<String> = serde_json::from_value(transfer["loaded"].clone()).unwrap();
        let fresh: Vec<String> = serde_json::from_value(transfer["fresh"].clone()).unwrap();
        let prefixes = [
            "world_model.encoder.",
            "world_model.rssm.posterior.",
            "world_model.rssm.img_in.",
            "world_model.rssm.gru.",
            "world_model.rssm.prior.",
            "world_model.reward.",
        ];
        let at_start = params(&fine);
        assert_eq!(loaded.len() + fresh.len(), at_start.len());
        for (name, t) in &at_start {
            let selected = prefixes.iter().any(|p| name.starts_with(p));
            assert_eq!(loaded.contains(name), selected, "{name}");
            assert_eq!(fresh.contains(name), !selected, "{name}");
            if selected {
                assert!(same(t, &source[name]), "{name} was not loaded bit for bit");
            } else if t.numel() > 1 && !name.ends_with(".bias") {
                // Fresh weights are a new initialisation (biases start at zero in both).
                assert!(!same(t, &source[name]), "{name} should be fresh");
            }
        }
        let stored = std::fs::read_to_string(fine.join("config.toml")).unwrap();
        assert!(
            stored.contains("components = [\"S\", \"P\", \"R\"]"),
            "{stored}"
        );
        assert!(
            stored.contains("label = \"\""),
            "the source's label is not inherited"
        );

        // Extended to 300 steps the agent trains: S stays frozen, P moves.
        let steps = args.len() - 7;
        args[steps] = "300";
        super::run(parse(&args)).unwrap();
        let trained = params(&fine);
        for (name, t) in &trained {
            let frozen = name.starts_with("world_model.encoder.")
                || name.starts_with("world_model.rssm.posterior.");
            if frozen {
                assert!(same(t, &source[name]), "frozen {name} moved");
            }
        }
        assert!(!same(
            &trained["world_model.rssm.gru.linear.weight"],
            &source["world_model.rssm.gru.linear.weight"]
        ));
        // The fine-tuning replay holds only the fine-tuning run's own steps: 300 steps and
        // the first observation of each episode (one per 250-step episode, plus the start).
        let state: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(fine.join("checkpoint/state.json")).unwrap(),
        )
        .unwrap();
        let episodes = state["train_episodes"].as_u64().unwrap() as usize;
        assert_eq!(replay_records(&fine, 15 + 147), 300 + 1 + episodes);
        assert_eq!(
            state["replay_added"].as_u64().unwrap() as usize,
            301 + episodes
        );

        crate::eval::run(parse(&[
            "--run-dir",
            fine.to_str().unwrap(),
            "--episodes",
            "1",
        ]))
        .unwrap();

        // The zero-shot figure of the pre-trained world model on the fine-tuning task: five
        // labelled rows of 6 frames (8-pixel cells × 7, scale 2, 2-pixel gaps).
        let png = root.join("recon.png");
        crate::reconstruct::run(parse(&[
            "--from",
            pre.to_str().unwrap(),
            "--task",
            "microgrid+exterior-noisy-color-swap",
            "--out",
            png.to_str().unwrap(),
            "--steps",
            "6",
            "--scale",
            "2",
        ]))
        .unwrap();
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
        let info = decoder.read_info().unwrap().info().clone();
        assert_eq!(info.height as usize, 2 + 5 * (7 * 8 * 2 + 2));
        assert!(
            info.width as usize > 6 * (7 * 8 * 2 + 2),
            "frames and a label column"
        );
        let e = crate::reconstruct::run(parse(&[
            "--from",
            pre.to_str().unwrap(),
            "--task",
            "macrogrid",
            "--out",
            png.to_str().unwrap(),
        ]))
        .unwrap_err();
        assert!(e.to_string().contains("reads symbolic observations"), "{e}");

        // A source without a checkpoint, and a component that does not fit, are usage errors.
        let e = super::run(parse(&[
            "--from",
            root.to_str().unwrap(),
            "--components",
            "S",
            "--task",
            "microgrid",
        ]))
        .unwrap_err();
        assert!(crate::usage::usage_text(&e).is_some(), "{e}");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
