//! `sfa-icac eval`: agent logs -> Table 1, Fig. 2 and index.html.

use crate::eval::{run_eval, EvalOptions};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Folder searched (recursively) for agent MCAP logs; agent, reward and seed come from each
    /// file's metadata.
    #[arg(long, default_value = "runs")]
    runs: PathBuf,
    /// Report folder (default RUNS/report).
    #[arg(long, short)]
    out: Option<PathBuf>,
    /// "Final performance" = the last this many episodes (paper: 200).
    #[arg(long, default_value_t = 200)]
    final_window: usize,
    /// Learning curves are smoothed over this many episodes (paper Fig. 2: 50).
    #[arg(long, default_value_t = 50)]
    smooth: usize,
}

pub fn run(args: EvalArgs) -> anyhow::Result<ExitCode> {
    let out = args.out.unwrap_or_else(|| args.runs.join("report"));
    let opts = EvalOptions {
        final_window: args.final_window,
        smooth: args.smooth,
        ..EvalOptions::default()
    };
    let s = run_eval(&args.runs, &out, &opts)?;
    println!("{}", s.markdown);
    for l in &s.left_out {
        println!("left out: {}: {}", l.path.display(), l.reason);
    }
    for n in &s.notes {
        println!("note: {n}");
    }
    let used: usize = s.runs_used.values().map(Vec::len).sum();
    println!(
        "eval: {used} runs used, {} left out -> {} ({} files; open {})",
        s.left_out.len(),
        out.display(),
        s.files.len(),
        out.join("index.html").display()
    );
    Ok(ExitCode::SUCCESS)
}
