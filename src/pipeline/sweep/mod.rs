//! pipeline::sweep: `reproduce` over a grid of config readings ([`spec::Grid`], e.g.
//! `configs/claim.toml`), one folder per cell, and a report across the cells ([`report`]).
//!
//! Layout under the output folder `OUT`:
//! - `OUT/cells/LABEL/` per cell (`LABEL` = `sigma=0.3,radius=0.33,...`): a `reproduce` folder
//!   (`config.toml`, `agents/`, `report/`) for that cell's config;
//! - `OUT/report/`: `claim.md`, `claim.csv`, `claim.json` and one figure per axis.
//!
//! Nothing is made twice. A cell's frames and SFA model are those of the first cell (in grid
//! order) whose config agrees on every section they depend on; they stay in that cell's folder
//! and the others read them from there ([`Layout::shared`]). Likewise each run (agent, reward,
//! seed) is made in the folder of the first cell that agrees on what that agent depends on
//! ([`agent_depends`]: a cacla run ignores `[agent.icac]`, a random run every learner setting),
//! and the other cells get a hard link to its log. The cells are done one after another in grid
//! order, each to its report, so a sweep stopped at any point has whole cells to show; run
//! again, every finished step is skipped and the interrupted runs resume from their
//! checkpoints, exactly as `reproduce` does.

pub mod report;
pub mod spec;

pub use spec::{Axis, Cell, Grid, SweepError};

use crate::agent::AgentKind;
use crate::pipeline::reproduce::{
    agent_depends, agent_freshness, agent_runs, depends_key, eval_stage, group_runs, reproduce,
    run_agents, shell_quote, train_agent_args, write_if_changed, AgentRun, Freshness, Layout,
    ReproduceOptions, Until, SFA_SECTIONS,
};
use anyhow::Context;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// How `sweep` runs.
#[derive(Clone, Debug)]
pub struct SweepOptions {
    /// The output folder.
    pub out: PathBuf,
    /// Child processes at a time, as for `reproduce`.
    pub jobs: usize,
    /// Runs per child process (`None`: spread over `jobs`), as for `reproduce`.
    pub per_process: Option<usize>,
    /// The binary the runs are started with.
    pub exe: PathBuf,
    /// The command line, for the record.
    pub command: String,
    /// Which cells (`1-4,7`; `None`: all).
    pub cells: Option<String>,
    /// Only link and report what is complete; start no work (a plan's last line).
    pub report_only: bool,
}

/// For each cell (by position in [`Grid::cells`]), which cell's folder holds what it uses.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Owners {
    /// The cell whose folder holds this cell's frames and SFA model.
    pub sfa: Vec<usize>,
    /// Per agent ([`AgentKind::ALL`] order), the cell whose folder holds this cell's runs.
    pub runs: Vec<[usize; 3]>,
}

fn agent_slot(agent: AgentKind) -> usize {
    AgentKind::ALL
        .iter()
        .position(|&a| a == agent)
        .expect("every agent is in ALL")
}

impl Owners {
    /// The first cell in grid order that agrees with each cell on what each output depends on.
    pub fn of(grid: &Grid) -> Owners {
        let first = |keys: Vec<String>| -> Vec<usize> {
            let mut seen: HashMap<String, usize> = HashMap::new();
            keys.into_iter()
                .enumerate()
                .map(|(i, k)| *seen.entry(k).or_insert(i))
                .collect()
        };
        let sfa = first(
            grid.cells
                .iter()
                .map(|c| {
                    // The held-out walk's length is not in the SFA model's sections (the model
                    // does not depend on it), but its report does.
                    format!(
                        "{} heldout={}",
                        depends_key(&c.config, SFA_SECTIONS),
                        c.config.collect.heldout_steps
                    )
                })
                .collect(),
        );
        let per_agent: Vec<Vec<usize>> = AgentKind::ALL
            .iter()
            .map(|&agent| {
                first(
                    grid.cells
                        .iter()
                        .zip(&sfa)
                        .map(|(c, s)| {
                            let model = if agent == AgentKind::Random { 0 } else { *s };
                            format!(
                                "{} model={model}",
                                depends_key(&c.config, agent_depends(agent))
                            )
                        })
                        .collect(),
                )
            })
            .collect();
        let runs = (0..grid.cells.len())
            .map(|i| [per_agent[0][i], per_agent[1][i], per_agent[2][i]])
            .collect();
        Owners { sfa, runs }
    }

    /// The runs of `cells`, each once, grouped by the cell whose folder makes them, owners in
    /// grid order (positions in [`Grid::cells`]).
    pub fn work(&self, grid: &Grid, cells: &[&Cell]) -> Vec<(usize, Vec<AgentRun>)> {
        let mut work: Vec<(usize, Vec<AgentRun>)> = Vec::new();
        for cell in cells {
            for run in agent_runs(&cell.config) {
                let o = self.run_owner(cell.index - 1, run.agent);
                match work.iter_mut().find(|(w, _)| *w == o) {
                    Some((_, runs)) if !runs.contains(&run) => runs.push(run),
                    Some(_) => {}
                    None => work.push((o, vec![run])),
                }
            }
        }
        debug_assert!(cells
            .iter()
            .all(|c| grid.cells[c.index - 1].label == c.label));
        work.sort_by_key(|(o, _)| *o);
        work
    }

    /// The cell whose folder holds `cell`'s runs of `agent`.
    pub fn run_owner(&self, cell: usize, agent: AgentKind) -> usize {
        self.runs[cell][agent_slot(agent)]
    }
}

/// The folder of a cell: `OUT/cells/LABEL`.
pub fn cell_dir(out: &Path, cell: &Cell) -> PathBuf {
    out.join("cells").join(&cell.label)
}

/// The layout of cell `i` (its frames and model in its SFA owner's folder).
fn cell_layout(out: &Path, grid: &Grid, owners: &Owners, i: usize) -> Layout {
    Layout::with_shared(
        &cell_dir(out, &grid.cells[i]),
        &cell_dir(out, &grid.cells[owners.sfa[i]]),
    )
}

/// What [`sweep`] did.
#[derive(Clone, Debug)]
pub struct SweepSummary {
    /// Cells selected.
    pub selected: usize,
    /// Selected cells whose report is complete.
    pub reported: usize,
    /// The cross-cell report's folder.
    pub report: PathBuf,
    /// The claim table as Markdown (when written).
    pub markdown: Option<String>,
    /// False when interrupted.
    pub complete: bool,
}

/// Where position `i` of the grid stands: `Ok` when every run of the cell is complete and up to
/// date in its owner's folder, else how many are.
fn runs_done(out: &Path, grid: &Grid, owners: &Owners, i: usize) -> anyhow::Result<(usize, usize)> {
    let cell = &grid.cells[i];
    let runs = agent_runs(&cell.config);
    let mut done = 0;
    let mut hashes: HashMap<PathBuf, String> = HashMap::new();
    for run in &runs {
        let o = owners.run_owner(i, run.agent);
        let layout = cell_layout(out, grid, owners, o);
        let hash = if run.agent == AgentKind::Random {
            String::new()
        } else {
            let model = layout.model();
            if !model.exists() {
                continue;
            }
            match hashes.get(&model) {
                Some(h) => h.clone(),
                None => {
                    let h = crate::provenance::file_hash(&model)?;
                    hashes.insert(model, h.clone());
                    h
                }
            }
        };
        let fresh = agent_freshness(&layout.agent_log(run), run, &grid.cells[o].config, &hash);
        done += usize::from(fresh == Freshness::UpToDate);
    }
    Ok((done, runs.len()))
}

/// Links every run of cell `i` that another cell's folder holds into this cell's `agents/`.
fn link_borrowed(out: &Path, grid: &Grid, owners: &Owners, i: usize) -> anyhow::Result<usize> {
    let here = cell_layout(out, grid, owners, i);
    let mut n = 0;
    for run in agent_runs(&grid.cells[i].config) {
        let o = owners.run_owner(i, run.agent);
        if o == i {
            continue;
        }
        let from = cell_layout(out, grid, owners, o).agent_log(&run);
        let to = here.agent_log(&run);
        crate::store::link(&from, &to)
            .with_context(|| format!("cannot link {} to {}", from.display(), to.display()))?;
        n += 1;
    }
    Ok(n)
}

/// Runs the sweep of `grid` under `opts.out` (see the module doc). `interrupt` and `say` as for
/// [`reproduce`].
pub fn sweep(
    grid: &Grid,
    opts: &SweepOptions,
    interrupt: &AtomicBool,
    multi: &indicatif::MultiProgress,
    say: &mut dyn FnMut(&str),
) -> anyhow::Result<SweepSummary> {
    let selected = grid.select(opts.cells.as_deref())?;
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let _lock = crate::store::FolderLock::acquire(&opts.out)?;
    let owners = Owners::of(grid);
    let out = &opts.out;
    let repro = |dir: PathBuf, until: Until| ReproduceOptions {
        out: dir,
        jobs: opts.jobs,
        per_process: opts.per_process,
        exe: opts.exe.clone(),
        command: opts.command.clone(),
        until,
    };
    let mut summary = SweepSummary {
        selected: selected.len(),
        reported: 0,
        report: out.join("report"),
        markdown: None,
        complete: false,
    };
    let mut sfa_done: Vec<usize> = Vec::new();
    for (k, cell) in selected.iter().enumerate() {
        let i = cell.index - 1;
        let head = format!(
            "cell {} ({} of {}) {}",
            cell.index,
            k + 1,
            selected.len(),
            cell.label
        );
        if !opts.report_only {
            say(&format!("{head}: starting"));
            // Frames and SFA model, in the SFA owner's folder.
            let s = owners.sfa[i];
            if !sfa_done.contains(&s) {
                let mut inner = |line: &str| say(&format!("  {line}"));
                let r = reproduce(
                    &grid.cells[s].config,
                    &repro(cell_dir(out, &grid.cells[s]), Until::Sfa),
                    interrupt,
                    multi,
                    &mut inner,
                )?;
                if !r.complete {
                    return Ok(summary);
                }
                sfa_done.push(s);
            }
            // The runs, each in its owner's folder, owners in grid order.
            for (o, runs) in owners.work(grid, &[cell]) {
                let owner = &grid.cells[o];
                let layout = cell_layout(out, grid, &owners, o);
                std::fs::create_dir_all(&layout.out)
                    .with_context(|| format!("cannot create {}", layout.out.display()))?;
                write_if_changed(&layout.config(), &owner.config.to_toml())?;
                let mut inner = |line: &str| say(&format!("  {line}"));
                let a = run_agents(
                    &owner.config,
                    &layout,
                    &runs,
                    &repro(layout.out.clone(), Until::Agents),
                    interrupt,
                    multi,
                    &mut inner,
                )?;
                if a.interrupted {
                    say(&format!(
                        "{head}: interrupted; run the sweep again to continue"
                    ));
                    return Ok(summary);
                }
                let whose = if o == i {
                    "this cell's".to_string()
                } else {
                    format!("cell {}'s", owner.index)
                };
                say(&format!(
                    "  train-agent ({whose} folder): {}",
                    a.detail(&layout)
                ));
            }
        }
        let (done, total) = runs_done(out, grid, &owners, i)?;
        if done < total {
            say(&format!(
                "{head}: {done} of {total} runs complete; no report yet"
            ));
            continue;
        }
        let here = cell_layout(out, grid, &owners, i);
        std::fs::create_dir_all(&here.out)
            .with_context(|| format!("cannot create {}", here.out.display()))?;
        write_if_changed(&here.config(), &cell.config.to_toml())?;
        let linked = link_borrowed(out, grid, &owners, i)?;
        let mut inner = |line: &str| say(&format!("  {line}"));
        let e = eval_stage(&here.agents(), &here.report(), multi, &mut inner)?;
        say(&format!(
            "{head}: {total} runs ({linked} from earlier cells); report {}",
            if e.skipped { "up to date" } else { "written" }
        ));
        summary.reported += 1;
        if interrupt.load(Ordering::SeqCst) {
            return Ok(summary);
        }
    }
    let written = report::write_report(grid, out, &opts.command)?;
    say(&format!(
        "sweep: {} of {} cells reported -> {}",
        written.cells_reported,
        grid.cells.len(),
        written.dir.join("claim.md").display()
    ));
    summary.markdown = Some(written.markdown);
    summary.complete = true;
    Ok(summary)
}

fn shell_words(w: &[String]) -> String {
    w.iter()
        .map(|x| shell_quote(x))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The sweep as shell lines (`sweep --plan`): for each cell's SFA owner one preparation line
/// (`reproduce --until sfa` into its folder: the frames and the model, skipped when up to date)
/// first, then one `train-agent` line per group of at most `per_process` runs in each owner's
/// folder (any order, in parallel), then one line that links and reports (`sweep
/// --report-only`). Each line reads the grid's base config with the cell's `--set` overrides,
/// so it needs no file that an earlier line writes but the frames and models. Returns (lines,
/// how many are preparation lines).
pub fn sweep_plan(
    grid: &Grid,
    grid_arg: &Path,
    extra_sets: &[String],
    opts: &SweepOptions,
    per_process: usize,
) -> anyhow::Result<(Vec<String>, usize)> {
    let selected = grid.select(opts.cells.as_deref())?;
    let owners = Owners::of(grid);
    let out = &opts.out;
    let exe = opts.exe.display().to_string();
    let mut prep = Vec::new();
    let mut sfa_seen = Vec::new();
    for cell in &selected {
        let i = cell.index - 1;
        let s = owners.sfa[i];
        if !sfa_seen.contains(&s) {
            sfa_seen.push(s);
            let owner = &grid.cells[s];
            let mut w = vec![exe.clone(), "reproduce".into(), "--config".into()];
            w.push(grid.base.display().to_string());
            for o in &owner.overrides {
                w.extend(["--set".to_string(), o.clone()]);
            }
            w.extend([
                "--out".into(),
                cell_dir(out, owner).display().to_string(),
                "--until".into(),
                "sfa".into(),
            ]);
            prep.push(shell_words(&w));
        }
    }
    let work = owners.work(grid, &selected);
    let n_prep = prep.len();
    let mut lines = prep;
    for (o, runs) in work {
        let owner = &grid.cells[o];
        let layout = cell_layout(out, grid, &owners, o);
        for group in group_runs(&runs, per_process) {
            let mut w = vec![exe.clone()];
            w.extend(train_agent_args(Some(&grid.base), &layout, &group));
            for s in &owner.overrides {
                w.extend(["--set".to_string(), s.clone()]);
            }
            lines.push(
                w.iter()
                    .map(|x| shell_quote(x))
                    .collect::<Vec<_>>()
                    .join(" "),
            );
        }
    }
    let mut w = vec![
        exe,
        "sweep".into(),
        "--grid".into(),
        grid_arg.display().to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    for s in extra_sets {
        w.extend(["--set".to_string(), s.clone()]);
    }
    if let Some(c) = &opts.cells {
        w.extend(["--cells".to_string(), c.clone()]);
    }
    w.push("--report-only".into());
    lines.push(
        w.iter()
            .map(|x| shell_quote(x))
            .collect::<Vec<_>>()
            .join(" "),
    );
    Ok((lines, n_prep))
}
