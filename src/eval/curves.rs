//! eval::curves: learning curves across seeds (Fig. 2 b, c and the ICAC diagnostics): each run's
//! per-episode series is smoothed with a trailing moving average, the runs are cut to their common
//! length, and the mean and a +-1 standard-error band across seeds are taken per episode.

use super::stats;

/// A curve over episodes `0..len`: the mean across runs and a band around it.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// Per episode: mean across runs of the (smoothed) per-run values.
    pub mean: Vec<f64>,
    /// Per episode: `mean - SEM` (SEM = sample standard deviation across runs / sqrt(n)).
    pub low: Vec<f64>,
    /// Per episode: `mean + SEM`.
    pub high: Vec<f64>,
    /// Number of runs averaged.
    pub runs: usize,
}

impl Curve {
    /// Number of episodes on the curve.
    pub fn len(&self) -> usize {
        self.mean.len()
    }

    /// Whether the curve has no points.
    pub fn is_empty(&self) -> bool {
        self.mean.is_empty()
    }
}

/// Aggregates per-run series into a [`Curve`].
///
/// Each run is smoothed with [`stats::moving_average`] over `smooth` episodes (trailing window:
/// the point at episode `i` is the mean of episodes `i-smooth+1 ..= i`, shorter at the start).
/// Runs of unequal length are cut to the shortest, so every point averages the same runs.
/// `None` without runs or when the shortest run is empty.
pub fn aggregate(runs: &[Vec<f64>], smooth: usize) -> Option<Curve> {
    let len = runs.iter().map(Vec::len).min()?;
    if len == 0 {
        return None;
    }
    let smoothed: Vec<Vec<f64>> = runs
        .iter()
        .map(|r| stats::moving_average(&r[..len], smooth))
        .collect();
    let mut curve = Curve {
        mean: Vec::with_capacity(len),
        low: Vec::with_capacity(len),
        high: Vec::with_capacity(len),
        runs: runs.len(),
    };
    let mut column = Vec::with_capacity(runs.len());
    for i in 0..len {
        column.clear();
        column.extend(smoothed.iter().map(|r| r[i]));
        let m = stats::mean(&column).unwrap_or(f64::NAN);
        let se = stats::standard_error(&column).unwrap_or(0.0);
        curve.mean.push(m);
        curve.low.push(m - se);
        curve.high.push(m + se);
    }
    Some(curve)
}
