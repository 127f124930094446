//! `sfa-icac train-sfa`: frames -> SFA model + report.

use super::ConfigArgs;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `train-sfa`.
#[derive(Debug, clap::Args)]
pub struct TrainSfaArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Training frames: an MCAP file written by `collect`.
    #[arg(long, default_value = "runs/frames.mcap")]
    frames: PathBuf,
    /// Held-out frames (a second `collect` with another seed) to score slowness and the readout.
    #[arg(long)]
    heldout: Option<PathBuf>,
    /// Output model file; the report goes beside it (sfa.model -> sfa_report.json).
    #[arg(long, short, default_value = "runs/sfa.model")]
    out: PathBuf,
}

pub fn run(args: TrainSfaArgs) -> anyhow::Result<ExitCode> {
    let cfg = args.config.load()?;
    let o = match crate::pipeline::train_sfa::train_sfa(
        &cfg,
        &args.frames,
        args.heldout.as_deref(),
        &args.out,
        &crate::provenance::command_line(),
        super::interrupted(),
    ) {
        Err(e) if matches!(e.downcast_ref(), Some(crate::sfa::SfaError::Interrupted)) => {
            eprintln!("train-sfa: {e}; {} was not written", args.out.display());
            return Ok(ExitCode::from(130));
        }
        r => r?,
    };
    let r = &o.report;
    for l in &r.training.layers {
        println!(
            "layer {}: {:.1} s, {} node(s) trained, input {} -> dropped directions per node: min {} / mean {:.1} / max {} (linear), max {} (quadratic)",
            l.layer + 1,
            l.seconds,
            l.distinct_nodes,
            l.input_dim,
            l.stage1_dropped.min,
            l.stage1_dropped.mean,
            l.stage1_dropped.max,
            l.stage2_dropped.max
        );
    }
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|d| format!("{d:.4}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    println!("Delta train:    {}", fmt(&r.delta_train));
    if let Some(h) = &r.delta_heldout {
        println!("Delta held-out: {}", fmt(h));
        println!(
            "held-out / train Delta, mean over outputs: {:.2}",
            r.delta_ratio_mean.unwrap_or(f64::NAN)
        );
    }
    println!(
        "linear readout R^2 ({}): {}",
        r.readout_scored_on,
        r.readout_r2
            .iter()
            .map(|(n, v)| format!("{n} {v:.3}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "train-sfa: {} frames in {:.1} s -> {} and {}",
        r.frames,
        r.seconds,
        args.out.display(),
        o.report_path.display()
    );
    Ok(ExitCode::SUCCESS)
}
