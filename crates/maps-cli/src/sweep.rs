//! `maps sweep FILE`: an experiment file's runs — printed (the default), run on this machine
//! in parallel processes (`--jobs N`), one of them run in this process (`--index I`, what a
//! Slurm array task does), or submitted to Slurm (`--backend slurm`).

use std::collections::BTreeSet;
use std::fs::OpenOptions;
use std::io::{IsTerminal, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use clap::{Args, ValueEnum};
use maps_experiment::sweep::{RunStatus, Sweep, SweepRun};

use crate::usage::{Stopped, UsageError};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Backend {
    /// Processes on this machine (with `--jobs N`).
    Local,
    /// A Slurm job array per stage, with `afterok` dependencies.
    Slurm,
}

#[derive(Args)]
pub struct SweepArgs {
    /// The experiment file, e.g. `configs/experiments/ablation-same-task.toml`.
    file: PathBuf,
    /// The scale to expand (a `[scales.<name>]` of the file), e.g. `--scale paper`.
    #[arg(long, default_value = "cpu")]
    scale: String,
    /// Where run directories go: `<root>/<experiment name>/<run>-seed<seed>`, e.g.
    /// `--root /shared/runs`.
    #[arg(long, default_value = "runs")]
    root: PathBuf,
    /// Run the sweep on this machine with up to N runs at once, e.g. `--jobs 2`. Finished
    /// runs are skipped, interrupted ones resumed, fine-tuning runs wait for their source.
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only run number I of the expanded list, in this process (Slurm array tasks run
    /// `maps sweep FILE --index $SLURM_ARRAY_TASK_ID --requeue`).
    #[arg(long)]
    index: Option<usize>,
    /// With `--index`: when the run is stopped by a signal inside a Slurm job that is still
    /// running (a preemption or time-limit warning), requeue the job (`scontrol requeue
    /// $SLURM_JOB_ID`) so that it resumes the run; a job being cancelled is left alone.
    #[arg(long, requires = "index")]
    requeue: bool,
    /// Where the runs go: `local` (with --jobs) or `slurm` (job arrays submitted with
    /// sbatch), e.g. `--backend slurm`.
    #[arg(long, value_enum, default_value = "local")]
    backend: Backend,
    #[command(flatten)]
    slurm: crate::slurm::SlurmArgs,
}

/// Runs `maps sweep …`.
pub fn run(args: SweepArgs) -> anyhow::Result<()> {
    // Slurm tasks may start elsewhere: every path in their commands is absolute.
    let root = if args.backend == Backend::Slurm {
        std::path::absolute(&args.root)?
    } else {
        args.root.clone()
    };
    let sweep = Sweep::load(&args.file, &args.scale, &root)?;
    if let Some(i) = args.index {
        let run = sweep.runs.get(i).ok_or_else(|| {
            UsageError::new(
                format!(
                    "run index {i} is out of range: {} has {} runs at scale {}",
                    sweep.name,
                    sweep.runs.len(),
                    sweep.scale
                ),
                "print the runs with `maps sweep FILE` (no flags)",
            )
        })?;
        eprintln!("sweep {} run {}: {}", sweep.name, run.index, run.id);
        let result = crate::dispatch(&run.args);
        if args.requeue {
            if let Err(e) = &result {
                if e.is::<Stopped>() {
                    crate::slurm::requeue_stopped_job();
                }
            }
        }
        return result;
    }
    match (args.backend, args.jobs) {
        (Backend::Slurm, _) => crate::slurm::submit(&sweep, &args.file, &args.slurm),
        (Backend::Local, Some(jobs)) => run_local(&sweep, jobs.max(1)),
        (Backend::Local, None) => {
            print_plan(&sweep);
            Ok(())
        }
    }
}

/// The dry run: every run with its status and command (stops quietly when stdout closes, as
/// under `| head`).
fn print_plan(sweep: &Sweep) {
    let text = sweep.listing(&|run| {
        Some(match maps_experiment::lock::holder(&run.run_dir) {
            Some(holder) => format!("running ({holder})"),
            None => status_name(run.status()).to_string(),
        })
    });
    let _ = std::io::stdout().write_all(text.as_bytes());
}

fn status_name(s: RunStatus) -> &'static str {
    match s {
        RunStatus::New => "new",
        RunStatus::Partial => "partial (resumes)",
        RunStatus::Finished => "finished (skipped)",
    }
}

/// Runs every unfinished run as a child process of this program, `jobs` at a time, each after
/// the run it depends on; a failed run's dependents are not started. Output of run R goes to
/// `<sweep dir>/logs/R.log`.
///
/// Ctrl-C or SIGTERM stops the sweep as it stops a run: each running run gets one SIGTERM and
/// writes its checkpoint, nothing new starts, and the sweep exits 130 ([`Stopped`]) when they
/// have, so that the same command resumes them. The runs sit in process groups of their own,
/// so a terminal's Ctrl-C reaches them through the sweep only, once; a second signal is
/// passed on too and makes them quit at once.
fn run_local(sweep: &Sweep, jobs: usize) -> anyhow::Result<()> {
    let exe = std::env::current_exe()?;
    let logs = sweep.dir.join("logs");
    std::fs::create_dir_all(&logs)?;
    // One local scheduler per experiment directory (each run also locks its own directory).
    let _lock = maps_experiment::lock::WriterLock::acquire(&sweep.dir)?;
    let signals = Arc::new(AtomicUsize::new(0));
    {
        let signals = signals.clone();
        let _ = ctrlc::set_handler(move || {
            signals.fetch_add(1, Ordering::SeqCst);
        });
    }
    let mut local = Local::new(sweep);
    let total = sweep.runs.len();
    let tty = std::io::stderr().is_terminal();
    eprintln!(
        "sweep {}: {total} runs, {} finished already, {jobs} at a time; logs in {}",
        sweep.name,
        local.done.len(),
        logs.display()
    );
    let (mut passed_on, mut last_line) = (0, String::new());
    loop {
        let asked = signals.load(Ordering::SeqCst);
        if asked > passed_on {
            local.terminate_all();
            passed_on = asked;
        }
        if asked == 0 {
            local.start_ready(&exe, &logs, jobs)?;
        }
        if local.running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
        local.reap(&logs, asked > 0)?;
        let line = local.progress_line();
        if line != last_line && (tty || local.running.is_empty() || line.len() != last_line.len()) {
            eprintln!("{line}");
            last_line = line;
        }
    }
    local.outcome(signals.load(Ordering::SeqCst) > 0)
}

/// The local scheduler's state: which runs are done, failed, stopped by a signal or running.
struct Local<'a> {
    sweep: &'a Sweep,
    done: BTreeSet<usize>,
    failed: BTreeSet<usize>,
    stopped: BTreeSet<usize>,
    running: Vec<(usize, Child)>,
}

impl<'a> Local<'a> {
    fn new(sweep: &'a Sweep) -> Self {
        let done = sweep
            .runs
            .iter()
            .filter(|run| run.status() == RunStatus::Finished)
            .map(|run| run.index)
            .collect();
        Local {
            sweep,
            done,
            failed: BTreeSet::new(),
            stopped: BTreeSet::new(),
            running: Vec::new(),
        }
    }

    /// Starts runs, in the file's order, until `jobs` run: each once the run it transfers
    /// from is done; one whose source failed is failed without starting.
    fn start_ready(&mut self, exe: &Path, logs: &Path, jobs: usize) -> anyhow::Result<()> {
        let sweep = self.sweep;
        for run in &sweep.runs {
            if self.running.len() >= jobs {
                break;
            }
            let i = run.index;
            if self.done.contains(&i)
                || self.failed.contains(&i)
                || self.running.iter().any(|(r, _)| *r == i)
            {
                continue;
            }
            match run.depends_on {
                Some(d) if self.failed.contains(&d) || blocked(sweep, d, &self.failed) => {
                    self.failed.insert(i);
                    eprintln!(
                        "  {}: not started, its source {} failed",
                        run.id, sweep.runs[d].id
                    );
                    continue;
                }
                Some(d) if !self.done.contains(&d) => continue,
                _ => {}
            }
            let status = status_name(run.status());
            self.running.push((i, spawn(exe, run, logs)?));
            eprintln!("  started {} ({status})", run.id);
        }
        Ok(())
    }

    /// Passes a stop request on to every running run (SIGTERM: checkpoint, then exit 130).
    fn terminate_all(&self) {
        for (_, child) in &self.running {
            // SAFETY: kill(2) with the pid of a child this process has not yet waited for.
            unsafe {
                libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
            }
        }
    }

    /// Collects the runs that ended: done on success, stopped when `stopping` and the run
    /// exited as a stopped run does (130), failed otherwise (with the end of its log).
    fn reap(&mut self, logs: &Path, stopping: bool) -> anyhow::Result<()> {
        let mut still = Vec::new();
        for (i, mut child) in std::mem::take(&mut self.running) {
            let id = &self.sweep.runs[i].id;
            match child.try_wait()? {
                None => still.push((i, child)),
                Some(code) if code.success() => {
                    self.done.insert(i);
                    eprintln!("  finished {id}");
                }
                Some(code) if stopping && code.code() == Some(130) => {
                    self.stopped.insert(i);
                    eprintln!("  stopped {id} (checkpointed; it resumes)");
                }
                Some(code) => {
                    self.failed.insert(i);
                    let log = logs.join(format!("{id}.log"));
                    eprintln!(
                        "  FAILED {id} ({code}); the end of {}:\n{}",
                        log.display(),
                        tail(&log, 8)
                    );
                }
            }
        }
        self.running = still;
        Ok(())
    }

    fn progress_line(&self) -> String {
        let total = self.sweep.runs.len();
        let settled = self.done.len() + self.failed.len() + self.stopped.len();
        format!(
            "progress: {} done, {} running, {} failed, {} waiting (of {total})",
            self.done.len(),
            self.running.len(),
            self.failed.len(),
            total - settled - self.running.len()
        )
    }

    /// The sweep's result once nothing runs: stopped by a signal, some runs failed, or all
    /// finished.
    fn outcome(&self, signalled: bool) -> anyhow::Result<()> {
        let (sweep, total) = (self.sweep, self.sweep.runs.len());
        if signalled {
            return Err(Stopped {
                at: format!(
                    "{} of {total} runs finished ({} stopped with a checkpoint)",
                    self.done.len(),
                    self.stopped.len()
                ),
            }
            .into());
        }
        if self.failed.is_empty() {
            eprintln!(
                "sweep {}: all {total} runs finished; `maps report {}` summarises them",
                sweep.name,
                sweep.dir.display()
            );
            return Ok(());
        }
        anyhow::bail!(
            "{} of {total} runs failed or could not start: {}; re-run the same command to retry them (finished runs are skipped)",
            self.failed.len(),
            self.failed
                .iter()
                .map(|&i| sweep.runs[i].id.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )
    }
}

/// Whether run `i` cannot finish because a run it depends on failed.
fn blocked(sweep: &Sweep, i: usize, failed: &BTreeSet<usize>) -> bool {
    let mut at = sweep.runs[i].depends_on;
    while let Some(d) = at {
        if failed.contains(&d) {
            return true;
        }
        at = sweep.runs[d].depends_on;
    }
    false
}

fn spawn(exe: &Path, run: &SweepRun, logs: &Path) -> anyhow::Result<Child> {
    let log_path = logs.join(format!("{}.log", run.id));
    let log = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)?;
    Ok(Command::new(exe)
        .args(&run.args)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        // Its own process group: a terminal's Ctrl-C reaches the sweep, which passes it on.
        .process_group(0)
        .spawn()?)
}

/// The last `n` lines of a file, indented.
fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..]
        .iter()
        .map(|l| format!("    {l}"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[cfg(test)]
mod tests {
    use crate::test_support::parse;

    /// A source and two fine-tuning runs through `--jobs 2`: the source is resumed from where
    /// an earlier, shorter command left it, the fine-tuning runs wait for it, and a second
    /// sweep finds everything finished. `--index` runs one run in-process.
    #[test]
    fn local_sweeps_resume_partial_runs_wait_for_sources_and_skip_finished_ones() {
        let root = std::env::temp_dir().join(format!("maps-cli-sweep-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let file = root.join("demo.toml");
        std::fs::write(
            &file,
            r#"
name = "demo"
[scales.smoke]
presets = ["microgrid", "tiny"]
seeds = [0, 1]
sets = ["train.eval_every=0"]
[scales.cpu]
presets = ["microgrid-cpu"]
seeds = [0]
[scales.paper]
presets = ["microgrid"]
seeds = [0]
[[runs]]
name = "source"
command = "train"
task = "microgrid"
steps = 200
seeds = "first"
[[runs]]
name = "R"
command = "finetune"
from = "source"
components = "R"
task = "microgrid+hflip"
steps = 120
"#,
        )
        .unwrap();
        let runs = root.join("runs");
        let sweep = maps_experiment::sweep::Sweep::load(&file, "smoke", &runs).unwrap();
        // The source's command with a smaller budget: a partial run the sweep resumes.
        let mut short = sweep.runs[0].args.clone();
        let at = short.iter().position(|a| a == "--steps").unwrap();
        short[at + 1] = "100".into();
        crate::dispatch(&short).unwrap();
        let dirs: Vec<_> = sweep.runs.iter().map(|r| r.run_dir.clone()).collect();
        use maps_experiment::sweep::RunStatus;
        assert_eq!(sweep.runs[0].status(), RunStatus::Partial);
        assert_eq!(sweep.runs[1].status(), RunStatus::New);

        let (f, r) = (file.to_str().unwrap(), runs.to_str().unwrap());
        // `--index` runs in this process; the sweep's own child processes are this test
        // binary, so the whole sweep goes through `dispatch` run by run here.
        for i in 0..sweep.runs.len() {
            super::run(parse(&[
                f,
                "--scale",
                "smoke",
                "--root",
                r,
                "--index",
                &i.to_string(),
            ]))
            .unwrap();
        }
        for run in &sweep.runs {
            assert_eq!(run.status(), RunStatus::Finished, "{}", run.id);
        }
        let log = std::fs::read_to_string(dirs[0].join("log.txt")).unwrap();
        assert!(log.contains("resumed at step 100 of 200"), "{log}");
        let transfer = std::fs::read_to_string(dirs[2].join("transfer.json")).unwrap();
        assert!(transfer.contains("source-seed0"), "{transfer}");
        let e =
            super::run(parse(&[f, "--scale", "smoke", "--root", r, "--index", "9"])).unwrap_err();
        assert!(e.to_string().contains("out of range"), "{e}");

        // Slurm scripts: the source finished, so one array of both fine-tuning runs; with the
        // source unfinished, the fine-tuning array waits for its task.
        let arrays = maps_experiment::sweep::slurm::arrays(&sweep, &|i| i == 0);
        assert_eq!(arrays.len(), 1);
        assert_eq!(
            (arrays[0].indices.clone(), arrays[0].after),
            (vec![1, 2], None)
        );
        let arrays = maps_experiment::sweep::slurm::arrays(&sweep, &|_| false);
        assert_eq!(arrays.len(), 2);
        assert_eq!(
            (arrays[1].indices.clone(), arrays[1].after),
            (vec![1, 2], Some(0))
        );
        std::fs::remove_dir_all(&root).unwrap();
    }
}
