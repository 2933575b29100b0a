//! Where a run of a sweep stands, read from its directory (never changed by reading).

use std::path::Path;

use super::SweepRun;
use crate::checkpoint::locate;
use crate::error::ExperimentError;
use crate::run_dir::RunDir;
use crate::state::LoopState;

/// Where a run stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunStatus {
    /// No run directory yet.
    New,
    /// Started (a directory, perhaps a checkpoint), not finished: re-running resumes it.
    Partial,
    /// Its last checkpoint was written at the end of its budget.
    Finished,
}

/// The status of the run in `dir` that must reach `budget` (agent steps, or updates for a
/// pre-training run; `None`: the budget its configuration has).
pub fn status(dir: &Path, budget: Option<u64>) -> RunStatus {
    if !dir.join("config.toml").exists() {
        return RunStatus::New;
    }
    let finished = (|| -> Result<bool, ExperimentError> {
        let Some(ckpt) = locate(dir) else {
            return Ok(false);
        };
        let state = LoopState::read(&ckpt)?;
        let (config, _) = RunDir::read_config(dir)?;
        let (reached, configured) = match state.phase.as_str() {
            "pretrain" => (state.updates, config.pretrain.updates),
            _ => (state.step, config.train.steps),
        };
        Ok(state.finished && reached >= budget.unwrap_or(configured))
    })();
    match finished {
        Ok(true) => RunStatus::Finished,
        _ => RunStatus::Partial,
    }
}

impl SweepRun {
    /// Where this run stands (see [`status`]).
    pub fn status(&self) -> RunStatus {
        status(&self.run_dir, self.budget)
    }
}
