//! MAPS augmentations on sequences the caller holds (numpy arrays in Python): one augmentation
//! or a group (`hflip`, `P`, `P+D`, `hflip:2,random-noop:1`…) applied row by row by the MAPS
//! batch builder's own augmentation step ([`MapsBatchBuilder::augment_with`]).
//!
//! Row `b` of batch `k` with seed `s` draws its augmentation and that augmentation's seed from
//! the builder's row generator `(s, "maps-batch", k) → ("sequence", b)`
//! ([`MapsBatchBuilder::row_rng`]), so the same (seed, batch) gives the same augmentation of
//! the same rows, however they are split into calls of one row or many. The builder's
//! `build` draws a task and a window from that generator first, so a row given here gets the
//! augmentation step of `build`, not its row of the same number.
//!
//! Rows are copied one at a time from the input into a reused sequence, augmented there and
//! written into the output: nothing larger than one row is copied besides the output batch.

use maps_augment::{AugmentParams, AugmentationSet, MapsBatchBuilder, SequenceWorkspace};
use maps_replay::Sequence;

use crate::error::ApiError;
use crate::task::TaskSpec;

/// What to apply: the set, its seed and the batch number.
#[derive(Clone, Debug, PartialEq)]
pub struct Request<'a> {
    /// An augmentation id, a group or a weighted mix, as `maps pretrain --augment` takes it.
    pub augment: &'a str,
    /// The task the sequences were recorded on.
    pub task: &'a TaskSpec,
    pub seed: u64,
    /// The batch number (the builder's count of batches drawn).
    pub batch: u64,
    /// The identity's weight in the draw; `None` is the builder's default, the mean weight of
    /// the set.
    pub identity_weight: Option<f64>,
}

/// The shape of the arrays of one call: `[T, …]` (one sequence) or `[B, T, …]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    pub batch: usize,
    pub length: usize,
    /// False for `[T, …]` arrays: the result has no batch axis either.
    pub batched: bool,
}

/// The shapes of a call's arrays.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Shapes<'a> {
    pub obs: &'a [usize],
    pub action: &'a [usize],
    pub reward: &'a [usize],
    /// `is_first`, `is_last`, `is_terminal`, where given.
    pub flags: [Option<&'a [usize]>; 3],
    pub aux: Option<&'a [usize]>,
}

/// Where the input rows come from: the bindings read numpy views, strided or not.
pub trait Rows {
    /// Copies row `b` into `seq`, which has the call's length, observation shape and aux
    /// length; every field must be written (`seq` is a reused buffer). Refuses actions outside
    /// `0..n_actions`.
    fn load(&self, b: usize, n_actions: usize, seq: &mut Sequence) -> Result<(), ApiError>;
}

/// The augmented batch: `[B, T, …]` arrays (or `[T, …]`, per [`Layout::batched`]) flattened.
#[derive(Clone, Debug, PartialEq)]
pub struct Augmented {
    pub obs: Vec<u8>,
    pub action: Vec<i64>,
    pub reward: Vec<f32>,
    pub is_first: Vec<bool>,
    pub is_last: Vec<bool>,
    pub is_terminal: Vec<bool>,
    /// The grid records, moved with their frames (`random-noop` inserts steps), if given.
    pub aux: Option<Vec<u8>>,
    /// The augmentation of each row, `identity` for none.
    pub labels: Vec<&'static str>,
}

/// Checks the arrays' shapes against the task: observations `[T, *obs]` or `[B, T, *obs]`,
/// actions, rewards and flags `[T]` or `[B, T]`, aux `[T, aux_len]` or `[B, T, aux_len]`.
pub fn layout(task: &TaskSpec, shapes: &Shapes<'_>) -> Result<Layout, ApiError> {
    let obs = &task.observation_space.shape[..];
    let (batched, lead) = match shapes.obs.len().checked_sub(obs.len()) {
        Some(1) => (false, &shapes.obs[..1]),
        Some(2) => (true, &shapes.obs[..2]),
        _ => (false, &[][..]),
    };
    let want = |tail: &[usize]| {
        let tail: Vec<String> = tail.iter().map(usize::to_string).collect();
        let tail = tail.join(", ");
        format!("[T, {tail}] or [B, T, {tail}] for task `{}`", task.info.id)
    };
    if lead.is_empty() || shapes.obs[shapes.obs.len() - obs.len()..] != *obs {
        return Err(ApiError::Shape {
            what: "obs",
            got: shapes.obs.to_vec(),
            want: want(obs),
        });
    }
    let steps = |what: &'static str, got: &[usize]| {
        if got == lead {
            Ok(())
        } else {
            Err(ApiError::Shape {
                what,
                got: got.to_vec(),
                want: format!("{lead:?}, the leading axes of obs"),
            })
        }
    };
    steps("action", shapes.action)?;
    steps("reward", shapes.reward)?;
    for (what, flag) in ["is_first", "is_last", "is_terminal"]
        .into_iter()
        .zip(shapes.flags)
    {
        if let Some(f) = flag {
            steps(what, f)?;
        }
    }
    if let Some(aux) = shapes.aux {
        let mut want_aux = lead.to_vec();
        want_aux.push(task.aux_len);
        if aux != want_aux || task.aux_len == 0 {
            return Err(ApiError::Shape {
                what: "aux",
                got: aux.to_vec(),
                want: if task.aux_len == 0 {
                    format!("nothing: task `{}` records no aux", task.info.id)
                } else {
                    format!("{want_aux:?}: obs's leading axes, then the task's aux length")
                },
            });
        }
    }
    Ok(Layout {
        batch: if batched { lead[0] } else { 1 },
        length: lead[lead.len() - 1],
        batched,
    })
}

/// Applies `request` to the rows, as the batch builder applies it.
pub fn augment(
    request: &Request<'_>,
    layout: Layout,
    has_aux: bool,
    rows: &dyn Rows,
) -> Result<Augmented, ApiError> {
    let task = request.task;
    let wrap = |error| ApiError::Augment {
        spec: request.augment.to_string(),
        task: task.info.id.clone(),
        error: Box::new(error),
    };
    let mut set = AugmentationSet::parse(request.augment, &task.info, &AugmentParams::default())
        .map_err(wrap)?;
    if let Some(w) = request.identity_weight {
        if !(w.is_finite() && w >= 0.0) {
            return Err(ApiError::IdentityWeight(w));
        }
        set = set.with_identity_weight(w);
    }
    if !has_aux {
        if let Some((a, _)) = set
            .entries
            .iter()
            .find(|(a, _)| a.id.needs_aux(task.info.target))
        {
            return Err(ApiError::NoAux {
                aug: a.id.name(),
                task: task.info.id.clone(),
            });
        }
    }
    let builder = MapsBatchBuilder::new(vec![task.info.clone()], vec![set], request.seed);
    let (b_n, t_n) = (layout.batch, layout.length);
    let space = task.observation_space;
    let aux_len = if has_aux { task.aux_len } else { 0 };
    let steps = b_n * t_n;
    let mut out = Augmented {
        obs: vec![0; steps * space.len()],
        action: vec![0; steps],
        reward: vec![0.0; steps],
        is_first: vec![false; steps],
        is_last: vec![false; steps],
        is_terminal: vec![false; steps],
        aux: has_aux.then(|| vec![0; steps * aux_len]),
        labels: Vec::with_capacity(b_n),
    };
    let mut seq = Sequence::zeros(t_n, space.kind, space.shape, aux_len);
    let mut ws = SequenceWorkspace::default();
    for b in 0..b_n {
        seq.resize(t_n, space.kind, space.shape, aux_len);
        rows.load(b, task.n_actions, &mut seq)?;
        let mut rng = builder.row_rng(request.batch, b);
        let label = builder
            .augment_with(0, &mut rng, &mut seq, &mut ws)
            .map_err(wrap)?;
        out.labels.push(label);
        let (o, r) = (space.len() * t_n, b * t_n..(b + 1) * t_n);
        out.obs[b * o..(b + 1) * o].copy_from_slice(&seq.obs);
        for (dst, &a) in out.action[r.clone()].iter_mut().zip(&seq.action) {
            *dst = i64::from(a);
        }
        out.reward[r.clone()].copy_from_slice(&seq.reward);
        out.is_first[r.clone()].copy_from_slice(&seq.is_first);
        out.is_last[r.clone()].copy_from_slice(&seq.is_last);
        out.is_terminal[r].copy_from_slice(&seq.is_terminal);
        if let Some(aux) = out.aux.as_mut() {
            let a = aux_len * t_n;
            aux[b * a..(b + 1) * a].copy_from_slice(&seq.aux);
        }
    }
    Ok(out)
}

/// Rows from flat row-major buffers (`[B, T, …]`): the Rust form of a call, for tests and
/// examples.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FlatRows {
    pub length: usize,
    pub obs: Vec<u8>,
    pub action: Vec<i64>,
    pub reward: Vec<f32>,
    /// `is_first`, `is_last`, `is_terminal`; all false where `None`.
    pub flags: [Option<Vec<bool>>; 3],
    pub aux: Option<Vec<u8>>,
}

impl Rows for FlatRows {
    fn load(&self, b: usize, n_actions: usize, seq: &mut Sequence) -> Result<(), ApiError> {
        let t = self.length;
        let (o, r) = (seq.obs_len() * t, b * t..(b + 1) * t);
        seq.obs.copy_from_slice(&self.obs[b * o..(b + 1) * o]);
        for (i, (dst, &a)) in seq
            .action
            .iter_mut()
            .zip(&self.action[r.clone()])
            .enumerate()
        {
            *dst = checked_action(a, n_actions, b, i)?;
        }
        seq.reward.copy_from_slice(&self.reward[r.clone()]);
        for (dst, src) in [&mut seq.is_first, &mut seq.is_last, &mut seq.is_terminal]
            .into_iter()
            .zip(&self.flags)
        {
            match src {
                Some(f) => dst.copy_from_slice(&f[r.clone()]),
                None => dst.fill(false),
            }
        }
        if let Some(aux) = &self.aux {
            let a = seq.aux_len * t;
            seq.aux.copy_from_slice(&aux[b * a..(b + 1) * a]);
        }
        Ok(())
    }
}

/// `a` as the sequence's action type, refused outside `0..n`.
pub fn checked_action(a: i64, n: usize, row: usize, step: usize) -> Result<u32, ApiError> {
    if (0..n as i64).contains(&a) {
        Ok(a as u32)
    } else {
        Err(ApiError::Action {
            at: format!("row {row}, step {step}"),
            action: a,
            n,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maps_env::Env;

    /// A recorded episode of `task`: `[T]` rows of observations, actions, rewards, flags and
    /// aux, in the builder's step conventions.
    fn record(task: &str, seed: u64, t: usize) -> FlatRows {
        let mut env = crate::task::make(task, seed, None).unwrap();
        let mut rng = maps_replay::Rng::new(seed);
        let mut rows = FlatRows {
            length: t,
            flags: [Some(vec![]), Some(vec![]), Some(vec![])],
            aux: Some(vec![]),
            ..Default::default()
        };
        let mut obs = env.reset(None).unwrap();
        let (mut action, mut reward, mut first, mut last, mut term) = (0, 0.0, true, false, false);
        for _ in 0..t {
            rows.obs.extend_from_slice(&obs.data);
            rows.action.push(action);
            rows.reward.push(reward);
            for (f, v) in rows.flags.iter_mut().zip([first, last, term]) {
                f.as_mut().unwrap().push(v);
            }
            rows.aux.as_mut().unwrap().extend(env.aux().unwrap());
            if last {
                obs = env.reset(None).unwrap();
                (action, reward, first, last, term) = (0, 0.0, true, false, false);
            } else {
                action = rng.index(7) as i64;
                let s = env.step(action as usize).unwrap();
                (reward, first, last, term) = (s.reward as f32, false, s.done(), s.terminated);
                obs = s.obs;
            }
        }
        rows
    }

    /// `rows` stacked into one batch.
    fn stack(rows: &[FlatRows]) -> FlatRows {
        let mut out = rows[0].clone();
        for r in &rows[1..] {
            out.obs.extend_from_slice(&r.obs);
            out.action.extend_from_slice(&r.action);
            out.reward.extend_from_slice(&r.reward);
            for (f, g) in out.flags.iter_mut().zip(&r.flags) {
                f.as_mut().unwrap().extend_from_slice(g.as_ref().unwrap());
            }
            out.aux
                .as_mut()
                .unwrap()
                .extend_from_slice(r.aux.as_ref().unwrap());
        }
        out
    }

    fn shapes<'a>(obs: &'a [usize], lead: &'a [usize]) -> Shapes<'a> {
        Shapes {
            obs,
            action: lead,
            reward: lead,
            ..Default::default()
        }
    }

    #[test]
    fn layouts_take_one_sequence_or_a_batch_and_refuse_other_shapes() {
        let task = TaskSpec::of("microgrid", None).unwrap();
        let l = layout(&task, &shapes(&[9, 7, 7, 3], &[9])).unwrap();
        assert_eq!((l.batch, l.length, l.batched), (1, 9, false));
        let l = layout(&task, &shapes(&[4, 9, 7, 7, 3], &[4, 9])).unwrap();
        assert_eq!((l.batch, l.length, l.batched), (4, 9, true));
        for (obs, lead) in [
            (&[9, 7, 7][..], &[9][..]),
            (&[9, 3, 7, 7], &[9]),
            (&[4, 9, 7, 7, 3], &[4, 8]),
            (&[2, 4, 9, 7, 7, 3], &[2, 4, 9]),
        ] {
            let e = layout(&task, &shapes(obs, lead)).unwrap_err();
            assert!(matches!(e, ApiError::Shape { .. }), "{obs:?} {lead:?}: {e}");
        }
        let bad_aux = Shapes {
            aux: Some(&[9, 101]),
            ..shapes(&[9, 7, 7, 3], &[9])
        };
        let e = layout(&task, &bad_aux).unwrap_err();
        assert!(e.to_string().contains("aux has shape [9, 101]"), "{e}");
    }

    #[test]
    fn rows_are_augmented_by_the_builders_step_whatever_the_split() {
        let task = TaskSpec::of("macrogrid", None).unwrap();
        let rows: Vec<FlatRows> = (0..4).map(|s| record("macrogrid", s, 12)).collect();
        let batch = stack(&rows);
        let request = Request {
            augment: "P+D+S",
            task: &task,
            seed: 5,
            batch: 3,
            identity_weight: Some(0.0),
        };
        let l = Layout {
            batch: 4,
            length: 12,
            batched: true,
        };
        let all = augment(&request, l, true, &batch).unwrap();
        assert!(!all.labels.contains(&"identity"), "{:?}", all.labels);
        // Row b alone, as batch row b: the builder's row generator of (seed, batch, b).
        let one = Layout {
            batch: 1,
            length: 12,
            batched: false,
        };
        let builder = MapsBatchBuilder::new(
            vec![task.info.clone()],
            vec![
                AugmentationSet::parse("P+D+S", &task.info, &AugmentParams::default())
                    .unwrap()
                    .with_identity_weight(0.0),
            ],
            5,
        );
        let n = 64 * 64 * 3 * 12;
        for (b, row) in rows.iter().enumerate() {
            let mut seq = Sequence::zeros(12, task.observation_space.kind, [64, 64, 3], 223);
            row.load(0, 7, &mut seq).unwrap();
            let mut ws = SequenceWorkspace::default();
            let label = builder
                .augment_with(0, &mut builder.row_rng(3, b), &mut seq, &mut ws)
                .unwrap();
            assert_eq!(label, all.labels[b]);
            assert!(seq.obs == all.obs[b * n..(b + 1) * n], "row {b}");
            // A call of one row numbered 0 is batch row 0.
            if b == 0 {
                assert_eq!(augment(&request, one, true, row).unwrap().obs, seq.obs);
            }
        }
        assert_ne!(all.obs, batch.obs, "something changed");
        // The same call again gives the same batch; another batch number another one.
        assert_eq!(augment(&request, l, true, &batch).unwrap(), all);
        let next = Request {
            batch: 4,
            ..request
        };
        assert_ne!(augment(&next, l, true, &batch).unwrap().obs, all.obs);
    }

    #[test]
    fn frame_redrawing_augmentations_need_aux_and_actions_must_be_in_range() {
        let task = TaskSpec::of("microgrid", None).unwrap();
        let mut row = record("microgrid", 1, 8);
        let l = Layout {
            batch: 1,
            length: 8,
            batched: false,
        };
        let request = |augment| Request {
            augment,
            task: &task,
            seed: 0,
            batch: 0,
            identity_weight: None,
        };
        let e = augment(&request("P"), l, false, &row).unwrap_err();
        assert!(
            matches!(
                e,
                ApiError::NoAux {
                    aug: "exterior-color-swap",
                    ..
                }
            ),
            "{e}"
        );
        // hflip on the symbolic view needs none.
        row.aux = None;
        assert!(augment(&request("hflip"), l, false, &row).is_ok());
        let e = augment(&request("hflp"), l, false, &row).unwrap_err();
        assert!(e.to_string().contains("did you mean `hflip`"), "{e}");
        let e = augment(&request("invert"), l, false, &row).unwrap_err();
        assert!(e.to_string().contains("cannot be applied"), "{e}");
        row.action[3] = 7;
        let e = augment(&request("hflip"), l, false, &row).unwrap_err();
        assert_eq!(
            e.to_string(),
            "action 7 at row 0, step 3 is out of range for the task's 7 actions"
        );
        let weight = Request {
            identity_weight: Some(-1.0),
            ..request("hflip")
        };
        assert!(matches!(
            augment(&weight, l, false, &row).unwrap_err(),
            ApiError::IdentityWeight(_)
        ));
    }
}
