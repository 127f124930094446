//! cli: the `sfa-icac` command line. Parses arguments (clap derive; the doc comments are the
//! help text), turns them into a checked [`Config`], runs one subcommand, and prints a short
//! summary of what was written where. Long work shows an indicatif progress bar.

mod collect;
mod eval;
mod recover;
mod render;
mod reproduce;
mod sweep;
mod train_agent;
mod train_sfa;

use crate::config::Config;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

/// Learn visually guided reaching from raw pixels: hierarchical SFA + ICAC (Hafez et al.).
#[derive(Debug, Parser)]
#[command(name = "sfa-icac", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Arguments every subcommand that reads a config shares.
#[derive(Debug, clap::Args)]
pub struct ConfigArgs {
    /// TOML config (default: the built-in paper values, as in configs/paper.toml).
    #[arg(long, short)]
    config: Option<PathBuf>,
    /// Master seed; overrides the config's `seed`. Every random stream derives from it.
    #[arg(long, value_parser = clap::value_parser!(u64).range(..=crate::config::MAX_SEED))]
    seed: Option<u64>,
    /// Override one config value, KEY=VALUE with KEY a dotted path (repeatable), e.g.
    /// `--set agent.cacla.sigma=0.5 --set agent.icac.w_lp=0`. Applied after --config; outputs
    /// record the effective config.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
}

impl ConfigArgs {
    fn load(&self) -> anyhow::Result<Config> {
        self.load_or(None)
    }

    /// Like `load`, but without `--config` reads `builtin` (TOML text, its name in errors)
    /// instead of the built-in paper values.
    fn load_or(&self, builtin: Option<(&str, &str)>) -> anyhow::Result<Config> {
        let sets = &self.overrides;
        let mut cfg = match (&self.config, builtin) {
            (None, Some((text, name))) => Config::from_toml_with(text, name, sets)?,
            (path, _) => Config::load_with(path.as_deref(), sets)?,
        };
        if let Some(seed) = self.seed {
            cfg.seed = seed;
            cfg.validate(&self.origin())?;
        }
        Ok(cfg)
    }

    fn origin(&self) -> String {
        self.origin_or("(built-in default)")
    }

    /// The config's name in messages; `builtin` when there is no `--config`.
    fn origin_or(&self, builtin: &str) -> String {
        self.config
            .as_ref()
            .map_or_else(|| builtin.to_string(), |p| p.display().to_string())
    }
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Random walk of the arm (paper Sec. 4), rendering every step: frames for train-sfa.
    Collect(collect::CollectArgs),
    /// Render one frame of the arm at given joint angles to PNG (plus an 8x upscaled copy).
    Render(render::RenderArgs),
    /// Train the hierarchical SFA network (paper Sec. 2) on collected frames.
    TrainSfa(train_sfa::TrainSfaArgs),
    /// Train an agent (icac, cacla or random) on the reaching task, logging episodes to MCAP.
    TrainAgent(train_agent::TrainAgentArgs),
    /// Table 1 and Fig. 2 (learning curves) from a folder of agent logs.
    Eval(eval::EvalArgs),
    /// The whole experiment: collect, held-out collect, train-sfa, every (agent, reward, seed)
    /// run of [reproduce] (in parallel), eval. Skips steps whose outputs are up to date, so a
    /// stopped run continues where it was. Default config: the quick experiment
    /// (configs/quick.toml, built in); --config configs/paper.toml for the paper's size.
    Reproduce(reproduce::ReproduceArgs),
    /// Print the shell commands reproduce would run, one per step, to run them elsewhere (GNU
    /// parallel, Slurm).
    Plan(reproduce::PlanArgs),
    /// Reproduce over a grid of config readings (default configs/claim.toml): a folder per
    /// cell, frames, SFA models and runs shared between cells where their values agree, then a
    /// table and one figure per axis across the cells. Resumable like reproduce; --plan prints
    /// it as shell lines.
    Sweep(sweep::SweepArgs),
    /// Make what a hard stop (SIGKILL, power loss, a full disk) left of a log readable: the
    /// whole chunks of its hidden .partial file, copied into a closed MCAP file.
    Recover(recover::RecoverArgs),
}

/// Set by Ctrl-C, SIGTERM or SIGHUP (a cluster's time limit or a closed terminal stops a run
/// as cleanly as Ctrl-C); long loops poll it and close their outputs properly.
pub fn interrupted() -> &'static AtomicBool {
    static FLAG: OnceLock<AtomicBool> = OnceLock::new();
    FLAG.get_or_init(|| AtomicBool::new(false))
}

/// A thread that takes SIGINT, SIGTERM and SIGHUP (signal-hook) and sets [`interrupted`]. A
/// second Ctrl-C (SIGINT) gives up at once (exit 130). A repeated SIGTERM or SIGHUP is the same
/// stop, not an abort: a child of `reproduce` gets its parent-death SIGTERM once for each thread
/// of a parent that was killed (the kernel re-sends it as the child is handed from thread to
/// thread), and an abort then would leave no checkpoint.
fn install_interrupt_handler() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
        return;
    };
    std::thread::spawn(move || {
        for signal in signals.forever() {
            if interrupted().swap(true, Ordering::SeqCst) {
                if signal == SIGINT {
                    std::process::exit(130);
                }
                continue;
            }
            eprintln!(
                "\ninterrupt: finishing the current block and closing outputs (Ctrl-C again to abort)"
            );
        }
    });
}

/// Parses the command line and runs it.
pub fn run() -> anyhow::Result<ExitCode> {
    // Mesa's device-select layer prints "XDG_RUNTIME_DIR is invalid" on headless machines; it
    // is noise for an offscreen renderer. Set before any thread exists.
    if std::env::var_os("NODEVICE_SELECT").is_none() {
        std::env::set_var("NODEVICE_SELECT", "1");
    }
    let cli = Cli::parse();
    install_interrupt_handler();
    // A write past a file-size limit (prlimit --fsize, some quotas) raises SIGXFSZ, which kills
    // the process before any cleanup; ignored, the write fails with EFBIG and the error path
    // reports it and removes its temporary files.
    // SAFETY: setting a signal's disposition to SIG_IGN has no preconditions.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    match cli.command {
        Command::Collect(args) => collect::run(args),
        Command::Render(args) => render::run(args),
        Command::TrainSfa(args) => train_sfa::run(args),
        Command::TrainAgent(args) => train_agent::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Reproduce(args) => reproduce::run_reproduce(args),
        Command::Plan(args) => reproduce::run_plan(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Recover(args) => recover::run(args),
    }
}

/// An error and its causes on one line, `outer: cause: cause`, leaving out a cause whose text
/// the line already ends with (our error types name their source in their own message, and
/// anyhow's `{:#}` would repeat it: "... (os error 2): No such file or directory (os error 2)").
pub fn error_report(e: &anyhow::Error) -> String {
    let mut line = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !line.ends_with(&c) {
            line.push_str(": ");
            line.push_str(&c);
        }
    }
    line
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub(crate) fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(len);
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>10} [{elapsed_precise}] {wide_bar} {pos}/{len} {per_sec} eta {eta} {msg}",
        )
        .expect("valid template"),
    );
    pb.set_prefix(what.to_string());
    pb
}

/// Human-readable byte count.
pub(crate) fn human_bytes(n: u64) -> String {
    let n = n as f64;
    if n >= 1e9 {
        format!("{:.2} GB", n / 1e9)
    } else if n >= 1e6 {
        format!("{:.1} MB", n / 1e6)
    } else if n >= 1e3 {
        format!("{:.1} kB", n / 1e3)
    } else {
        format!("{n} B")
    }
}
