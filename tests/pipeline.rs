//! The whole pipeline on the smoke config through the real binary (collect -> train-sfa ->
//! train-agent), and resume: an interrupted run continued with --resume ends exactly where an
//! uninterrupted one does.

use sfa_icac::agent::AgentKind;
use sfa_icac::config::Config;
use sfa_icac::log::{EpisodeRecord, LogFile, StepRecord};
use sfa_icac::pipeline::train_agent::{train_agent, TrainAgentOptions};
use sfa_icac::task::RewardKind;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

mod common;
use common::{bin, run_ok, smoke_path};

/// Training episodes, steps and the test episodes after training (`/greedy_episode`).
fn all_episodes(path: &Path) -> (Vec<EpisodeRecord>, Vec<StepRecord>, Vec<EpisodeRecord>) {
    let f = LogFile::open(path).unwrap();
    let (mut eps, mut steps, mut greedy) = (Vec::new(), Vec::new(), Vec::new());
    f.for_each_message(|topic, _, data| {
        match topic {
            "/episode" => eps.push(serde_json::from_slice(data).unwrap()),
            "/step" => steps.push(serde_json::from_slice(data).unwrap()),
            "/greedy_episode" => greedy.push(serde_json::from_slice(data).unwrap()),
            _ => {}
        }
        Ok(())
    })
    .unwrap();
    (eps, steps, greedy)
}

/// One temp dir with smoke frames and an SFA model, shared by the tests of this file.
fn smoke_model(dir: &Path) -> PathBuf {
    let frames = dir.join("frames.mcap");
    let model = dir.join("sfa.model");
    let cfg = smoke_path();
    run_ok(
        bin()
            .args(["collect", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&frames),
    );
    let out = run_ok(
        bin()
            .args(["train-sfa", "--config"])
            .arg(&cfg)
            .arg("--frames")
            .arg(&frames)
            .arg("--out")
            .arg(&model),
    );
    assert!(out.contains("Delta train"), "{out}");
    assert!(dir.join("sfa_report.json").exists());
    model
}

#[test]
fn pipeline_runs_end_to_end_and_resume_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let model = smoke_model(dir.path());
    let cfg_path = smoke_path();
    // Every agent through the binary.
    for agent in ["icac", "cacla", "random"] {
        let out = dir.path().join(format!("{agent}.mcap"));
        let stdout = run_ok(
            bin()
                .args([
                    "train-agent",
                    "--agent",
                    agent,
                    "--reward",
                    "sparse",
                    "--config",
                ])
                .arg(&cfg_path)
                .arg("--sfa")
                .arg(&model)
                .arg("--out")
                .arg(&out),
        );
        assert!(stdout.contains("6 episodes"), "{stdout}");
        let rec = LogFile::open(&out).unwrap().record().unwrap();
        let meta = rec.agent().unwrap();
        assert_eq!(meta.agent.as_str(), agent);
        assert_eq!(meta.reward, sfa_icac::task::RewardKind::Sparse);
        assert!(rec.complete);
        let (eps, steps, greedy) = all_episodes(&out);
        assert_eq!(eps.len(), 6);
        // test episodes are not training steps: /step holds the training episodes only
        assert_eq!(steps.len() as u64, eps.iter().map(|e| e.steps).sum::<u64>());
        // smoke: 2 test episodes of at most 100 steps, summarised in the metadata and stdout
        assert_eq!(greedy.len(), 2, "{agent}");
        let k: Vec<u64> = greedy.iter().map(|e| e.episode).collect();
        assert_eq!(k, [0, 1]);
        for e in &greedy {
            assert!(e.steps >= 1 && e.steps <= 100 && (e.reached || e.steps == 100));
        }
        let mean = greedy.iter().map(|e| e.steps as f64).sum::<f64>() / 2.0;
        assert_eq!(meta.greedy_episodes, 2);
        assert_eq!(meta.greedy_mean_steps, Some(mean));
        // Every agent logs frames here (smoke: every 3rd episode), so each names the adapter
        // that rendered them: the backend changes the frames.
        let adapter = meta.adapter.as_deref().unwrap_or("none");
        assert!(adapter.contains("(Vulkan backend"), "{agent}: {adapter}");
        assert!(stdout.contains("2 test episodes without noise"), "{stdout}");
        assert!(!sfa_icac::pipeline::train_agent::checkpoint_path(&out).exists());
    }

    // Resume: uninterrupted vs interrupted-then-resumed, library level.
    let cfg = Config::load(Some(&cfg_path)).unwrap();
    let opts = |out: PathBuf, resume: bool| TrainAgentOptions {
        agent: AgentKind::Icac,
        reward: RewardKind::Dense,
        sfa_model: Some(model.clone()),
        observation: Default::default(),
        out,
        resume,
        command: "test".into(),
    };
    let a = dir.path().join("a.mcap");
    train_agent(
        &cfg,
        &opts(a.clone(), false),
        &AtomicBool::new(false),
        &indicatif::ProgressBar::hidden(),
    )
    .unwrap();
    let b = dir.path().join("b.mcap");
    let stop = Arc::new(AtomicBool::new(false));
    let pb = indicatif::ProgressBar::hidden();
    let watcher = {
        let (stop, pb) = (stop.clone(), pb.clone());
        std::thread::spawn(move || {
            while pb.position() < 3 && !pb.is_finished() {
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            stop.store(true, Ordering::SeqCst);
        })
    };
    let first = train_agent(&cfg, &opts(b.clone(), false), &stop, &pb).unwrap();
    watcher.join().unwrap();
    assert!(
        !first.complete && first.episodes >= 3 && first.episodes < 6,
        "{first:?}"
    );
    assert!(!LogFile::open(&b).unwrap().record().unwrap().complete);
    let resumed = train_agent(
        &cfg,
        &opts(b.clone(), true),
        &AtomicBool::new(false),
        &indicatif::ProgressBar::hidden(),
    )
    .unwrap();
    assert!(resumed.complete);
    let (ea, sa, ga) = all_episodes(&a);
    let (eb, sb, gb) = all_episodes(&b);
    let strip = |v: Vec<EpisodeRecord>| {
        v.into_iter()
            .map(|mut e| {
                e.wall_time = 0.0;
                e
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(ea), strip(eb), "episode records differ after resume");
    assert_eq!(sa, sb, "step records differ after resume");
    assert_eq!(ga.len(), 2);
    assert_eq!(strip(ga), strip(gb), "test episodes differ after resume");
}

#[test]
fn sfa_model_of_the_wrong_size_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let model = smoke_model(dir.path());
    // A config whose network has 8 outputs cannot use a 16-output model.
    let cfg = dir.path().join("eight.toml");
    let mut text = std::fs::read_to_string(smoke_path()).unwrap();
    text.push_str(
        "\n[[sfa.layers]]\nfield = 8\nstride = 4\nreduce_dim = 32\nout_dim = 32\nshare_weights = true\n\
         [[sfa.layers]]\nfield = 6\nstride = 3\nreduce_dim = 32\nout_dim = 32\nshare_weights = true\n\
         [[sfa.layers]]\nfield = 4\nstride = 1\nreduce_dim = 32\nout_dim = 8\nshare_weights = true\n",
    );
    std::fs::write(&cfg, text).unwrap();
    let out = dir.path().join("x.mcap");
    let o = bin()
        .args([
            "train-agent",
            "--agent",
            "icac",
            "--reward",
            "dense",
            "--config",
        ])
        .arg(&cfg)
        .arg("--sfa")
        .arg(&model)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("gives 16 features but the agent expects 8"),
        "{e}"
    );
    assert!(!out.exists());
}

#[test]
fn unknown_agent_and_reward_names_are_rejected() {
    for (agent, reward, word) in [("icak", "dense", "icak"), ("icac", "sparce", "sparce")] {
        let o = bin()
            .args(["train-agent", "--agent", agent, "--reward", reward])
            .output()
            .unwrap();
        assert!(!o.status.success());
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(word) && e.contains("expected"), "{e}");
    }
}

#[test]
fn a_random_run_without_its_backend_logs_no_frames_and_says_why() {
    // The random agent needs no frames: without the configured backend it still runs, logs
    // no frames and records no adapter, and the console says why there are none.
    let dir = tempfile::tempdir().unwrap();
    let random_run = |out: &Path| {
        let mut c = bin();
        c.args(["train-agent", "--agent", "random", "--reward", "dense"])
            .arg("--config")
            .arg(smoke_path())
            .arg("--out")
            .arg(out);
        c
    };
    let out = dir.path().join("random.mcap");
    let o = random_run(&out)
        .env("VK_ICD_FILENAMES", dir.path().join("none.json"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("no frames will be logged: no wgpu adapter for render.backend = \"vulkan\""),
        "{err}"
    );
    let f = LogFile::open(&out).unwrap();
    assert_eq!(f.message_count(sfa_icac::log::TOPIC_IMAGE), 0);
    assert_eq!(f.record().unwrap().agent().unwrap().adapter, None);
    // With the backend, the same run logs its frames (smoke: every 3rd of 6 episodes).
    let with = dir.path().join("with.mcap");
    run_ok(&mut random_run(&with));
    let frames = LogFile::open(&with)
        .unwrap()
        .message_count(sfa_icac::log::TOPIC_IMAGE);
    assert!(frames > 0);
}
