//! Golden snapshot of a report (Markdown and CSV) on synthetic run directories made here.
//! After an intended change, look at the differences and bless them with
//! `MAPS_BLESS=1 cargo test -p maps-eval --test report`; `MAPS_REPORT_OUT=DIR` also writes
//! the whole report, figures included, to DIR for looking at.

mod common;

use std::path::{Path, PathBuf};

use maps_eval::report::{self, Context};
use maps_eval::{discover, Analysis, AnalysisOptions, Groups};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("maps-eval-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn build(root: &Path, figures: bool) -> Vec<report::ReportFile> {
    let found = discover(&[root.to_path_buf()]).unwrap();
    let context = Context {
        roots: vec![PathBuf::from("runs")],
        runs: found.runs.len(),
        notes: found
            .skipped
            .iter()
            .map(|(p, e)| format!("{}: {e}", p.display()))
            .collect(),
    };
    let groups = Groups::new(found.runs);
    let analysis = Analysis::new(&groups, AnalysisOptions::default()).unwrap();
    report::render(&analysis, &context, figures)
}

#[test]
fn report_snapshot() {
    let root = temp_dir("golden");
    common::experiment(&root);
    let files = build(&root, false);
    let golden = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let bless = std::env::var_os("MAPS_BLESS").is_some();
    let mut names = Vec::new();
    for f in &files {
        names.push(f.name.clone());
        let path = golden.join(&f.name);
        if bless {
            std::fs::create_dir_all(&golden).unwrap();
            std::fs::write(&path, &f.bytes).unwrap();
            continue;
        }
        let want = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (bless it, see the module docs)", path.display()));
        let got = String::from_utf8(f.bytes.clone()).unwrap();
        if want != got {
            let line = want
                .lines()
                .zip(got.lines())
                .position(|(a, b)| a != b)
                .unwrap_or(want.lines().count().min(got.lines().count()));
            panic!(
                "{} differs from the golden file at line {}:\n  golden: {:?}\n  now:    {:?}\nif intended, bless it (see the module docs)",
                f.name,
                line + 1,
                want.lines().nth(line),
                got.lines().nth(line)
            );
        }
    }
    assert!(
        names.contains(&"table-5.1-gym-ALE-SpaceInvaders-v5.csv".to_string()),
        "{names:?}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn figures_are_valid_png_and_svg() {
    let root = temp_dir("figures");
    common::experiment(&root);
    let files = build(&root, true);
    let out = std::env::var_os("MAPS_REPORT_OUT").map(PathBuf::from);
    if let Some(out) = &out {
        report::write(out, &files).unwrap();
    }
    let pngs: Vec<_> = files.iter().filter(|f| f.name.ends_with(".png")).collect();
    let svgs: Vec<_> = files.iter().filter(|f| f.name.ends_with(".svg")).collect();
    // Per task (3): curves and intervals; aggregates ×3, improvement, profile, Table 5.1.
    assert_eq!(
        pngs.len(),
        3 * 2 + 3 + 1 + 1 + 1,
        "{:?}",
        pngs.iter().map(|f| &f.name).collect::<Vec<_>>()
    );
    assert_eq!(svgs.len(), pngs.len());
    for f in pngs {
        let decoder = png::Decoder::new(std::io::Cursor::new(&f.bytes));
        let reader = decoder.read_info().unwrap();
        let info = reader.info();
        assert!(
            info.width > 600 && info.height > 300,
            "{}: {}×{}",
            f.name,
            info.width,
            info.height
        );
    }
    for f in svgs {
        let s = std::str::from_utf8(&f.bytes).unwrap();
        assert!(
            s.starts_with("<svg") && s.trim_end().ends_with("</svg>"),
            "{}",
            f.name
        );
    }
    let _ = std::fs::remove_dir_all(&root);
}
