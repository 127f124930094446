//! The sweep that calibrated `task.goal_radius` and `task.dense_scale` against the paper's
//! Random column of Table 1 (mean steps ~198-201, ~98% of sparse episodes reach the goal,
//! mean dense return ~ -424 to -435). Physics only: the random agent needs no frames.
//!
//!     cargo run --release --example calibrate_task -- [episodes] [radius ...]
use rand::{Rng, SeedableRng};
use sfa_icac::config::Config;
use sfa_icac::env::ReachEnv;
use sfa_icac::task::RewardKind;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let episodes: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(1000);
    let radii: Vec<f32> = if args.len() > 2 {
        args[2..]
            .iter()
            .map(|s| s.parse())
            .collect::<Result<_, _>>()?
    } else {
        vec![Config::default().task.goal_radius]
    };
    for r in radii {
        let mut cfg = Config::default();
        cfg.task.goal_radius = r;
        if let Ok(start) = std::env::var("START") {
            cfg.task.start = toml::Value::String(start).try_into()?;
        }
        let env_seed = std::env::var("SEED")
            .ok()
            .map(|s| s.parse())
            .transpose()?
            .unwrap_or(0);
        let mut env = ReachEnv::new(&cfg, RewardKind::Dense, env_seed)?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (mut steps, mut reached, mut dist_sum) = (0usize, 0usize, 0f64);
        for _ in 0..episodes {
            env.reset()?;
            loop {
                let a = [0; 3].map(|_| rng.random_range(-1f32..=1.0));
                let s = env.step(&a)?;
                if !s.reached {
                    dist_sum += f64::from(s.distance);
                }
                if s.reached || s.timed_out {
                    reached += usize::from(s.reached);
                    break;
                }
            }
            steps += env.steps();
        }
        let n = episodes as f64;
        // Dense return per unit scale: -(sum of distances)/episode; +10 per reach.
        let per_scale = dist_sum / n;
        let target = 430.0;
        let scale = (target + 10.0 * reached as f64 / n) / per_scale;
        println!(
            "radius {r:.3}: mean steps {:.1}, reached {:.1}%, mean sparse return {:.2}, sum of distances/episode {:.1} -> dense_scale for -{target}: {scale:.3}",
            steps as f64 / n,
            100.0 * reached as f64 / n,
            10.0 * reached as f64 / n,
            per_scale
        );
    }
    Ok(())
}
