//! eval::plot: draws line plots with shaded bands (Fig. 2 b, c and the ICAC diagnostics) with
//! plotters, to SVG (text as SVG `<text>`, so no font file is needed) and to PNG (text drawn with
//! a TrueType font loaded at run time; without one the PNG is written without text). The layout
//! (ticks, labels, legend) is computed here so that no plotters call needs font metrics.

use super::curves::Curve;
use super::EvalError;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontTransform;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Where the PNG text font comes from.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum FontSource {
    /// The first of [`FONT_CANDIDATES`] that exists and parses.
    #[default]
    Auto,
    /// This TrueType/OpenType file.
    File(PathBuf),
    /// No font: PNGs are written without text (SVGs keep theirs).
    Disabled,
}

/// Font files tried by [`FontSource::Auto`], in order (Debian `fonts-dejavu-core` first).
pub const FONT_CANDIDATES: [&str; 5] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation/LiberationSans-Regular.ttf",
];

/// Fonts registered with plotters so far: (file, family name it was registered under).
static REGISTERED: Mutex<Vec<(PathBuf, String)>> = Mutex::new(Vec::new());

fn register(path: &Path) -> Option<String> {
    let mut reg = REGISTERED.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, name)) = reg.iter().find(|(p, _)| p == path) {
        return Some(name.clone());
    }
    let bytes = std::fs::read(path).ok()?;
    // plotters keeps `&'static` font data; each distinct file is leaked once per process.
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    let name = format!("sfa-icac-font-{}", reg.len());
    plotters::style::register_font(&name, FontStyle::Normal, bytes).ok()?;
    reg.push((path.to_path_buf(), name.clone()));
    Some(name)
}

/// Resolves `source` to a registered plotters font family and the file it came from; `None`
/// when no usable font was found (PNG text is then left out).
pub fn resolve_font(source: &FontSource) -> Option<(String, PathBuf)> {
    match source {
        FontSource::Disabled => None,
        FontSource::File(p) => register(p).map(|n| (n, p.clone())),
        FontSource::Auto => FONT_CANDIDATES.iter().find_map(|c| {
            let p = Path::new(c);
            if p.is_file() {
                register(p).map(|n| (n, p.to_path_buf()))
            } else {
                None
            }
        }),
    }
}

/// One line with its band.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Line colour (the band is the same colour, translucent).
    pub color: (u8, u8, u8),
    /// The data, plotted against episode `0..len`.
    pub curve: Curve,
}

/// A line plot: title, axis labels, a note under the plot (what the band means), the series.
#[derive(Clone, Debug)]
pub struct Figure {
    /// Title, top centre.
    pub title: String,
    /// x-axis label (with units).
    pub x_label: String,
    /// y-axis label (with units).
    pub y_label: String,
    /// One line under the title saying how the curves were made.
    pub note: String,
    /// The series; may be empty (the plot then says so).
    pub series: Vec<Series>,
    /// Names of the x positions `0, 1, ...` (a sweep's axis values), drawn as the x ticks
    /// instead of numbers; `None`: numeric ticks.
    pub x_categories: Option<Vec<String>>,
    /// The y range; `None`: the data's, padded.
    pub y_range: Option<(f64, f64)>,
    /// A horizontal reference line (grey) at this y, e.g. 0.5 = no difference.
    pub h_line: Option<f64>,
}

/// Image size in pixels (SVG and PNG).
pub const SIZE: (u32, u32) = (1000, 600);
const LEFT: i32 = 95;
const RIGHT: i32 = 200;

/// The right margin: room for the legend, [`RIGHT`] or wider for long labels (about 9 px a
/// character of the 17-px legend font; at most half the image).
fn right_margin(fig: &Figure) -> i32 {
    let longest = fig
        .series
        .iter()
        .map(|s| s.label.chars().count())
        .max()
        .unwrap_or(0);
    (60 + 9 * longest as i32).clamp(RIGHT, SIZE.0 as i32 / 2)
}
const TOP: i32 = 70;
const BOTTOM: i32 = 65;

/// "Nice" tick values covering `[lo, hi]`: steps of 1, 2 or 5 times a power of ten, about
/// `target` of them (Heckbert, "Nice numbers for graph labels", Graphics Gems 1990).
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    let s = format!("{v:.decimals$}");
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

/// The data range of a figure, padded by 5% (0..1 when empty or flat).
fn ranges(fig: &Figure) -> ((f64, f64), (f64, f64)) {
    let xmax = fig.series.iter().map(|s| s.curve.len()).max().unwrap_or(0);
    let x = match &fig.x_categories {
        // Half a position of margin either side, so the first and last values are not on the
        // frame.
        Some(c) => (-0.5, c.len().max(1) as f64 - 0.5),
        None => (0.0, (xmax.max(2) - 1) as f64),
    };
    if let Some((lo, hi)) = fig.y_range.filter(|(lo, hi)| lo < hi) {
        return (x, (lo, hi));
    }
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for s in &fig.series {
        for v in s.curve.low.iter().chain(&s.curve.high).chain(&s.curve.mean) {
            if v.is_finite() {
                lo = lo.min(*v);
                hi = hi.max(*v);
            }
        }
    }
    if !lo.is_finite() {
        return (x, (0.0, 1.0));
    }
    if hi - lo < 1e-9 {
        let d = if lo.abs() > 1e-9 { lo.abs() * 0.1 } else { 1.0 };
        return (x, (lo - d, hi + d));
    }
    let pad = 0.05 * (hi - lo);
    (x, (lo - pad, hi + pad))
}

fn plot_err<E: std::error::Error + Send + Sync>(what: &str, e: DrawingAreaErrorKind<E>) -> String {
    format!("{what}: {e}")
}

/// Calls `put` for every pixel of the segment `a`-`b` (Bresenham 1965, all octants): each
/// pixel touches the previous one, so a polyline drawn with it has no gaps.
fn bresenham(a: (i32, i32), b: (i32, i32), put: &mut impl FnMut(i32, i32)) {
    let (mut x, mut y) = a;
    let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
    let (sx, sy) = ((b.0 - a.0).signum(), (b.1 - a.1).signum());
    let mut err = dx + dy;
    loop {
        put(x, y);
        if (x, y) == b {
            return;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// Draws `fig` on `root`. `family` is the font family for text; `None` leaves all text out.
/// The runs of consecutive positions where a curve's mean and band are all finite (a sweep's
/// cells not run yet are gaps, not zeros).
fn finite_segments(c: &Curve) -> Vec<Vec<usize>> {
    let mut out: Vec<Vec<usize>> = Vec::new();
    let mut cur = Vec::new();
    for i in 0..c.len() {
        let ok = [c.mean.get(i), c.low.get(i), c.high.get(i)]
            .iter()
            .all(|v| v.is_some_and(|v| v.is_finite()));
        if ok {
            cur.push(i);
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    family: Option<&str>,
    raster: bool,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| plot_err("background", e))?;
    let (w, h) = root.dim_in_pixel();
    let ((x0, x1), (y0, y1)) = ranges(fig);
    let chart = ChartBuilder::on(root)
        .margin_left(LEFT as u32)
        .margin_right(right_margin(fig) as u32)
        .margin_top(TOP as u32)
        .margin_bottom(BOTTOM as u32)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| plot_err("chart", e))?;
    let area = chart.plotting_area();
    let grid = RGBColor(225, 225, 225);
    let xticks = match &fig.x_categories {
        Some(c) => (0..c.len()).map(|i| i as f64).collect(),
        None => nice_ticks(x0, x1, 8),
    };
    let yticks = nice_ticks(y0, y1, 7);
    for &t in &xticks {
        area.draw(&PathElement::new(vec![(t, y0), (t, y1)], grid))
            .map_err(|e| plot_err("grid", e))?;
    }
    for &t in &yticks {
        area.draw(&PathElement::new(vec![(x0, t), (x1, t)], grid))
            .map_err(|e| plot_err("grid", e))?;
    }
    if let Some(y) = fig.h_line.filter(|y| (y0..=y1).contains(y)) {
        area.draw(&PathElement::new(
            vec![(x0, y), (x1, y)],
            RGBColor(120, 120, 120).stroke_width(2),
        ))
        .map_err(|e| plot_err("reference line", e))?;
    }
    // With categories on x, the series sit side by side around each position (so that equal
    // values stay visible) and their CIs are error bars.
    let m = fig.series.len();
    let dodge = |k: usize| match fig.x_categories {
        Some(_) if m > 1 => (k as f64 - (m - 1) as f64 / 2.0) * (0.3 / m as f64),
        _ => 0.0,
    };
    for (k, s) in fig.series.iter().enumerate() {
        let c = RGBColor(s.color.0, s.color.1, s.color.2);
        for seg in finite_segments(&s.curve) {
            // A lone point's band, or any band over categories, is an error bar.
            if seg.len() == 1 || fig.x_categories.is_some() {
                for &i in &seg {
                    let x = i as f64 + dodge(k);
                    area.draw(&PathElement::new(
                        vec![(x, s.curve.low[i]), (x, s.curve.high[i])],
                        c.stroke_width(2),
                    ))
                    .map_err(|e| plot_err("error bar", e))?;
                }
                continue;
            }
            let mut poly: Vec<(f64, f64)> =
                seg.iter().map(|&i| (i as f64, s.curve.high[i])).collect();
            poly.extend(seg.iter().rev().map(|&i| (i as f64, s.curve.low[i])));
            area.draw(&Polygon::new(poly, c.mix(0.22).filled()))
                .map_err(|e| plot_err("band", e))?;
        }
    }
    for (k, s) in fig.series.iter().enumerate() {
        let c = RGBColor(s.color.0, s.color.1, s.color.2);
        for seg in finite_segments(&s.curve) {
            let pts: Vec<(f64, f64)> = seg
                .iter()
                .map(|&i| (i as f64 + dodge(k), s.curve.mean[i]))
                .collect();
            if fig.x_categories.is_some() {
                for p in &pts {
                    area.draw(&Circle::new(*p, 5, c.filled()))
                        .map_err(|e| plot_err("marker", e))?;
                }
            }
            if raster {
                // On a bitmap, plotters draws 1-px lines anti-aliased (Wu's algorithm: steep
                // segments become faint, broken strokes) and 2-px lines as polygons (spikes at
                // sharp corners that the data does not have). Solid Bresenham segments at four
                // offsets make a 2-px line with neither.
                let px: Vec<(i32, i32)> = pts.iter().map(|p| chart.backend_coord(p)).collect();
                let mut put = |x: i32, y: i32| {
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        let _ = root.draw_pixel((x + dx, y + dy), &c);
                    }
                };
                if let [only] = px[..] {
                    put(only.0, only.1);
                }
                for seg in px.windows(2) {
                    bresenham(seg[0], seg[1], &mut put);
                }
            } else {
                area.draw(&PathElement::new(pts, c.stroke_width(2)))
                    .map_err(|e| plot_err("line", e))?;
            }
        }
    }
    // Frame and tick marks, in pixels.
    // Frame and tick marks, in pixels.
    let (px0, py1) = chart.backend_coord(&(x0, y0));
    let (px1, py0) = chart.backend_coord(&(x1, y1));
    root.draw(&Rectangle::new(
        [(px0, py0), (px1, py1)],
        BLACK.stroke_width(1),
    ))
    .map_err(|e| plot_err("frame", e))?;
    for &t in &xticks {
        let (px, _) = chart.backend_coord(&(t, y0));
        root.draw(&PathElement::new(vec![(px, py1), (px, py1 + 5)], BLACK))
            .map_err(|e| plot_err("ticks", e))?;
    }
    for &t in &yticks {
        let (_, py) = chart.backend_coord(&(x0, t));
        root.draw(&PathElement::new(vec![(px0 - 5, py), (px0, py)], BLACK))
            .map_err(|e| plot_err("ticks", e))?;
    }
    // Legend, right of the plot: a line sample per series.
    let lx = px1 + 15;
    for (i, s) in fig.series.iter().enumerate() {
        let c = RGBColor(s.color.0, s.color.1, s.color.2);
        let ly = py0 + 14 + 28 * i as i32;
        root.draw(&Rectangle::new(
            [(lx, ly - 7), (lx + 28, ly + 7)],
            c.mix(0.22).filled(),
        ))
        .map_err(|e| plot_err("legend", e))?;
        root.draw(&PathElement::new(
            vec![(lx, ly), (lx + 28, ly)],
            c.stroke_width(2),
        ))
        .map_err(|e| plot_err("legend", e))?;
    }
    let Some(family) = family else {
        return Ok(());
    };
    let text = |size: f64, h: HPos, v: VPos| {
        TextStyle::from((family, size).into_font())
            .color(&BLACK)
            .pos(Pos::new(h, v))
    };
    let put = |s: &str, style: &TextStyle, at: (i32, i32)| {
        root.draw_text(s, style, at)
            .map_err(|e| plot_err("text", e))
    };
    put(
        &fig.title,
        &text(27.0, HPos::Center, VPos::Top),
        ((w / 2) as i32, 12),
    )?;
    put(
        &fig.note,
        &text(16.0, HPos::Center, VPos::Top).color(&RGBColor(70, 70, 70)),
        ((w / 2) as i32, 42),
    )?;
    let xstep = if xticks.len() > 1 {
        xticks[1] - xticks[0]
    } else {
        1.0
    };
    let ystep = if yticks.len() > 1 {
        yticks[1] - yticks[0]
    } else {
        1.0
    };
    for &t in &xticks {
        let (px, _) = chart.backend_coord(&(t, y0));
        let label = match &fig.x_categories {
            Some(c) => c.get(t as usize).cloned().unwrap_or_default(),
            None => tick_label(t, xstep),
        };
        put(&label, &text(17.0, HPos::Center, VPos::Top), (px, py1 + 8))?;
    }
    for &t in &yticks {
        let (_, py) = chart.backend_coord(&(x0, t));
        put(
            &tick_label(t, ystep),
            &text(17.0, HPos::Right, VPos::Center),
            (px0 - 8, py),
        )?;
    }
    put(
        &fig.x_label,
        &text(20.0, HPos::Center, VPos::Bottom),
        ((px0 + px1) / 2, h as i32 - 12),
    )?;
    put(
        &fig.y_label,
        &text(20.0, HPos::Center, VPos::Top).transform(FontTransform::Rotate270),
        (18, (py0 + py1) / 2),
    )?;
    for (i, s) in fig.series.iter().enumerate() {
        let ly = py0 + 14 + 28 * i as i32;
        put(
            &s.label,
            &text(17.0, HPos::Left, VPos::Center),
            (lx + 36, ly),
        )?;
    }
    if fig.series.is_empty() {
        put(
            "no complete runs",
            &text(24.0, HPos::Center, VPos::Center),
            ((px0 + px1) / 2, (py0 + py1) / 2),
        )?;
    }
    Ok(())
}

/// Renders `fig` as an SVG document (text uses the generic `sans-serif` family).
pub fn render_svg(fig: &Figure) -> Result<String, EvalError> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, SIZE).into_drawing_area();
        draw(&root, fig, Some("sans-serif"), false).map_err(|message| EvalError::Plot {
            title: fig.title.clone(),
            message,
        })?;
        root.present().map_err(|e| EvalError::Plot {
            title: fig.title.clone(),
            message: e.to_string(),
        })?;
    }
    Ok(out)
}

/// Renders `fig` as a PNG file's bytes; `family` from [`resolve_font`], `None` for no text.
pub fn render_png(fig: &Figure, family: Option<&str>) -> Result<Vec<u8>, EvalError> {
    let (w, h) = SIZE;
    let mut rgb = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        draw(&root, fig, family, true).map_err(|message| EvalError::Plot {
            title: fig.title.clone(),
            message,
        })?;
        root.present().map_err(|e| EvalError::Plot {
            title: fig.title.clone(),
            message: e.to_string(),
        })?;
    }
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header()?;
        writer.write_image_data(&rgb)?;
        writer.finish()?;
    }
    Ok(png_bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A noisy learning curve over 1,000 episodes with a stretch of sharp zigzags: what made
    /// plotters' 2-px bitmap lines break into strokes and grow spikes.
    fn noisy() -> Figure {
        let mut mean = Vec::new();
        let (mut x, mut s) = (150.0f64, 1u64);
        for i in 0..1000 {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let r = (s >> 33) as f64 / (1u64 << 31) as f64 - 0.5;
            x = x * 0.97 + (40.0 + 100.0 * (-(i as f64) / 150.0).exp()) * 0.03 + r * 6.0;
            mean.push(if (600..640).contains(&i) {
                x + if i % 2 == 0 { 30.0 } else { -30.0 }
            } else {
                x
            });
        }
        let curve = Curve {
            low: mean.iter().map(|m| m - 5.0).collect(),
            high: mean.iter().map(|m| m + 5.0).collect(),
            mean,
            runs: 3,
        };
        Figure {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            note: String::new(),
            series: vec![Series {
                label: String::new(),
                color: (200, 30, 30),
                curve,
            }],
            x_categories: None,
            y_range: None,
            h_line: None,
        }
    }

    #[test]
    fn the_png_line_is_unbroken_and_stays_within_the_data() {
        let fig = noisy();
        let png = render_png(&fig, None).unwrap();
        let mut reader = png::Decoder::new(std::io::Cursor::new(&png))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        let (w, h) = (info.width as i32, info.height as i32);
        let line = |x: i32, y: i32| {
            let i = 3 * (y * w + x) as usize;
            buf[i..i + 3] == [200, 30, 30]
        };
        // Where each episode's value falls, in pixels (the chart maps the ranges linearly
        // onto the area inside the margins).
        let ((x0, x1), (y0, y1)) = ranges(&fig);
        let (left, right, top, bottom) = (LEFT, w - right_margin(&fig), TOP, h - BOTTOM);
        let to_px = |i: f64, v: f64| {
            (
                left as f64 + (i - x0) / (x1 - x0) * (right - left) as f64,
                top as f64 + (y1 - v) / (y1 - y0) * (bottom - top) as f64,
            )
        };
        let pts: Vec<(f64, f64)> = fig.series[0]
            .curve
            .mean
            .iter()
            .enumerate()
            .map(|(i, &v)| to_px(i as f64, v))
            .collect();
        let (first, last) = (pts[0].0.ceil() as i32 + 2, pts[999].0.floor() as i32 - 2);
        let mut prev: Option<(i32, i32)> = None;
        for x in first..=last {
            let rows: Vec<i32> = (top..bottom).filter(|&y| line(x, y)).collect();
            let (lo, hi) = (
                *rows
                    .first()
                    .unwrap_or_else(|| panic!("column {x}: no line")),
                *rows.last().unwrap(),
            );
            // No gap inside a column's run of line pixels, and each column touches the last.
            assert_eq!(
                rows.len() as i32,
                hi - lo + 1,
                "column {x}: a gap in {rows:?}"
            );
            if let Some((plo, phi)) = prev {
                assert!(
                    lo <= phi + 1 && hi + 1 >= plo,
                    "columns {} and {x} do not touch: {plo}..={phi}, then {rows:?}",
                    x - 1
                );
            }
            prev = Some((lo, hi));
            // No spike: every line pixel is within the data of the neighbouring columns (5 px
            // of slack: the line's width and the rounding of the mapping).
            let near: Vec<f64> = pts
                .iter()
                .filter(|p| (p.0 - x as f64).abs() <= 2.0)
                .map(|p| p.1)
                .collect();
            let (dmin, dmax) = near
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), &y| (a.min(y), b.max(y)));
            assert!(
                lo as f64 >= dmin - 5.0 && hi as f64 <= dmax + 5.0,
                "column {x}: line rows {lo}..={hi}, data {dmin:.1}..={dmax:.1}"
            );
        }
    }
}
