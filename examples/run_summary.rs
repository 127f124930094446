//! Learning curve of `train-agent` logs in blocks of episodes: mean steps, mean extrinsic return,
//! share reached, mean intrinsic reward and ITM nodes per block. Reads any agent log, including the
//! `--observation joints` controls that `eval` leaves out.
//!
//!     cargo run --release --example run_summary -- [--block 100] runs/icac_sparse_s0.mcap ...
use sfa_icac::log::{EpisodeRecord, LogFile, TOPIC_EPISODE};

fn main() -> anyhow::Result<()> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut block = 100usize;
    if let Some(i) = args.iter().position(|a| a == "--block") {
        block = args
            .get(i + 1)
            .and_then(|b| b.parse().ok())
            .filter(|&b| b > 0)
            .ok_or_else(|| anyhow::anyhow!("--block needs a positive integer"))?;
        args.drain(i..i + 2);
    }
    for path in &args {
        let file = LogFile::open(std::path::Path::new(path))?;
        let record = file.record()?;
        let Some(meta) = record.agent() else {
            anyhow::bail!(
                "{path} is {}, not a train-agent log",
                record.output.describe()
            );
        };
        let mut eps: Vec<EpisodeRecord> = Vec::new();
        file.for_each_message(|topic, _, data| {
            if topic == TOPIC_EPISODE {
                if let Ok(e) = serde_json::from_slice(data) {
                    eps.push(e);
                }
            }
            Ok(())
        })?;
        let observation = meta
            .observation
            .map_or("none".to_string(), |o| format!("{o:?}").to_lowercase());
        println!(
            "{path}: agent {} reward {} seed {} observation {observation} episodes {}",
            meta.agent,
            meta.reward,
            record.provenance.seed,
            eps.len()
        );
        println!("  episodes    steps   return  reached  intrinsic  nodes");
        for (b, chunk) in eps.chunks(block).enumerate() {
            let n = chunk.len() as f64;
            let mean = |f: &dyn Fn(&EpisodeRecord) -> f64| chunk.iter().map(f).sum::<f64>() / n;
            println!(
                "  {:>4}-{:<4} {:>7.1} {:>8.2} {:>7.1}% {:>10.4} {:>6}",
                b * block,
                b * block + chunk.len() - 1,
                mean(&|e| e.steps as f64),
                mean(&|e| e.extrinsic_return),
                100.0 * mean(&|e| f64::from(u8::from(e.reached))),
                mean(&|e| e.mean_intrinsic),
                chunk.last().map_or(0, |e| e.itm_nodes)
            );
        }
    }
    Ok(())
}
