//! `maps sweep FILE --backend slurm`: the sweep's unfinished runs as Slurm job arrays. Runs
//! that depend on nothing (or on runs finished already) form one array; the runs that
//! fine-tune from a run R form an array that starts `afterok` R's own array task. Every array
//! task runs `maps sweep FILE --index $SLURM_ARRAY_TASK_ID` (the task id is the run's index in
//! the expanded list), so a requeued task resumes its run like any re-run command.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context;
use clap::Args;
use maps_experiment::sweep::{RunStatus, Sweep};

use crate::sweep::shell_words;

/// Resources of the job arrays; each overrides the experiment file's `[slurm]` value.
#[derive(Args, Clone, Debug, Default)]
pub struct SlurmArgs {
    /// Partition, e.g. `--slurm-partition gpu`.
    #[arg(long)]
    slurm_partition: Option<String>,
    /// Time limit per run, e.g. `--slurm-time 12:00:00`.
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
    /// Write the job scripts (into `<sweep dir>/slurm/`) without submitting them.
    #[arg(long)]
    no_submit: bool,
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

/// The `#SBATCH` script of one array.
pub fn script(
    sweep: &Sweep,
    file: &Path,
    array: &Array,
    exe: &Path,
    resources: &BTreeMap<String, String>,
) -> String {
    let logs = sweep.dir.join("logs");
    let indices: Vec<String> = array.indices.iter().map(usize::to_string).collect();
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!(
        "# maps sweep {}: {} ({} runs)\n",
        sweep.name,
        array.name,
        array.indices.len()
    ));
    s.push_str(&format!(
        "#SBATCH --job-name=maps-{}-{}\n",
        sweep.name, array.name
    ));
    s.push_str(&format!("#SBATCH --array={}\n", indices.join(",")));
    s.push_str(&format!(
        "#SBATCH --output={}/slurm-%A_%a.out\n",
        logs.display()
    ));
    // A requeued task appends to its log and resumes its run.
    s.push_str("#SBATCH --open-mode=append\n#SBATCH --requeue\n");
    // SIGTERM to the task two minutes before its time limit: it checkpoints and stops.
    s.push_str("#SBATCH --signal=B:TERM@120\n");
    for (key, option) in [
        ("partition", "partition"),
        ("time", "time"),
        ("cpus_per_task", "cpus-per-task"),
        ("mem", "mem"),
        ("gres", "gres"),
    ] {
        if let Some(v) = resources.get(key) {
            s.push_str(&format!("#SBATCH --{option}={v}\n"));
        }
    }
    let args = vec![
        "sweep".to_string(),
        file.display().to_string(),
        "--scale".into(),
        sweep.scale.clone(),
        "--root".into(),
        sweep
            .dir
            .parent()
            .unwrap_or(Path::new("."))
            .display()
            .to_string(),
        "--index".into(),
    ];
    s.push_str(&format!(
        "exec {} {} \"$SLURM_ARRAY_TASK_ID\"\n",
        shell_words(&[exe.display().to_string()]),
        shell_words(&args)
    ));
    s
}

/// Writes the scripts into `<sweep dir>/slurm/` and submits them with `sbatch --parsable`,
/// each dependent array `--dependency=afterok:<job>_<task>` on its source's task.
pub fn submit(sweep: &Sweep, file: &Path, args: &SlurmArgs) -> anyhow::Result<()> {
    let mut resources = sweep.slurm.clone();
    for (key, value) in [
        ("partition", &args.slurm_partition),
        ("time", &args.slurm_time),
        ("cpus_per_task", &args.slurm_cpus),
        ("mem", &args.slurm_mem),
        ("gres", &args.slurm_gres),
    ] {
        if let Some(v) = value {
            resources.insert(key.to_string(), v.clone());
        }
    }
    let file = std::fs::canonicalize(file).unwrap_or_else(|_| file.to_path_buf());
    let exe = std::env::current_exe()?;
    let dir = sweep.dir.join("slurm");
    std::fs::create_dir_all(&dir)?;
    std::fs::create_dir_all(sweep.dir.join("logs"))?;
    let finished = |i: usize| sweep.runs[i].status() == RunStatus::Finished;
    let arrays = arrays(sweep, &finished);
    if arrays.is_empty() {
        eprintln!(
            "sweep {}: every run is finished; nothing to submit",
            sweep.name
        );
        return Ok(());
    }
    // Job id of the array that runs each run index.
    let mut job_of: BTreeMap<usize, String> = BTreeMap::new();
    for array in &arrays {
        let path: PathBuf = dir.join(format!("{}.sbatch", array.name));
        std::fs::write(&path, script(sweep, &file, array, &exe, &resources))
            .with_context(|| format!("cannot write {}", path.display()))?;
        if args.no_submit {
            eprintln!("wrote {}", path.display());
            continue;
        }
        let mut cmd = Command::new("sbatch");
        cmd.arg("--parsable");
        if let Some(source) = array.after {
            let job = &job_of[&source];
            cmd.arg(format!("--dependency=afterok:{job}_{source}"));
        }
        let out = cmd.arg(&path).output().with_context(|| {
            "cannot run sbatch; is Slurm installed here? (hint: `--no-submit` writes the scripts only)"
        })?;
        anyhow::ensure!(
            out.status.success(),
            "sbatch {} failed: {}",
            path.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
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
    }
    Ok(())
}
