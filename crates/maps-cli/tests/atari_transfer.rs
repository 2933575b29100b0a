//! Pre-training, component transfer and the reconstruction figure on Atari, through the
//! binary: MAPS (P+D) and Reptile pre-training on two games at once (the thesis' Atari
//! multi-task set, with the full 18-action space), fine-tuning on a third game with Ŝ+P̂+R̂
//! loaded and Ŝ frozen, and `maps reconstruct` of the third game through the pre-trained model.
//! Skipped without gymnasium and ale-py unless `MAPS_REQUIRE_ALE=1` (CI).
#![cfg(target_os = "linux")]

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

use maps_agent::agent::CHECKPOINT_FILE;
use tch::Tensor;

mod common;
use common::{ale_available, temp_dir};

const SOURCES: &str = "gym:ALE/Pong-v5,gym:ALE/Breakout-v5";
const TARGET: &str = "gym:ALE/SpaceInvaders-v5";

fn maps(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_maps"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "maps {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `maps pretrain` on both source games at smoke-test scale: 100 random steps per game,
/// 3 world-model updates.
fn pretrain(method: &str, run_dir: &Path) {
    maps(&[
        "pretrain",
        "--preset",
        "atari,tiny",
        "--task",
        SOURCES,
        "--method",
        method,
        "--augment",
        "P+D",
        "--updates",
        "3",
        "--set",
        "pretrain.prefill=100",
        "--set",
        "train.envs=1",
        "--run-dir",
        run_dir.to_str().unwrap(),
    ]);
}

fn params(run: &Path) -> BTreeMap<String, Tensor> {
    maps_agent::checkpoint::read_params(&run.join("checkpoint/agent").join(CHECKPOINT_FILE))
        .unwrap()
}

fn metrics(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn atari_pretraining_transfers_its_world_model_to_another_game() {
    if !ale_available() {
        return;
    }
    let dir = temp_dir("atari-transfer", "chain");
    let (pre, reptile, fine) = (dir.join("pre"), dir.join("reptile"), dir.join("fine"));

    // MAPS over both games: losses per augmentation, one replay stream per game.
    pretrain("maps", &pre);
    let rows = metrics(&pre);
    let last = rows
        .iter()
        .rev()
        .find(|r| r.get("train/model_loss").is_some())
        .expect("a world-model row");
    assert_eq!(last["progress/updates"], 3.0, "{last}");
    let per_aug: Vec<&String> = last
        .as_object()
        .unwrap()
        .keys()
        .filter(|k| k.starts_with("aug/") && k.ends_with("/sequences"))
        .collect();
    assert!(!per_aug.is_empty(), "no per-augmentation rows: {last}");
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(pre.join("checkpoint/state.json")).unwrap())
            .unwrap();
    assert_eq!(state["phase"], "pretrain", "{state}");
    assert_eq!(state["tasks"].as_array().unwrap().len(), 2, "{state}");

    // Reptile over the same games runs the same number of world-model updates.
    pretrain("reptile", &reptile);
    let state: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(reptile.join("checkpoint/state.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(state["updates"], 3, "{state}");

    // Ŝ+P̂+R̂ into a fresh agent on a third game, Ŝ frozen; 50 steps stay inside the prefill,
    // so the checkpoint holds the agent as the transfer left it.
    maps(&[
        "finetune",
        "--from",
        pre.to_str().unwrap(),
        "--components",
        "S+P+R",
        "--freeze",
        "S",
        "--task",
        TARGET,
        "--steps",
        "50",
        "--seed",
        "1",
        "--set",
        "train.envs=1",
        "--set",
        "train.eval_every=0",
        "--run-dir",
        fine.to_str().unwrap(),
    ]);
    let transfer: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fine.join("transfer.json")).unwrap())
            .unwrap();
    assert_eq!(transfer["components"], serde_json::json!(["S", "P", "R"]));
    assert_eq!(transfer["frozen"], serde_json::json!(["S"]));
    let loaded: Vec<String> = serde_json::from_value(transfer["loaded"].clone()).unwrap();
    let (source, target) = (params(&pre), params(&fine));
    assert!(
        loaded
            .iter()
            .any(|n| n.starts_with("world_model.encoder.convs.")),
        "the conv encoder is loaded: {loaded:?}"
    );
    for (name, t) in &target {
        let equal = t.size() == source[name].size() && t.equal(&source[name]);
        if loaded.contains(name) {
            assert!(equal, "{name} was not loaded bit for bit");
        } else if name.starts_with("world_model.decoder.") && name.ends_with(".weight") {
            assert!(!equal, "{name} should be fresh");
        }
    }

    // The zero-shot figure of the unseen game: five labelled rows of 64×64 frames.
    let png = dir.join("recon.png");
    maps(&[
        "reconstruct",
        "--from",
        pre.to_str().unwrap(),
        "--task",
        TARGET,
        "--steps",
        "6",
        "--out",
        png.to_str().unwrap(),
    ]);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    std::fs::remove_dir_all(&dir).unwrap();
}
