//! Augmentation sets for MAPS: groups selected by name (`P`, `D`, `S`, `P+D`, `P+D+S`),
//! explicit lists, weighted mixes, hold-outs, and the identity's share.

use maps_replay::Rng;

use crate::augmentation::{Augmentation, TaskInfo};
use crate::catalog::{AugId, Kind};
use crate::error::AugmentError;
use crate::params::AugmentParams;

/// A weighted set of augmentations plus the identity, from which each sequence draws one.
#[derive(Clone, Debug, PartialEq)]
pub struct AugmentationSet {
    /// Each augmentation once, with its weight (> 0).
    pub entries: Vec<(Augmentation, f64)>,
    /// The identity's weight: by default the mean entry weight, so with equal weights the
    /// identity is drawn with probability 1/(n+1) (spec §5 **Decision**).
    pub identity_weight: f64,
}

/// The members of a group name such as `P+D`, for a task: the augmentations of those kinds
/// that fit the task and that groups draw on its observations ([`AugId::in_groups`]: on grid
/// worlds not the image-only four nor `black-flicker`, a downstream task; on MicroGrid's
/// symbolic view no sprite augmentation, so its `S` is `occlusion` alone, spec §4).
pub fn group_members(kinds: &[Kind], task: &TaskInfo, params: &AugmentParams) -> Vec<AugId> {
    AugId::ALL
        .iter()
        .copied()
        .filter(|a| kinds.contains(&a.kind()))
        .filter(|a| a.in_groups(task.target))
        .filter(|a| Augmentation::new(*a, params).check(task).is_ok())
        .collect()
}

/// `P`, `D+S`, `P+D+S`… as kinds, or `None` when `item` is not a group name.
fn parse_group(item: &str) -> Option<Vec<Kind>> {
    let mut kinds = Vec::new();
    for part in item.split('+') {
        let k = match part {
            "P" => Kind::Perceptual,
            "D" => Kind::Dynamical,
            "S" => Kind::Semantic,
            _ => return None,
        };
        if !kinds.contains(&k) {
            kinds.push(k);
        }
    }
    Some(kinds)
}

impl AugmentationSet {
    /// The set that only ever draws the identity.
    pub fn none() -> Self {
        AugmentationSet {
            entries: Vec::new(),
            identity_weight: 1.0,
        }
    }

    /// Parses a set for `task`: a comma-separated list of items, each an augmentation id or a
    /// group (`P`, `D`, `S` joined by `+`; `all` = `P+D+S`; `none` adds nothing), optionally
    /// weighted as `item:w`.
    ///
    /// An unweighted item gives weight 1 to each of its members; a weighted group shares its
    /// weight `w` evenly among its members (so `P:1,D:1` draws P and D equally often however
    /// many each has). Weights of an augmentation named twice add up. Explicitly named
    /// augmentations that do not fit the task are an error; groups keep the ones that fit.
    pub fn parse(
        spec: &str,
        task: &TaskInfo,
        params: &AugmentParams,
    ) -> Result<Self, AugmentError> {
        params.validate()?;
        let bad = |reason: String| AugmentError::BadSet {
            spec: spec.to_string(),
            reason,
        };
        let mut entries: Vec<(Augmentation, f64)> = Vec::new();
        for raw in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (item, weight) = match raw.split_once(':') {
                Some((i, w)) => {
                    let w: f64 = w
                        .trim()
                        .parse()
                        .map_err(|_| bad(format!("weight `{w}` of `{i}` is not a number")))?;
                    if !(w.is_finite() && w >= 0.0) {
                        return Err(bad(format!("weight {w} of `{i}` must be finite and >= 0")));
                    }
                    (i.trim(), Some(w))
                }
                None => (raw, None),
            };
            let group = match item {
                "none" | "identity" => Some(Vec::new()),
                "all" => Some(vec![Kind::Perceptual, Kind::Dynamical, Kind::Semantic]),
                _ => parse_group(item),
            };
            let members = match group {
                Some(kinds) => group_members(&kinds, task, params),
                None => {
                    let id = AugId::parse(item)?;
                    Augmentation::new(id, params).check(task)?;
                    vec![id]
                }
            };
            let each = match weight {
                Some(w) if !members.is_empty() => w / members.len() as f64,
                _ => 1.0,
            };
            for id in members {
                match entries.iter_mut().find(|(a, _)| a.id == id) {
                    Some((_, w)) => *w += each,
                    None => entries.push((Augmentation::new(id, params), each)),
                }
            }
        }
        entries.retain(|(_, w)| *w > 0.0);
        let identity_weight = if entries.is_empty() {
            1.0
        } else {
            entries.iter().map(|(_, w)| w).sum::<f64>() / entries.len() as f64
        };
        Ok(AugmentationSet {
            entries,
            identity_weight,
        })
    }

    /// The set without the held-out augmentations and their families (spec §5 `holdout`: keep
    /// the downstream task's change out of pre-training under any draw schedule, so holding
    /// out `exterior-noisy-color-swap` removes `exterior-color-swap` too; [`AugId::family`]).
    pub fn holdout(mut self, ids: &[AugId]) -> Self {
        self.entries
            .retain(|(a, _)| !ids.iter().any(|h| h.family() == a.id.family()));
        self
    }

    /// Sets the identity's weight (0 never draws it).
    pub fn with_identity_weight(mut self, w: f64) -> Self {
        self.identity_weight = w.max(0.0);
        self
    }

    /// The augmentation ids, in catalog order of first mention.
    pub fn ids(&self) -> Vec<AugId> {
        self.entries.iter().map(|(a, _)| a.id).collect()
    }

    /// Probability of each outcome: identity first, then the entries in order.
    pub fn probabilities(&self) -> Vec<f64> {
        let total = self.identity_weight + self.entries.iter().map(|(_, w)| w).sum::<f64>();
        std::iter::once(self.identity_weight)
            .chain(self.entries.iter().map(|(_, w)| *w))
            .map(|w| w / total)
            .collect()
    }

    /// Draws one augmentation (`None` = the identity).
    pub fn draw(&self, rng: &mut Rng) -> Option<&Augmentation> {
        if self.entries.is_empty() {
            return None;
        }
        let weights: Vec<f64> = std::iter::once(self.identity_weight)
            .chain(self.entries.iter().map(|(_, w)| *w))
            .collect();
        match rng.weighted(&weights) {
            0 => None,
            i => Some(&self.entries[i - 1].0),
        }
    }
}
