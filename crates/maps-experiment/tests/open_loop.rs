//! The open-loop images of training (`train.video_every`), read back with TensorBoard's own
//! event reader: a live test, run by scripts/test.sh, that starts `python3
//! python/tensorboard_events.py` on the events a training run with a fake world model wrote.
//! Without the `tensorboard` package (scripts/setup.sh installs it) the test is skipped with a
//! printed reason, unless `MAPS_REQUIRE_TENSORBOARD=1` (scripts/test.sh) makes it a failure.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::*;
use maps_env::{Action, Observation};
use maps_error::DynError;
use maps_experiment::reconstruction::{Reconstruction, OPEN_LOOP_SEQUENCES, OPEN_LOOP_TAG};
use maps_experiment::{train, ActMode, Agent, Hooks, RunDir, UpdateKind, UpdateReport};
use maps_replay::SequenceBatch;

/// The counting agent with a world model of sorts: its posterior is the sequence itself, its
/// open loop the sequence with every imagined byte inverted. It counts its reconstructions.
struct Dreaming {
    inner: CountingAgent,
    calls: std::cell::Cell<u64>,
}

impl Agent for Dreaming {
    fn act(&mut self, mode: ActMode, obs: &[Observation], is_first: &[bool]) -> Vec<Action> {
        self.inner.act(mode, obs, is_first)
    }
    fn update(&mut self, batch: &SequenceBatch, kind: UpdateKind) -> UpdateReport {
        self.inner.update(batch, kind)
    }
    fn save(&self, dir: &Path) -> Result<(), DynError> {
        self.inner.save(dir)
    }
    fn load(&mut self, dir: &Path) -> Result<(), DynError> {
        self.inner.load(dir)
    }
    fn snapshot(&mut self, kind: UpdateKind) {
        self.inner.snapshot(kind);
    }
    fn interpolate(&mut self, epsilon: f64) -> Result<(), DynError> {
        self.inner.interpolate(epsilon)
    }
    fn reconstruct(&self, batch: &SequenceBatch, context: usize) -> Option<Vec<Reconstruction>> {
        self.calls.set(self.calls.get() + 1);
        let per_sequence = batch.length * batch.obs_len();
        let from = context * batch.obs_len();
        Some(
            batch
                .obs
                .chunks(per_sequence)
                .map(|seq| Reconstruction {
                    posterior: seq.to_vec(),
                    open_loop: (seq.iter().enumerate())
                        .map(|(i, &b)| if i < from { b } else { !b })
                        .collect(),
                    context,
                })
                .collect(),
        )
    }
}

/// The run directory's TensorBoard events as `python/tensorboard_events.py` reads them, or
/// `None` (with the reason printed) where Python or its `tensorboard` package is missing and
/// the test may skip.
fn events_read_by_tensorboard(dir: &Path) -> Option<serde_json::Value> {
    let required = std::env::var("MAPS_REQUIRE_TENSORBOARD").as_deref() == Ok("1");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../python/tensorboard_events.py");
    let python = std::env::var("MAPS_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = match Command::new(&python).arg(&script).arg(dir).output() {
        Ok(out) => out,
        Err(e) if !required => {
            eprintln!("skipped: cannot run {python}: {e}");
            return None;
        }
        Err(e) => panic!("MAPS_REQUIRE_TENSORBOARD=1 but {python} does not run: {e}"),
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(3) && !required {
        eprintln!("skipped: {stderr} (bash scripts/setup.sh installs it)");
        return None;
    }
    assert!(out.status.success(), "{}: {stderr}", script.display());
    Some(serde_json::from_slice(&out.stdout).unwrap())
}

fn events_file(dir: &Path) -> PathBuf {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("events.out.tfevents.")
        })
        .expect("an events file")
}

/// 1000 corridor steps with an image every 200: five images at steps 200 to 1000, each the
/// rows of six replay sequences (truth, model, error) of five steps, a corridor view of 1 × 6
/// cells drawn 8 pixels a cell; TensorBoard's reader decodes each PNG at the size its
/// Summary.Image says. The scalars are TensorBoard's as before. With images off, the same run
/// writes no image and the same metrics; killed and resumed, it writes each image once.
#[test]
fn open_loop_images_read_back_with_tensorboards_reader() {
    let dir = temp_dir("open-loop");
    let config = config(&["train.video_every=200"]);
    let run = RunDir::open(&dir, &config, &provenance()).unwrap();
    let mut agent = Dreaming {
        inner: CountingAgent::new(),
        calls: Default::default(),
    };
    let summary = train(&config, &run, &mut agent, &make_env, Hooks::default()).unwrap();
    assert_eq!(summary.step, 1000);
    assert_eq!(agent.calls.get(), 5);
    let events = std::fs::read(events_file(&dir)).unwrap();
    let tags = events
        .windows(OPEN_LOOP_TAG.len())
        .filter(|w| *w == OPEN_LOOP_TAG.as_bytes())
        .count();
    assert_eq!(tags, 5);

    // The same run without images: the same metric lines, no image.
    let off = temp_dir("open-loop-off");
    let quiet = common::config(&["train.video_every=0"]);
    let run_off = RunDir::open(&off, &quiet, &provenance()).unwrap();
    let mut plain = Dreaming {
        inner: CountingAgent::new(),
        calls: Default::default(),
    };
    train(&quiet, &run_off, &mut plain, &make_env, Hooks::default()).unwrap();
    assert_eq!(plain.calls.get(), 0);
    assert_eq!(metrics_without_timing(&dir), metrics_without_timing(&off));
    assert_eq!(read(&dir, "episodes.csv"), read(&off, "episodes.csv"));

    // Killed at step 550 and resumed from the checkpoint of step 400: the images after it are
    // written once, by the resumed run, and the file is the uninterrupted run's but for times.
    quiet_kills();
    let parts = temp_dir("open-loop-parts");
    let run_parts = RunDir::open(&parts, &config, &provenance()).unwrap();
    let mut killed = Dreaming {
        inner: CountingAgent::new(),
        calls: Default::default(),
    };
    killed.inner.kill_at = Some(450);
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let _ = train(
            &config,
            &run_parts,
            &mut killed,
            &make_env,
            Hooks::default(),
        );
    }));
    assert!(result.is_err(), "the run was not killed");
    assert_eq!(killed.calls.get(), 2);
    drop(run_parts);
    let run_parts = RunDir::open(&parts, &config, &provenance()).unwrap();
    let mut resumed = Dreaming {
        inner: CountingAgent::new(),
        calls: Default::default(),
    };
    let s = train(
        &config,
        &run_parts,
        &mut resumed,
        &make_env,
        Hooks::default(),
    )
    .unwrap();
    assert_eq!((s.resumed_from, resumed.calls.get()), (Some(400), 3));
    let events_parts = std::fs::read(events_file(&parts)).unwrap();
    let count = |bytes: &[u8]| {
        bytes
            .windows(OPEN_LOOP_TAG.len())
            .filter(|w| *w == OPEN_LOOP_TAG.as_bytes())
            .count()
    };
    assert_eq!(count(&events_parts), 5);
    assert_eq!(events_parts.len(), events.len());

    let Some(tb) = events_read_by_tensorboard(&dir) else {
        return;
    };
    let images = tb["images"].as_array().unwrap();
    let steps: Vec<u64> = images.iter().map(|i| i["step"].as_u64().unwrap()).collect();
    assert_eq!(steps, [200, 400, 600, 800, 1000]);
    let (frame_h, frame_w) = (LEN * 8, 8);
    let (height, width) = (
        2 + 3 * OPEN_LOOP_SEQUENCES * (frame_h + 2),
        2 + 5 * (frame_w + 2),
    );
    for image in images {
        assert_eq!(image["tag"], OPEN_LOOP_TAG);
        assert_eq!(
            (image["width"].as_u64(), image["height"].as_u64()),
            (Some(width as u64), Some(height as u64))
        );
        assert_eq!(image["png"], serde_json::json!([width, height, "RGB"]));
    }
    let losses = tb["scalars"]["train/model_loss"].as_array().unwrap();
    assert_eq!(
        losses.len(),
        10,
        "a metric line every 100 steps: {losses:?}"
    );
    for d in [&dir, &off, &parts] {
        let _ = std::fs::remove_dir_all(d);
    }
}
