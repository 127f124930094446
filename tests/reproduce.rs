//! `reproduce` and `plan` on the smoke config through the real binary: the whole pipeline end to
//! end, a second run that skips everything, a changed [agent] that reruns only the agent runs,
//! and the plan's train-agent lines run with GNU parallel, then eval.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::SystemTime;

mod common;
use common::{bin, run_ok, smoke_path};

fn reproduce(config: &Path, out: &Path) -> String {
    run_ok(
        bin()
            .args(["reproduce", "--jobs", "2", "--config"])
            .arg(config)
            .arg("--out")
            .arg(out),
    )
}

/// The stages `reproduce` reports, in order.
const STAGES: [&str; 5] = [
    "collect",
    "collect-heldout",
    "train-sfa",
    "train-agent",
    "eval",
];

const RUNS: usize = 6; // 3 agents x 2 rewards x 1 seed in configs/smoke.toml

fn mtimes(out: &Path) -> BTreeMap<PathBuf, SystemTime> {
    let mut m = BTreeMap::new();
    let mut files = vec![
        out.join("frames.mcap"),
        out.join("frames_heldout.mcap"),
        out.join("sfa.model"),
        out.join("sfa_report.json"),
        out.join("report/table1.md"),
    ];
    for e in std::fs::read_dir(out.join("agents")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "mcap") {
            files.push(p);
        }
    }
    for f in files {
        let t = std::fs::metadata(&f)
            .unwrap_or_else(|e| panic!("{}: {e}", f.display()))
            .modified()
            .unwrap();
        m.insert(f, t);
    }
    m
}

fn line_of<'a>(out: &'a str, stage: &str) -> &'a str {
    // The stage's last line is its summary (train-agent says first what it runs and why).
    out.lines()
        .rev()
        .find(|l| l.starts_with(&format!("{stage}: ")))
        .unwrap_or_else(|| panic!("no `{stage}:` line in:\n{out}"))
}

#[test]
fn reproduce_runs_skips_and_reruns_what_a_change_affects() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("runs");

    // 1. End to end.
    let first = reproduce(&smoke_path(), &out);
    for stage in STAGES {
        assert!(
            line_of(&first, stage).contains("ran"),
            "{stage} should have run:\n{first}"
        );
    }
    assert!(out.join("report/index.html").exists());
    assert!(out.join("report/table1.md").exists());
    assert!(first.contains("| "), "no Table 1 in:\n{first}");
    let agents: Vec<_> = std::fs::read_dir(out.join("agents"))
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            p.extension().is_some_and(|x| x == "mcap").then_some(p)
        })
        .collect();
    assert_eq!(agents.len(), RUNS, "{agents:?}");
    assert!(out.join("agents/icac_sparse_s0.mcap").exists());

    // 2. Again: nothing to do, nothing touched.
    let before = mtimes(&out);
    let second = reproduce(&smoke_path(), &out);
    assert!(
        second.contains("every stage was skipped"),
        "second run did work:\n{second}"
    );
    for stage in STAGES {
        assert!(line_of(&second, stage).contains("skipped"), "{second}");
    }
    assert_eq!(before, mtimes(&out), "a skipped run modified outputs");

    // 3. A different [agent] episodes: only the agent runs and eval rerun.
    let changed = dir.path().join("changed.toml");
    let text = std::fs::read_to_string(smoke_path())
        .unwrap()
        .replace("episodes = 6", "episodes = 4");
    assert!(text.contains("episodes = 4"));
    std::fs::write(&changed, text).unwrap();
    let third = reproduce(&changed, &out);
    for stage in ["collect", "collect-heldout", "train-sfa"] {
        assert!(line_of(&third, stage).contains("skipped"), "{third}");
    }
    assert!(
        line_of(&third, "train-agent").contains(&format!("ran {RUNS} of {RUNS}")),
        "{third}"
    );
    assert!(line_of(&third, "eval").contains("ran"), "{third}");
    let after = mtimes(&out);
    for f in ["frames.mcap", "frames_heldout.mcap", "sfa.model"] {
        let p = out.join(f);
        assert_eq!(before[&p], after[&p], "{f} was remade");
    }
    let log = out.join("agents/cacla_dense_s0.mcap");
    assert_ne!(before[&log], after[&log], "the agent run was not remade");

    // 4. A damaged chunk under a complete record: not up to date, remade (the record alone is
    //    never enough), and nothing else reruns but eval.
    let damaged = out.join("agents/icac_sparse_s0.mcap");
    let mut bytes = std::fs::read(&damaged).unwrap();
    let summary = mcap::read::Summary::read(&bytes).unwrap().unwrap();
    let chunk = &summary.chunk_indexes[summary.chunk_indexes.len() / 2];
    let mid = (chunk.chunk_start_offset + chunk.chunk_length / 2) as usize;
    for b in &mut bytes[mid..mid + 8] {
        *b ^= 0x5a;
    }
    std::fs::write(&damaged, &bytes).unwrap();
    let fourth = reproduce(&changed, &out);
    let line = line_of(&fourth, "train-agent");
    assert!(line.contains(&format!("ran 1 of {RUNS}")), "{fourth}");
    assert!(fourth.contains("does not read completely"), "{fourth}");
    assert!(
        sfa_icac::log::LogFile::open(&damaged)
            .unwrap()
            .read_all_counting(sfa_icac::log::TOPIC_EPISODE)
            .is_ok(),
        "the remade log reads completely"
    );
}

#[test]
fn plan_lines_run_with_gnu_parallel_then_eval() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("runs");
    let text = run_ok(
        bin()
            .args(["plan", "--runs-per-process", "3", "--config"])
            .arg(smoke_path())
            .arg("--out")
            .arg(&out),
    );
    let lines: Vec<&str> = text.lines().collect();
    // Processes of at most three runs in lock-step (--runs-per-process 3): each reward's
    // learners, and the random runs, so that GNU parallel has lines to run side by side.
    let groups = 3;
    assert_eq!(lines.len(), 3 + groups + 1, "{text}");
    assert!(lines[0].contains(" collect "), "{text}");
    assert!(lines[1].contains("frames_heldout.mcap"), "{text}");
    assert!(lines[2].contains(" train-sfa "), "{text}");
    assert!(lines[3 + groups].contains(" eval "), "{text}");
    let agent_lines: Vec<&str> = lines
        .iter()
        .copied()
        .filter(|l| l.contains(" train-agent "))
        .collect();
    assert_eq!(agent_lines.len(), groups);
    for (l, runs) in agent_lines.iter().zip([
        "--agent cacla,icac --reward dense --seeds 0 ",
        "--agent cacla,icac --reward sparse --seeds 0 ",
        "--agent random --reward dense,sparse --seeds 0 ",
    ]) {
        assert!(l.contains(runs) && l.ends_with(" --resume"), "{l}");
    }

    let sh = |line: &str| run_ok(Command::new("sh").arg("-c").arg(line));
    for l in &lines[..3] {
        sh(l);
    }
    let have_parallel = Command::new("parallel")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if have_parallel {
        let jobs = dir.path().join("agents.txt");
        std::fs::write(&jobs, agent_lines.join("\n") + "\n").unwrap();
        sh(&format!(
            "parallel --will-cite --halt now,fail=1 -j 2 < '{}'",
            jobs.display()
        ));
    } else {
        eprintln!("GNU parallel not installed (scripts/setup.sh installs it): running the lines one by one");
        for l in &agent_lines {
            sh(l);
        }
    }
    let eval = sh(lines[3 + groups]);
    assert!(eval.contains(&format!("{RUNS} runs used")), "{eval}");
    assert!(out.join("report/table1.md").exists());

    // What plan made is what reproduce would have made: nothing left to do but eval's stamp.
    let again = reproduce(&smoke_path(), &out);
    for stage in ["collect", "collect-heldout", "train-sfa", "train-agent"] {
        assert!(line_of(&again, stage).contains("skipped"), "{again}");
    }
}

#[test]
fn quick_toml_is_a_smaller_paper_experiment() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let c = sfa_icac::config::Config::load(Some(&p)).unwrap_or_else(|e| panic!("{e}"));
    let paper = sfa_icac::config::Config::default();
    // The paper's frames and SFA model (so a later paper-size reproduce reuses them), fewer
    // episodes and seeds.
    assert_eq!(c.collect, paper.collect);
    assert_eq!(c.sfa, paper.sfa);
    assert!(c.agent.episodes < paper.agent.episodes);
    assert!(c.reproduce.seeds < paper.reproduce.seeds);
    assert_eq!(c.reproduce.agents, paper.reproduce.agents);
    assert_eq!(c.reproduce.rewards, paper.reproduce.rewards);
    assert_eq!(sfa_icac::pipeline::reproduce::agent_runs(&c).len(), 18);
}

#[test]
fn plan_without_config_is_the_built_in_quick_experiment() {
    let text = run_ok(bin().args(["plan", "--out", "runs/q"]));
    let quick = sfa_icac::config::Config::load(Some(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml"),
    ))
    .unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let agents =
        quick.reproduce.seeds * quick.reproduce.agents.len() * quick.reproduce.rewards.len();
    // The learners in one process of the default size, the random runs in another.
    assert!(agents <= sfa_icac::pipeline::reproduce::DEFAULT_RUNS_PER_PROCESS);
    assert_eq!(lines.len(), 3 + 2 + 1, "{text}");
    assert!(
        lines[0].contains(&format!("--steps {}", quick.collect.steps)),
        "{text}"
    );
    assert!(lines[3].contains("--config configs/quick.toml"), "{text}");
}
