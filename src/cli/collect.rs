//! `sfa-icac collect`: the random walk to MCAP.

use super::{interrupted, progress_bar, ConfigArgs};
use crate::render::Renderer;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `collect`.
#[derive(Debug, clap::Args)]
pub struct CollectArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Output MCAP file (written under a temporary name, renamed when complete).
    #[arg(long, short, default_value = "runs/frames.mcap")]
    out: PathBuf,
    /// Steps of the random walk (one frame each); overrides `collect.steps`.
    #[arg(long)]
    steps: Option<usize>,
}

pub fn run(args: CollectArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = args.config.load()?;
    if let Some(steps) = args.steps {
        cfg.collect.steps = steps;
    }
    cfg.validate(&args.config.origin())?;
    let mut renderer = Renderer::new(&cfg.render)?;
    eprintln!("{}", renderer.adapter_summary());
    let pb = progress_bar(cfg.collect.steps as u64, "collect");
    let s = crate::pipeline::collect::collect(
        &cfg,
        &args.out,
        &mut renderer,
        &crate::provenance::command_line(),
        interrupted(),
        &pb,
    )?;
    pb.finish_and_clear();
    let rate = s.frames as f64 / s.seconds.max(1e-9);
    println!(
        "collect: {} frames in {:.1} s ({:.0} steps/s) -> {} ({}){}",
        s.frames,
        s.seconds,
        rate,
        args.out.display(),
        super::human_bytes(s.bytes),
        if s.complete {
            ""
        } else {
            " [interrupted: metadata says complete=false]"
        }
    );
    Ok(if s.complete {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(130)
    })
}
