//! `sfa-icac reproduce` (the whole experiment, resumable) and `sfa-icac plan` (the same steps as
//! shell commands, to run elsewhere). The work is in [`crate::pipeline::reproduce`].

use super::{interrupted, ConfigArgs};
use crate::config::Config;
use crate::pipeline::reproduce::{plan, reproduce, ReproduceOptions, Until};
use anyhow::Context;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// The quick experiment, built into the binary: what `reproduce` and `plan` run without
/// `--config` (a new user's first run, ~15 minutes on 2 cores).
pub const QUICK_TOML: &str = include_str!("../../configs/quick.toml");
/// Where the built-in quick config lives in the repository (printed by `plan`).
pub const QUICK_PATH: &str = "configs/quick.toml";

/// `--config` and `--seed` of `reproduce` and `plan`: their default is the quick experiment,
/// not the paper's size.
#[derive(Debug, clap::Args)]
pub struct ExperimentConfigArgs {
    /// TOML config (default: configs/quick.toml, built in: 50K frames, 500 episodes, 3 seeds;
    /// configs/paper.toml is the paper's full size).
    #[arg(long, short)]
    config: Option<PathBuf>,
    /// Master seed; overrides the config's `seed`. Every random stream derives from it.
    #[arg(long, value_parser = clap::value_parser!(u64).range(..=crate::config::MAX_SEED))]
    seed: Option<u64>,
    /// Override one config value, KEY=VALUE with KEY a dotted path (repeatable), e.g.
    /// `--set agent.cacla.sigma=0.5`. Applied after --config; the folder's config.toml holds
    /// the effective config.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
}

impl ExperimentConfigArgs {
    fn args(&self) -> ConfigArgs {
        ConfigArgs {
            config: self.config.clone(),
            seed: self.seed,
            overrides: self.overrides.clone(),
        }
    }

    fn load(&self) -> anyhow::Result<Config> {
        self.args()
            .load_or(Some((QUICK_TOML, &format!("{QUICK_PATH} (built in)"))))
    }

    fn origin(&self) -> String {
        self.args().origin_or(&format!("{QUICK_PATH} (built in)"))
    }
}

/// Arguments of `reproduce`.
#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {
    #[command(flatten)]
    config: ExperimentConfigArgs,
    /// Output folder: frames.mcap, frames_heldout.mcap, sfa.model, sfa_report.json,
    /// agents/AGENT_REWARD_sSEED.mcap, report/ (and config.toml, the effective config).
    #[arg(long, short, default_value = "runs")]
    out: PathBuf,
    /// Child processes at a time (default: the number of cores), each a lock-step group of
    /// agent runs.
    #[arg(long, short)]
    jobs: Option<usize>,
    #[command(flatten)]
    grouping: GroupingArgs,
    /// The last stage to run: `sfa` (frames and the SFA model: the first job of a cluster
    /// submission, scripts/slurm_submit.sh), `agents` (and the agent runs) or `report` (all).
    /// Stages already up to date are skipped as always.
    #[arg(long, value_enum, default_value_t = Until::Report)]
    until: Until,
}

/// How agent runs are grouped into processes (reproduce and plan).
#[derive(Debug, clap::Args)]
pub struct GroupingArgs {
    /// Agent runs per process, run in lock-step (they share each step's rendering and SFA
    /// work; a run's log is the same however runs are grouped). 1: a process per run. Default:
    /// reproduce spreads the learning runs evenly over --jobs processes (at most 32 each);
    /// plan puts up to 32 in a line.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub runs_per_process: Option<u64>,
}

/// Arguments of `plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    #[command(flatten)]
    config: ExperimentConfigArgs,
    /// Output folder the commands write to (as for reproduce).
    #[arg(long, short, default_value = "runs")]
    out: PathBuf,
    #[command(flatten)]
    grouping: GroupingArgs,
}

fn exe() -> anyhow::Result<PathBuf> {
    std::env::current_exe().context("cannot find the path of this binary")
}

pub fn run_reproduce(args: ReproduceArgs) -> anyhow::Result<ExitCode> {
    let cfg = args.config.load()?;
    cfg.validate(&args.config.origin())?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        anyhow::bail!("--jobs 0: expected at least 1");
    }
    let opts = ReproduceOptions {
        out: args.out.clone(),
        jobs,
        per_process: args.grouping.runs_per_process.map(|k| k as usize),
        exe: exe()?,
        command: crate::provenance::command_line(),
        until: args.until,
    };
    let multi = indicatif::MultiProgress::new();
    let mut say = |line: &str| multi.suspend(|| println!("{line}"));
    let s = reproduce(&cfg, &opts, interrupted(), &multi, &mut say)?;
    if !s.complete {
        println!(
            "reproduce: interrupted; the same command continues where it stopped ({})",
            args.out.display()
        );
        return Ok(ExitCode::from(130));
    }
    if let Some(md) = &s.markdown {
        println!("\n{md}");
    }
    if s.all_skipped() {
        println!("reproduce: every stage was skipped (all outputs up to date)");
    }
    if opts.until != Until::Report {
        let last = s.stages.last().map_or("nothing", |st| st.stage);
        println!(
            "reproduce: stopped after {last} (--until); the same command without --until goes on -> {}",
            args.out.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "reproduce: report {}",
        s.report.join("index.html").display()
    );
    Ok(ExitCode::SUCCESS)
}

pub fn run_plan(args: PlanArgs) -> anyhow::Result<ExitCode> {
    let cfg = args.config.load()?;
    cfg.validate(&args.config.origin())?;
    let exe = exe()?;
    let mut stdout = std::io::stdout().lock();
    for line in plan(
        &cfg,
        // Without --config the commands name the repository's copy of the built-in file.
        Some(
            args.config
                .config
                .as_deref()
                .unwrap_or(std::path::Path::new(QUICK_PATH)),
        ),
        &args.config.overrides,
        &args.out,
        &exe.display().to_string(),
        args.grouping
            .runs_per_process
            .map_or(crate::pipeline::reproduce::DEFAULT_RUNS_PER_PROCESS, |k| {
                k as usize
            }),
    ) {
        // Piped into `head` or `sed -n 1p`, the reader may close early: that is not an error.
        match writeln!(stdout, "{line}") {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(ExitCode::SUCCESS),
            r => r.context("cannot write the plan to stdout")?,
        }
    }
    Ok(ExitCode::SUCCESS)
}
