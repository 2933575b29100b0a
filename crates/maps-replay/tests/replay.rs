//! Replay behaviour: boundaries, eviction, reproducibility, streams, prioritised ends, memory.

use maps_env::{ObsKind, ObservationSpace};
use maps_error::Diagnostic;
use maps_replay::{
    Replay, ReplayConfig, ReplayError, Rng, Sequence, StepRecord, StreamKey, TaskSampling,
};

fn space(len: usize) -> ObservationSpace {
    ObservationSpace {
        kind: ObsKind::Rgb,
        shape: [1, len, 1],
        high: 255,
    }
}

/// Adds episodes of the given lengths to one stream; observation byte 0 is a global step
/// counter (mod 256) and byte 1 the step index inside its episode, so windows can be checked.
fn fill(replay: &mut Replay, key: StreamKey, episodes: &[usize], counter: &mut u32) {
    for &len in episodes {
        for t in 0..len {
            let obs = [
                (*counter % 256) as u8,
                t as u8,
                key.task as u8,
                key.worker as u8,
            ];
            let last = t + 1 == len;
            let rec = StepRecord {
                obs: &obs,
                action: if t == 0 { 0 } else { (t % 7) as u32 },
                reward: if last { 1.0 } else { 0.0 },
                is_first: t == 0,
                is_last: last,
                is_terminal: last,
                aux: None,
            };
            replay.add(key, &rec).unwrap();
            *counter += 1;
        }
    }
}

fn replay(capacity: usize, tasks: usize) -> Replay {
    let cfg = ReplayConfig {
        capacity,
        ..ReplayConfig::default()
    };
    Replay::new(
        cfg,
        space(4),
        0,
        (0..tasks).map(|i| format!("task{i}")).collect(),
    )
    .unwrap()
}

#[test]
fn sequences_cross_episode_boundaries_and_is_first_marks_them() {
    let mut r = replay(1000, 1);
    let mut c = 0;
    // Short "successful" episodes of 3 steps, shorter than the sequence length.
    fill(&mut r, StreamKey::task(0), &[3; 20], &mut c);
    let mut rng = Rng::new(1);
    let mut seq = Sequence::zeros(0, ObsKind::Rgb, [1, 4, 1], 0);
    for _ in 0..50 {
        r.sample_sequence(0, 10, &mut rng, &mut seq).unwrap();
        assert_eq!(seq.length, 10);
        let firsts = seq.is_first.iter().filter(|&&f| f).count();
        assert!(
            firsts >= 3,
            "a 10-step window over 3-step episodes starts at least 3 episodes"
        );
        for t in 0..10 {
            let step_in_episode = seq.obs_at(t)[1];
            assert_eq!(seq.is_first[t], step_in_episode == 0);
            assert_eq!(seq.is_last[t], step_in_episode == 2);
            assert_eq!(seq.reward[t], if step_in_episode == 2 { 1.0 } else { 0.0 });
            if t > 0 {
                // Consecutive steps of one stream.
                assert_eq!(seq.obs_at(t)[0], seq.obs_at(t - 1)[0].wrapping_add(1));
            }
        }
    }
}

#[test]
fn eviction_is_fifo_and_capacity_is_counted_in_steps() {
    let mut r = replay(10, 1);
    let mut c = 0;
    fill(&mut r, StreamKey::task(0), &[25], &mut c);
    assert_eq!(r.len(), 10);
    assert_eq!(r.added(), 25);
    let mut rng = Rng::new(2);
    let mut seq = Sequence::zeros(0, ObsKind::Rgb, [1, 4, 1], 0);
    // Only one 10-step window remains: the newest ten steps, 15..25.
    r.sample_sequence(0, 10, &mut rng, &mut seq).unwrap();
    let counters: Vec<u8> = (0..10).map(|t| seq.obs_at(t)[0]).collect();
    assert_eq!(counters, (15..25).collect::<Vec<u8>>());
    assert!(matches!(
        r.sample_sequence(0, 11, &mut rng, &mut seq),
        Err(ReplayError::NotEnoughData {
            length: 11,
            longest: 10,
            ..
        })
    ));
}

#[test]
fn eviction_across_streams_drops_the_globally_oldest_step() {
    let mut r = replay(6, 2);
    let mut c = 0;
    fill(&mut r, StreamKey::task(0), &[4], &mut c); // steps 0..4, task 0
    fill(&mut r, StreamKey::task(1), &[4], &mut c); // steps 4..8, task 1: evicts 0 and 1
    assert_eq!(r.task_len(0), 2);
    assert_eq!(r.task_len(1), 4);
    let mut seq = Sequence::zeros(0, ObsKind::Rgb, [1, 4, 1], 0);
    r.sample_sequence(0, 2, &mut Rng::new(3), &mut seq).unwrap();
    assert_eq!([seq.obs_at(0)[0], seq.obs_at(1)[0]], [2, 3]);
    assert_eq!(seq.task, 0);
}

#[test]
fn interleaved_workers_never_mix_inside_a_sequence() {
    let mut r = replay(10_000, 1);
    let (a, b) = (
        StreamKey { task: 0, worker: 0 },
        StreamKey { task: 0, worker: 1 },
    );
    for t in 0..200u32 {
        for key in [a, b] {
            let obs = [0, t as u8, 0, key.worker as u8];
            r.add(
                key,
                &StepRecord {
                    obs: &obs,
                    is_first: t == 0,
                    ..StepRecord::first(&obs, None)
                },
            )
            .unwrap();
        }
    }
    let mut rng = Rng::new(4);
    let mut seq = Sequence::zeros(0, ObsKind::Rgb, [1, 4, 1], 0);
    let mut seen = [false; 2];
    for _ in 0..100 {
        r.sample_sequence(0, 20, &mut rng, &mut seq).unwrap();
        let w = seq.obs_at(0)[3];
        seen[w as usize] = true;
        for t in 1..20 {
            assert_eq!(seq.obs_at(t)[3], w);
            assert_eq!(seq.obs_at(t)[1], seq.obs_at(t - 1)[1] + 1);
        }
    }
    assert_eq!(seen, [true, true]);
}

#[test]
fn sampling_is_reproducible_given_the_seed() {
    let mut r = replay(500, 2);
    let mut c = 0;
    fill(&mut r, StreamKey::task(0), &[7, 13, 40, 5], &mut c);
    fill(&mut r, StreamKey::task(1), &[30, 30], &mut c);
    let a = r.sample_batch(8, 6, &mut Rng::new(11)).unwrap();
    let b = r.sample_batch(8, 6, &mut Rng::new(11)).unwrap();
    let d = r.sample_batch(8, 6, &mut Rng::new(12)).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, d);
    assert_eq!(
        (a.batch, a.length, a.obs.len(), a.action.len()),
        (8, 6, 8 * 6 * 4, 48)
    );
    for (i, &task) in a.task.iter().enumerate() {
        // Byte 2 of every observation is its task.
        assert!(a.obs[i * 24..(i + 1) * 24]
            .chunks(4)
            .all(|o| o[2] as u16 == task));
    }
}

#[test]
fn uniform_task_sampling_balances_tasks_of_different_sizes() {
    let mut r = replay(10_000, 2);
    let mut c = 0;
    fill(&mut r, StreamKey::task(0), &[900], &mut c);
    fill(&mut r, StreamKey::task(1), &[100], &mut c);
    let mut rng = Rng::new(5);
    let n1 = (0..4000)
        .filter(|_| r.sample_task(10, &mut rng).unwrap() == 1)
        .count();
    assert!((1800..2200).contains(&n1), "{n1}");

    let cfg = ReplayConfig {
        capacity: 10_000,
        task_sampling: TaskSampling::Proportional,
        ..Default::default()
    };
    let mut p = Replay::new(cfg, space(4), 0, vec!["a".into(), "b".into()]).unwrap();
    fill(&mut p, StreamKey::task(0), &[900], &mut c);
    fill(&mut p, StreamKey::task(1), &[100], &mut c);
    let n1 = (0..4000)
        .filter(|_| p.sample_task(10, &mut rng).unwrap() == 1)
        .count();
    // 91 of 982 starts belong to task 1.
    assert!((280..460).contains(&n1), "{n1}");
}

#[test]
fn prioritise_ends_makes_episode_ends_more_frequent() {
    let count_ends = |offset: usize| {
        let cfg = ReplayConfig {
            capacity: 10_000,
            ends_offset: offset,
            ..Default::default()
        };
        let mut r = Replay::new(cfg, space(4), 0, vec!["t".into()]).unwrap();
        let mut c = 0;
        fill(&mut r, StreamKey::task(0), &[100; 20], &mut c);
        let mut rng = Rng::new(6);
        let mut seq = Sequence::zeros(0, ObsKind::Rgb, [1, 4, 1], 0);
        let mut ends_at_last = 0;
        let mut crossing = 0;
        for _ in 0..5000 {
            r.sample_sequence(0, 10, &mut rng, &mut seq).unwrap();
            ends_at_last += usize::from(seq.is_last[9]);
            crossing += usize::from(seq.is_first[1..].iter().any(|&f| f));
        }
        (ends_at_last, crossing)
    };
    let (plain, plain_cross) = count_ends(0);
    let (prio, prio_cross) = count_ends(9);
    // Uniform: 20 of 1991 starts end on an episode end (~50 in 5000); with offset 9 each end
    // gets 10 starts' mass (~500) and no window crosses an episode end.
    assert!((20..90).contains(&plain), "{plain}");
    assert!((400..620).contains(&prio), "{prio}");
    assert!(plain_cross > 0);
    assert_eq!(prio_cross, 0);
}

#[test]
fn wrong_shapes_are_refused_with_a_hint() {
    let mut r = replay(10, 1);
    let e = r
        .add(StreamKey::task(0), &StepRecord::first(&[0; 3], None))
        .unwrap_err();
    assert_eq!(
        e,
        ReplayError::ObsLen {
            got: 3,
            expected: 4,
            shape: [1, 4, 1]
        }
    );
    assert!(e.hint().is_some_and(|h| h.contains("one replay per space")));
    let e = r
        .add(
            StreamKey::task(0),
            &StepRecord::first(&[0; 4], Some(&[1, 2])),
        )
        .unwrap_err();
    assert_eq!(
        e,
        ReplayError::AuxLen {
            got: 2,
            expected: 0
        }
    );
    let e = r
        .add(StreamKey::task(3), &StepRecord::first(&[0; 4], None))
        .unwrap_err();
    assert_eq!(e, ReplayError::UnknownTask { task: 3, n: 1 });
}

#[test]
fn aux_records_travel_with_their_steps() {
    let cfg = ReplayConfig {
        capacity: 100,
        ..Default::default()
    };
    let mut r = Replay::new(cfg, space(4), 2, vec!["t".into()]).unwrap();
    for t in 0..30u8 {
        let obs = [t, 0, 0, 0];
        let aux = [t, t.wrapping_mul(3)];
        r.add(
            StreamKey::task(0),
            &StepRecord {
                is_first: t == 0,
                ..StepRecord::first(&obs, Some(&aux))
            },
        )
        .unwrap();
    }
    let mut seq = Sequence::zeros(0, ObsKind::Rgb, [1, 4, 1], 0);
    r.sample_sequence(0, 5, &mut Rng::new(7), &mut seq).unwrap();
    for t in 0..5 {
        let o = seq.obs_at(t)[0];
        assert_eq!(seq.aux_at(t).unwrap(), &[o, o.wrapping_mul(3)]);
    }
}

#[test]
fn memory_is_close_to_the_raw_observation_bytes() {
    // 64×64×3 frames, a capacity of 3 blocks and a bit: bookkeeping must be nil in comparison.
    let cfg = ReplayConfig {
        capacity: 3_500,
        ..Default::default()
    };
    let sp = ObservationSpace {
        kind: ObsKind::Rgb,
        shape: [64, 64, 3],
        high: 255,
    };
    let mut r = Replay::new(cfg, sp, 0, vec!["t".into()]).unwrap();
    let obs = vec![7u8; 64 * 64 * 3];
    for t in 0..4_000 {
        r.add(
            StreamKey::task(0),
            &StepRecord {
                is_first: t == 0,
                ..StepRecord::first(&obs, None)
            },
        )
        .unwrap();
    }
    let raw = 3_500 * 64 * 64 * 3;
    let ratio = r.memory_bytes() as f64 / raw as f64;
    assert!((1.0..1.01).contains(&ratio), "ratio {ratio}");
    // Half full: allocation follows what is held, a block at a time.
    let mut half = Replay::new(
        ReplayConfig {
            capacity: 100_000,
            ..Default::default()
        },
        sp,
        0,
        vec!["t".into()],
    )
    .unwrap();
    for t in 0..2_000 {
        half.add(
            StreamKey::task(0),
            &StepRecord {
                is_first: t == 0,
                ..StepRecord::first(&obs, None)
            },
        )
        .unwrap();
    }
    assert!(
        half.memory_bytes() <= 2_048 * 64 * 64 * 3 + 100_000,
        "{}",
        half.memory_bytes()
    );
}
