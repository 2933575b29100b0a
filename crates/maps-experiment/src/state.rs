//! The loop state: everything a phase needs to continue exactly, as `checkpoint/state.json`
//! stores it — counters, the named clocks, the drivers' running episodes, the record files'
//! offsets and the metric sums since the last metrics line.
//!
//! `state.json` is a file format: a field is added with a default and renamed with a
//! migration in [`LoopState::read`], so that checkpoints of earlier builds still resume.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::checkpoint;
use crate::clock::Every;
use crate::driver::DriverState;
use crate::error::ExperimentError;
use crate::eval::ReturnStats;
use crate::metrics::FileOffsets;

/// The named clocks of a phase, all part of the checkpoint. They fire on the phase's unit
/// (agent steps for `train`, updates for `pretrain`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Clocks {
    pub train: Every,
    pub eval: Every,
    pub log: Every,
    pub save: Every,
    /// Training's open-loop image (`train.video_every`); `None` for a phase without one, and
    /// in checkpoints written before it existed (a resumed run then takes its phase's).
    #[serde(default)]
    pub video: Option<Every>,
}

/// Running sums of named values: name → (sum, count).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub(crate) struct Sums(BTreeMap<String, (f64, u64)>);

impl Sums {
    /// Adds one value to `name`'s sum and counts it.
    pub(crate) fn add(&mut self, name: String, value: f64) {
        let entry = self.0.entry(name).or_insert((0.0, 0));
        entry.0 += value;
        entry.1 += 1;
    }

    /// Every name with its sum and count, in name order.
    pub(crate) fn iter(&self) -> impl Iterator<Item = (&String, f64, u64)> {
        self.0.iter().map(|(name, &(sum, n))| (name, sum, n))
    }
}

/// Metric sums since the last log line.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct Pending {
    /// Agent metric name → (sum, count).
    pub(crate) agent: Sums,
    /// `aug/<augmentation>/<term>` → (sum over sequences, sequences).
    #[serde(default)]
    pub(crate) per_aug: Sums,
    pub(crate) episodes: u64,
    pub(crate) return_sum: f64,
    pub(crate) length_sum: u64,
    pub(crate) updates: u64,
    /// Updates skipped because the replay held no full sequence yet.
    pub(crate) skipped: u64,
}

/// Everything a phase needs to continue exactly; `checkpoint/state.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LoopState {
    pub format: u32,
    pub phase: String,
    pub tasks: Vec<String>,
    /// The tasks' spaces, so that a fine-tuning run can say why a component cannot transfer.
    pub obs_kind: String,
    pub obs_shape: [usize; 3],
    pub actions: usize,
    /// Agent steps taken, all tasks and environments together.
    pub step: u64,
    pub updates: u64,
    /// Batches drawn so far (updates and skipped ones); indexes the batch generators.
    pub batches_drawn: u64,
    pub train_episodes: u64,
    /// Evaluation episodes run on each task (they index the evaluation seeds).
    pub eval_episodes: Vec<u64>,
    /// `train`: the `train.prefill_updates` updates that follow the prefill have run.
    #[serde(default)]
    pub prefill_updates_done: bool,
    /// `pretrain`: the prefill is over, logged and checkpointed (it is never redone).
    #[serde(default)]
    pub prefill_saved: bool,
    /// The one field that meant either of the two above, by phase, in checkpoints written
    /// before they existed; [`LoopState::read`] moves it into the phase's own and it is never
    /// written again.
    #[serde(default, rename = "prefilled", skip_serializing)]
    legacy_prefilled: bool,
    /// Reptile: outer steps done.
    pub outer_steps: u64,
    /// The phase ended at its budget and wrote its final checkpoint (raising the budget
    /// continues it).
    #[serde(default)]
    pub finished: bool,
    /// Where (in the session's unit) the last evaluation ran.
    pub last_eval_at: Option<u64>,
    pub last_return: Option<f64>,
    pub last_eval: Option<ReturnStats>,
    pub clocks: Clocks,
    pub drivers: Vec<DriverState>,
    pub replay_added: u64,
    pub files: FileOffsets,
    pub(crate) pending: Pending,
}

impl LoopState {
    /// The state of a phase that starts: nothing done, the clocks as given.
    pub(crate) fn fresh(
        phase: &str,
        tasks: &[String],
        obs_kind: &str,
        obs_shape: [usize; 3],
        actions: usize,
        clocks: Clocks,
    ) -> LoopState {
        LoopState {
            format: checkpoint::FORMAT,
            phase: phase.to_string(),
            tasks: tasks.to_vec(),
            obs_kind: obs_kind.to_string(),
            obs_shape,
            actions,
            step: 0,
            updates: 0,
            batches_drawn: 0,
            train_episodes: 0,
            eval_episodes: vec![0; tasks.len()],
            prefill_updates_done: false,
            prefill_saved: false,
            legacy_prefilled: false,
            outer_steps: 0,
            finished: false,
            last_eval_at: None,
            last_return: None,
            last_eval: None,
            clocks,
            drivers: Vec::new(),
            replay_added: 0,
            files: FileOffsets::default(),
            pending: Pending::default(),
        }
    }

    /// Reads the loop state of the checkpoint directory `checkpoint`
    /// ([`checkpoint::read_state`]), with the fields of earlier builds moved to where this
    /// build keeps them.
    pub fn read(checkpoint: &Path) -> Result<LoopState, ExperimentError> {
        let mut state: LoopState = checkpoint::read_state(checkpoint)?;
        if std::mem::take(&mut state.legacy_prefilled) {
            match state.phase.as_str() {
                "pretrain" => state.prefill_saved = true,
                _ => state.prefill_updates_done = true,
            }
        }
        Ok(state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clocks() -> Clocks {
        let never = Every::new(0, 0, false);
        Clocks {
            train: never.clone(),
            eval: never.clone(),
            log: never.clone(),
            save: never,
            video: None,
        }
    }

    /// `prefilled` of a checkpoint written before the split goes to the phase's own field.
    #[test]
    fn the_earlier_prefilled_field_becomes_the_phases_own() {
        let dir = std::env::temp_dir().join(format!("maps-state-legacy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (phase, prefilled) in [("train", true), ("pretrain", true), ("train", false)] {
            let state = LoopState::fresh(phase, &["t".into()], "symbolic", [1, 6, 1], 3, clocks());
            let mut json = serde_json::to_value(&state).unwrap();
            let object = json.as_object_mut().unwrap();
            object.remove("prefill_updates_done");
            object.remove("prefill_saved");
            object.insert("prefilled".into(), prefilled.into());
            std::fs::write(dir.join("state.json"), json.to_string()).unwrap();
            let read = LoopState::read(&dir).unwrap();
            assert_eq!(read.prefill_updates_done, prefilled && phase == "train");
            assert_eq!(read.prefill_saved, prefilled && phase == "pretrain");
            let written = serde_json::to_value(&read).unwrap();
            assert!(written.get("prefilled").is_none(), "{written}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn sums_add_and_count() {
        let mut sums = Sums::default();
        sums.add("a".into(), 1.5);
        sums.add("a".into(), 2.0);
        sums.add("b".into(), 1.0);
        let all: Vec<_> = sums.iter().map(|(n, s, c)| (n.clone(), s, c)).collect();
        assert_eq!(all, [("a".to_string(), 3.5, 2), ("b".to_string(), 1.0, 1)]);
        // The file format of before: a map of [sum, count] pairs.
        assert_eq!(
            serde_json::to_string(&sums).unwrap(),
            r#"{"a":[3.5,2],"b":[1.0,1]}"#
        );
    }
}
