//! The task is calibrated against the paper's Random column of Table 1 (mean ~198-201 steps,
//! ~98% of sparse episodes reached; docs/RESULTS.md "Task calibration" has the 1,000-episode figures).
//! This checks the default config on 1,000 random episodes, with bounds of about +-20%: the
//! heavy tail of time-outs (6-9% of episodes run the full 1,000 steps) makes the mean of 1,000
//! episodes vary between seeds (measured 188, 198, 198, 202 and 223 steps).

use rand::{Rng, SeedableRng};
use sfa_icac::config::Config;
use sfa_icac::env::ReachEnv;
use sfa_icac::task::RewardKind;

#[test]
fn random_baseline_matches_the_papers_random_column() {
    let cfg = Config::default();
    let mut env = ReachEnv::new(&cfg, RewardKind::Dense, 123).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let n = 1000;
    let (mut steps, mut reached, mut ret) = (0usize, 0usize, 0f64);
    for _ in 0..n {
        env.reset().unwrap();
        loop {
            let a = [0; 3].map(|_| rng.random_range(-1f32..=1.0));
            let s = env.step(&a).unwrap();
            ret += f64::from(s.reward);
            if s.reached || s.timed_out {
                reached += usize::from(s.reached);
                break;
            }
        }
        steps += env.steps();
    }
    let mean_steps = steps as f64 / n as f64;
    let reach = reached as f64 / n as f64;
    let dense = ret / n as f64;
    eprintln!(
        "random: mean steps {mean_steps:.1}, reached {:.1}%, dense return {dense:.1}",
        100.0 * reach
    );
    assert!(
        (160.0..=240.0).contains(&mean_steps),
        "mean steps {mean_steps}"
    );
    assert!(reach >= 0.88, "reach rate {reach}");
    assert!((-520.0..=-340.0).contains(&dense), "dense return {dense}");
}
