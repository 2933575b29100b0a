//! `maps sweep FILE --backend slurm`: the sweep's unfinished runs as Slurm job arrays. Runs
//! that depend on nothing (or on runs finished already) form one array; the runs that
//! fine-tune from a run R form an array that starts `afterok` R's own array task. Every array
//! task runs `maps sweep FILE --index $SLURM_ARRAY_TASK_ID --requeue` (the task id is the run's
//! index in the expanded list), so a requeued task resumes its run like any re-run command.
//!
//! Preemption and time limits (measured on Slurm 22.05, docs/experiments.md): a task stopped
//! by SIGTERM checkpoints, and, while its job is still running, requeues itself with
//! `scontrol requeue`. Its dependents then stay pending (`Dependency`) and start once it
//! finishes. Had it only exited (130), Slurm would mark it FAILED and its dependents
//! `DependencyNeverSatisfied`, and no later requeue of the source revives them; so dependent
//! arrays are submitted with `--kill-on-invalid-dep=yes`, which cancels them instead of
//! leaving them pending forever after a real failure.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context;
use clap::Args;
use maps_experiment::sweep::{RunStatus, Sweep};

use maps_experiment::sweep::shell_words;

/// Resources of the job arrays; each overrides the experiment file's `[slurm]` value.
#[derive(Args, Clone, Debug, Default)]
pub struct SlurmArgs {
    /// Partition, e.g. `--slurm-partition gpu`.
    #[arg(long)]
    slurm_partition: Option<String>,
    /// Time limit per run, e.g. `--slurm-time 12:00:00`. A run stopped at its limit
    /// checkpoints and requeues itself, so a limit shorter than the run is fine.
    #[arg(long)]
    slurm_time: Option<String>,
    /// CPUs per run, e.g. `--slurm-cpus 4`.
    #[arg(long)]
    slurm_cpus: Option<String>,
    /// Memory per run, e.g. `--slurm-mem 16G`.
    #[arg(long)]
    slurm_mem: Option<String>,
    /// Generic resources per run, e.g. `--slurm-gres gpu:1`.
    #[arg(long)]
    slurm_gres: Option<String>,
    /// Account to charge, e.g. `--slurm-account rl-lab`.
    #[arg(long)]
    slurm_account: Option<String>,
    /// Quality of service, e.g. `--slurm-qos preemptible`.
    #[arg(long)]
    slurm_qos: Option<String>,
    /// Node features, e.g. `--slurm-constraint a100`.
    #[arg(long)]
    slurm_constraint: Option<String>,
    /// Any other sbatch option, written as an `#SBATCH` line (repeatable), e.g.
    /// `--slurm-option=--exclude=node7`.
    #[arg(
        long = "slurm-option",
        value_name = "OPTION",
        allow_hyphen_values = true
    )]
    slurm_option: Vec<String>,
    /// Write the job scripts and `submit.sh` (into `<sweep dir>/slurm/`) without submitting
    /// them; `bash <sweep dir>/slurm/submit.sh` submits them later.
    #[arg(long)]
    no_submit: bool,
}

/// What can go wrong when submitting.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    #[error("cannot run `{program}`")]
    NoSlurm {
        program: &'static str,
        source: std::io::Error,
    },
    #[error("sbatch {} failed: {stderr}{}", .script.display(), submitted_note(.submitted))]
    Sbatch {
        script: PathBuf,
        stderr: String,
        submitted: Vec<String>,
    },
    #[error("squeue failed: {stderr}")]
    Squeue { stderr: String },
    #[error("jobs of this sweep are still queued or running: {}", .jobs.join(", "))]
    AlreadyQueued { jobs: Vec<String> },
}

/// Every submission error is a failure of the sweep (exit code 1): the experiment file and
/// flags were right, Slurm was not there or refused.
impl maps_error::Diagnostic for SlurmError {
    fn hint(&self) -> Option<String> {
        Some(match self {
            SlurmError::NoSlurm { .. } => "run this where Slurm's commands are installed, e.g. a \
                 login node (or start a local Slurm with scripts/slurm_local.sh start); \
                 `--no-submit` writes the scripts only"
                .into(),
            SlurmError::Sbatch { script, .. } => format!(
                "check the resources (`--slurm-partition`, `--slurm-time`, …) against `sinfo`; \
                 the scripts are in {}",
                script
                    .parent()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default()
            ),
            SlurmError::Squeue { .. } => "check that the Slurm controller answers (`sinfo`); \
                 `--no-submit` writes the scripts only"
                .into(),
            SlurmError::AlreadyQueued { jobs } => format!(
                "wait for them (`squeue --me`) or cancel them (`scancel {}`); then submit \
                 again, which skips finished runs and resumes the others",
                jobs.join(" ")
            ),
        })
    }

    fn exit_class(&self) -> maps_error::ExitClass {
        maps_error::ExitClass::Failure
    }
}

fn submitted_note(jobs: &[String]) -> String {
    if jobs.is_empty() {
        String::new()
    } else {
        format!(
            " (jobs {} were submitted before it; `scancel {}` removes them)",
            jobs.join(", "),
            jobs.join(" ")
        )
    }
}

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

/// The `#SBATCH` options of every array, in order: the file's `[slurm]` resources with the
/// command line's overrides, then the `--slurm-option` lines.
pub fn resources(sweep: &Sweep, args: &SlurmArgs) -> Vec<String> {
    let mut values = sweep.slurm.clone();
    for (key, value) in [
        ("partition", &args.slurm_partition),
        ("time", &args.slurm_time),
        ("cpus_per_task", &args.slurm_cpus),
        ("mem", &args.slurm_mem),
        ("gres", &args.slurm_gres),
        ("account", &args.slurm_account),
        ("qos", &args.slurm_qos),
        ("constraint", &args.slurm_constraint),
    ] {
        if let Some(v) = value {
            values.insert(key.to_string(), v.clone());
        }
    }
    let mut out: Vec<String> = maps_experiment::sweep::SLURM_KEYS
        .iter()
        .filter_map(|key| {
            values
                .get(*key)
                .map(|v| format!("--{}={v}", key.replace('_', "-")))
        })
        .collect();
    out.extend(args.slurm_option.iter().cloned());
    out
}

/// The `#SBATCH` script of one array. Slurm's own messages go to
/// `<sweep dir>/logs/slurm-<job>_<task>.out`; the run's output is appended to
/// `<sweep dir>/logs/<run id>.log`, the file `--jobs N` writes too.
pub fn script(sweep: &Sweep, array: &Array, paths: &Paths, resources: &[String]) -> String {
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
    for r in resources {
        opt(r.clone());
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

fn dependency(job: &str, task: usize) -> String {
    format!("--dependency=afterok:{job}_{task}")
}

fn script_name(array: &Array) -> String {
    format!("{}.sbatch", shell_safe(&array.name))
}

/// `--comment` of the sweep's jobs: its directory, which no other sweep shares.
fn comment(sweep: &Sweep) -> String {
    shell_safe(&format!("maps-sweep:{}", sweep.dir.display()))
}

/// `s` with characters a shell or a file name could trip on replaced by `_`.
fn shell_safe(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.+:/=,".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Writes the scripts into `<sweep dir>/slurm/` and, unless `--no-submit`, submits them with
/// `sbatch --parsable`, each dependent array `--dependency=afterok:<job>_<task>` on its
/// source's task. The sweep must have been expanded with an absolute root.
pub fn submit(sweep: &Sweep, file: &Path, args: &SlurmArgs) -> anyhow::Result<()> {
    let file =
        std::path::absolute(file).with_context(|| format!("cannot resolve {}", file.display()))?;
    let exe = std::env::current_exe()?;
    let cwd = std::env::current_dir()?;
    let paths = Paths {
        file: &file,
        exe: &exe,
        cwd: &cwd,
    };
    let resources = resources(sweep, args);
    let finished = |i: usize| sweep.runs[i].status() == RunStatus::Finished;
    let arrays = arrays(sweep, &finished);
    if arrays.is_empty() {
        eprintln!(
            "sweep {}: every run is finished; nothing to submit (`maps report {}` summarises them)",
            sweep.name,
            sweep.dir.display()
        );
        return Ok(());
    }
    if !args.no_submit {
        let queued = queued_jobs(sweep)?;
        if !queued.is_empty() {
            return Err(SlurmError::AlreadyQueued { jobs: queued }.into());
        }
    }
    let dir = sweep.dir.join("slurm");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    std::fs::create_dir_all(sweep.dir.join("logs"))?;
    for array in &arrays {
        let path = dir.join(script_name(array));
        std::fs::write(&path, script(sweep, array, &paths, &resources))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let submit_sh = dir.join("submit.sh");
    std::fs::write(&submit_sh, submit_script(sweep, &arrays))
        .with_context(|| format!("cannot write {}", submit_sh.display()))?;
    if args.no_submit {
        eprintln!(
            "sweep {}: wrote {} job array script(s) and submit.sh into {}; `bash {}` submits them",
            sweep.name,
            arrays.len(),
            dir.display(),
            submit_sh.display()
        );
        return Ok(());
    }
    // Job id of the array that runs each run index.
    let mut job_of: BTreeMap<usize, String> = BTreeMap::new();
    let mut submitted: Vec<String> = Vec::new();
    for array in &arrays {
        let path = dir.join(script_name(array));
        let mut cmd = Command::new("sbatch");
        cmd.arg("--parsable");
        if let Some(source) = array.after {
            cmd.arg(dependency(&job_of[&source], source));
        }
        let out = cmd
            .arg(&path)
            .output()
            .map_err(|source| SlurmError::NoSlurm {
                program: "sbatch",
                source,
            })?;
        if !out.status.success() {
            return Err(SlurmError::Sbatch {
                script: path,
                stderr: String::from_utf8_lossy(&out.stderr).trim().to_string(),
                submitted,
            }
            .into());
        }
        // `--parsable` prints `<job id>` or `<job id>;<cluster>`.
        let job = String::from_utf8_lossy(&out.stdout)
            .trim()
            .split(';')
            .next()
            .unwrap_or("")
            .to_string();
        println!(
            "{job} {} ({} runs{})",
            array.name,
            array.indices.len(),
            array
                .after
                .map(|s| format!(", after {}", sweep.runs[s].id))
                .unwrap_or_default()
        );
        for &i in &array.indices {
            job_of.insert(i, job.clone());
        }
        submitted.push(job);
    }
    eprintln!(
        "sweep {}: submitted {} array(s); logs in {}; when they are done, `maps report {}`",
        sweep.name,
        arrays.len(),
        sweep.dir.join("logs").display(),
        sweep.dir.display()
    );
    Ok(())
}

/// Job ids of this sweep's arrays still in the queue (found by their `--comment`).
fn queued_jobs(sweep: &Sweep) -> anyhow::Result<Vec<String>> {
    let out = Command::new("squeue")
        .args(["--noheader", "--format=%A %k"])
        .output()
        .map_err(|source| SlurmError::NoSlurm {
            program: "squeue",
            source,
        })?;
    if !out.status.success() {
        return Err(SlurmError::Squeue {
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        }
        .into());
    }
    let wanted = comment(sweep);
    let mut jobs: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|line| {
            let (id, comment) = line.trim().split_once(' ')?;
            (comment.trim() == wanted).then(|| id.to_string())
        })
        .collect();
    // One line per pending array and one per running task, all with the array's job id.
    jobs.sort();
    jobs.dedup();
    Ok(jobs)
}

/// What `maps sweep --index I --requeue` does when its run stopped on a signal: inside a
/// Slurm job that is still running (SIGTERM from `scancel --signal=TERM` or the time-limit
/// warning of `--signal`), put the job back in the queue so the run resumes; a job being
/// cancelled (plain `scancel`) or requeued by Slurm itself is left alone. Never fails: the run's
/// checkpoint is written already, and what happened is logged.
pub fn requeue_stopped_job() {
    let Ok(job) = std::env::var("SLURM_JOB_ID") else {
        eprintln!("--requeue: not inside a Slurm job (no SLURM_JOB_ID); not requeued");
        return;
    };
    let state = Command::new("scontrol")
        .args(["show", "job", "--oneliner", &job])
        .output()
        .ok()
        .and_then(|out| job_state(&String::from_utf8_lossy(&out.stdout)));
    match state.as_deref() {
        Some("RUNNING") => {
            eprintln!(
                "requeueing Slurm job {job}: it resumes this run when it starts again (Slurm \
                 holds a requeued job for about 2 minutes)"
            );
            match Command::new("scontrol").args(["requeue", &job]).output() {
                Ok(out) if out.status.success() => {}
                Ok(out) => eprintln!(
                    "scontrol requeue {job} failed: {}; resubmit the sweep to resume the run",
                    String::from_utf8_lossy(&out.stderr).trim()
                ),
                Err(e) => {
                    eprintln!("cannot run scontrol: {e}; resubmit the sweep to resume the run")
                }
            }
        }
        Some(state) => {
            eprintln!("Slurm job {job} is {state} (cancelled, or requeued by Slurm): not requeued")
        }
        None => eprintln!("cannot read the state of Slurm job {job} with scontrol: not requeued"),
    }
}

/// `JobState=X` of `scontrol show job --oneliner`.
fn job_state(text: &str) -> Option<String> {
    text.split_whitespace()
        .find_map(|w| w.strip_prefix("JobState="))
        .map(str::to_string)
}

#[cfg(test)]
mod tests {
    #[test]
    fn job_state_is_read_from_scontrol() {
        let line = "JobId=12 ArrayJobId=10 ArrayTaskId=1 JobName=x UserId=root(0) \
                    JobState=RUNNING Reason=None Dependency=(null)";
        assert_eq!(super::job_state(line).as_deref(), Some("RUNNING"));
        assert_eq!(
            super::job_state("slurm_load_jobs error: Invalid job id"),
            None
        );
    }
}
