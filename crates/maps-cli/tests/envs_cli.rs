//! Smoke tests of `maps envs`: output format and exit codes.

use std::process::{Command, Output};

fn maps(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_maps"))
        .args(args)
        .output()
        .expect("run maps")
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn list_shows_every_id_with_its_space() {
    let out = maps(&["envs", "list"]);
    assert!(out.status.success());
    let text = stdout(&out);
    assert!(
        text.contains("microgrid                    symbolic 7x7x3"),
        "{text}"
    );
    assert!(
        text.contains("macrogrid                    rgb 64x64x3"),
        "{text}"
    );
    assert!(text.contains("MiniGrid-DoorKey-16x16-v0"), "{text}");
}

#[test]
fn show_prints_the_layout_python_prints() {
    // `print(gym.make("MiniGrid-DoorKey-5x5-v0").unwrapped)` after `reset(seed=3)`.
    let out = maps(&["envs", "show", "microgrid", "--seed", "3"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(
        stdout(&out),
        "WGWGWGWGWG\nWG  LY  WG\nWG>>WG  WG\nWGKYWGGGWG\nWGWGWGWGWG\n"
    );
}

#[test]
fn show_writes_a_png() {
    let dir = std::env::temp_dir().join(format!("maps-show-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("grid.png");
    let out = maps(&[
        "envs",
        "show",
        "macrogrid",
        "--seed",
        "1",
        "--tile-size",
        "8",
        "--png",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR width and height: 8 tiles of 8 pixels.
    assert_eq!(&bytes[16..24], &[0, 0, 0, 64, 0, 0, 0, 64]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn rollout_prints_reset_then_one_line_per_step() {
    let out = maps(&[
        "envs",
        "rollout",
        "microgrid",
        "--seed",
        "3",
        "--actions",
        "2,2,1,5",
        "--obs",
        "full",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 5);
    assert!(lines[0].starts_with(r#"{"reset": {"id": "microgrid", "seed": 3, "kind": "symbolic", "shape": [5, 5, 3]}, "obs": ""#));
    assert!(lines[1].starts_with(
        r#"{"action": 2, "reward": 0.0, "terminated": false, "truncated": false, "obs": ""#
    ));
    for line in &lines {
        let value: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(value["obs"].as_str().unwrap().len(), 5 * 5 * 3 * 2);
    }
}

#[test]
fn usage_errors_are_one_line_with_a_hint_and_exit_2() {
    for (args, needle) in [
        (
            vec!["envs", "rollout", "microgird"],
            "did you mean `microgrid`?",
        ),
        (
            vec!["envs", "rollout", "microgrid", "--seed", "-1"],
            "invalid seed `-1`",
        ),
        (
            vec!["envs", "rollout", "microgrid", "--seed", "abc"],
            "invalid seed `abc`",
        ),
        (
            vec!["envs", "rollout", "microgrid", "--actions", "2,9"],
            "action 9 is out of range",
        ),
        (
            vec!["envs", "rollout", "microgrid", "--actions", "2,up"],
            "invalid action `up`",
        ),
        (
            vec!["envs", "show", "nope"],
            "unknown environment id `nope`",
        ),
    ] {
        let out = maps(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = stderr(&out);
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(
            err.starts_with("error: ") && err.contains(needle) && err.contains("(hint: "),
            "{args:?}: {err}"
        );
    }
}
