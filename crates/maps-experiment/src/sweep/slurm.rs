//! A sweep's unfinished runs as Slurm job arrays, as text: which arrays (runs that depend on
//! nothing, or on runs finished already, form one; the runs that fine-tune from a run R form
//! one that starts `afterok` R's own array task), the `#SBATCH` script of each, the
//! `submit.sh` that submits them in order, and what Slurm's commands print back. Pure: `maps
//! sweep --backend slurm` writes the scripts and runs `sbatch`, `squeue` and `scontrol`.
//!
//! Every array task runs `maps sweep FILE --index $SLURM_ARRAY_TASK_ID --requeue` (the task id
//! is the run's index in the expanded list), so a requeued task resumes its run like any
//! re-run command. Preemption and time limits (measured on Slurm 22.05, docs/experiments.md):
//! a task stopped by SIGTERM checkpoints, and, while its job is still running, requeues itself
//! with `scontrol requeue`. Its dependents then stay pending (`Dependency`) and start once it
//! finishes. Had it only exited (130), Slurm would mark it FAILED and its dependents
//! `DependencyNeverSatisfied`, and no later requeue of the source revives them; so dependent
//! arrays are submitted with `--kill-on-invalid-dep=yes`, which cancels them instead of
//! leaving them pending forever after a real failure.

use std::collections::BTreeMap;
use std::path::Path;

use super::quoting::shell_safe;
use super::{shell_words, Sweep, SLURM_KEYS};

/// One job array: its name, the run indices it runs, and the run whose array task it waits
/// for (`None`: no dependency).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Array {
    pub name: String,
    pub indices: Vec<usize>,
    pub after: Option<usize>,
}

/// The arrays of the sweep's unfinished runs, in submission order (a run's array comes after
/// the array of the run it depends on).
pub fn arrays(sweep: &Sweep, finished: &dyn Fn(usize) -> bool) -> Vec<Array> {
    let mut roots = Vec::new();
    let mut by_source: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for run in &sweep.runs {
        if finished(run.index) {
            continue;
        }
        match run.depends_on {
            Some(d) if !finished(d) => by_source.entry(d).or_default().push(run.index),
            _ => roots.push(run.index),
        }
    }
    let mut out = Vec::new();
    if !roots.is_empty() {
        out.push(Array {
            name: "runs".into(),
            indices: roots,
            after: None,
        });
    }
    // Sources have lower indices than their dependents, so index order is submission order.
    for (source, indices) in by_source {
        out.push(Array {
            name: format!("after-{}", sweep.runs[source].id),
            indices,
            after: Some(source),
        });
    }
    out
}

/// Where the scripts go and what they run.
pub struct Paths<'a> {
    /// The experiment file, absolute.
    pub file: &'a Path,
    /// The `maps` binary, absolute.
    pub exe: &'a Path,
    /// The working directory of every task (where `maps sweep` was called).
    pub cwd: &'a Path,
}

/// The `#SBATCH` options of every array, in order: the file's `[slurm]` resources with
/// `overrides` (keyed as the file keys them, [`SLURM_KEYS`]; the command line's) on top, then
/// the `extra` options as given.
pub fn sbatch_options(
    sweep: &Sweep,
    overrides: &BTreeMap<&str, String>,
    extra: &[String],
) -> Vec<String> {
    let mut values = sweep.slurm.clone();
    for (key, value) in overrides {
        values.insert(key.to_string(), value.clone());
    }
    let mut out: Vec<String> = SLURM_KEYS
        .iter()
        .filter_map(|key| {
            values
                .get(*key)
                .map(|v| format!("--{}={v}", key.replace('_', "-")))
        })
        .collect();
    out.extend(extra.iter().cloned());
    out
}

/// The `#SBATCH` script of one array. Slurm's own messages go to
/// `<sweep dir>/logs/slurm-<job>_<task>.out`; the run's output is appended to
/// `<sweep dir>/logs/<run id>.log`, the file `--jobs N` writes too.
pub fn script(sweep: &Sweep, array: &Array, paths: &Paths, options: &[String]) -> String {
    let logs = sweep.dir.join("logs");
    let indices: Vec<String> = array.indices.iter().map(usize::to_string).collect();
    let q = |p: &Path| shell_words(&[p.display().to_string()]);
    // `#SBATCH` lines are read by sbatch, not a shell: a value is written as it is, in double
    // quotes only when it has a space.
    let raw = |p: &Path| {
        let p = p.display().to_string();
        if p.contains(char::is_whitespace) {
            format!("\"{p}\"")
        } else {
            p
        }
    };
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!(
        "# maps sweep {} at scale {}: array `{}`, {} run(s){}.\n",
        sweep.name,
        sweep.scale,
        array.name,
        array.indices.len(),
        array
            .after
            .map(|a| format!(", each after run {} ({})", a, sweep.runs[a].id))
            .unwrap_or_default()
    ));
    s.push_str("# Written by `maps sweep --backend slurm`; submitted by submit.sh beside it.\n");
    let mut opt = |o: String| s.push_str(&format!("#SBATCH {o}\n"));
    opt(format!(
        "--job-name={}",
        shell_safe(&format!("maps-{}-{}", sweep.name, array.name))
    ));
    opt(format!("--array={}", indices.join(",")));
    opt(format!("--chdir={}", raw(paths.cwd)));
    opt(format!("--output={}", raw(&logs.join("slurm-%A_%a.out"))));
    // The sweep's own jobs, found by `maps sweep --backend slurm` before it submits again.
    opt(format!("--comment={}", comment(sweep)));
    // A requeued task appends to its logs and resumes its run.
    opt("--open-mode=append".into());
    opt("--requeue".into());
    // SIGTERM to the task (`B:`, the batch shell, which `exec` makes the run itself) two
    // minutes before its time limit: it checkpoints and requeues itself.
    opt("--signal=B:TERM@120".into());
    if array.after.is_some() {
        // A source that failed cancels its dependents rather than leaving them pending.
        opt("--kill-on-invalid-dep=yes".into());
    }
    for o in options {
        opt(o.clone());
    }
    s.push_str("\n# Run index (the array task id) → run id.\ndeclare -A runs=(");
    for &i in &array.indices {
        s.push_str(&format!(
            " [{i}]={}",
            shell_words(std::slice::from_ref(&sweep.runs[i].id))
        ));
    }
    s.push_str(" )\n");
    s.push_str("run=${runs[$SLURM_ARRAY_TASK_ID]}\n");
    s.push_str(&format!("log={}/\"$run\".log\n", q(&logs)));
    s.push_str(
        "echo \"$(date '+%F %T') job $SLURM_JOB_ID (${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}, \
         restart ${SLURM_RESTART_COUNT:-0}) on $(hostname): run $run, output in $log\"\n",
    );
    let args = vec![
        "sweep".to_string(),
        paths.file.display().to_string(),
        "--scale".into(),
        sweep.scale.clone(),
        "--root".into(),
        sweep
            .dir
            .parent()
            .unwrap_or(Path::new("."))
            .display()
            .to_string(),
    ];
    // `exec`: the run is the batch shell, so Slurm's signals reach it.
    s.push_str(&format!(
        "exec {} {} --index \"$SLURM_ARRAY_TASK_ID\" --requeue >>\"$log\" 2>&1\n",
        q(paths.exe),
        shell_words(&args)
    ));
    s
}

/// The `submit.sh` that submits the arrays in order, each dependent array `afterok` on its
/// source's task (what `maps sweep --backend slurm` does itself).
pub fn submit_script(sweep: &Sweep, arrays: &[Array]) -> String {
    let mut s = format!(
        "#!/bin/bash\n# Submits the job arrays of maps sweep {} at scale {} (written by `maps sweep \
         --backend slurm`).\nset -euo pipefail\ncd \"$(dirname \"$0\")\"\n",
        sweep.name, sweep.scale
    );
    let mut var_of: BTreeMap<usize, String> = BTreeMap::new();
    for (n, array) in arrays.iter().enumerate() {
        let var = format!("job{n}");
        let dep = match array.after {
            Some(source) => format!(
                " {}",
                dependency(&format!("${{{}}}", var_of[&source]), source)
            ),
            None => String::new(),
        };
        s.push_str(&format!(
            "{var}=$(sbatch --parsable{dep} {})\n{var}=${{{var}%%;*}}\necho \"${var} {} ({} runs)\"\n",
            script_name(array),
            array.name,
            array.indices.len()
        ));
        for &i in &array.indices {
            var_of.insert(i, var.clone());
        }
    }
    s
}

/// The `sbatch` option that makes an array wait for task `task` of job `job`.
pub fn dependency(job: &str, task: usize) -> String {
    format!("--dependency=afterok:{job}_{task}")
}

/// The file name of an array's script.
pub fn script_name(array: &Array) -> String {
    format!("{}.sbatch", shell_safe(&array.name))
}

/// `--comment` of the sweep's jobs: its directory, which no other sweep shares.
pub fn comment(sweep: &Sweep) -> String {
    shell_safe(&format!("maps-sweep:{}", sweep.dir.display()))
}

/// The job ids of this sweep's arrays in `squeue --noheader --format="%A %k"`'s output (job id
/// and comment), found by their `--comment` ([`comment`]), sorted, each once (a pending array
/// and each of its running tasks have a line of the array's job id).
pub fn queued_jobs(sweep: &Sweep, squeue: &str) -> Vec<String> {
    let wanted = comment(sweep);
    let mut jobs: Vec<String> = squeue
        .lines()
        .filter_map(|line| {
            let (id, comment) = line.trim().split_once(' ')?;
            (comment.trim() == wanted).then(|| id.to_string())
        })
        .collect();
    jobs.sort();
    jobs.dedup();
    jobs
}

/// The job id that `sbatch --parsable` prints (`<job id>` or `<job id>;<cluster>`).
pub fn parsable_job(stdout: &str) -> String {
    stdout.trim().split(';').next().unwrap_or("").to_string()
}

/// `JobState=X` of `scontrol show job --oneliner`.
pub fn job_state(text: &str) -> Option<String> {
    text.split_whitespace()
        .find_map(|w| w.strip_prefix("JobState="))
        .map(str::to_string)
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = r#"
name = "chain"
[scales.smoke]
presets = ["microgrid", "tiny"]
seeds = [0, 1]
[slurm]
mem = "1G"
cpus_per_task = 1
[[runs]]
name = "pre"
command = "pretrain"
tasks = ["microgrid"]
seeds = "first"
[[runs]]
name = "scratch"
command = "train"
task = "microgrid"
seeds = "first"
[[runs]]
name = "maps"
command = "finetune"
from = "pre"
components = "world-model"
task = "microgrid+hflip"
"#;

    fn sweep() -> Sweep {
        Sweep::parse(FILE, Path::new("chain.toml"), "smoke", Path::new("/r")).unwrap()
    }

    /// Runs whose source is unfinished wait for its array task; a finished source (or none)
    /// puts them in the first array; finished runs are left out.
    #[test]
    fn arrays_wait_for_their_sources_tasks() {
        let s = sweep();
        let all = arrays(&s, &|_| false);
        assert_eq!(
            all,
            [
                Array {
                    name: "runs".into(),
                    indices: vec![0, 1],
                    after: None
                },
                Array {
                    name: "after-pre-seed0".into(),
                    indices: vec![2, 3],
                    after: Some(0)
                },
            ]
        );
        let source_done = arrays(&s, &|i| i == 0);
        assert_eq!(source_done.len(), 1);
        assert_eq!(source_done[0].indices, [1, 2, 3]);
        assert!(arrays(&s, &|_| true).is_empty());
    }

    /// The file's resources in [`SLURM_KEYS`] order, the command line's on top, then the extra
    /// options as given.
    #[test]
    fn options_are_the_files_with_the_overrides_on_top() {
        let overrides = BTreeMap::from([("time", "2:00:00".to_string()), ("mem", "4G".into())]);
        let options = sbatch_options(&sweep(), &overrides, &["--exclude=node7".into()]);
        assert_eq!(
            options,
            [
                "--time=2:00:00",
                "--cpus-per-task=1",
                "--mem=4G",
                "--exclude=node7"
            ]
        );
    }

    /// A dependent array's script: its tasks' run ids, the requeue and signal settings, the
    /// cancellation of dependents of a failed source, a working directory with a space quoted
    /// for sbatch and for the shell; the independent array has no `--kill-on-invalid-dep`.
    #[test]
    fn scripts_run_each_task_s_run_and_submit_sh_chains_them() {
        let s = sweep();
        let all = arrays(&s, &|_| false);
        let paths = Paths {
            file: Path::new("/e/chain.toml"),
            exe: Path::new("/opt/maps bin/maps"),
            cwd: Path::new("/work dir"),
        };
        let text = script(&s, &all[1], &paths, &["--mem=1G".into()]);
        let sbatch: Vec<&str> = text.lines().filter(|l| l.starts_with("#SBATCH")).collect();
        assert_eq!(
            sbatch,
            [
                "#SBATCH --job-name=maps-chain-after-pre-seed0",
                "#SBATCH --array=2,3",
                "#SBATCH --chdir=\"/work dir\"",
                "#SBATCH --output=/r/chain/logs/slurm-%A_%a.out",
                "#SBATCH --comment=maps-sweep:/r/chain",
                "#SBATCH --open-mode=append",
                "#SBATCH --requeue",
                "#SBATCH --signal=B:TERM@120",
                "#SBATCH --kill-on-invalid-dep=yes",
                "#SBATCH --mem=1G",
            ]
        );
        assert!(
            text.contains("declare -A runs=( [2]=maps-seed0 [3]=maps-seed1 )\n"),
            "{text}"
        );
        assert!(
            text.ends_with(
                "exec '/opt/maps bin/maps' sweep /e/chain.toml --scale smoke --root /r --index \
                 \"$SLURM_ARRAY_TASK_ID\" --requeue >>\"$log\" 2>&1\n"
            ),
            "{text}"
        );
        let first = script(&s, &all[0], &paths, &[]);
        assert!(!first.contains("kill-on-invalid-dep"), "{first}");

        let submit = submit_script(&s, &all);
        assert!(
            submit.contains("job0=$(sbatch --parsable runs.sbatch)\n"),
            "{submit}"
        );
        assert!(
            submit.contains(
                "job1=$(sbatch --parsable --dependency=afterok:${job0}_0 after-pre-seed0.sbatch)\n"
            ),
            "{submit}"
        );
        assert_eq!(dependency("77", 0), "--dependency=afterok:77_0");
        assert_eq!(script_name(&all[1]), "after-pre-seed0.sbatch");
    }

    /// What Slurm's commands print back: squeue's lines of this sweep's jobs (by comment),
    /// sbatch's job id, scontrol's job state.
    #[test]
    fn slurm_s_answers_are_read() {
        let s = sweep();
        let squeue = "12 maps-sweep:/r/chain\n13 maps-sweep:/r/other\n12 maps-sweep:/r/chain\n \
                      9 maps-sweep:/r/chain\n";
        assert_eq!(queued_jobs(&s, squeue), ["12", "9"]);
        assert_eq!(parsable_job("4711;cluster\n"), "4711");
        assert_eq!(parsable_job("4712\n"), "4712");
        let line = "JobId=12 ArrayJobId=10 ArrayTaskId=1 JobName=x UserId=root(0) \
                    JobState=RUNNING Reason=None Dependency=(null)";
        assert_eq!(job_state(line).as_deref(), Some("RUNNING"));
        assert_eq!(job_state("slurm_load_jobs error: Invalid job id"), None);
    }
}
