//! Where a phase's training batches come from: plain replay sequences (DreamerV2), or
//! sequences augmented by the MAPS batch builder (MAPS, naive pre-training, Reptile's tasks).

use maps_augment::{AugmentError, MapsBatchBuilder, Plan};
use maps_env::seed::purpose;
use maps_replay::{Replay, ReplayError, Rng, SequenceBatch};

use crate::error::ExperimentError;

/// The batch source of a phase.
#[derive(Debug)]
pub enum Batches {
    /// Uniformly sampled replay sequences, batch `k` drawn from (run seed, "replay-sample", k).
    Replay { seed: u64 },
    /// The MAPS builder with the plan of the next batch (see [`Plan`]); batch `k` draws from
    /// (builder seed, "maps-batch", k).
    Augmented {
        builder: Box<MapsBatchBuilder>,
        plan: Plan,
    },
}

/// One drawn batch and, for augmented batches, the augmentation of each row.
#[derive(Debug)]
pub struct Drawn {
    pub batch: SequenceBatch,
    pub labels: Option<Vec<&'static str>>,
}

impl Batches {
    /// Batch number `index` of `batch` sequences of `length` steps, or `None` while the replay
    /// holds no full sequence yet (a prefill shorter than a sequence).
    pub fn draw(
        &mut self,
        replay: &Replay,
        batch: usize,
        length: usize,
        index: u64,
    ) -> Result<Option<Drawn>, ExperimentError> {
        let drawn = match self {
            Batches::Replay { seed } => {
                let mut rng = Rng::derive(*seed, purpose::REPLAY_SAMPLE, index);
                replay
                    .sample_batch(batch, length, &mut rng)
                    .map(|batch| Drawn {
                        batch,
                        labels: None,
                    })
                    .map_err(AugmentError::from)
            }
            Batches::Augmented { builder, plan } => {
                builder.set_built(index);
                builder
                    .build_planned(replay, batch, length, *plan)
                    .map(|(batch, counts)| Drawn {
                        batch,
                        labels: Some(counts.labels),
                    })
            }
        };
        match drawn {
            Ok(d) => Ok(Some(d)),
            Err(AugmentError::Replay(ReplayError::NotEnoughData { .. })) => Ok(None),
            Err(AugmentError::Replay(e)) => Err(e.into()),
            Err(e) => Err(ExperimentError::Augment(e)),
        }
    }
}
