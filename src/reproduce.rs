//! reproduce: the whole experiment of the paper in one resumable command, and the same steps as
//! shell lines (`plan`) for running them elsewhere.
//!
//! The steps, in order: collect the training frames (seed = the config's `seed`), collect the
//! held-out frames (`collect.heldout_steps` steps, seed [`heldout_seed`]), train the SFA network
//! on them, run every (agent, reward, seed) of `[reproduce]` (seeds `seed`, `seed + 1`, ...; at
//! most `jobs` child processes of this binary at a time), and evaluate. Everything goes under one
//! output folder ([`Layout`]).
//!
//! A step is skipped when its outputs exist, are complete and were made from the same values.
//! Every output records the full effective config as TOML, so a step compares only the sections
//! it depends on ([`config_difference`]): frames on `seed`, `[arm]`, `[sim]`, `[collect]` (less
//! `heldout_steps`, which only the held-out walk reads, as its `steps`) and `[render]`; the SFA
//! model on those plus `[sfa]` and the exact training frames (their config hash); an agent run on
//! its seed, `[task]`, `[agent]` and (for icac and cacla) the exact SFA model (its file hash, which
//! the log records). A stopped `reproduce` therefore picks up where it was, and a changed config
//! reruns only what it affects. An agent log that is incomplete but otherwise current continues
//! with `--resume` when its checkpoint exists.

use crate::agent::AgentKind;
use crate::config::Config;
use crate::log::LogFile;
use crate::provenance::{Output, RunRecord};
use crate::task::RewardKind;
use anyhow::{bail, Context};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Sections the frames depend on (besides `seed`).
pub const FRAMES_SECTIONS: &[&str] = &["arm", "sim", "collect", "render"];
/// Sections the SFA model depends on (besides `seed` and the frames themselves).
pub const SFA_SECTIONS: &[&str] = &["arm", "sim", "collect", "render", "sfa"];
/// Sections an icac or cacla run depends on (besides its seed and the SFA model itself).
pub const AGENT_SECTIONS: &[&str] = &["arm", "sim", "collect", "render", "sfa", "task", "agent"];
/// Sections a random run depends on (besides its seed): it never sees the features.
pub const RANDOM_SECTIONS: &[&str] = &["arm", "sim", "render", "task", "agent"];

/// The seed of the held-out walk: the stream "heldout" of the master seed (see [`crate::seed`]),
/// so that it differs from the training walk's and from every agent seed in practice.
pub fn heldout_seed(seed: u64) -> u64 {
    // Keep it within i64 so that the TOML the outputs record can hold it.
    crate::seed::derive(seed, "heldout") >> 1
}

/// The config the held-out walk runs with: `seed` = [`heldout_seed`], `collect.steps` =
/// `collect.heldout_steps`.
pub fn heldout_config(cfg: &Config) -> Config {
    let mut c = cfg.clone();
    c.seed = heldout_seed(cfg.seed);
    c.collect.steps = cfg.collect.heldout_steps;
    c
}

/// Where everything goes under the output folder.
#[derive(Clone, Debug)]
pub struct Layout {
    /// The output folder.
    pub out: PathBuf,
}

impl Layout {
    /// The layout under `out`.
    pub fn new(out: &Path) -> Self {
        Self {
            out: out.to_path_buf(),
        }
    }
    /// The effective config the agent runs read: `OUT/config.toml`.
    pub fn config(&self) -> PathBuf {
        self.out.join("config.toml")
    }
    /// Training frames: `OUT/frames.mcap`.
    pub fn frames(&self) -> PathBuf {
        self.out.join("frames.mcap")
    }
    /// Held-out frames: `OUT/frames_heldout.mcap`.
    pub fn heldout(&self) -> PathBuf {
        self.out.join("frames_heldout.mcap")
    }
    /// The SFA model: `OUT/sfa.model` (its report is `OUT/sfa_report.json`).
    pub fn model(&self) -> PathBuf {
        self.out.join("sfa.model")
    }
    /// The folder of agent logs (what `eval` reads): `OUT/agents`.
    pub fn agents(&self) -> PathBuf {
        self.out.join("agents")
    }
    /// One agent log: `OUT/agents/AGENT_REWARD_sSEED.mcap`.
    pub fn agent_log(&self, run: &AgentRun) -> PathBuf {
        self.agents().join(format!("{}.mcap", run.name()))
    }
    /// The console output of one agent run's child process: `OUT/agents/AGENT_REWARD_sSEED.log`.
    pub fn agent_console(&self, run: &AgentRun) -> PathBuf {
        self.agents().join(format!("{}.log", run.name()))
    }
    /// The report folder: `OUT/report`.
    pub fn report(&self) -> PathBuf {
        self.out.join("report")
    }
    /// What the report was made from (so that an unchanged report is not remade).
    pub fn report_stamp(&self) -> PathBuf {
        self.report().join("reproduce_inputs.txt")
    }
}

/// One learning run of the experiment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AgentRun {
    /// Which agent.
    pub agent: AgentKind,
    /// Which reward.
    pub reward: RewardKind,
    /// Its master seed.
    pub seed: u64,
}

impl AgentRun {
    /// `AGENT_REWARD_sSEED`, the stem of its files.
    pub fn name(&self) -> String {
        format!("{}_{}_s{}", self.agent, self.reward, self.seed)
    }
}

/// Every run of `[reproduce]`, agents outermost, then rewards, then seeds `seed`, `seed + 1`, ...
pub fn agent_runs(cfg: &Config) -> Vec<AgentRun> {
    let mut v = Vec::new();
    for &agent in &cfg.reproduce.agents {
        for &reward in &cfg.reproduce.rewards {
            for i in 0..cfg.reproduce.seeds as u64 {
                v.push(AgentRun {
                    agent,
                    reward,
                    seed: cfg.seed + i,
                });
            }
        }
    }
    v
}

fn parse_table(text: &str) -> Result<toml::Table, String> {
    toml::from_str::<toml::Table>(text).map_err(|e| e.to_string().trim_end().to_string())
}

fn section(t: &toml::Table, name: &str) -> Option<toml::Value> {
    let mut v = t.get(name).cloned();
    if name == "collect" {
        // Only the held-out walk reads it, and as its `steps`.
        if let Some(toml::Value::Table(c)) = v.as_mut() {
            c.remove("heldout_steps");
        }
    }
    v
}

/// Compares the config an output recorded (`recorded`, TOML) with `expected` on `seed` and
/// `sections`. `None` when they agree; otherwise says what differs.
pub fn config_difference(recorded: &str, expected: &Config, sections: &[&str]) -> Option<String> {
    let rec = match parse_table(recorded) {
        Ok(t) => t,
        Err(e) => return Some(format!("its recorded config is unreadable: {e}")),
    };
    let exp = parse_table(&expected.to_toml()).expect("a config's own TOML parses");
    if rec.get("seed") != exp.get("seed") {
        return Some(format!(
            "it was made with seed {}, now {}",
            rec.get("seed")
                .map_or("(none)".to_string(), |v| v.to_string()),
            expected.seed
        ));
    }
    let changed: Vec<String> = sections
        .iter()
        .filter(|s| section(&rec, s) != section(&exp, s))
        .map(|s| format!("[{s}]"))
        .collect();
    if changed.is_empty() {
        None
    } else {
        Some(format!("{} changed", changed.join(", ")))
    }
}

/// Whether a step's outputs are current.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Freshness {
    /// Present, complete, made from the same values: skip the step.
    UpToDate,
    /// Present and current but incomplete, with a checkpoint: continue with `--resume`.
    Resume(String),
    /// Missing or stale: (re)make it; says why.
    Stale(String),
}

/// Opens a log and reads its run record; `Err` is the freshness to report.
fn open_log(path: &Path) -> Result<(LogFile, RunRecord), Freshness> {
    if !path.exists() {
        return Err(Freshness::Stale("not there yet".into()));
    }
    LogFile::open(path)
        .and_then(|f| f.record().map(|r| (f, r)))
        .map_err(|e| Freshness::Stale(format!("unreadable ({e})")))
}

/// `UpToDate` when every chunk of `file` reads (CRCs checked) and `topic` holds `expected`
/// messages: a complete record alone is never enough.
fn reads_completely(file: &LogFile, topic: &str, expected: u64) -> Freshness {
    match file.read_all_counting(topic) {
        Err(e) => Freshness::Stale(format!("it does not read completely ({e})")),
        Ok(n) if n != expected => Freshness::Stale(format!(
            "it holds {n} messages on {topic}, expected {expected}"
        )),
        Ok(_) => Freshness::UpToDate,
    }
}

/// Checks a frames file against the config it should have been made with (for the held-out
/// frames pass [`heldout_config`]).
pub fn frames_freshness(path: &Path, expected: &Config) -> Freshness {
    let (file, record) = match open_log(path) {
        Ok(x) => x,
        Err(f) => return f,
    };
    let Output::Frames(frames) = &record.output else {
        return Freshness::Stale(format!("it is {}", record.output.describe()));
    };
    if !record.complete {
        return Freshness::Stale("it is from an interrupted collect".into());
    }
    if let Some(d) = config_difference(&record.provenance.config, expected, FRAMES_SECTIONS) {
        return Freshness::Stale(d);
    }
    let steps = expected.collect.steps as u64;
    if frames.frames != steps {
        return Freshness::Stale(format!(
            "its record says {} frames, expected {steps}",
            frames.frames
        ));
    }
    reads_completely(&file, crate::log::TOPIC_IMAGE, steps)
}

/// Checks the SFA model (and its report) against the config and the training frames.
pub fn sfa_freshness(model: &Path, frames: &Path, cfg: &Config) -> Freshness {
    if !model.exists() {
        return Freshness::Stale("not there yet".into());
    }
    if !crate::train_sfa::report_path(model).exists() {
        return Freshness::Stale("its report is missing".into());
    }
    let record = match crate::sfa::SfaNetwork::load(model)
        .map_err(|e| e.to_string())
        .and_then(|(_, m)| RunRecord::from_json(&m).map_err(|e| e.to_string()))
    {
        Ok(r) => r,
        Err(e) => return Freshness::Stale(format!("unreadable ({e})")),
    };
    let Output::SfaModel(sfa) = &record.output else {
        return Freshness::Stale(format!("it is {}", record.output.describe()));
    };
    if let Some(d) = config_difference(&record.provenance.config, cfg, SFA_SECTIONS) {
        return Freshness::Stale(d);
    }
    let frames_hash = open_log(frames).ok().map(|(_, r)| r.provenance.config_hash);
    if frames_hash.as_ref() != Some(&sfa.frames_config_hash) {
        return Freshness::Stale("it was trained on other frames".into());
    }
    Freshness::UpToDate
}

/// Checks one agent log. `model_hash` is the current SFA model's [`crate::provenance::file_hash`].
pub fn agent_freshness(log: &Path, run: &AgentRun, cfg: &Config, model_hash: &str) -> Freshness {
    let (file, record) = match open_log(log) {
        Ok(x) => x,
        Err(f) => return f,
    };
    let Some(meta) = record
        .agent()
        .filter(|m| m.agent == run.agent && m.reward == run.reward)
    else {
        return Freshness::Stale(format!("it is not a log of {} {}", run.agent, run.reward));
    };
    let mut expected = cfg.clone();
    expected.seed = run.seed;
    let sections = if run.agent == AgentKind::Random {
        RANDOM_SECTIONS
    } else {
        AGENT_SECTIONS
    };
    if let Some(d) = config_difference(&record.provenance.config, &expected, sections) {
        return Freshness::Stale(d);
    }
    if run.agent != AgentKind::Random && meta.sfa_model_hash.as_deref() != Some(model_hash) {
        return Freshness::Stale("it was made with another SFA model".into());
    }
    if !record.complete {
        return if crate::train_agent::checkpoint_path(log).exists() {
            Freshness::Resume("it was interrupted; its checkpoint is there".into())
        } else {
            Freshness::Stale("it was interrupted and has no checkpoint".into())
        };
    }
    let episodes = cfg.agent.episodes as u64;
    if meta.episodes != episodes {
        return Freshness::Stale(format!(
            "its record says {} episodes, expected {episodes}",
            meta.episodes
        ));
    }
    reads_completely(&file, crate::log::TOPIC_EPISODE, episodes)
}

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

/// The arguments (after the binary) of one agent run's `train-agent` command.
pub fn train_agent_args(
    config: Option<&Path>,
    layout: &Layout,
    run: &AgentRun,
    resume: bool,
) -> Vec<String> {
    let mut a = vec!["train-agent".to_string()];
    if let Some(c) = config {
        a.extend(["--config".into(), path_str(c)]);
    }
    a.extend([
        "--seed".into(),
        run.seed.to_string(),
        "--agent".into(),
        run.agent.to_string(),
        "--reward".into(),
        run.reward.to_string(),
        "--sfa".into(),
        path_str(&layout.model()),
        "--out".into(),
        path_str(&layout.agent_log(run)),
    ]);
    if resume {
        a.push("--resume".into());
    }
    a
}

/// One shell command per step, in order: collect, collect held-out, train-sfa, one `train-agent`
/// per run, eval. `exe` is the binary; `config` the config file (`None`: the built-in default).
/// `overrides` are the `--set KEY=VALUE` arguments, repeated on every line that reads the
/// config. Each line passes `--seed` explicitly, so the lines are exactly what `reproduce` runs.
pub fn plan(
    cfg: &Config,
    config: Option<&Path>,
    overrides: &[String],
    out: &Path,
    exe: &str,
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
    for run in agent_runs(cfg) {
        let mut w = train_agent_args(config, &layout, &run, false);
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

/// How `reproduce` runs.
#[derive(Clone, Debug)]
pub struct ReproduceOptions {
    /// The output folder.
    pub out: PathBuf,
    /// At most this many agent runs at a time (child processes).
    pub jobs: usize,
    /// The `sfa-icac` binary the agent runs are started with.
    pub exe: PathBuf,
    /// The command line, for the record.
    pub command: String,
}

/// What one stage did.
#[derive(Clone, Debug)]
pub struct StageOutcome {
    /// "collect", "collect-heldout", "train-sfa", "train-agent" or "eval".
    pub stage: &'static str,
    /// Whether all its work was skipped (outputs up to date).
    pub skipped: bool,
    /// One line for a person.
    pub detail: String,
}

/// What [`reproduce`] did.
#[derive(Clone, Debug)]
pub struct ReproduceSummary {
    /// Each stage in order (fewer when interrupted).
    pub stages: Vec<StageOutcome>,
    /// The report folder.
    pub report: PathBuf,
    /// Table 1 as Markdown (when eval was reached).
    pub markdown: Option<String>,
    /// False when interrupted before the end.
    pub complete: bool,
}

impl ReproduceSummary {
    /// Whether every stage was skipped (nothing was out of date).
    pub fn all_skipped(&self) -> bool {
        self.complete && self.stages.iter().all(|s| s.skipped)
    }
}

/// On Linux, the child gets SIGTERM when this process dies, however it dies (SIGKILL included):
/// it then checkpoints and closes its log like on Ctrl-C, and no orphan keeps writing into the
/// folder. Elsewhere a no-op.
fn die_with_parent(cmd: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: getpid, prctl and getppid are async-signal-safe, as pre_exec requires.
        let parent = unsafe { libc::getpid() };
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The parent may have died before prctl: then do not start at all.
                if libc::getppid() != parent {
                    return Err(std::io::Error::other("the parent process has exited"));
                }
                Ok(())
            });
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = cmd;
}

/// Writes `text` to `path` atomically ([`crate::store`]) unless it already holds exactly that.
fn write_if_changed(path: &Path, text: &str) -> anyhow::Result<()> {
    if std::fs::read_to_string(path).ok().as_deref() == Some(text) {
        return Ok(());
    }
    crate::store::write(path, text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))
}

/// What the report is made from: every agent log's name, size and modification time.
fn report_inputs(layout: &Layout, runs: &[AgentRun]) -> String {
    let mut s = format!("sfa-icac {}\n", crate::provenance::CRATE_VERSION);
    for r in runs {
        let p = layout.agent_log(r);
        let (len, mtime) = std::fs::metadata(&p)
            .map(|m| {
                let t = m
                    .modified()
                    .ok()
                    .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                    .map_or(0, |d| d.as_nanos());
                (m.len(), t)
            })
            .unwrap_or((0, 0));
        s.push_str(&format!("{} {len} {mtime}\n", p.display()));
    }
    s
}

fn stage_bar(multi: &indicatif::MultiProgress, len: u64, what: &str) -> indicatif::ProgressBar {
    let pb = multi.add(indicatif::ProgressBar::new(len));
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>15} [{elapsed_precise}] {wide_bar} {pos}/{len} {msg}",
        )
        .expect("valid template"),
    );
    pb.set_prefix(what.to_string());
    pb
}

/// Tells a person what a stage did and keeps it in the summary.
fn record(
    summary: &mut ReproduceSummary,
    say: &mut dyn FnMut(&str),
    stage: &'static str,
    skipped: bool,
    detail: String,
) {
    say(&format!("{stage}: {detail}"));
    summary.stages.push(StageOutcome {
        stage,
        skipped,
        detail,
    });
}

/// One agent run in flight.
struct Running {
    run: AgentRun,
    child: Child,
    resumed: bool,
}

/// Runs the whole pipeline under `opts.out` (see the module doc). `interrupt` is polled between
/// and inside steps: when set, the current step closes its output as incomplete and nothing new
/// starts. `say` receives one line per stage for a person (print it with
/// `multi.suspend` so that it does not tear the bars).
pub fn reproduce(
    cfg: &Config,
    opts: &ReproduceOptions,
    interrupt: &AtomicBool,
    multi: &indicatif::MultiProgress,
    say: &mut dyn FnMut(&str),
) -> anyhow::Result<ReproduceSummary> {
    let layout = Layout::new(&opts.out);
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    // One reproduce per folder at a time: a second would write the same files.
    let _lock = crate::store::FolderLock::acquire(&opts.out)?;
    write_if_changed(&layout.config(), &cfg.to_toml())?;
    let mut summary = ReproduceSummary {
        stages: Vec::new(),
        report: layout.report(),
        markdown: None,
        complete: false,
    };
    // 1-2. Frames.
    let mut renderer: Option<crate::render::Renderer> = None;
    let mut frames_remade = false;
    for (stage, c, path) in [
        ("collect", cfg.clone(), layout.frames()),
        ("collect-heldout", heldout_config(cfg), layout.heldout()),
    ] {
        let pb = stage_bar(multi, c.collect.steps as u64, stage);
        match frames_freshness(&path, &c) {
            Freshness::UpToDate => {
                pb.finish_with_message("skipped");
                record(
                    &mut summary,
                    say,
                    stage,
                    true,
                    format!("skipped (up to date: {})", path.display()),
                );
            }
            Freshness::Stale(why) | Freshness::Resume(why) => {
                if renderer.is_none() {
                    renderer = Some(crate::render::Renderer::new(&cfg.render)?);
                }
                let r = renderer.as_mut().expect("just made");
                let s = crate::collect::collect(&c, &path, r, &opts.command, interrupt, &pb)
                    .with_context(|| format!("{stage} -> {}", path.display()))?;
                pb.finish_with_message("done");
                frames_remade = true;
                if !s.complete {
                    say(&format!("{stage}: interrupted ({} frames)", s.frames));
                    return Ok(summary);
                }
                record(
                    &mut summary,
                    say,
                    stage,
                    false,
                    format!(
                        "ran ({why}): {} frames in {:.1} s -> {}",
                        s.frames,
                        s.seconds,
                        path.display()
                    ),
                );
            }
        }
    }
    drop(renderer);

    // 3. SFA.
    let pb = stage_bar(multi, 1, "train-sfa");
    let sfa_state = if frames_remade {
        Freshness::Stale("its frames were just remade".into())
    } else {
        sfa_freshness(&layout.model(), &layout.frames(), cfg)
    };
    match sfa_state {
        Freshness::UpToDate => {
            pb.finish_with_message("skipped");
            record(
                &mut summary,
                say,
                "train-sfa",
                true,
                format!("skipped (up to date: {})", layout.model().display()),
            );
        }
        Freshness::Stale(why) | Freshness::Resume(why) => {
            pb.set_message("training");
            pb.enable_steady_tick(Duration::from_millis(500));
            let o = crate::train_sfa::train_sfa(
                cfg,
                &layout.frames(),
                Some(&layout.heldout()),
                &layout.model(),
                &opts.command,
                interrupt,
            );
            if let Err(e) = &o {
                if matches!(e.downcast_ref(), Some(crate::sfa::SfaError::Interrupted)) {
                    pb.abandon_with_message("interrupted");
                    say("train-sfa: interrupted (nothing written; it starts over on a rerun)");
                    summary.complete = false;
                    return Ok(summary);
                }
            }
            let o = o?;
            pb.set_position(1);
            pb.finish_with_message("done");
            record(
                &mut summary,
                say,
                "train-sfa",
                false,
                format!(
                    "ran ({why}): {:.1} s -> {} and {}",
                    o.report.seconds,
                    layout.model().display(),
                    o.report_path.display()
                ),
            );
        }
    }
    if interrupt.load(Ordering::SeqCst) {
        return Ok(summary);
    }

    // 4. Agent runs, as child processes.
    let runs = agent_runs(cfg);
    let model_hash = crate::provenance::file_hash(&layout.model())?;
    let pb = stage_bar(multi, runs.len() as u64, "train-agent");
    let mut pending: Vec<(AgentRun, bool, String)> = Vec::new();
    let mut up_to_date = 0usize;
    for run in &runs {
        match agent_freshness(&layout.agent_log(run), run, cfg, &model_hash) {
            Freshness::UpToDate => up_to_date += 1,
            Freshness::Resume(why) => pending.push((*run, true, why)),
            Freshness::Stale(why) => pending.push((*run, false, why)),
        }
    }
    pb.set_position(up_to_date as u64);
    if !pending.is_empty() {
        std::fs::create_dir_all(layout.agents())
            .with_context(|| format!("cannot create {}", layout.agents().display()))?;
    }
    pending.reverse(); // pop() takes them in plan order
    let to_run = pending.len();
    let jobs = opts.jobs.max(1);
    let mut running: Vec<Running> = Vec::new();
    let mut failed: Vec<String> = Vec::new();
    let config_path = layout.config();
    let spawn = |run: &AgentRun, resume: bool| -> anyhow::Result<Child> {
        let console = layout.agent_console(run);
        let f = std::fs::File::create(&console)
            .with_context(|| format!("cannot create {}", console.display()))?;
        let f2 = f
            .try_clone()
            .with_context(|| format!("cannot reopen {}", console.display()))?;
        let mut cmd = Command::new(&opts.exe);
        cmd.args(train_agent_args(Some(&config_path), &layout, run, resume))
            .stdin(Stdio::null())
            .stdout(f)
            .stderr(f2);
        die_with_parent(&mut cmd);
        cmd.spawn()
            .with_context(|| format!("cannot start {}", opts.exe.display()))
    };
    // SIGINT or SIGTERM to this process alone (a cluster's time limit, `kill`) is passed on
    // once, so every run checkpoints and closes its log.
    let mut forwarded = false;
    while !pending.is_empty() || !running.is_empty() {
        while running.len() < jobs && !interrupt.load(Ordering::SeqCst) {
            let Some((run, resume, why)) = pending.pop() else {
                break;
            };
            say(&format!(
                "train-agent: {} {} ({why})",
                if resume { "resuming" } else { "starting" },
                run.name()
            ));
            let child = spawn(&run, resume)?;
            running.push(Running {
                run,
                child,
                resumed: resume,
            });
        }
        if interrupt.load(Ordering::SeqCst) {
            pending.clear();
            if !forwarded {
                for r in &running {
                    // SAFETY: kill(2) on a child's PID; no memory is involved.
                    unsafe {
                        libc::kill(r.child.id() as libc::pid_t, libc::SIGTERM);
                    }
                }
                forwarded = true;
            }
        }
        pb.set_message(format!("{} running", running.len()));
        std::thread::sleep(Duration::from_millis(100));
        let mut i = 0;
        while i < running.len() {
            let Some(status) = running[i].child.try_wait().context("waiting for a run")? else {
                i += 1;
                continue;
            };
            let r = running.swap_remove(i);
            let console = layout.agent_console(&r.run);
            if status.success() {
                pb.inc(1);
            } else if interrupt.load(Ordering::SeqCst) {
                // It closed its log as incomplete; the next reproduce resumes it.
            } else if r.resumed {
                // The checkpoint may be of other values ([reproduce] is part of its hash):
                // start over once.
                say(&format!(
                    "train-agent: resuming {} failed (see {}); starting it from scratch",
                    r.run.name(),
                    console.display()
                ));
                let child = spawn(&r.run, false)?;
                running.push(Running {
                    run: r.run,
                    child,
                    resumed: false,
                });
            } else {
                failed.push(format!(
                    "{} ({status}; its output is in {})",
                    r.run.name(),
                    console.display()
                ));
            }
        }
    }
    pb.finish_with_message("done");
    if !failed.is_empty() {
        bail!(
            "{} of {} agent runs failed: {}",
            failed.len(),
            to_run,
            failed.join("; ")
        );
    }
    if interrupt.load(Ordering::SeqCst) {
        say("train-agent: interrupted; run reproduce again to continue");
        return Ok(summary);
    }
    record(
        &mut summary,
        say,
        "train-agent",
        to_run == 0,
        if to_run == 0 {
            format!("skipped (all {} runs up to date)", runs.len())
        } else {
            format!(
                "ran {to_run} of {} runs ({up_to_date} up to date) -> {}",
                runs.len(),
                layout.agents().display()
            )
        },
    );

    // 5. Eval.
    let pb = stage_bar(multi, 1, "eval");
    let inputs = report_inputs(&layout, &runs);
    let table = layout.report().join("table1.md");
    let stamp_ok = std::fs::read_to_string(layout.report_stamp())
        .ok()
        .as_deref()
        == Some(inputs.as_str());
    if stamp_ok && table.exists() {
        pb.finish_with_message("skipped");
        summary.markdown = std::fs::read_to_string(&table).ok();
        record(
            &mut summary,
            say,
            "eval",
            true,
            format!("skipped (up to date: {})", layout.report().display()),
        );
    } else {
        let s = crate::eval::run_eval(
            &layout.agents(),
            &layout.report(),
            &crate::eval::EvalOptions::default(),
        )
        .with_context(|| format!("eval of {}", layout.agents().display()))?;
        write_if_changed(&layout.report_stamp(), &inputs)?;
        pb.set_position(1);
        pb.finish_with_message("done");
        let used: usize = s.runs_used.values().map(Vec::len).sum();
        for l in &s.left_out {
            say(&format!(
                "eval: left out {}: {}",
                l.path.display(),
                l.reason
            ));
        }
        summary.markdown = Some(s.markdown);
        record(
            &mut summary,
            say,
            "eval",
            false,
            format!(
                "ran: {used} runs used -> {}",
                layout.report().join("index.html").display()
            ),
        );
    }
    summary.complete = true;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn difference_names_the_changed_section_only_when_relevant() {
        let a = Config::default();
        let mut b = a.clone();
        b.agent.episodes = 7;
        let rec = a.to_toml();
        assert_eq!(config_difference(&rec, &b, FRAMES_SECTIONS), None);
        let d = config_difference(&rec, &b, AGENT_SECTIONS).unwrap();
        assert!(d.contains("[agent]"), "{d}");
        let mut c = a.clone();
        c.collect.heldout_steps = 5;
        assert_eq!(config_difference(&rec, &c, FRAMES_SECTIONS), None);
        c.seed = 3;
        assert!(config_difference(&rec, &c, FRAMES_SECTIONS)
            .unwrap()
            .contains("seed"));
    }

    #[test]
    fn plan_has_one_line_per_step() {
        let cfg = Config::default();
        let lines = plan(&cfg, None, &[], Path::new("runs x"), "sfa-icac");
        assert_eq!(lines.len(), 3 + 60 + 1);
        assert!(lines[3].contains("'runs x/sfa.model'"), "{}", lines[3]);
        assert!(lines[1].contains(&format!("--seed {}", heldout_seed(0))));
        // --set overrides travel with every line that reads the config (all but eval)
        let sets = ["agent.cacla.sigma=0.5".to_string()];
        let lines = plan(&cfg, None, &sets, Path::new("runs"), "sfa-icac");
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
