//! pipeline::reproduce::plan: the steps of `reproduce` as shell lines (`sfa-icac plan`), each
//! runnable as it is elsewhere (GNU parallel, Slurm), with outputs exactly what `reproduce` makes.

use super::layout::{agent_runs, group_runs, heldout_config, Layout, RunGroup};
use crate::config::Config;
use std::path::Path;

/// Quotes a word for a POSIX shell when it needs it.
pub fn shell_quote(s: &str) -> String {
    let safe = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c));
    if safe {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

fn join_words(words: &[String]) -> String {
    words
        .iter()
        .map(|w| shell_quote(w))
        .collect::<Vec<_>>()
        .join(" ")
}

fn path_str(p: &Path) -> String {
    p.display().to_string()
}

/// The arguments (after the binary) of one group's `train-agent` command: its runs in
/// lock-step, each logging to `OUT/agents/AGENT_REWARD_sSEED.mcap`. It always passes
/// `--resume`: run again (a requeued cluster task, a rerun of the same line), it continues each
/// run from its checkpoint, leaves a complete log as it is, and starts the others.
pub fn train_agent_args(config: Option<&Path>, layout: &Layout, group: &RunGroup) -> Vec<String> {
    let mut a = vec!["train-agent".to_string()];
    if let Some(c) = config {
        a.extend(["--config".into(), path_str(c)]);
    }
    let list = |v: Vec<String>| v.join(",");
    a.extend([
        "--agent".into(),
        list(group.agents.iter().map(|x| x.to_string()).collect()),
        "--reward".into(),
        list(group.rewards.iter().map(|x| x.to_string()).collect()),
        "--seeds".into(),
        crate::seed::format_seed_list(&group.seeds),
        "--sfa".into(),
        path_str(&layout.model()),
        "--out-dir".into(),
        path_str(&layout.agents()),
        "--resume".into(),
    ]);
    a
}

/// One shell command per step, in order: collect, collect held-out, train-sfa, one `train-agent`
/// per group of at most `per_process` runs ([`group_runs`]), eval. `exe` is the binary; `config`
/// the config file (`None`: the built-in default).
/// `overrides` are the `--set KEY=VALUE` arguments, repeated on every line that reads the
/// config. Each line passes `--seed` explicitly, so the lines are exactly what `reproduce` runs.
pub fn plan(
    cfg: &Config,
    config: Option<&Path>,
    overrides: &[String],
    out: &Path,
    exe: &str,
    per_process: usize,
) -> Vec<String> {
    let layout = Layout::new(out);
    let exe = exe.to_string();
    let sets: Vec<String> = overrides
        .iter()
        .flat_map(|o| ["--set".to_string(), o.clone()])
        .collect();
    let mut conf: Vec<String> = config
        .map(|c| vec!["--config".to_string(), path_str(c)])
        .unwrap_or_default();
    conf.extend(sets.iter().cloned());
    let with = |words: Vec<String>| {
        let mut w = vec![exe.clone()];
        w.extend(words);
        join_words(&w)
    };
    let mut lines = Vec::new();
    for (c, path) in [
        (cfg.clone(), layout.frames()),
        (heldout_config(cfg), layout.heldout()),
    ] {
        let mut w = vec!["collect".to_string()];
        w.extend(conf.iter().cloned());
        w.extend([
            "--seed".into(),
            c.seed.to_string(),
            "--steps".into(),
            c.collect.steps.to_string(),
            "--out".into(),
            path_str(&path),
        ]);
        lines.push(with(w));
    }
    let mut w = vec!["train-sfa".to_string()];
    w.extend(conf.iter().cloned());
    w.extend([
        "--seed".into(),
        cfg.seed.to_string(),
        "--frames".into(),
        path_str(&layout.frames()),
        "--heldout".into(),
        path_str(&layout.heldout()),
        "--out".into(),
        path_str(&layout.model()),
    ]);
    lines.push(with(w));
    for group in group_runs(&agent_runs(cfg), per_process) {
        let mut w = train_agent_args(config, &layout, &group);
        w.extend(sets.iter().cloned());
        lines.push(with(w));
    }
    lines.push(with(vec![
        "eval".into(),
        "--runs".into(),
        path_str(&layout.agents()),
        "--out".into(),
        path_str(&layout.report()),
    ]));
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::reproduce::heldout_seed;

    #[test]
    fn plan_has_one_line_per_step_and_group() {
        let cfg = Config::default();
        let lines = plan(&cfg, None, &[], Path::new("runs x"), "sfa-icac", 1);
        assert_eq!(lines.len(), 3 + 60 + 1);
        assert!(lines[3].contains("'runs x/sfa.model'"), "{}", lines[3]);
        assert!(lines[1].contains(&format!("--seed {}", heldout_seed(0))));
        assert!(
            lines[3].contains("--agent cacla --reward dense --seeds 0 ")
                && lines[3].ends_with("--out-dir 'runs x/agents' --resume"),
            "{}",
            lines[3]
        );
        let lines = plan(&cfg, None, &[], Path::new("runs"), "sfa-icac", 32);
        assert_eq!(lines.len(), 3 + 3 + 1);
        for (l, runs) in lines[3..6].iter().zip([
            "--agent cacla,icac --reward dense --seeds 0-9 ",
            "--agent cacla,icac --reward sparse --seeds 0-9 ",
            "--agent random --reward dense,sparse --seeds 0-9 ",
        ]) {
            assert!(l.contains(runs), "{l}");
        }
        // --set overrides travel with every line that reads the config (all but eval)
        let sets = ["agent.cacla.sigma=0.5".to_string()];
        let lines = plan(&cfg, None, &sets, Path::new("runs"), "sfa-icac", 32);
        let (last, steps) = lines.split_last().unwrap();
        for l in steps {
            assert!(l.contains("--set agent.cacla.sigma=0.5"), "{l}");
        }
        assert!(
            last.starts_with("sfa-icac eval") && !last.contains("--set"),
            "{last}"
        );
    }

    #[test]
    fn quoting() {
        assert_eq!(shell_quote("a/b.mcap"), "a/b.mcap");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
    }
}
