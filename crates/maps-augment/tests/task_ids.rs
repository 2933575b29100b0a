//! Augmented task ids: `base+aug1+aug2`.

use maps_augment::{make_task, make_task_with, AugmentParams, TaskError};
use maps_error::Diagnostic;

#[test]
fn augmented_ids_make_wrapped_environments() {
    let mut env = make_task("microgrid+exterior-noisy-color-swap", 0).unwrap();
    assert_eq!(env.id(), "microgrid+exterior-noisy-color-swap");
    let obs = env.reset(Some(1)).unwrap();
    assert_eq!(obs.shape, [7, 7, 3]);
    let mut m = make_task("macrogrid+sprite-set+hflip", 0).unwrap();
    assert_eq!(m.reset(Some(1)).unwrap().shape, [64, 64, 3]);
    assert!(m.aux().is_some());
    // A plain id is the base environment.
    assert_eq!(make_task("macrogrid", 0).unwrap().id(), "macrogrid");
}

#[test]
fn unknown_parts_get_did_you_mean() {
    let e = make_task("microgrid+exterior-noisy-colour-swap", 0)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("did you mean `exterior-noisy-color-swap`"),
        "{e}"
    );
    let e = make_task("micrgrid+hflip", 0).err().unwrap();
    assert!(e.is_usage(), "{e}");
    assert!(e.hint().is_some_and(|h| h.contains("`microgrid`")), "{e}");
    let e = make_task("microgrid+invert", 0).err().unwrap();
    assert!(matches!(e, TaskError::Augment { .. }), "{e}");
}

#[test]
fn params_come_from_config() {
    let mut p = AugmentParams::default();
    p.black_flicker.p = 1.0;
    let mut env = make_task_with("macrogrid+black-flicker", 0, &p).unwrap();
    assert!(env.reset(Some(0)).unwrap().data.iter().all(|&v| v == 0));
    p.black_flicker.p = 2.0;
    assert!(make_task_with("macrogrid+black-flicker", 0, &p).is_err());
}
