//! eval::table: Table 1 of the paper: per reward setting and agent, the mean extrinsic reward and
//! the mean steps per episode over the whole learning period ("learning speed") and over the last
//! episodes ("final performance"), averaged over seeds, with bootstrap confidence intervals,
//! Welch's t-test of ICAC against CACLA, the paper's values beside ours, and the Markdown, CSV and
//! JSON renderings.

use super::load::Run;
use super::stats::{self, ConfidenceInterval, WelchTest};
use super::EvalOptions;
use super::{AgentKind, RewardKind};
use serde::Serialize;
use std::fmt::Write as _;

/// What is averaged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    /// Mean extrinsic return per episode (Table 1, upper half).
    Reward,
    /// Mean number of steps per episode (Table 1, lower half).
    Steps,
}

impl Quantity {
    /// Both, in the paper's order.
    pub const ALL: [Quantity; 2] = [Quantity::Reward, Quantity::Steps];

    /// Human-readable name.
    pub fn label(self) -> &'static str {
        match self {
            Quantity::Reward => "mean extrinsic reward per episode",
            Quantity::Steps => "mean steps per episode",
        }
    }

    /// Machine name (CSV/JSON).
    pub fn key(self) -> &'static str {
        match self {
            Quantity::Reward => "reward",
            Quantity::Steps => "steps",
        }
    }

    fn of(self, run: &Run) -> Vec<f64> {
        match self {
            Quantity::Reward => run.returns(),
            Quantity::Steps => run.steps(),
        }
    }
}

/// Over which episodes of a run the mean is taken.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Period {
    /// All episodes of the run ("learning speed").
    LearningSpeed,
    /// The last [`EvalOptions::final_window`] episodes ("final performance").
    FinalPerformance,
}

impl Period {
    /// Both, in the paper's order.
    pub const ALL: [Period; 2] = [Period::LearningSpeed, Period::FinalPerformance];

    /// Human-readable name.
    pub fn label(self) -> &'static str {
        match self {
            Period::LearningSpeed => "learning speed",
            Period::FinalPerformance => "final performance",
        }
    }

    /// Machine name (CSV/JSON).
    pub fn key(self) -> &'static str {
        match self {
            Period::LearningSpeed => "learning_speed",
            Period::FinalPerformance => "final_performance",
        }
    }
}

/// REFERENCE DATA, not results: Table 1 of Hafez et al. (ESANN 2018), as printed, indexed
/// `[quantity][reward][period][agent]` in the order of [`Quantity::ALL`], [`RewardKind::ALL`],
/// [`Period::ALL`] and [`AgentKind::ALL`] (Random, CACLA, ICAC). Averages over 10 runs of 1000
/// episodes in V-REP; the paper gives no spread.
pub const PAPER_TABLE1: [[[[f64; 3]; 2]; 2]; 2] = [
    // Mean reward per episode.
    [
        // reward-dense world: learning speed, final performance.
        [[-423.58, -85.93, -7.81], [-434.70, -97.55, 0.87]],
        // reward-sparse world.
        [[9.80, 8.07, 9.64], [9.95, 7.45, 10.00]],
    ],
    // Mean number of steps per episode.
    [
        [[198.15, 58.17, 15.20], [201.08, 63.26, 10.63]],
        [[198.15, 236.58, 57.65], [201.08, 250.50, 30.82]],
    ],
];

/// The paper's Table 1 value for one cell (reference data, see [`PAPER_TABLE1`]).
pub fn paper_value(
    quantity: Quantity,
    reward: RewardKind,
    period: Period,
    agent: AgentKind,
) -> f64 {
    PAPER_TABLE1[quantity as usize][reward as usize][period as usize][agent as usize]
}

/// One cell of Table 1: one quantity, reward setting, period and agent.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    /// What is averaged.
    pub quantity: Quantity,
    /// RewardKind setting.
    pub reward: RewardKind,
    /// Period.
    pub period: Period,
    /// AgentKind.
    pub agent: AgentKind,
    /// Seeds of the runs used, ascending.
    pub seeds: Vec<u64>,
    /// Per run (same order as `seeds`): the mean of the quantity over the period's episodes.
    pub per_seed: Vec<f64>,
    /// Per run: how many episodes the mean was taken over.
    pub episodes_used: Vec<usize>,
    /// Mean of `per_seed` (`None` without runs).
    pub mean: Option<f64>,
    /// Bootstrap confidence interval of `mean` over seeds (`None` without runs).
    pub ci: Option<ConfidenceInterval>,
    /// The paper's value (reference data).
    pub paper: f64,
}

/// Welch's t-test of ICAC against CACLA for one quantity, reward setting and period.
#[derive(Clone, Debug, Serialize)]
pub struct WelchCell {
    /// What is compared.
    pub quantity: Quantity,
    /// RewardKind setting.
    pub reward: RewardKind,
    /// Period.
    pub period: Period,
    /// Number of ICAC seeds.
    pub n_icac: usize,
    /// Number of CACLA seeds.
    pub n_cacla: usize,
    /// The test (t > 0: ICAC's mean is larger); `None` with fewer than 2 seeds on a side or zero
    /// variance on both.
    pub test: Option<WelchTest>,
}

/// Table 1 with everything needed to print or check it.
#[derive(Clone, Debug, Serialize)]
pub struct Table1 {
    /// Episodes in the "final performance" window.
    pub final_window: usize,
    /// Bootstrap resamples per interval.
    pub bootstrap_resamples: usize,
    /// Base seed of the bootstrap generator (cell `i` uses `bootstrap_seed + i`).
    pub bootstrap_seed: u64,
    /// Confidence level of the intervals.
    pub confidence: f64,
    /// All cells, ordered by quantity, reward, period, agent.
    pub cells: Vec<Cell>,
    /// ICAC vs CACLA tests, ordered by quantity, reward, period.
    pub welch: Vec<WelchCell>,
    /// Runs shorter than the final window (their "final performance" uses all their episodes).
    pub short_runs: Vec<String>,
}

/// Computes Table 1 from the runs used.
///
/// Per run: learning speed = mean over all its episodes; final performance = mean over its last
/// `min(final_window, len)` episodes. Per cell: the mean of those per-run values over seeds, and
/// a percentile bootstrap CI over seeds ([`stats::bootstrap_mean_ci`]).
pub fn compute_table1(runs: &[Run], opts: &EvalOptions) -> Table1 {
    let mut cells = Vec::new();
    let mut welch = Vec::new();
    let mut short_runs = Vec::new();
    for run in runs {
        if run.len() < opts.final_window {
            short_runs.push(format!(
                "{} ({} {} seed {}): {} episodes < final window {}",
                run.path.display(),
                run.agent.as_str(),
                run.reward.as_str(),
                run.seed,
                run.len(),
                opts.final_window
            ));
        }
    }
    for quantity in Quantity::ALL {
        for reward in RewardKind::ALL {
            for period in Period::ALL {
                for agent in AgentKind::ALL {
                    let group: Vec<&Run> = runs
                        .iter()
                        .filter(|r| r.agent == agent && r.reward == reward)
                        .collect();
                    let mut seeds = Vec::new();
                    let mut per_seed = Vec::new();
                    let mut episodes_used = Vec::new();
                    for run in group {
                        let xs = quantity.of(run);
                        let window = match period {
                            Period::LearningSpeed => &xs[..],
                            Period::FinalPerformance => {
                                &xs[xs.len().saturating_sub(opts.final_window)..]
                            }
                        };
                        seeds.push(run.seed);
                        per_seed.push(stats::mean(window).unwrap_or(f64::NAN));
                        episodes_used.push(window.len());
                    }
                    let index = cells.len() as u64;
                    let ci = stats::bootstrap_mean_ci(
                        &per_seed,
                        opts.bootstrap_resamples,
                        opts.confidence,
                        opts.bootstrap_seed.wrapping_add(index),
                    );
                    cells.push(Cell {
                        quantity,
                        reward,
                        period,
                        agent,
                        mean: stats::mean(&per_seed),
                        ci,
                        seeds,
                        per_seed,
                        episodes_used,
                        paper: paper_value(quantity, reward, period, agent),
                    });
                }
                let n = cells.len();
                let (cacla, icac) = (&cells[n - 2], &cells[n - 1]);
                welch.push(WelchCell {
                    quantity,
                    reward,
                    period,
                    n_icac: icac.per_seed.len(),
                    n_cacla: cacla.per_seed.len(),
                    test: stats::welch_t_test(&icac.per_seed, &cacla.per_seed),
                });
            }
        }
    }
    Table1 {
        final_window: opts.final_window,
        bootstrap_resamples: opts.bootstrap_resamples,
        bootstrap_seed: opts.bootstrap_seed,
        confidence: opts.confidence,
        cells,
        welch,
        short_runs,
    }
}

/// Formats a number as in the paper (two decimals), or "n/a".
pub fn fmt_value(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.2}"),
        _ => "n/a".into(),
    }
}

/// Formats a p-value: three decimals, or scientific below 0.001.
pub fn fmt_p(p: f64) -> String {
    if !p.is_finite() {
        "n/a".into()
    } else if p < 0.001 {
        format!("{p:.1e}")
    } else {
        format!("{p:.3}")
    }
}

/// Formats a confidence interval, flagging the degenerate single-seed case.
pub fn fmt_ci(ci: Option<&ConfidenceInterval>) -> String {
    match ci {
        None => "n/a".into(),
        Some(c) if c.degenerate => format!("[{:.2}, {:.2}] (1 seed)", c.low, c.high),
        Some(c) => format!("[{:.2}, {:.2}]", c.low, c.high),
    }
}

impl Table1 {
    /// The cell for one quantity, reward setting, period and agent.
    pub fn cell(
        &self,
        quantity: Quantity,
        reward: RewardKind,
        period: Period,
        agent: AgentKind,
    ) -> &Cell {
        self.cells
            .iter()
            .find(|c| {
                c.quantity == quantity
                    && c.reward == reward
                    && c.period == period
                    && c.agent == agent
            })
            .expect("compute_table1 fills every cell")
    }

    /// The ICAC-vs-CACLA test for one quantity, reward setting and period.
    pub fn welch(&self, quantity: Quantity, reward: RewardKind, period: Period) -> &WelchCell {
        self.welch
            .iter()
            .find(|w| w.quantity == quantity && w.reward == reward && w.period == period)
            .expect("compute_table1 fills every test")
    }

    fn level_pct(&self) -> String {
        format!("{}%", (self.confidence * 100.0).round())
    }

    /// Markdown: per quantity a table with one row per reward setting and agent, and a table of
    /// the Welch tests.
    pub fn to_markdown(&self) -> String {
        let lvl = self.level_pct();
        let mut s = String::new();
        let _ = writeln!(
            s,
            "## Table 1: learning speed (all episodes) and final performance (last {} episodes)\n",
            self.final_window
        );
        let _ = writeln!(
            s,
            "Ours: mean over seeds of each run's mean; {lvl} percentile bootstrap CI over seeds \
             ({} resamples, seed {}). Paper: Hafez et al. 2018, Table 1 (10 runs, V-REP).\n",
            self.bootstrap_resamples, self.bootstrap_seed
        );
        for quantity in Quantity::ALL {
            let _ = writeln!(s, "### {}\n", capitalise(quantity.label()));
            let _ = writeln!(
                s,
                "| reward | agent | seeds | learning speed | {lvl} CI | paper | final performance | {lvl} CI | paper |"
            );
            let _ = writeln!(s, "|---|---|---:|---:|---|---:|---:|---|---:|");
            for reward in RewardKind::ALL {
                for agent in AgentKind::ALL {
                    let ls = self.cell(quantity, reward, Period::LearningSpeed, agent);
                    let fp = self.cell(quantity, reward, Period::FinalPerformance, agent);
                    let _ = writeln!(
                        s,
                        "| {} | {} | {} | {} | {} | {:.2} | {} | {} | {:.2} |",
                        reward.as_str(),
                        agent.label(),
                        ls.seeds.len(),
                        fmt_value(ls.mean),
                        fmt_ci(ls.ci.as_ref()),
                        ls.paper,
                        fmt_value(fp.mean),
                        fmt_ci(fp.ci.as_ref()),
                        fp.paper,
                    );
                }
            }
            s.push('\n');
        }
        let _ = writeln!(
            s,
            "### Welch's t-test, ICAC vs CACLA (over seeds; t > 0: ICAC larger)\n"
        );
        let _ = writeln!(
            s,
            "| quantity | reward | period | n ICAC | n CACLA | t | df | p (two-sided) |"
        );
        let _ = writeln!(s, "|---|---|---|---:|---:|---:|---:|---:|");
        for w in &self.welch {
            let (t, df, p) = match &w.test {
                Some(t) => (format!("{:.3}", t.t), format!("{:.2}", t.df), fmt_p(t.p)),
                None => ("n/a".into(), "n/a".into(), "n/a".into()),
            };
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {t} | {df} | {p} |",
                w.quantity.key(),
                w.reward.as_str(),
                w.period.label(),
                w.n_icac,
                w.n_cacla
            );
        }
        if !self.short_runs.is_empty() {
            let _ = writeln!(
                s,
                "\nRuns shorter than the final window (final performance uses all their episodes):\n"
            );
            for r in &self.short_runs {
                let _ = writeln!(s, "- {r}");
            }
        }
        s
    }

    /// CSV, one row per cell; the Welch test (ICAC vs CACLA) is on the ICAC rows.
    pub fn to_csv(&self) -> String {
        let mut s = String::from(
            "quantity,reward,period,agent,n_seeds,seeds,mean,ci_low,ci_high,ci_degenerate,paper,welch_t,welch_df,welch_p\n",
        );
        let num = |x: Option<f64>| match x {
            Some(v) if v.is_finite() => format!("{v}"),
            _ => String::new(),
        };
        for c in &self.cells {
            let seeds = c
                .seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(" ");
            let test = if c.agent == AgentKind::Icac {
                self.welch(c.quantity, c.reward, c.period).test
            } else {
                None
            };
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                c.quantity.key(),
                c.reward.as_str(),
                c.period.key(),
                c.agent.as_str(),
                c.seeds.len(),
                seeds,
                num(c.mean),
                num(c.ci.map(|x| x.low)),
                num(c.ci.map(|x| x.high)),
                c.ci.map(|x| x.degenerate.to_string()).unwrap_or_default(),
                c.paper,
                num(test.map(|t| t.t)),
                num(test.map(|t| t.df)),
                num(test.map(|t| t.p)),
            );
        }
        s
    }

    /// JSON with every number (non-finite values become `null`).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("Table1 always serialises")
    }

    /// An HTML `<table>` per quantity and one for the tests (for `index.html`).
    pub fn to_html(&self) -> String {
        let lvl = self.level_pct();
        let mut s = String::new();
        for quantity in Quantity::ALL {
            let _ = writeln!(s, "<h3>{}</h3>", capitalise(quantity.label()));
            let _ = writeln!(
                s,
                "<table>\n<tr><th rowspan=\"2\">reward</th><th rowspan=\"2\">agent</th><th rowspan=\"2\">seeds</th>\
                 <th colspan=\"3\">learning speed (all episodes)</th><th colspan=\"3\">final performance (last {} episodes)</th></tr>\n\
                 <tr><th>ours</th><th>{lvl} CI</th><th>paper</th><th>ours</th><th>{lvl} CI</th><th>paper</th></tr>",
                self.final_window
            );
            for reward in RewardKind::ALL {
                for agent in AgentKind::ALL {
                    let ls = self.cell(quantity, reward, Period::LearningSpeed, agent);
                    let fp = self.cell(quantity, reward, Period::FinalPerformance, agent);
                    let _ = writeln!(
                        s,
                        "<tr><td>{}</td><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td>{}</td><td class=\"n\">{:.2}</td>\
                         <td class=\"n\">{}</td><td>{}</td><td class=\"n\">{:.2}</td></tr>",
                        reward.label(),
                        agent.label(),
                        ls.seeds.len(),
                        fmt_value(ls.mean),
                        fmt_ci(ls.ci.as_ref()),
                        ls.paper,
                        fmt_value(fp.mean),
                        fmt_ci(fp.ci.as_ref()),
                        fp.paper
                    );
                }
            }
            s.push_str("</table>\n");
        }
        s.push_str(
            "<h3>Welch's t-test, ICAC vs CACLA (over seeds; t &gt; 0: ICAC larger)</h3>\n<table>\n",
        );
        s.push_str("<tr><th>quantity</th><th>reward</th><th>period</th><th>n ICAC</th><th>n CACLA</th><th>t</th><th>df</th><th>p (two-sided)</th></tr>\n");
        for w in &self.welch {
            let (t, df, p) = match &w.test {
                Some(t) => (format!("{:.3}", t.t), format!("{:.2}", t.df), fmt_p(t.p)),
                None => ("n/a".into(), "n/a".into(), "n/a".into()),
            };
            let _ = writeln!(
                s,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{t}</td><td class=\"n\">{df}</td><td class=\"n\">{p}</td></tr>",
                w.quantity.key(),
                w.reward.as_str(),
                w.period.label(),
                w.n_icac,
                w.n_cacla
            );
        }
        s.push_str("</table>\n");
        s
    }
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().collect::<String>() + c.as_str(),
        None => String::new(),
    }
}
