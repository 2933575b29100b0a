//! How maps names a Gymnasium environment: `gym:` and the Gymnasium id
//! (`gym:ALE/SpaceInvaders-v5`). Every file of the bridge that writes or reads task ids takes
//! the prefix from here; this file imports nothing, so no file circle runs through it.

/// Every Gymnasium task id starts with this.
pub const TASK_PREFIX: &str = "gym:";

/// The task id of the Gymnasium id `id`: `ALE/Pong-v5` → `gym:ALE/Pong-v5`.
pub fn task_id_of(id: &str) -> String {
    format!("{TASK_PREFIX}{id}")
}
