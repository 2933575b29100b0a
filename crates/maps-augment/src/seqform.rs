//! The sequence form: an augmentation applied to a sequence sampled from replay, for
//! pre-training (spec §4 (b), thesis Algorithm 4.1 line 12).

use maps_env::grid_aux::GridAux;
use maps_replay::Sequence;

use crate::augmentation::{apply_obs_chain, Augmentation, Draw, Drawn, TaskInfo, Workspace};
use crate::catalog::AugId;
use crate::error::AugmentError;

/// Buffers reused across sequences: the tile painter and a spare sequence for the
/// frame-inserting `random-noop`.
#[derive(Debug, Default)]
pub struct SequenceWorkspace {
    pub frames: Workspace,
    spare: Option<Sequence>,
}

/// Applies `aug` to `seq` in place, with its parameters drawn once from `seed`, and returns
/// that draw.
///
/// - Observation augmentations change every frame; per-step ones draw at step `t` from the
///   draw's step seed (the same draws the wrapper makes at episode step `t`).
/// - `swap-actions` relabels each action `b` (what the environment executed) as the action an
///   agent in the swapped task would have chosen, `forward⁻¹(b)`.
/// - `random-action` relabels each action, with probability `p`, as a uniformly random one.
/// - `random-noop` inserts, before each step with probability `p` (never across an episode
///   start), a copy of the previous frame labelled with a random action, reward 0 and no
///   flags — what an ignored action looks like — and drops the steps pushed past the end.
///
/// Actions at `is_first` steps are left at 0 (they are meaningless there).
pub fn apply_to_sequence(
    aug: &Augmentation,
    seq: &mut Sequence,
    task: &TaskInfo,
    seed: u64,
    ws: &mut SequenceWorkspace,
) -> Result<Draw, AugmentError> {
    let draw = aug.draw(seed, task);
    match (aug.id, &draw.value) {
        (AugId::SwapActions, Drawn::Actions { inverse, .. }) => {
            for t in 0..seq.length {
                if !seq.is_first[t] {
                    let a = seq.action[t] as usize;
                    seq.action[t] = inverse.get(a).copied().unwrap_or(a) as u32;
                }
            }
        }
        (AugId::RandomAction, _) => {
            for t in 0..seq.length {
                let mut rng = draw.act_rng(t as u64);
                if !seq.is_first[t] && rng.chance(aug.params.random_action.p) {
                    seq.action[t] = rng.index(task.n_actions) as u32;
                }
            }
        }
        (AugId::RandomNoop, _) => insert_noops(aug, &draw, seq, task, ws),
        _ => {
            let needs_aux = aug.id.needs_aux(task.target);
            let chain = [(aug, &draw)];
            for t in 0..seq.length {
                let aux = match seq.aux_at(t) {
                    Some(bytes) if needs_aux => Some(GridAux::decode(bytes)?),
                    _ if needs_aux => return Err(AugmentError::MissingAux { aug: aug.id.name() }),
                    _ => None,
                };
                let (kind, shape) = (seq.obs_kind, seq.obs_shape);
                apply_obs_chain(
                    &chain,
                    t as u64,
                    kind,
                    shape,
                    seq.obs_at_mut(t),
                    aux.as_ref(),
                    &mut ws.frames,
                )?;
            }
        }
    }
    Ok(draw)
}

fn insert_noops(
    aug: &Augmentation,
    draw: &Draw,
    seq: &mut Sequence,
    task: &TaskInfo,
    ws: &mut SequenceWorkspace,
) {
    let p = aug.params.random_noop.p;
    if p <= 0.0 {
        return;
    }
    let mut out = ws
        .spare
        .take()
        .unwrap_or_else(|| Sequence::zeros(0, seq.obs_kind, seq.obs_shape, seq.aux_len));
    out.resize(seq.length, seq.obs_kind, seq.obs_shape, seq.aux_len);
    out.task = seq.task;
    let (n, a) = (seq.obs_len(), seq.aux_len);
    let mut o = 0;
    for t in 0..seq.length {
        if o == seq.length {
            break;
        }
        let mut rng = draw.act_rng(t as u64);
        if t > 0 && o > 0 && !seq.is_first[t] && !seq.is_last[t - 1] && rng.chance(p) {
            // The previous output frame again: the environment ignored the agent's action.
            out.obs.copy_within((o - 1) * n..o * n, o * n);
            out.aux.copy_within((o - 1) * a..o * a, o * a);
            out.action[o] = rng.index(task.n_actions) as u32;
            out.reward[o] = 0.0;
            out.is_first[o] = false;
            out.is_last[o] = false;
            out.is_terminal[o] = false;
            o += 1;
            if o == seq.length {
                break;
            }
        }
        out.obs[o * n..(o + 1) * n].copy_from_slice(seq.obs_at(t));
        if a > 0 {
            out.aux[o * a..(o + 1) * a].copy_from_slice(&seq.aux[t * a..(t + 1) * a]);
        }
        out.action[o] = seq.action[t];
        out.reward[o] = seq.reward[t];
        out.is_first[o] = seq.is_first[t];
        out.is_last[o] = seq.is_last[t];
        out.is_terminal[o] = seq.is_terminal[t];
        o += 1;
    }
    std::mem::swap(seq, &mut out);
    ws.spare = Some(out);
}
