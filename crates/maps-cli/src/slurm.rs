//! `maps sweep FILE --backend slurm`: the sweep's unfinished runs as Slurm job arrays, their
//! scripts written into `<sweep dir>/slurm/` and submitted with `sbatch` (the scripts
//! themselves, and what Slurm's commands print back, are
//! [`maps_experiment::sweep::slurm`]'s), and what a stopped array task does to requeue itself.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context;
use clap::Args;
use maps_experiment::sweep::slurm::{
    arrays, dependency, job_state, parsable_job, queued_jobs, sbatch_options, script, script_name,
    submit_script, Paths,
};
use maps_experiment::sweep::{RunStatus, Sweep};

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

impl SlurmArgs {
    /// The `#SBATCH` options of every array: the file's `[slurm]` resources with these flags'
    /// overrides, then the `--slurm-option` lines.
    fn options(&self, sweep: &Sweep) -> Vec<String> {
        let overrides: BTreeMap<&str, String> = [
            ("partition", &self.slurm_partition),
            ("time", &self.slurm_time),
            ("cpus_per_task", &self.slurm_cpus),
            ("mem", &self.slurm_mem),
            ("gres", &self.slurm_gres),
            ("account", &self.slurm_account),
            ("qos", &self.slurm_qos),
            ("constraint", &self.slurm_constraint),
        ]
        .into_iter()
        .filter_map(|(key, value)| value.clone().map(|v| (key, v)))
        .collect();
        sbatch_options(sweep, &overrides, &self.slurm_option)
    }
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
    let options = args.options(sweep);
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
        let queued = queued_now(sweep)?;
        if !queued.is_empty() {
            return Err(SlurmError::AlreadyQueued { jobs: queued }.into());
        }
    }
    let dir = sweep.dir.join("slurm");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    std::fs::create_dir_all(sweep.dir.join("logs"))?;
    for array in &arrays {
        let path = dir.join(script_name(array));
        std::fs::write(&path, script(sweep, array, &paths, &options))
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
        let job = parsable_job(&String::from_utf8_lossy(&out.stdout));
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
fn queued_now(sweep: &Sweep) -> anyhow::Result<Vec<String>> {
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
    Ok(queued_jobs(sweep, &String::from_utf8_lossy(&out.stdout)))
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
