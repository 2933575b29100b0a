//! Differential tests of the RGB renderer against frames produced by Python `minigrid` 3.2.0
//! (fixtures written by `python/minigrid_render_dump.py`; re-run it to regenerate them).
//!
//! `render_doorkey.jsonl` and `render_objects.jsonl` hold full frames (as a tile dictionary plus
//! per-cell tile indices); `render_sweep.jsonl` holds digests of single tiles of every object,
//! agent direction and highlight at tile sizes 1–24, 28, 32 and 40, plus tile 100 (where the agent
//! triangle's float32 maths first shows) for an empty cell and lava.
//!
//! The throughput check is ignored by default; run it with
//! `cargo test --release -p maps-env --test render -- --ignored --nocapture`.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use maps_env::grid::{Color, DoorState, Grid, Object};
use maps_env::render::{AgentPose, Renderer};
use maps_env::seed::fnv1a;
use serde_json::Value;

fn fixture_lines(name: &str) -> Vec<Value> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "cannot read {}: {e}\nhint: run python/minigrid_render_dump.py",
            path.display()
        )
    });
    text.lines()
        .map(|l| serde_json::from_str(l).expect("fixture line is JSON"))
        .collect()
}

fn unhex(s: &str) -> Vec<u8> {
    assert!(s.len().is_multiple_of(2), "odd-length hex");
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex digit"))
        .collect()
}

/// The inverse of MiniGrid's `WorldObj.encode()` for the objects the grid model holds.
fn object_from_encoding(enc: [u8; 3]) -> Option<Object> {
    let color = || Color::from_index(enc[1]).unwrap_or_else(|| panic!("bad colour in {enc:?}"));
    match enc[0] {
        1 => None,
        2 => Some(Object::Wall(color())),
        3 => Some(Object::Floor(color())),
        4 => {
            let state = match enc[2] {
                0 => DoorState::Open,
                1 => DoorState::Closed,
                2 => DoorState::Locked,
                s => panic!("bad door state {s}"),
            };
            Some(Object::Door {
                color: color(),
                state,
            })
        }
        5 => Some(Object::Key(color())),
        6 => Some(Object::Ball(color())),
        7 => Some(Object::Box(color())),
        8 => {
            assert_eq!(
                enc[1],
                Color::Green.index(),
                "the grid model's goal is green"
            );
            Some(Object::Goal)
        }
        9 => Some(Object::Lava),
        _ => panic!("cannot decode {enc:?}"),
    }
}

/// A grid from MiniGrid's `Grid.encode()` bytes (array order `[x][y][c]`).
fn decode_grid(width: usize, height: usize, bytes: &[u8]) -> Grid {
    assert_eq!(bytes.len(), width * height * 3);
    let mut grid = Grid::new(width, height);
    for x in 0..width {
        for y in 0..height {
            let i = (x * height + y) * 3;
            grid.set(
                x,
                y,
                object_from_encoding([bytes[i], bytes[i + 1], bytes[i + 2]]),
            );
        }
    }
    // Round trip: the decoded grid encodes back to the same bytes.
    for x in 0..width {
        for y in 0..height {
            let i = (x * height + y) * 3;
            assert_eq!(
                grid.encode_cell(x, y),
                [bytes[i], bytes[i + 1], bytes[i + 2]]
            );
        }
    }
    grid
}

struct Case {
    name: String,
    grid: Grid,
    agent: Option<AgentPose>,
    highlight: Option<Vec<bool>>,
    tile_size: usize,
    expected: Vec<u8>,
}

fn usize_of(v: &Value) -> usize {
    v.as_u64().expect("unsigned integer") as usize
}

/// Reads the cases of a frame fixture, pasting each expected frame from the tile dictionary.
fn load_cases(name: &str) -> Vec<Case> {
    let lines = fixture_lines(name);
    let mut tiles: HashMap<usize, Vec<Vec<u8>>> = HashMap::new();
    let mut cases = Vec::new();
    for line in &lines {
        match line["kind"].as_str() {
            Some("tiles") => {
                let list = line["tiles"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|t| unhex(t.as_str().unwrap()))
                    .collect();
                tiles.insert(usize_of(&line["tile_size"]), list);
            }
            Some("case") => {
                let (w, h, t) = (
                    usize_of(&line["width"]),
                    usize_of(&line["height"]),
                    usize_of(&line["tile_size"]),
                );
                let grid = decode_grid(w, h, &unhex(line["grid"].as_str().unwrap()));
                let agent = line["agent"].as_array().map(|a| AgentPose {
                    x: usize_of(&a[0]),
                    y: usize_of(&a[1]),
                    dir: usize_of(&a[2]) as u8,
                });
                let highlight = line["highlight"]
                    .as_str()
                    .map(|s| s.bytes().map(|b| b == b'1').collect());
                let book = &tiles[&t];
                let ids: Vec<usize> = line["tiles"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(usize_of)
                    .collect();
                assert_eq!(ids.len(), w * h);
                let mut expected = vec![0u8; h * t * w * t * 3];
                for (k, &id) in ids.iter().enumerate() {
                    let (cy, cx) = (k / w, k % w);
                    for r in 0..t {
                        let dst = ((cy * t + r) * w * t + cx * t) * 3;
                        expected[dst..dst + t * 3]
                            .copy_from_slice(&book[id][r * t * 3..(r + 1) * t * 3]);
                    }
                }
                let name = line["name"].as_str().unwrap().to_string();
                cases.push(Case {
                    name,
                    grid,
                    agent,
                    highlight,
                    tile_size: t,
                    expected,
                });
            }
            other => panic!("unknown fixture line kind {other:?} in {name}"),
        }
    }
    cases
}

/// Renders every case and fails with the first differing pixel of each mismatching case.
fn check_frames(fixture: &str, min_cases: usize) {
    let cases = load_cases(fixture);
    assert!(
        cases.len() >= min_cases,
        "{fixture}: only {} cases",
        cases.len()
    );
    let mut renderer = Renderer::new();
    let mut failures = Vec::new();
    for case in &cases {
        let obs = renderer.render(
            &case.grid,
            case.agent,
            case.highlight.as_deref(),
            case.tile_size,
        );
        let (w, t) = (case.grid.width(), case.tile_size);
        assert_eq!(
            obs.shape,
            [case.grid.height() * t, w * t, 3],
            "{}",
            case.name
        );
        if let Some(i) = obs
            .data
            .iter()
            .zip(&case.expected)
            .position(|(a, b)| a != b)
        {
            let (row, col, ch) = (i / 3 / (w * t), i / 3 % (w * t), i % 3);
            let cell = (col / t, row / t);
            failures.push(format!(
                "{}: first difference at pixel (row {row}, col {col}, channel {ch}) in cell {cell:?} \
                 (object {:?}, agent {:?}): expected {}, got {}",
                case.name,
                case.grid.get(cell.0, cell.1),
                case.agent,
                case.expected[i],
                obs.data[i]
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases differ:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

#[test]
fn doorkey_frames_match_minigrid() {
    check_frames("render_doorkey.jsonl", 100);
}

#[test]
fn every_object_matches_minigrid() {
    check_frames("render_objects.jsonl", 10);
}

#[test]
fn tile_sweep_matches_minigrid() {
    let rows = fixture_lines("render_sweep.jsonl");
    assert!(rows.len() >= 20);
    let mut renderer = Renderer::new();
    let mut failures = Vec::new();
    let mut checked = 0;
    for row in &rows {
        let t = usize_of(&row["tile_size"]);
        for cell in row["cells"].as_array().unwrap() {
            let obj = cell["enc"].as_array().map(|e| {
                let e: Vec<u8> = e.iter().map(|v| usize_of(v) as u8).collect();
                object_from_encoding([e[0], e[1], e[2]]).expect("sweep objects are not empty")
            });
            let mut grid = Grid::new(1, 1);
            grid.set(0, 0, obj);
            // Same order as the script: agent none, 0, 1, 2, 3; highlight off then on.
            let mut blob = Vec::new();
            for dir in [None, Some(0u8), Some(1), Some(2), Some(3)] {
                for hl in [false, true] {
                    let agent = dir.map(|dir| AgentPose { x: 0, y: 0, dir });
                    blob.extend(renderer.render(&grid, agent, Some(&[hl]), t).data);
                }
            }
            let got = format!("{:016x}", fnv1a(&blob));
            if got != cell["fnv1a64"].as_str().unwrap() {
                failures.push(format!("tile {t}, object {obj:?}"));
            }
            checked += 1;
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {checked} tile digests differ:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn render_into_equals_render() {
    let case = load_cases("render_doorkey.jsonl")
        .into_iter()
        .find(|c| c.highlight.is_some())
        .unwrap();
    let mut r = Renderer::new();
    let obs = r.render(
        &case.grid,
        case.agent,
        case.highlight.as_deref(),
        case.tile_size,
    );
    let mut buf = vec![7u8; obs.data.len()];
    Renderer::new().render_into(
        &case.grid,
        case.agent,
        case.highlight.as_deref(),
        case.tile_size,
        &mut buf,
    );
    assert_eq!(buf, obs.data);
}

/// A DoorKey-8×8-like grid: walls, wall column, locked door, key, goal.
fn doorkey8() -> Grid {
    let mut g = Grid::new(8, 8);
    g.wall_rect(0, 0, 8, 8, Object::Wall(Color::Grey));
    g.vert_wall(4, 0, 8, Object::Wall(Color::Grey));
    g.set(
        4,
        3,
        Some(Object::Door {
            color: Color::Yellow,
            state: DoorState::Locked,
        }),
    );
    g.set(2, 5, Some(Object::Key(Color::Yellow)));
    g.set(6, 6, Some(Object::Goal));
    g
}

#[test]
#[ignore = "throughput figure, meaningful only in release; run with cargo test --release -p maps-env --test render -- --ignored --nocapture"]
fn render_throughput() {
    let grid = doorkey8();
    let mut mask = vec![false; 64];
    for y in 1..7 {
        for x in 1..4 {
            mask[y * 8 + x] = true;
        }
    }
    let mut r = Renderer::new();
    let mut buf = vec![0u8; 64 * 64 * 3];
    let n = 1_000_000u32;
    let start = Instant::now();
    let mut check = 0u64;
    for i in 0..n {
        let agent = AgentPose {
            x: 1 + (i as usize % 3),
            y: 1 + (i as usize / 3 % 6),
            dir: (i % 4) as u8,
        };
        r.render_into(
            std::hint::black_box(&grid),
            Some(agent),
            Some(&mask),
            8,
            &mut buf,
        );
        check = check.wrapping_add(buf[(i as usize * 7) % buf.len()] as u64);
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "{:.0} renders/s of an 8×8 grid at tile 8 with highlight (checksum {check})",
        n as f64 / secs
    );
}
