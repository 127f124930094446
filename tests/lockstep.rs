//! Lock-step groups (`train-agent` with several runs): a group of mixed runs (agents, rewards,
//! observations, seeds, configs, so episodes of different lengths and runs that end at
//! different ticks) writes logs record-identical to the same runs made one at a time; a group
//! killed with SIGKILL and resumed with `--resume` ends with the logs of an uninterrupted group.

use rand::{Rng, SeedableRng};
use sfa_icac::agent::{AgentKind, Observation};
use sfa_icac::config::Config;
use sfa_icac::log::LogFile;
use sfa_icac::pipeline::train_agent::{train_agent, train_agents, RunSpec, TrainAgentOptions};
use sfa_icac::task::RewardKind;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::OnceLock;

mod common;
use common::{bin, files, run_ok, smoke_path};

/// Smoke frames and an SFA model, made once for the tests of this file.
fn model() -> &'static Path {
    static MODEL: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &MODEL
        .get_or_init(|| {
            let dir = tempfile::tempdir().unwrap();
            let frames = dir.path().join("frames.mcap");
            let model = dir.path().join("sfa.model");
            run_ok(
                bin()
                    .args(["collect", "--config"])
                    .arg(smoke_path())
                    .arg("--out")
                    .arg(&frames),
            );
            run_ok(
                bin()
                    .args(["train-sfa", "--config"])
                    .arg(smoke_path())
                    .arg("--frames")
                    .arg(&frames)
                    .arg("--out")
                    .arg(&model),
            );
            (dir, model)
        })
        .1
}

/// Every message of a complete log ([`common::records`]) and its run record less the command
/// line.
fn records(path: &Path) -> (Vec<(String, u64, String)>, String) {
    let mut rec = LogFile::open(path).unwrap().record().unwrap();
    rec.provenance.command.clear();
    (common::records(path), serde_json::to_string(&rec).unwrap())
}

fn spec(
    cfg: &Config,
    agent: AgentKind,
    reward: RewardKind,
    observation: Observation,
    seed: u64,
    dir: &Path,
) -> RunSpec {
    let mut cfg = cfg.clone();
    cfg.seed = seed;
    cfg.validate("test").unwrap();
    RunSpec {
        opts: TrainAgentOptions {
            agent,
            reward,
            sfa_model: (agent != AgentKind::Random && observation == Observation::Sfa)
                .then(|| model().to_path_buf()),
            observation,
            out: dir.join(format!("{agent}_{reward}_{observation:?}_s{seed}.mcap")),
            resume: false,
            command: "test".into(),
        },
        cfg,
    }
}

#[test]
fn a_group_of_mixed_runs_writes_what_each_run_writes_alone() {
    let dir = tempfile::tempdir().unwrap();
    let (grouped, alone) = (dir.path().join("group"), dir.path().join("alone"));
    let base = Config::load(Some(&smoke_path())).unwrap();
    // Episodes of different lengths and runs that leave the group at different ticks: another
    // time limit, fewer episodes, frames logged on other episodes.
    let mut short = base.clone();
    short.task.max_steps = 30;
    short.agent.log_frames_every = 2;
    let mut few = base.clone();
    few.agent.episodes = 3;
    few.agent.greedy_episodes = 1;
    let runs = |d: &Path| {
        use AgentKind::*;
        use Observation::*;
        use RewardKind::*;
        vec![
            spec(&base, Icac, Sparse, Sfa, 0, d),
            spec(&short, Cacla, Dense, Sfa, 1, d),
            spec(&base, Random, Sparse, Sfa, 2, d),
            spec(&few, Icac, Dense, Sfa, 3, d),
            spec(&base, Cacla, Sparse, Joints, 4, d),
            spec(&short, Icac, Sparse, Sfa, 5, d),
        ]
    };
    let group = runs(&grouped);
    let outcomes = train_agents(
        &group,
        &AtomicBool::new(false),
        &indicatif::ProgressBar::hidden(),
    )
    .unwrap();
    let (outcomes, costs) = (outcomes.outcomes, outcomes.costs);
    let mut lengths = Vec::new();
    let mut test_steps = 0.0;
    for (r, o) in group.iter().zip(outcomes) {
        let s = o.unwrap_or_else(|e| panic!("{}: {e:#}", r.name()));
        assert!(s.complete && s.episodes == r.cfg.agent.episodes, "{s:?}");
        lengths.push(s.steps);
        test_steps += s.greedy_episodes as f64 * s.greedy_mean_steps;
    }
    // The group's clocks count every training step and every test-episode step.
    assert_eq!(costs.steps, lengths.iter().sum::<u64>());
    assert!(test_steps > 0.0);
    assert_eq!(costs.test_steps, test_steps.round() as u64);
    // The runs did not all take the same number of steps (so they ended at different ticks).
    lengths.sort();
    lengths.dedup();
    assert!(lengths.len() >= 3, "{lengths:?}");

    for r in runs(&alone) {
        train_agent(
            &r.cfg,
            &r.opts,
            &AtomicBool::new(false),
            &indicatif::ProgressBar::hidden(),
        )
        .unwrap();
    }
    let mut frames = 0;
    for r in &group {
        let name = r.opts.out.file_name().unwrap();
        let (a, ra) = records(&r.opts.out);
        let (b, rb) = records(&alone.join(name));
        frames += a.iter().filter(|m| m.0 == "/camera/image").count();
        assert_eq!(a.len(), b.len(), "{}", r.name());
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(x, y, "{}: message {k} differs", r.name());
        }
        assert_eq!(ra, rb, "{}: run records differ", r.name());
    }
    assert!(frames > 0, "no frames were logged: the test checks none");
}

/// A group of three runs of two agents, one with slow features, with checkpoints every two
/// episodes.
fn group_command(out_dir: &Path) -> std::process::Command {
    let mut c = bin();
    c.args(["train-agent", "--config"])
        .arg(smoke_path())
        .args([
            "--agent",
            "icac,random",
            "--reward",
            "dense",
            "--seeds",
            "3-4",
        ])
        .args([
            "--set",
            "agent.episodes=16",
            "--set",
            "agent.checkpoint_every=2",
        ])
        .args(["--set", "task.max_steps=60", "--sfa"])
        .arg(model())
        .arg("--out-dir")
        .arg(out_dir);
    c
}

#[test]
fn a_sigkilled_group_resumes_to_the_logs_of_an_uninterrupted_one() {
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("reference");
    let mut cmd = group_command(&reference); // (makes the model first: not timed)
    let t0 = std::time::Instant::now();
    let stdout = run_ok(&mut cmd);
    let full = t0.elapsed();
    assert!(stdout.contains("4 runs in lock-step"), "{stdout}");
    let names = files(&reference);
    assert_eq!(names.len(), 4, "{names:?}");
    let want: Vec<_> = names.iter().map(|n| records(&reference.join(n))).collect();

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2027);
    let mut resumed = 0;
    for trial in 0..4 {
        let out = dir.path().join(format!("trial{trial}"));
        let mut child = group_command(&out)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // A random moment after the first checkpoint of some run.
        let has_ckpt = || out.exists() && files(&out).iter().any(|f| f.ends_with(".ckpt"));
        while !has_ckpt() && child.try_wait().unwrap().is_none() {
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        std::thread::sleep(full.mul_f64(rng.random_range(0.0..0.5)));
        let _ = child.kill(); // SIGKILL
        child.wait().unwrap();
        resumed += usize::from(has_ckpt());
        let stdout = run_ok(group_command(&out).arg("--resume"));
        assert!(stdout.contains("4 runs in lock-step"), "{stdout}");
        assert_eq!(files(&out), names, "trial {trial}: stray or missing files");
        for (n, w) in names.iter().zip(&want) {
            assert_eq!(&records(&out.join(n)), w, "trial {trial}: {n} differs");
        }
    }
    assert!(
        resumed >= 2,
        "only {resumed} trials were killed mid-run: kill earlier"
    );
}

#[test]
fn resume_starts_a_run_without_a_checkpoint_and_leaves_a_complete_one() {
    let dir = tempfile::tempdir().unwrap();
    let cmd = |seeds: &str| {
        let mut c = bin();
        c.args(["train-agent", "--config"])
            .arg(smoke_path())
            .args(["--agent", "cacla", "--reward", "sparse", "--seeds", seeds])
            .args(["--observation", "joints", "--resume", "--out-dir"])
            .arg(dir.path());
        c
    };
    let o = cmd("0").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("starting") && err.contains("from the beginning"),
        "{err}"
    );
    let first = records(&dir.path().join("cacla_sparse_s0.mcap"));
    // Seed 0 is complete now: left as it was; seed 1 starts.
    let stdout = run_ok(&mut cmd("0-1"));
    assert!(stdout.contains("seed 0: already complete"), "{stdout}");
    assert!(stdout.contains("seed 1: 6 episodes"), "{stdout}");
    // A run shorter than the final window averages over what it has, and says so.
    assert!(
        stdout.contains("; last 6 episodes: mean return"),
        "{stdout}"
    );
    assert_eq!(records(&dir.path().join("cacla_sparse_s0.mcap")), first);
    // A complete log of another config is not "complete" for this one: it is made again.
    let o = cmd("0")
        .args(["--set", "agent.cacla.sigma=0.3"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && stdout.contains("seed 0: 6 episodes"),
        "{stdout}"
    );
    assert_ne!(records(&dir.path().join("cacla_sparse_s0.mcap")), first);
}

#[test]
fn each_run_recalls_most_of_its_frames_sfa_positions() {
    use sfa_icac::pipeline::train_agent::Group;
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = Config::load(Some(&smoke_path())).unwrap();
    cfg.agent.episodes = 100; // more ticks than the test takes
    let runs: Vec<RunSpec> = (0..2)
        .map(|seed| {
            spec(
                &cfg,
                AgentKind::Icac,
                RewardKind::Dense,
                Observation::Sfa,
                seed,
                dir.path(),
            )
        })
        .collect();
    let mut group = Group::new(&runs).unwrap();
    let stop = AtomicBool::new(false);
    for _ in 0..60 {
        group.tick(&stop).unwrap();
    }
    let c = group.costs();
    // 242 positions a frame; a moving arm changes a fraction of them from one step to the next
    // (about 60% of the positions are recalled in the paper's runs).
    assert!(c.sfa_recalled + c.sfa_computed >= 242 * 2 * 50, "{c:?}");
    assert!(c.sfa_recalled > c.sfa_computed, "{c:?}");
}
