//! pipeline::reproduce::jobs: the agent runs as child processes of this binary, at most `jobs` at
//! a time, each writing its console output beside its log. A child dies with this process
//! ([`die_with_parent`]); SIGINT or SIGTERM to this process alone is forwarded once, so every run
//! checkpoints and closes its log; a resumed run that fails starts over once. Each child is
//! waited for by a thread of its own, so a run that ends is seen at once (no sleep-polling).

use super::layout::{AgentRun, Layout};
use super::plan::train_agent_args;
use super::ReproduceOptions;
use anyhow::Context;
use std::collections::HashMap;
use std::process::{Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

/// One agent run to start.
pub(super) struct Job {
    /// Which run.
    pub(super) run: AgentRun,
    /// Continue it from its checkpoint (`--resume`).
    pub(super) resume: bool,
    /// Why it runs (for a person).
    pub(super) why: String,
}

/// What the jobs did.
pub(super) struct JobsOutcome {
    /// One line per run that failed.
    pub(super) failed: Vec<String>,
}

/// On Linux, the child gets SIGTERM when this process dies, however it dies (SIGKILL included):
/// it then checkpoints and closes its log like on Ctrl-C, and no orphan keeps writing into the
/// folder. Elsewhere a no-op.
fn die_with_parent(cmd: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: getpid, prctl and getppid are async-signal-safe, as pre_exec requires.
        let parent = unsafe { libc::getpid() };
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The parent may have died before prctl: then do not start at all.
                if libc::getppid() != parent {
                    return Err(std::io::Error::other("the parent process has exited"));
                }
                Ok(())
            });
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = cmd;
}

/// One agent run in flight.
struct Running {
    run: AgentRun,
    pid: u32,
    resumed: bool,
}

/// Runs `jobs` (in order) as child processes, at most `opts.jobs` at a time; `pb` counts the
/// finished ones. Returns when every started run has ended; after an interrupt nothing new
/// starts.
pub(super) fn run_jobs(
    mut jobs: Vec<Job>,
    layout: &Layout,
    opts: &ReproduceOptions,
    interrupt: &AtomicBool,
    pb: &indicatif::ProgressBar,
    say: &mut dyn FnMut(&str),
) -> anyhow::Result<JobsOutcome> {
    jobs.reverse(); // pop() takes them in order
    let slots = opts.jobs.max(1);
    let config_path = layout.config();
    let (done_tx, done_rx) = mpsc::channel::<(u64, std::io::Result<ExitStatus>)>();
    let mut next_id = 0u64;
    let mut spawn = |run: &AgentRun, resume: bool| -> anyhow::Result<(u64, u32)> {
        let console = layout.agent_console(run);
        let f = std::fs::File::create(&console)
            .with_context(|| format!("cannot create {}", console.display()))?;
        let f2 = f
            .try_clone()
            .with_context(|| format!("cannot reopen {}", console.display()))?;
        let mut cmd = Command::new(&opts.exe);
        cmd.args(train_agent_args(Some(&config_path), layout, run, resume))
            .stdin(Stdio::null())
            .stdout(f)
            .stderr(f2);
        die_with_parent(&mut cmd);
        let mut child = cmd
            .spawn()
            .with_context(|| format!("cannot start {}", opts.exe.display()))?;
        let (id, pid, tx) = (next_id, child.id(), done_tx.clone());
        next_id += 1;
        std::thread::spawn(move || {
            let _ = tx.send((id, child.wait()));
        });
        Ok((id, pid))
    };
    let mut running: HashMap<u64, Running> = HashMap::new();
    let mut failed = Vec::new();
    // SIGINT or SIGTERM to this process alone (a cluster's time limit, `kill`) is passed on
    // once, so every run checkpoints and closes its log.
    let mut forwarded = false;
    loop {
        while running.len() < slots && !interrupt.load(Ordering::SeqCst) {
            let Some(job) = jobs.pop() else { break };
            say(&format!(
                "train-agent: {} {} ({})",
                if job.resume { "resuming" } else { "starting" },
                job.run.name(),
                job.why
            ));
            let (id, pid) = spawn(&job.run, job.resume)?;
            running.insert(
                id,
                Running {
                    run: job.run,
                    pid,
                    resumed: job.resume,
                },
            );
        }
        if running.is_empty() {
            break;
        }
        if interrupt.load(Ordering::SeqCst) && !forwarded {
            jobs.clear();
            for r in running.values() {
                // SAFETY: kill(2) on the PID of a child not yet reaped; no memory is involved.
                unsafe {
                    libc::kill(r.pid as libc::pid_t, libc::SIGTERM);
                }
            }
            forwarded = true;
        }
        pb.set_message(format!("{} running", running.len()));
        // Blocks until a run ends; the timeout only lets an interrupt (a flag set by the signal
        // handler) be noticed.
        let (id, status) = match done_rx.recv_timeout(Duration::from_millis(200)) {
            Ok(x) => x,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                unreachable!("this function holds a sender")
            }
        };
        let r = running
            .remove(&id)
            .expect("every child waited for is running");
        let status = status.context("waiting for a run")?;
        let console = layout.agent_console(&r.run);
        if status.success() {
            pb.inc(1);
        } else if interrupt.load(Ordering::SeqCst) {
            // It closed its log as incomplete; the next reproduce resumes it.
        } else if r.resumed {
            // The checkpoint may be of other values ([reproduce] is part of its hash): start
            // over once.
            say(&format!(
                "train-agent: resuming {} failed (see {}); starting it from scratch",
                r.run.name(),
                console.display()
            ));
            let (id, pid) = spawn(&r.run, false)?;
            running.insert(
                id,
                Running {
                    run: r.run,
                    pid,
                    resumed: false,
                },
            );
        } else {
            failed.push(format!(
                "{} ({status}; its output is in {})",
                r.run.name(),
                console.display()
            ));
        }
    }
    Ok(JobsOutcome { failed })
}
