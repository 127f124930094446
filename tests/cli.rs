//! The real binary: bad input gives a clear message, a non-zero exit, and no file under the
//! output name; `render` writes a PNG; Ctrl-C during `collect` leaves a closed, readable file.

use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::bin;

fn smoke() -> String {
    common::smoke_path().display().to_string()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_no_outputs(dir: &Path) {
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(left.is_empty(), "files left behind: {left:?}");
}

#[test]
fn unknown_config_key_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    std::fs::write(&cfg, "[collect]\nstep = 10\n").unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let o = bin()
        .args(["collect", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(out.join("f.mcap"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("bad.toml") && e.contains("step"), "{e}");
    assert_no_outputs(&out);
}

#[test]
fn zero_steps_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let o = bin()
        .args(["collect", "--config", &smoke(), "--steps", "0", "--out"])
        .arg(dir.path().join("f.mcap"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("steps = 0") && e.contains("expected"), "{e}");
    assert_no_outputs(dir.path());
}

#[test]
fn unwritable_out_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    // A path below a regular file can never be created.
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, "x").unwrap();
    let target = blocker.join("f.mcap");
    let o = bin()
        .args(["collect", "--config", &smoke(), "--steps", "10", "--out"])
        .arg(&target)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("cannot create") && e.contains("f.mcap"), "{e}");
    assert!(!target.exists());
}

#[test]
fn joints_outside_the_box_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("arm.png");
    let o = bin()
        .args(["render", "--joints", "0,2.0,0", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("joint 1 = 2") && e.contains("[-1.5708, 1.5708]"),
        "{e}"
    );
    assert_no_outputs(dir.path());
}

#[test]
fn render_writes_png_and_upscaled_copy() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("arm.png");
    let o = bin()
        .args(["render", "--joints", "0.3,-0.5,1.0", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let decode = |p: &Path| {
        let d = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()));
        let r = d.read_info().unwrap();
        (r.info().width, r.info().height, r.info().color_type)
    };
    assert_eq!(decode(&png), (64, 64, png::ColorType::Grayscale));
    assert_eq!(
        decode(&dir.path().join("arm_x8.png")),
        (512, 512, png::ColorType::Grayscale)
    );
}

#[test]
fn ctrl_c_during_collect_leaves_a_closed_file_marked_incomplete() {
    interrupted_collect("-INT");
}

#[test]
fn sigterm_during_collect_closes_the_file_like_ctrl_c() {
    // What a cluster's time limit or `kill` sends.
    interrupted_collect("-TERM");
}

fn interrupted_collect(signal: &str) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.mcap");
    let mut child = bin()
        .args([
            "collect",
            "--config",
            &smoke(),
            "--steps",
            "2000000",
            "--out",
        ])
        .arg(&path)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the run has written something, then interrupt it.
    let tmp = dir.path().join(".f.mcap.partial");
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&tmp).map(|m| m.len()).unwrap_or(0) < 200_000 {
        assert!(t0.elapsed().as_secs() < 120, "collect wrote nothing");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let ok = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "an interrupted collect must not report success"
    );
    let f = sfa_icac::log::LogFile::open(&path).expect("closed, complete MCAP with summary");
    let meta = f.metadata().unwrap();
    assert_eq!(meta["complete"], "false");
    let frames: usize = meta["frames"].parse().unwrap();
    assert!(frames > 0 && frames < 2_000_000);
    assert_eq!(f.message_count("/camera/image") as usize, frames);
    assert!(!tmp.exists());
}

#[test]
fn joints_observation_runs_without_a_model_and_eval_leaves_it_out() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("cacla_dense_s0.mcap");
    let o = bin()
        .args([
            "train-agent",
            "--config",
            &smoke(),
            "--agent",
            "cacla",
            "--reward",
            "dense",
            "--observation",
            "joints",
            "--sfa",
            "/no/such/model",
            "--out",
        ])
        .arg(&log)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let meta = sfa_icac::log::LogFile::open(&log)
        .unwrap()
        .metadata()
        .unwrap();
    assert_eq!(meta["observation"], "joints+goal");
    assert_eq!(meta["complete"], "true");
    let e = bin()
        .args(["eval", "--runs"])
        .arg(dir.path())
        .arg("--out")
        .arg(dir.path().join("report"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&e.stdout).into_owned() + &stderr(&e);
    assert!(
        text.contains("left out") && text.contains("true joint angles"),
        "{text}"
    );
}

#[test]
fn set_overrides_a_config_value_and_the_log_records_it() {
    let dir = tempfile::tempdir().unwrap();
    let run = |set: &str, log: &Path| {
        bin()
            .args(["train-agent", "--config", &smoke(), "--agent", "cacla"])
            .args([
                "--reward",
                "sparse",
                "--observation",
                "joints",
                "--episodes",
                "1",
            ])
            .args(["--set", set, "--out"])
            .arg(log)
            .output()
            .unwrap()
    };
    let log = dir.path().join("cacla_sparse_s0.mcap");
    let o = run("agent.cacla.sigma=0.25", &log);
    assert!(o.status.success(), "{}", stderr(&o));
    let meta = sfa_icac::log::LogFile::open(&log)
        .unwrap()
        .metadata()
        .unwrap();
    let cfg = sfa_icac::config::Config::from_toml(&meta["config"], "log").unwrap();
    assert_eq!(cfg.agent.cacla.sigma, 0.25);
    // the smoke file's own values stay
    assert_eq!(cfg.agent.greedy_episodes, 2);

    let bad_dir = dir.path().join("bad");
    std::fs::create_dir(&bad_dir).unwrap();
    let o = run("agent.cacla.sigmaa=0.25", &bad_dir.join("x.mcap"));
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("--set agent.cacla.sigmaa=0.25") && e.contains("unknown field"),
        "{e}"
    );
    assert_no_outputs(&bad_dir);
}
