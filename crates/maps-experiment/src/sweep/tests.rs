//! The experiment files' format end to end: expansion, messages, the shipped files and their
//! golden listings.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use maps_error::Diagnostic;
use toml::Value;

use super::schema::{typed, FileSpec, RunHead, RunSpec, RUN_FIELDS};
use super::*;

const FILE: &str = r#"
name = "demo"
[scales.cpu]
presets = ["microgrid-cpu"]
seeds = [0, 1]
sets = ["train.eval_every=1000"]
[scales.paper]
presets = ["microgrid"]
seeds = [0, 1, 2]
[slurm]
cpus_per_task = 2
time = "1:00:00"
gres = { paper = "gpu:1" }
[[runs]]
name = "source"
command = "train"
task = "microgrid"
steps = { cpu = 100, paper = 225000 }
seeds = "first"
[[runs]]
name = "pre"
command = "pretrain"
tasks = ["microgrid", "microgrid+hflip"]
method = "maps"
augment = "P+D"
holdout = ["hflip"]
updates = 10
[[runs]]
name = "S+P"
command = "finetune"
from = "source"
components = "S+P"
freeze = "S"
task = "microgrid+hflip"
steps = { cpu = 50, paper = 1000 }
sets = { cpu = ["train.prefill=10"], paper = [] }
[[runs]]
name = "wm"
command = "finetune"
from = "pre"
components = "world-model"
task = "microgrid"
"#;

fn parse(text: &str, scale: &str) -> Result<Sweep, SweepError> {
    Sweep::parse(text, Path::new("demo.toml"), scale, Path::new("/r"))
}

#[test]
fn runs_expand_per_seed_with_their_sources_and_scale_values() {
    let s = parse(FILE, "cpu").unwrap();
    let ids: Vec<&str> = s.runs.iter().map(|r| r.id.as_str()).collect();
    assert_eq!(
        ids,
        [
            "source-seed0",
            "pre-seed0",
            "pre-seed1",
            "S+P-seed0",
            "S+P-seed1",
            "wm-seed0",
            "wm-seed1"
        ]
    );
    assert_eq!(s.dir, Path::new("/r/demo"));
    assert_eq!(s.slurm["time"], "1:00:00");
    assert_eq!(s.slurm["cpus_per_task"], "2");
    assert!(!s.slurm.contains_key("gres"));
    // One source seed: every fine-tuning seed transfers from it; several: the same seed.
    let deps: Vec<Option<usize>> = s.runs.iter().map(|r| r.depends_on).collect();
    assert_eq!(deps, [None, None, None, Some(0), Some(0), Some(1), Some(2)]);
    assert_eq!(
        s.runs[4].args.join(" "),
        "finetune --from /r/demo/source-seed0 --components S+P --freeze S --task microgrid+hflip \
         --steps 50 --preset microgrid-cpu --seed 1 --label S+P --set train.eval_every=1000 \
         --set train.prefill=10 --run-dir /r/demo/S+P-seed1"
    );
    assert_eq!(
        s.runs[1].args.join(" "),
        "pretrain --task microgrid,microgrid+hflip --method maps --augment P+D --holdout hflip \
         --updates 10 --preset microgrid-cpu --seed 0 --label pre --set train.eval_every=1000 \
         --run-dir /r/demo/pre-seed0"
    );
    let paper = parse(FILE, "paper").unwrap();
    assert_eq!(paper.runs.len(), 1 + 3 + 3 + 3);
    assert!(paper.runs[0].args.contains(&"225000".to_string()));
    assert_eq!(paper.slurm["gres"], "gpu:1");
}

#[test]
fn mistakes_in_experiment_files_name_the_run_and_the_fix() {
    let e = parse(FILE, "laptop").unwrap_err();
    let (e, hint) = (e.to_string(), e.hint().unwrap());
    assert!(
        e.contains("no scale `laptop`") && hint.contains("cpu, paper"),
        "{e}"
    );
    let bad = FILE.replace("from = \"pre\"", "from = \"later\"");
    let e = parse(&bad, "cpu").unwrap_err().to_string();
    assert!(e.contains("`later`, which is not declared above it"), "{e}");
    let bad = FILE.replace("method = \"maps\"", "method = \"maps\"\ncomponents = \"S\"");
    let e = parse(&bad, "cpu").unwrap_err().to_string();
    assert!(
        e.contains("run `pre` (pretrain) has field `components`"),
        "{e}"
    );
    let bad = FILE.replace(
        "steps = { cpu = 50, paper = 1000 }",
        "steps = { paper = 1000 }",
    );
    let e = parse(&bad, "cpu").unwrap_err().to_string();
    assert!(e.contains("no value for scale `cpu`"), "{e}");
    let bad = FILE.replace(
        "components = \"world-model\"",
        "components = \"wm\"\nseeds = [2]",
    );
    let e = parse(&bad, "cpu").unwrap_err().to_string();
    assert!(e.contains("run `wm` seed 2 has no source run"), "{e}");
    let bad = FILE.replace("time = \"1:00:00\"", "walltime = \"1:00:00\"");
    let e = parse(&bad, "cpu").unwrap_err();
    let (e, hint) = (e.to_string(), e.hint().unwrap());
    assert!(
        e.contains("[slurm] has key `walltime`") && hint.contains("--slurm-option"),
        "{e}"
    );
}

/// `each` gives one entry per value (and per combination of several variables), its
/// variables replaced in every string, sources included; `label` names the method.
#[test]
fn each_expands_an_entry_per_value_and_label_names_the_method() {
    let file = r#"
name = "demo"
[scales.cpu]
presets = ["microgrid-cpu"]
seeds = [0, 1]
[[runs]]
each = { aug = ["hflip", "random-noop"] }
name = "pre-{aug}"
label = "pre"
command = "pretrain"
tasks = ["microgrid"]
holdout = ["{aug}"]
updates = { cpu = 10 }
seeds = "first"
[[runs]]
each = { part = ["S", "S+P"], aug = ["hflip", "random-noop"] }
name = "{aug}-{part}"
label = "{part}"
command = "finetune"
from = "pre-{aug}"
components = "{part}"
task = "microgrid+{aug}"
sets = { cpu = ["label_of={aug}"] }
"#;
    let s = parse(file, "cpu").unwrap();
    let ids: Vec<&str> = s.runs.iter().map(|r| r.id.as_str()).collect();
    assert_eq!(
        ids,
        [
            "pre-hflip-seed0",
            "pre-random-noop-seed0",
            "hflip-S-seed0",
            "hflip-S-seed1",
            "hflip-S+P-seed0",
            "hflip-S+P-seed1",
            "random-noop-S-seed0",
            "random-noop-S-seed1",
            "random-noop-S+P-seed0",
            "random-noop-S+P-seed1",
        ]
    );
    let deps: Vec<Option<usize>> = s.runs.iter().map(|r| r.depends_on).collect();
    assert_eq!(
        deps,
        [
            None,
            None,
            Some(0),
            Some(0),
            Some(0),
            Some(0),
            Some(1),
            Some(1),
            Some(1),
            Some(1)
        ]
    );
    assert_eq!(s.runs[1].label, "pre");
    assert!(s.runs[1].args.join(" ").contains("--holdout random-noop"));
    let run = &s.runs[9];
    assert_eq!(
        (run.name.as_str(), run.label.as_str()),
        ("random-noop-S+P", "S+P")
    );
    let args = run.args.join(" ");
    assert!(
        args.contains("--components S+P --task microgrid+random-noop")
            && args.contains("--label S+P --set label_of=random-noop"),
        "{args}"
    );

    let bad = file.replace("task = \"microgrid+{aug}\"", "task = \"microgrid+{agu}\"");
    let e = parse(&bad, "cpu").unwrap_err().to_string();
    assert!(
        e.contains("`{agu}` in `task` but no such `each` variable"),
        "{e}"
    );
    let bad = file.replace("name = \"{aug}-{part}\"", "name = \"{aug}\"");
    let e = parse(&bad, "cpu").unwrap_err();
    let (e, hint) = (e.to_string(), e.hint().unwrap());
    assert!(
        e.contains("two runs are named `hflip`") && hint.contains("put its variables in the name"),
        "{e}"
    );
    let bad = file.replace("part = [\"S\", \"S+P\"]", "part = \"S\"");
    assert!(bad != file);
    let e = parse(&bad, "cpu").unwrap_err().to_string();
    assert!(e.contains("`each.part` is not a list"), "{e}");
    let bad = file.replace("name = \"pre-{aug}\"", "name = \"pre/{aug}\"");
    let e = parse(&bad, "cpu").unwrap_err().to_string();
    assert!(e.contains("cannot name a directory"), "{e}");
}

/// Paired sources (spec §5): a source with several seeds serves each fine-tuning seed from
/// the run of that seed (`--from` names it, the run waits for it); a one-seed source
/// serves every seed; a seed the source lacks is an error.
#[test]
fn fine_tuning_seeds_pair_with_the_source_of_their_own_seed() {
    let file = r#"
name = "paired"
[scales.cpu]
presets = []
seeds = [3, 5, 7]
[[runs]]
name = "pre"
command = "pretrain"
tasks = ["microgrid"]
[[runs]]
name = "shared"
command = "train"
task = "microgrid"
seeds = [3]
[[runs]]
name = "ft"
command = "finetune"
from = "pre"
components = "world-model"
task = "microgrid+hflip"
[[runs]]
name = "ft-shared"
command = "finetune"
from = "shared"
task = "microgrid"
"#;
    let s = parse(file, "cpu").unwrap();
    let row = |r: &SweepRun| {
        let arg = |flag: &str| {
            let at = r.args.iter().position(|a| a == flag).unwrap();
            r.args[at + 1].clone()
        };
        (
            r.id.clone(),
            r.depends_on.map(|d| s.runs[d].id.clone()),
            arg("--from"),
            arg("--seed"),
        )
    };
    let rows: Vec<_> = s.runs[4..].iter().map(row).collect();
    let want = |id: &str, src: &str, seed: &str| {
        (
            id.to_string(),
            Some(src.to_string()),
            format!("/r/paired/{src}"),
            seed.to_string(),
        )
    };
    assert_eq!(
        rows,
        [
            want("ft-seed3", "pre-seed3", "3"),
            want("ft-seed5", "pre-seed5", "5"),
            want("ft-seed7", "pre-seed7", "7"),
            want("ft-shared-seed3", "shared-seed3", "3"),
            want("ft-shared-seed5", "shared-seed3", "5"),
            want("ft-shared-seed7", "shared-seed3", "7"),
        ]
    );
    let bad = file.replace(
        "components = \"world-model\"",
        "components = \"world-model\"\nseeds = [3, 9]",
    );
    let e = parse(&bad, "cpu").unwrap_err().to_string();
    assert!(
        e.contains("run `ft` seed 9 has no source run of that seed"),
        "{e}"
    );
}

/// `scales` leaves an entry out at the scales it does not name; what transfers from it
/// must be left out too; a scale the file lacks is an error.
#[test]
fn scales_leave_an_entry_out_at_the_other_scales() {
    let bad_scales = FILE.replace("updates = 10", "updates = 10\nscales = [\"paper\"]");
    let e = parse(&bad_scales, "cpu").unwrap_err().to_string();
    assert!(
        e.contains("run `wm` transfers from `pre`, which does not run at scale `cpu`"),
        "{e}"
    );
    let file = bad_scales.replace(
        "components = \"world-model\"",
        "components = \"world-model\"\nscales = [\"paper\"]",
    );
    let cpu = parse(&file, "cpu").unwrap();
    let ids: Vec<&str> = cpu.runs.iter().map(|r| r.id.as_str()).collect();
    assert_eq!(ids, ["source-seed0", "S+P-seed0", "S+P-seed1"]);
    let indices: Vec<usize> = cpu.runs.iter().map(|r| r.index).collect();
    assert_eq!(indices, [0, 1, 2]);
    assert_eq!(parse(&file, "paper").unwrap().runs.len(), 10);
    let e = parse(&file.replace("[\"paper\"]", "[\"gpu\"]"), "cpu").unwrap_err();
    let (e, hint) = (e.to_string(), e.hint().unwrap());
    assert!(
        e.contains("run `pre` names scale `gpu`, which the file does not have")
            && hint.contains("cpu, paper"),
        "{e}"
    );
    let e = parse(&file.replace("[\"paper\"]", "\"paper\""), "cpu")
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a list of scale names"), "{e}");
}

fn shipped_files() -> Vec<(PathBuf, FileSpec)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/experiments");
    let mut files: Vec<(PathBuf, FileSpec)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| {
            let spec = toml::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            (p, spec)
        })
        .collect();
    files.sort_by(|a, b| a.0.cmp(&b.0));
    files
}

/// The value after `flag` in a run's arguments, every one if repeated.
fn flag_values(run: &SweepRun, flag: &str) -> Vec<String> {
    run.args
        .windows(2)
        .filter(|w| w[0] == flag)
        .map(|w| w[1].clone())
        .collect()
}

/// The thesis' protocol in every shipped file at every scale (docs/experiments.md): paired
/// sources, no holdout but in an arm named for it, the same fine-tuning settings for
/// every arm of a file (scratch too), and the Ŝ+P̂+R̂ arm is the complete world model.
#[test]
fn the_shipped_experiment_files_follow_the_thesis_protocol() {
    for (path, spec) in shipped_files() {
        for scale in spec.scales.keys() {
            let s = Sweep::load(&path, scale, Path::new("runs")).unwrap();
            let at = format!("{} at {scale}", spec.name);
            let sources: std::collections::BTreeSet<usize> =
                s.runs.iter().filter_map(|r| r.depends_on).collect();
            let mut settings = BTreeMap::new();
            for run in &s.runs {
                if let Some(d) = run.depends_on {
                    assert_eq!(s.runs[d].seed, run.seed, "{at}: {} is not paired", run.id);
                }
                if !flag_values(run, "--holdout").is_empty() {
                    assert!(
                        run.label.contains("holdout"),
                        "{at}: {} holds out by default",
                        run.id
                    );
                }
                if run.label == "S+P+R" {
                    assert_eq!(flag_values(run, "--components"), ["world-model"], "{at}");
                }
                // An arm: a fine-tuning run, or a training run nothing transfers from.
                let arm = run.command == Command::Finetune
                    || (run.command == Command::Train && !sources.contains(&run.index));
                if arm {
                    let these = (flag_values(run, "--steps"), flag_values(run, "--set"));
                    settings
                        .entry(these)
                        .or_insert_with(Vec::new)
                        .push(run.id.clone());
                }
            }
            assert_eq!(
                settings.len(),
                1,
                "{at}: arms differ in settings: {settings:?}"
            );
        }
    }
}

/// Issue 16's evidence run, the cpu scales of ablation-same-task and microgrid-maps: five
/// paired seeds, 80k-step sources (pre-training matched to them), 80k fine-tuning steps with
/// a 5k prefill for every arm, the preset's evaluations every 2.5k.
#[test]
fn the_cpu_scale_is_the_evidence_run() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/experiments");
    let load = |name: &str| {
        Sweep::load(&dir.join(format!("{name}.toml")), "cpu", Path::new("runs")).unwrap()
    };
    let labels = |s: &Sweep| {
        let mut l: Vec<String> = Vec::new();
        for r in &s.runs {
            if !l.contains(&r.label) {
                l.push(r.label.clone());
            }
        }
        l
    };
    for s in [load("ablation-same-task"), load("microgrid-maps")] {
        for run in &s.runs {
            assert_eq!(flag_values(run, "--preset"), ["microgrid-cpu"]);
            let set = flag_values(run, "--set");
            match run.command {
                Command::Pretrain => {
                    assert_eq!(flag_values(run, "--updates"), ["12000"], "{}", run.id);
                    assert_eq!(set, ["pretrain.prefill=80000"], "{}", run.id);
                }
                _ if run.name == "source" => {
                    assert_eq!(flag_values(run, "--steps"), ["80000"]);
                    // The prefill the committed sources were trained with (the preset's
                    // until it took the thesis' 5k).
                    assert_eq!(set, ["train.prefill=20000"], "{}", run.id);
                }
                _ => {
                    assert_eq!(flag_values(run, "--steps"), ["80000"], "{}", run.id);
                    assert_eq!(set, ["train.prefill=5000"], "{}", run.id);
                }
            }
        }
        let seeds: std::collections::BTreeSet<u64> = s.runs.iter().map(|r| r.seed).collect();
        assert_eq!(seeds.into_iter().collect::<Vec<_>>(), [0, 1, 2, 3, 4]);
    }
    let ablation = load("ablation-same-task");
    assert_eq!(
        labels(&ablation),
        [
            "source",
            "none",
            "S",
            "P",
            "R",
            "S+P",
            "S+P+R",
            "S+P+R-fresh-decoder-discount"
        ]
    );
    assert_eq!(ablation.runs.len(), 5 + 7 * 5);
    assert_eq!(
        flag_values(ablation.runs.last().unwrap(), "--components"),
        ["S+P+R"]
    );
    let maps = load("microgrid-maps");
    assert_eq!(
        labels(&maps),
        [
            "scratch",
            "pre-naive",
            "pre-maps",
            "pre-reptile",
            "naive",
            "maps",
            "reptile",
            "pre-maps-P",
            "maps-P",
            "pre-maps-holdout",
            "maps-holdout"
        ]
    );
    assert_eq!(maps.runs.len(), 11 * 5);
    for run in &maps.runs {
        let holdout = flag_values(run, "--holdout");
        let want: &[&str] = if run.name == "pre-maps-holdout" {
            &["exterior-noisy-color-swap"]
        } else {
            &[]
        };
        assert_eq!(holdout, want, "{}", run.id);
        if run.command == Command::Pretrain && run.name != "pre-naive" {
            let aug = if run.name == "pre-maps-P" { "P" } else { "P+D" };
            assert_eq!(flag_values(run, "--augment"), [aug], "{}", run.id);
        }
        if run.command != Command::Pretrain {
            assert_eq!(
                flag_values(run, "--task"),
                ["microgrid+exterior-noisy-color-swap"]
            );
        }
    }
}

/// Every shipped file at every scale expands to its golden listing (the dry run of `maps
/// sweep FILE --scale S` without statuses), so that a changed expansion is a visible diff.
/// After an intended change: `MAPS_BLESS=1 cargo test -p maps-experiment golden`.
#[test]
fn the_shipped_experiment_files_expand_as_their_golden_listings() {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/experiments");
    let bless = std::env::var_os("MAPS_BLESS").is_some();
    let mut expected = Vec::new();
    for (path, spec) in shipped_files() {
        for scale in spec.scales.keys() {
            let s = Sweep::load(&path, scale, Path::new("runs")).unwrap();
            let text = s.listing(&|_| None);
            let name = format!("{}.{scale}.txt", spec.name);
            let file = golden.join(&name);
            expected.push(name.clone());
            if bless {
                std::fs::create_dir_all(&golden).unwrap();
                std::fs::write(&file, &text).unwrap();
                continue;
            }
            let want = std::fs::read_to_string(&file)
                .unwrap_or_else(|e| panic!("{}: {e} (MAPS_BLESS=1 writes it)", file.display()));
            assert!(
                text == want,
                "{} expands differently from {} (MAPS_BLESS=1 rewrites the golden files):\n{}",
                path.display(),
                file.display(),
                first_difference(&want, &text)
            );
        }
    }
    let mut present: Vec<String> = std::fs::read_dir(&golden)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    present.sort();
    expected.sort();
    if bless {
        for stale in present.iter().filter(|p| !expected.contains(p)) {
            std::fs::remove_file(golden.join(stale)).unwrap();
        }
    } else {
        assert_eq!(
            present, expected,
            "golden files without an experiment scale"
        );
    }
}

/// The first line where two listings differ, for a readable failure.
fn first_difference(want: &str, got: &str) -> String {
    let (w, g): (Vec<&str>, Vec<&str>) = (want.lines().collect(), got.lines().collect());
    let n = w.len().max(g.len());
    (0..n)
        .find(|&i| w.get(i) != g.get(i))
        .map(|i| {
            format!(
                "line {}:\n  golden: {}\n  now:    {}",
                i + 1,
                w.get(i).unwrap_or(&"(none)"),
                g.get(i).unwrap_or(&"(none)")
            )
        })
        .unwrap_or_default()
}

#[test]
fn the_shipped_experiment_files_expand_at_every_scale() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/experiments");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|x| x != "toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let spec: FileSpec = toml::from_str(&text).unwrap();
        assert_eq!(
            path.file_stem().unwrap().to_str().unwrap(),
            spec.name,
            "the file is named after its experiment"
        );
        for scale in spec.scales.keys() {
            let s = Sweep::load(&path, scale, Path::new("runs"))
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(!s.runs.is_empty());
        }
        for scale in ["cpu", "paper"] {
            assert!(
                spec.scales.contains_key(scale),
                "{} lacks scale {scale}",
                path.display()
            );
        }
        n += 1;
    }
    assert!(n >= 2);
}

/// Unknown and misplaced fields name the run, its command and the closest field it takes
/// (issue 17: the format is typed, the messages stay).
#[test]
fn a_misspelt_or_misplaced_field_gets_a_did_you_mean() {
    let bad = FILE.replace("steps = { cpu = 100", "step = { cpu = 100");
    let e = parse(&bad, "cpu").unwrap_err();
    let (e, hint) = (e.to_string(), e.hint().unwrap());
    assert!(
        e.contains("run `source` (train) has unknown field `step`; did you mean `steps`?")
            && hint.contains(
                "train runs take: name, label, command, scales, seeds, sets, task, steps"
            ),
        "{e}"
    );
    let bad = FILE.replace(
        "task = \"microgrid\"\nsteps",
        "tasks = [\"microgrid\"]\nsteps",
    );
    let e = parse(&bad, "cpu").unwrap_err();
    let (e, hint) = (e.to_string(), e.hint().unwrap());
    assert!(
        e.contains("run `source` (train) has field `tasks`; did you mean `task`?")
            && hint.contains("`tasks` is for pretrain runs"),
        "{e}"
    );
    let bad = FILE.replace("name = \"demo\"", "name = \"demo\"\ndescripton = \"x\"");
    let e = parse(&bad, "cpu").unwrap_err().to_string();
    assert!(
        e.contains("line 3, column 1: unknown field `descripton`"),
        "{e}"
    );
}

/// A value of the wrong type is shown with its run, what the field takes and an example;
/// a per-scale table names the scale it lacks or the one it misspells.
#[test]
fn values_of_the_wrong_type_or_scale_name_the_run_and_the_value() {
    let cases = [
        (
            "steps = { cpu = 100, paper = 225000 }",
            "steps = { cpu = 100, papr = 225000 }",
            "field `steps` of run `source` has a value for scale `papr`, which the file does \
             not have; did you mean `paper`?",
        ),
        (
            "steps = { cpu = 100, paper = 225000 }",
            "steps = -5",
            "run `source` has steps = -5, not a whole number",
        ),
        (
            "seeds = \"first\"",
            "seeds = [1, -2]",
            "run `source` has seeds = [1, -2], not \"all\", \"first\" or a list",
        ),
        (
            "seeds = \"first\"",
            "seeds = \"last\"",
            "run `source` has seeds = \"last\", not \"all\", \"first\"",
        ),
        (
            "command = \"train\"",
            "command = \"trian\"",
            "run `source` has command = \"trian\", not train, pretrain or finetune",
        ),
        ("command = \"train\"", "", "run `source` has no `command`"),
        (
            "task = \"microgrid\"\nsteps",
            "task = true\nsteps",
            "run `source` has task = true, not a string, a number or a list of them",
        ),
        (
            "sets = { cpu = [\"train.prefill=10\"], paper = [] }",
            "sets = { cpu = [\"train.prefill=10\"] }",
            "field `sets` of run `S+P` has no value for scale `paper`",
        ),
        (
            "gres = { paper = \"gpu:1\" }",
            "gres = { papr = \"gpu:1\" }",
            "[slurm] gres has a value for scale `papr`",
        ),
        (
            "cpus_per_task = 2",
            "cpus_per_task = 2.5",
            "[slurm] cpus_per_task = 2.5 is not a string or a number",
        ),
    ];
    for (from, to, want) in cases {
        let bad = FILE.replacen(from, to, 1);
        assert!(bad != FILE, "{from}");
        let e = parse(&bad, "paper").unwrap_err().to_string();
        assert!(e.contains(want), "{to}: {e}");
    }
    let e = parse(FILE, "papr").unwrap_err().to_string();
    assert!(e.contains("no scale `papr`; did you mean `paper`?"), "{e}");
}

/// Every field `check_field` lets through is one serde reads, so that the typed entry
/// never refuses a key the check passed.
#[test]
fn every_run_field_is_a_field_of_the_typed_entry() {
    for (key, _) in RUN_FIELDS {
        let table = BTreeMap::from([(key.to_string(), Value::from("x"))]);
        let read = if ["name", "command"].contains(key) {
            typed::<RunHead>(table).map(|_| ())
        } else {
            typed::<RunSpec>(table).map(|_| ())
        };
        assert!(read.is_ok(), "{key}: {read:?}");
    }
}
