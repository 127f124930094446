//! A diverging network stops the run with a message naming the episode and the network, and the
//! log up to there stays readable.

use std::path::Path;
use std::process::Command;

#[test]
fn diverging_critic_stops_the_run_with_a_readable_log() {
    let dir = tempfile::tempdir().unwrap();
    let smoke = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/smoke.toml");
    let mut text = std::fs::read_to_string(&smoke).unwrap();
    // An absurd critic learning rate makes the critic's weights overflow within a few steps.
    text = text.replace("[agent.cacla]\n", "[agent.cacla]\nlr_critic = 1e30\n");
    let cfg = dir.path().join("diverge.toml");
    std::fs::write(&cfg, text).unwrap();
    let out = dir.path().join("nan.mcap");
    let o = Command::new(env!("CARGO_BIN_EXE_sfa-icac"))
        .args(["train-agent", "--agent", "random", "--reward", "dense"])
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    // The random agent has no networks: it must finish. Now CACLA, which needs an SFA model:
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let frames = dir.path().join("f.mcap");
    let model = dir.path().join("sfa.model");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_sfa-icac"))
            .args(args)
            .arg("--config")
            .arg(&cfg)
            .output()
            .unwrap()
    };
    assert!(run(&["collect", "--out", frames.to_str().unwrap()])
        .status
        .success());
    assert!(run(&[
        "train-sfa",
        "--frames",
        frames.to_str().unwrap(),
        "--out",
        model.to_str().unwrap()
    ])
    .status
    .success());
    let o = run(&[
        "train-agent",
        "--agent",
        "cacla",
        "--reward",
        "dense",
        "--sfa",
        model.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("episode") && e.contains("critic"), "{e}");
    let f = sfa_icac::log::LogFile::open(&out).expect("the log stays readable");
    let rec = f.record().unwrap();
    assert!(!rec.complete);
    let error = rec.agent().unwrap().error.clone().unwrap_or_default();
    assert!(error.contains("critic"), "{error:?}");
}
