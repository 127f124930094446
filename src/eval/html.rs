//! eval::html: `index.html`, one self-contained page with Table 1, the runs used and left out,
//! and the figures (embedded by relative path to the SVG, linked to the PNG).

use super::load::{LeftOut, Run};
use super::table::Table1;
use std::fmt::Write as _;
use std::path::Path;

/// A figure as shown on the page.
pub struct PageFigure<'a> {
    /// File name of the SVG, relative to the page.
    pub svg: &'a str,
    /// File name of the PNG, relative to the page.
    pub png: &'a str,
    /// Caption.
    pub caption: &'a str,
}

/// Escapes `&`, `<`, `>` and `"` for HTML text and attributes.
pub fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            _ => o.push(c),
        }
    }
    o
}

fn rel(path: &Path, base: &Path) -> String {
    path.strip_prefix(base)
        .unwrap_or(path)
        .display()
        .to_string()
}

/// The page.
pub fn index_html(
    table: &Table1,
    aggregate: &super::aggregate::Aggregate,
    runs: &[Run],
    left_out: &[LeftOut],
    runs_dir: &Path,
    figures: &[PageFigure<'_>],
    notes: &[String],
) -> String {
    let mut s = String::new();
    s.push_str(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>sfa-icac evaluation: Table 1 and Fig. 2</title>\n<style>\n\
         body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}\n\
         table{border-collapse:collapse;margin:0.5em 0 1.5em}\n\
         th,td{border:1px solid #bbb;padding:3px 8px;font-size:14px}\n\
         th{background:#eee}td.n{text-align:right;font-variant-numeric:tabular-nums}\n\
         figure{margin:1.5em 0}figure img{max-width:100%;border:1px solid #ddd}\n\
         figcaption{font-size:14px;color:#444}code{font-size:13px}\n\
         </style>\n</head>\n<body>\n",
    );
    s.push_str("<h1>sfa-icac: evaluation against Hafez et al. (2018)</h1>\n");
    let _ = writeln!(
        s,
        "<p>Runs read from <code>{}</code>: {} used, {} left out.</p>",
        escape(&runs_dir.display().to_string()),
        runs.len(),
        left_out.len()
    );
    let _ = writeln!(
        s,
        "<h2>Table 1</h2>\n<p>Mean over seeds of each run's mean over all episodes (learning \
         speed) and over its last {} episodes (final performance); {}% percentile bootstrap \
         confidence interval over seeds ({} resamples); the paper's value (10 runs in V-REP) \
         beside ours.</p>",
        table.final_window,
        (table.confidence * 100.0).round(),
        table.bootstrap_resamples
    );
    s.push_str(&table.to_html());
    if !table.short_runs.is_empty() {
        s.push_str("<p>Runs shorter than the final window (final performance uses all their episodes):</p>\n<ul>\n");
        for r in &table.short_runs {
            let _ = writeln!(s, "<li>{}</li>", escape(r));
        }
        s.push_str("</ul>\n");
    }
    s.push_str(&aggregate.to_html());
    s.push_str("<h2>Figures</h2>\n");
    for f in figures {
        let _ = writeln!(
            s,
            "<figure><a href=\"{png}\"><img src=\"{svg}\" alt=\"{cap}\"></a>\
             <figcaption>{cap} (<a href=\"{svg}\">SVG</a>, <a href=\"{png}\">PNG</a>)</figcaption></figure>",
            svg = escape(f.svg),
            png = escape(f.png),
            cap = escape(f.caption)
        );
    }
    if !notes.is_empty() {
        s.push_str("<h2>Notes</h2>\n<ul>\n");
        for n in notes {
            let _ = writeln!(s, "<li>{}</li>", escape(n));
        }
        s.push_str("</ul>\n");
    }
    s.push_str("<h2>Runs used</h2>\n<table>\n<tr><th>reward</th><th>agent</th><th>seed</th><th>episodes</th><th>config hash</th><th>git revision</th><th>file</th></tr>\n");
    for r in runs {
        let _ = writeln!(
            s,
            "<tr><td>{}</td><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td><code>{}</code></td><td><code>{}</code></td><td><code>{}</code></td></tr>",
            r.reward.as_str(),
            r.agent.label(),
            r.seed,
            r.len(),
            escape(&r.config_hash),
            escape(&r.git_revision),
            escape(&rel(&r.path, runs_dir))
        );
    }
    s.push_str("</table>\n<h2>Runs left out</h2>\n");
    if left_out.is_empty() {
        s.push_str("<p>None.</p>\n");
    } else {
        s.push_str("<table>\n<tr><th>file</th><th>reason</th></tr>\n");
        for l in left_out {
            let _ = writeln!(
                s,
                "<tr><td><code>{}</code></td><td>{}</td></tr>",
                escape(&rel(&l.path, runs_dir)),
                escape(&l.reason)
            );
        }
        s.push_str("</table>\n");
    }
    s.push_str("</body>\n</html>\n");
    s
}
