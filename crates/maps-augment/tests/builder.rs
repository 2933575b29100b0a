//! Augmentation sets (groups, mixes, hold-outs) and the MAPS batch builder.

mod common;

use maps_augment::{
    AugId, AugmentParams, AugmentationSet, MapsBatchBuilder, Rng, TaskInfo, IDENTITY,
};
use maps_env::Env;
use maps_error::Diagnostic;
use maps_replay::{Replay, ReplayConfig, StepRecord, StreamKey};

fn fill(replay: &mut Replay, task: u16, env: &mut dyn Env, steps: usize, seed: u64) {
    let mut rng = Rng::new(seed);
    let obs = env.reset(Some(seed)).unwrap();
    let aux = env.aux();
    replay
        .add(
            StreamKey::task(task),
            &StepRecord::first(&obs.data, aux.as_deref()),
        )
        .unwrap();
    for _ in 1..steps {
        let a = rng.index(env.action_space().n);
        let step = env.step(a).unwrap();
        let aux = env.aux();
        replay
            .add(
                StreamKey::task(task),
                &StepRecord::from_step(a, &step, aux.as_deref()),
            )
            .unwrap();
        if step.done() {
            let obs = env.reset(None).unwrap();
            let aux = env.aux();
            replay
                .add(
                    StreamKey::task(task),
                    &StepRecord::first(&obs.data, aux.as_deref()),
                )
                .unwrap();
        }
    }
}

fn macro_info() -> TaskInfo {
    TaskInfo::of_env(common::macrogrid(0).as_ref())
}

#[test]
fn groups_select_by_kind_and_fit_the_task() {
    let p = AugmentParams::default();
    let micro = TaskInfo::of_env(common::microgrid(0).as_ref());
    let ids = |spec: &str, info: &TaskInfo| AugmentationSet::parse(spec, info, &p).unwrap().ids();
    assert_eq!(
        ids("P", &micro),
        vec![
            AugId::ColorStatic,
            AugId::ColorEveryStep,
            AugId::ExteriorColorSwap,
            AugId::ExteriorNoisyColorSwap,
            AugId::FloorNoise,
            AugId::HFlip
        ]
    );
    assert_eq!(
        ids("D", &micro),
        vec![AugId::RandomNoop, AugId::SwapActions, AugId::RandomAction]
    );
    assert_eq!(ids("P+D", &micro).len(), 9);
    assert_eq!(ids("all", &macro_info()), ids("P+D+S", &macro_info()));
    // On images without aux, P is the image family plus the flip.
    let atari = TaskInfo {
        id: "atari".into(),
        n_actions: 18,
        obs_shape: [64, 64, 3],
        target: maps_augment::Target {
            kind: maps_env::ObsKind::Rgb,
            grid_aux: false,
        },
    };
    assert_eq!(
        ids("P", &atari),
        vec![
            AugId::HFlip,
            AugId::Invert,
            AugId::ChannelShuffle,
            AugId::ColorJitter,
            AugId::GaussianNoise
        ]
    );
    assert!(ids("none", &atari).is_empty());
    // Atari-like images keep black flicker in S (the grid worlds' exclusions are theirs).
    assert_eq!(
        ids("S", &atari),
        vec![AugId::BlackFlicker, AugId::Occlusion]
    );
}

/// Spec §4 / thesis App. B.1: MicroGrid's semantic group is image occlusion only (sprite
/// augmentations are "only in MacroGrid"); MacroGrid's is occlusion, sprite swap and sprite
/// set; black flicker, a downstream task, is in no group on either (still nameable by id).
#[test]
fn the_semantic_group_is_the_thesis_one_on_each_grid_world() {
    use AugId::*;
    let p = AugmentParams::default();
    let micro = TaskInfo::of_env(common::microgrid(0).as_ref());
    let macro_ = macro_info();
    let ids = |spec: &str, info: &TaskInfo| AugmentationSet::parse(spec, info, &p).unwrap().ids();
    assert_eq!(ids("S", &micro), vec![Occlusion]);
    assert_eq!(ids("S", &macro_), vec![Occlusion, SpriteSwap, SpriteSet]);
    let p_and_d = [
        ColorStatic,
        ColorEveryStep,
        ExteriorColorSwap,
        ExteriorNoisyColorSwap,
        FloorNoise,
        HFlip,
        RandomNoop,
        SwapActions,
        RandomAction,
    ];
    let with = |extra: &[maps_augment::AugId]| [&p_and_d[..], extra].concat();
    assert_eq!(ids("P+D+S", &micro), with(&[Occlusion]));
    assert_eq!(
        ids("P+D+S", &macro_),
        with(&[Occlusion, SpriteSwap, SpriteSet])
    );
    // By id they are still there: black flicker on both, the sprites on MicroGrid too.
    assert_eq!(ids("black-flicker", &micro), vec![BlackFlicker]);
    assert_eq!(
        ids("sprite-swap,sprite-set", &micro),
        vec![SpriteSwap, SpriteSet]
    );
    assert_eq!(
        ids("S,black-flicker", &macro_),
        vec![Occlusion, SpriteSwap, SpriteSet, BlackFlicker]
    );
}

/// Spec §5: a holdout removes the named augmentation's whole family, so holding out the
/// downstream `exterior-noisy-color-swap` does not leave its once-per-sequence form in.
#[test]
fn holdout_removes_the_whole_family() {
    use AugId::*;
    let p = AugmentParams::default();
    let micro = TaskInfo::of_env(common::microgrid(0).as_ref());
    let set = AugmentationSet::parse("P+D", &micro, &p).unwrap();
    let held = set.clone().holdout(&[ExteriorNoisyColorSwap]);
    assert_eq!(
        held.ids(),
        vec![
            ColorStatic,
            ColorEveryStep,
            FloorNoise,
            HFlip,
            RandomNoop,
            SwapActions,
            RandomAction
        ]
    );
    // The identity keeps the weight it had: 1/(7+1) now.
    assert!((held.probabilities()[0] - 1.0 / 8.0).abs() < 1e-12);
    // Either member names the family; a one-member family removes just itself.
    assert_eq!(set.clone().holdout(&[ExteriorColorSwap]).ids(), held.ids());
    assert_eq!(
        set.clone().holdout(&[ColorStatic]).ids(),
        vec![
            ExteriorColorSwap,
            ExteriorNoisyColorSwap,
            FloorNoise,
            HFlip,
            RandomNoop,
            SwapActions,
            RandomAction
        ]
    );
    assert_eq!(
        set.clone().holdout(&[RandomNoop]).ids(),
        vec![
            ColorStatic,
            ColorEveryStep,
            ExteriorColorSwap,
            ExteriorNoisyColorSwap,
            FloorNoise,
            HFlip,
            SwapActions,
            RandomAction
        ]
    );
    // Holding out what the set lacks changes nothing.
    assert_eq!(set.clone().holdout(&[BlackFlicker]), set);
}

#[test]
fn identity_gets_one_share_and_weights_mix() {
    let p = AugmentParams::default();
    let set = AugmentationSet::parse("P+D", &macro_info(), &p).unwrap();
    let probs = set.probabilities();
    let n = set.entries.len() as f64;
    assert!(
        probs.iter().all(|&q| (q - 1.0 / (n + 1.0)).abs() < 1e-12),
        "{probs:?}"
    );
    let mix = AugmentationSet::parse("hflip:3,random-noop:1", &macro_info(), &p).unwrap();
    // identity weight = mean(3, 1) = 2: probabilities 2/6, 3/6, 1/6.
    let q = mix.probabilities();
    assert!(
        (q[0] - 2.0 / 6.0).abs() < 1e-12
            && (q[1] - 0.5).abs() < 1e-12
            && (q[2] - 1.0 / 6.0).abs() < 1e-12,
        "{q:?}"
    );
    let per_group = AugmentationSet::parse("P:1,D:1", &macro_info(), &p).unwrap();
    let d_total: f64 = per_group
        .entries
        .iter()
        .filter(|(a, _)| a.id.changes_actions())
        .map(|(_, w)| w)
        .sum();
    assert!((d_total - 1.0).abs() < 1e-12);
    let held = AugmentationSet::parse("P+D+S", &macro_info(), &p)
        .unwrap()
        .holdout(&[AugId::SpriteSet]);
    assert!(!held.ids().contains(&AugId::SpriteSet));
}

#[test]
fn bad_sets_say_why() {
    let p = AugmentParams::default();
    let micro = TaskInfo::of_env(common::microgrid(0).as_ref());
    let e = AugmentationSet::parse("hflp", &micro, &p)
        .unwrap_err()
        .to_string();
    assert!(e.contains("did you mean `hflip`"), "{e}");
    let e = AugmentationSet::parse("invert", &micro, &p).unwrap_err();
    assert!(e.to_string().contains("cannot be applied"), "{e}");
    assert!(
        e.hint().is_some_and(|h| h.contains("maps augment list")),
        "{e}"
    );
    let e = AugmentationSet::parse("hflip:x", &micro, &p)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a number"), "{e}");
}

#[test]
fn batches_are_seeded_counted_and_per_task() {
    let p = AugmentParams::default();
    let mut replay = Replay::new(
        ReplayConfig {
            capacity: 5_000,
            ..Default::default()
        },
        common::macrogrid(0).observation_space(),
        223,
        vec!["macrogrid-a".into(), "macrogrid-b".into()],
    )
    .unwrap();
    fill(&mut replay, 0, common::macrogrid(1).as_mut(), 600, 1);
    fill(&mut replay, 1, common::macrogrid(2).as_mut(), 300, 2);
    let info = macro_info();
    let set = AugmentationSet::parse("P+D+S", &info, &p).unwrap();
    let make = |seed| {
        MapsBatchBuilder::new(
            vec![info.clone(), info.clone()],
            vec![set.clone(), set.clone()],
            seed,
        )
    };

    let (mut a, mut b) = (make(5), make(5));
    let (ba, ca) = a.build(&replay, 16, 20).unwrap();
    let (bb, cb) = b.build(&replay, 16, 20).unwrap();
    assert_eq!((&ba, &ca), (&bb, &cb));
    assert_eq!(
        (ba.batch, ba.length, ba.obs.len()),
        (16, 20, 16 * 20 * 64 * 64 * 3)
    );
    assert_eq!(ca.counts.values().sum::<usize>(), 16);
    // Threads change nothing.
    let (bt, ct) = make(5).with_threads(3).build(&replay, 16, 20).unwrap();
    assert_eq!((&bt, &ct), (&ba, &ca));
    // The next batch differs; another seed differs.
    assert_ne!(a.build(&replay, 16, 20).unwrap().0, ba);
    assert_ne!(make(6).build(&replay, 16, 20).unwrap().0, ba);
    // Both tasks appear (uniform task sampling) and counts cover identity and augmentations.
    let mut total = maps_augment::AugmentCounts::default();
    let mut tasks = [0usize; 2];
    let mut c = make(7);
    for _ in 0..20 {
        let (batch, counts) = c.build(&replay, 10, 10).unwrap();
        total.add(&counts);
        for &t in &batch.task {
            tasks[t as usize] += 1;
        }
    }
    assert!(tasks[0] > 60 && tasks[1] > 60, "{tasks:?}");
    let identity = total.counts[IDENTITY];
    // 200 sequences, identity share 1/14: about 14.
    assert!((4..30).contains(&identity), "{total:?}");
    assert!(total.counts.len() >= 10, "{total:?}");
}

/// The per-augmentation counts of MAPS batches follow the configured mix: `hflip:3`,
/// `color-static:1` and the identity at the mean weight 2 draw with probabilities 1/2, 1/6
/// and 1/3. Over 2,000 sequences each count lies within 4.5 standard deviations of its
/// binomial mean (a false failure about once in 10⁵ runs, and the seed is fixed).
#[test]
fn per_augmentation_counts_follow_the_configured_mix() {
    let p = AugmentParams::default();
    let micro = TaskInfo::of_env(common::microgrid(0).as_ref());
    let mut env = common::microgrid(3);
    let aux_len = env.aux().unwrap().len();
    let mut replay = Replay::new(
        ReplayConfig::default(),
        env.observation_space(),
        aux_len,
        vec!["microgrid".into()],
    )
    .unwrap();
    fill(&mut replay, 0, env.as_mut(), 2_000, 4);
    let set = AugmentationSet::parse("hflip:3,color-static:1", &micro, &p).unwrap();
    let mut builder = MapsBatchBuilder::new(vec![micro], vec![set], 11);
    let mut total = maps_augment::AugmentCounts::default();
    for _ in 0..50 {
        let (batch, counts) = builder.build(&replay, 40, 8).unwrap();
        assert_eq!(counts.labels.len(), batch.batch);
        total.add(&counts);
    }
    let n = 2_000.0f64;
    for (name, prob) in [
        ("hflip", 0.5f64),
        ("color-static", 1.0 / 6.0),
        (IDENTITY, 1.0 / 3.0),
    ] {
        let got = total.counts[name] as f64;
        let sd = (n * prob * (1.0 - prob)).sqrt();
        assert!(
            (got - n * prob).abs() < 4.5 * sd,
            "{name}: {got} of {n}, expected {}",
            n * prob
        );
        let labelled = total.labels.iter().filter(|l| **l == name).count();
        assert_eq!(labelled as f64, got, "labels and counts agree");
    }
}

/// A fixed plan (a Reptile task) gives every row the same task and augmentation; resuming the
/// builder's count continues its batches exactly.
#[test]
fn fixed_plans_use_one_task_and_augmentation_and_builders_resume() {
    let p = AugmentParams::default();
    let info = macro_info();
    let mut replay = Replay::new(
        ReplayConfig::default(),
        common::macrogrid(0).observation_space(),
        223,
        vec!["a".into(), "b".into()],
    )
    .unwrap();
    fill(&mut replay, 0, common::macrogrid(1).as_mut(), 200, 1);
    fill(&mut replay, 1, common::macrogrid(2).as_mut(), 200, 2);
    let set = AugmentationSet::parse("hflip,color-static", &info, &p).unwrap();
    let make = || {
        MapsBatchBuilder::new(
            vec![info.clone(), info.clone()],
            vec![set.clone(), set.clone()],
            5,
        )
    };
    let mut b = make();
    let plan = maps_augment::Plan::Fixed {
        task: 1,
        aug: Some(1),
    };
    let (batch, counts) = b.build_planned(&replay, 6, 10, plan).unwrap();
    assert!(batch.task.iter().all(|&t| t == 1));
    assert_eq!(counts.labels, vec!["color-static"; 6]);
    let identity = maps_augment::Plan::Fixed { task: 0, aug: None };
    let (batch, counts) = b.build_planned(&replay, 3, 10, identity).unwrap();
    assert!(batch.task.iter().all(|&t| t == 0));
    assert_eq!(counts.labels, vec![IDENTITY; 3]);
    let bad = maps_augment::Plan::Fixed {
        task: 0,
        aug: Some(2),
    };
    assert!(b.build_planned(&replay, 3, 10, bad).is_err());
    // The third batch of an uninterrupted builder equals the first of one resumed at 2.
    let third = b.build(&replay, 4, 10).unwrap();
    let mut resumed = make();
    resumed.set_built(2);
    assert_eq!(resumed.build(&replay, 4, 10).unwrap(), third);
}

/// A batch of `build` is, row by row, its sampling then [`MapsBatchBuilder::augment_with`] on
/// the row's generator: the step the Python package's `maps.augment` runs on sequences given as
/// arrays (without the sampling draws) is the builder's own.
#[test]
fn build_is_sampling_then_augment_with_on_the_row_generator() {
    let p = AugmentParams::default();
    let info = macro_info();
    let mut replay = Replay::new(
        ReplayConfig::default(),
        common::macrogrid(0).observation_space(),
        223,
        vec!["a".into(), "b".into()],
    )
    .unwrap();
    fill(&mut replay, 0, common::macrogrid(1).as_mut(), 300, 1);
    fill(&mut replay, 1, common::macrogrid(2).as_mut(), 300, 2);
    let set = AugmentationSet::parse("P+D+S", &info, &p).unwrap();
    let make = || {
        MapsBatchBuilder::new(
            vec![info.clone(), info.clone()],
            vec![set.clone(), set.clone()],
            9,
        )
    };
    let mut builder = make();
    builder.build(&replay, 3, 12).unwrap();
    let (batch, counts) = builder.build(&replay, 12, 12).unwrap();
    let again = make();
    let space = replay.observation_space();
    let mut seq = maps_replay::Sequence::zeros(0, space.kind, space.shape, 0);
    let mut ws = maps_augment::SequenceWorkspace::default();
    let n = space.len() * 12;
    for b in 0..12 {
        let mut rng = again.row_rng(1, b);
        let task = replay.sample_task(12, &mut rng).unwrap();
        replay
            .sample_sequence(task, 12, &mut rng, &mut seq)
            .unwrap();
        let label = again
            .augment_with(task, &mut rng, &mut seq, &mut ws)
            .unwrap();
        assert_eq!(label, counts.labels[b], "row {b}");
        assert_eq!(task, batch.task[b], "row {b}");
        assert!(seq.obs == batch.obs[b * n..(b + 1) * n], "row {b}'s frames");
        assert_eq!(seq.action, batch.action[b * 12..(b + 1) * 12], "row {b}");
        assert_eq!(seq.reward, batch.reward[b * 12..(b + 1) * 12], "row {b}");
        assert_eq!(
            seq.is_first,
            batch.is_first[b * 12..(b + 1) * 12],
            "row {b}"
        );
    }
    assert!(counts.labels.iter().any(|l| *l != IDENTITY), "{counts:?}");
    assert!(again
        .augment_with(2, &mut again.row_rng(0, 0), &mut seq, &mut ws)
        .is_err());
}
