//! eval::stats: the arithmetic behind Table 1 and the curves: means, sample standard deviation,
//! Pearson's correlation, the trailing moving average, the percentile bootstrap confidence
//! interval over seeds, Welch's t-test and the Student-t CDF (via statrs's regularized
//! incomplete beta function); and the statistics of Agarwal et al. (2021): the interquartile
//! mean, the probability of improvement and the stratified bootstrap.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Arithmetic mean; `None` for an empty slice.
pub fn mean(xs: &[f64]) -> Option<f64> {
    if xs.is_empty() {
        None
    } else {
        Some(xs.iter().sum::<f64>() / xs.len() as f64)
    }
}

/// Unbiased sample variance `s^2 = sum (x_i - mean)^2 / (n - 1)`; `None` when `n < 2`.
pub fn sample_variance(xs: &[f64]) -> Option<f64> {
    if xs.len() < 2 {
        return None;
    }
    let m = mean(xs)?;
    Some(xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (xs.len() - 1) as f64)
}

/// Standard error of the mean, `s / sqrt(n)`; 0 for a single value, `None` for none.
pub fn standard_error(xs: &[f64]) -> Option<f64> {
    match xs.len() {
        0 => None,
        1 => Some(0.0),
        n => Some((sample_variance(xs)? / n as f64).sqrt()),
    }
}

/// Pearson's correlation `sum (a-ma)(b-mb) / sqrt(sum (a-ma)^2 sum (b-mb)^2)` over the common
/// length; `None` for fewer than 2 pairs or when either side is constant (undefined).
pub fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    let n = a.len().min(b.len());
    if n < 2 {
        return None;
    }
    let (a, b) = (&a[..n], &b[..n]);
    let (ma, mb) = (mean(a)?, mean(b)?);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    let r = sab / (saa * sbb).sqrt();
    r.is_finite().then_some(r)
}

/// Trailing moving average over `window` values: `y_i = mean(x_{max(0, i-window+1)} ..= x_i)`.
///
/// The first `window - 1` outputs average over the values seen so far (a shorter window), so the
/// output has the same length as the input and `y_i` only depends on episodes `<= i`. A window of
/// 0 or 1 returns the input unchanged.
pub fn moving_average(xs: &[f64], window: usize) -> Vec<f64> {
    let w = window.max(1);
    (0..xs.len())
        .map(|i| {
            let lo = (i + 1).saturating_sub(w);
            xs[lo..=i].iter().sum::<f64>() / (i + 1 - lo) as f64
        })
        .collect()
}

/// Linear-interpolation quantile (type 7, as R's default and numpy's `linear`) of sorted data.
pub fn quantile_sorted(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let h = (sorted.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = h.ceil() as usize;
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

/// A confidence interval for a mean.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ConfidenceInterval {
    /// Lower bound.
    pub low: f64,
    /// Upper bound.
    pub high: f64,
    /// True when it is degenerate because there was only one value (`low == high == value`).
    pub degenerate: bool,
}

/// Percentile bootstrap confidence interval of the mean of `values` (Efron & Tibshirani 1993,
/// ch. 13): draw `resamples` samples of size n with replacement from `values`, take each
/// sample's mean, and return the `(1-level)/2` and `(1+level)/2` quantiles of those means.
///
/// The generator is ChaCha8 seeded with `seed`, so the interval is reproducible. With one value
/// the interval is degenerate (`[x, x]`, flagged); with none it is `None`.
pub fn bootstrap_mean_ci(
    values: &[f64],
    resamples: usize,
    level: f64,
    seed: u64,
) -> Option<ConfidenceInterval> {
    // One stratum: the same draws, in the same order, as a plain bootstrap.
    stratified_bootstrap_ci(&[values], |s| mean(&s[0]), resamples, level, seed)
}

/// The result of Welch's unequal-variance t-test.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct WelchTest {
    /// `t = (mean_a - mean_b) / sqrt(s_a^2/n_a + s_b^2/n_b)`.
    pub t: f64,
    /// Welch–Satterthwaite degrees of freedom.
    pub df: f64,
    /// Two-sided p-value, `2 * (1 - F_t(|t|; df))`.
    pub p: f64,
}

/// Welch's t-test of `a` against `b` (Welch 1947; Satterthwaite 1946):
///
/// `t = (mean_a - mean_b) / sqrt(v_a + v_b)` with `v = s^2 / n`, and
/// `df = (v_a + v_b)^2 / (v_a^2 / (n_a - 1) + v_b^2 / (n_b - 1))`.
///
/// `None` when either sample has fewer than 2 values or both have zero variance (t undefined).
pub fn welch_t_test(a: &[f64], b: &[f64]) -> Option<WelchTest> {
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let va = sample_variance(a)? / na;
    let vb = sample_variance(b)? / nb;
    let se2 = va + vb;
    if se2 <= 0.0 || !se2.is_finite() {
        return None;
    }
    let t = (mean(a)? - mean(b)?) / se2.sqrt();
    let df = se2 * se2 / (va * va / (na - 1.0) + vb * vb / (nb - 1.0));
    let p = student_t_two_sided_p(t, df);
    Some(WelchTest { t, df, p })
}

/// Two-sided p-value `P(|T| >= |t|)` for Student's t with `df` degrees of freedom:
/// `I_{df/(df+t^2)}(df/2, 1/2)` (Abramowitz & Stegun 26.7.1 with 26.5.27).
/// NaN for a NaN `t` or `df` or `df <= 0`; 0 for an infinite `t`.
pub fn student_t_two_sided_p(t: f64, df: f64) -> f64 {
    incomplete_beta(df / (df + t * t), df / 2.0, 0.5).clamp(0.0, 1.0)
}

/// Student-t cumulative distribution function `F(t; df)`, for real `df > 0`:
/// `F(t) = 1 - I_{df/(df+t^2)}(df/2, 1/2) / 2` for `t >= 0` and `F(-t) = 1 - F(t)`
/// (Abramowitz & Stegun 26.7.1, 26.5.27).
/// NaN for a NaN `t` or `df` or `df <= 0`; 1 and 0 at `t = +-inf`.
pub fn student_t_cdf(t: f64, df: f64) -> f64 {
    let tail = 0.5 * incomplete_beta(df / (df + t * t), df / 2.0, 0.5);
    if t >= 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// The regularized incomplete beta function `I_x(a, b)`, from statrs (a well-kept crate, in
/// place of our former continued fraction; `tests/eval_stats.rs` checks it against mpmath);
/// NaN where it is undefined (`a <= 0`, `b <= 0`, `x` outside [0, 1] or NaN), never a panic.
fn incomplete_beta(x: f64, a: f64, b: f64) -> f64 {
    statrs::function::beta::checked_beta_reg(a, b, x).unwrap_or(f64::NAN)
}

/// The interquartile mean (Agarwal et al. 2021, "Deep RL at the edge of the statistical
/// precipice"): the mean of the middle half of the values, as rliable computes it with
/// `scipy.stats.trim_mean(x, 0.25)`: sort, cut `floor(n / 4)` values from each end, take the
/// mean of the rest (all of them when n < 4). `None` without values.
pub fn iqm(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let cut = v.len() / 4;
    mean(&v[cut..v.len() - cut])
}

/// The probability that a value drawn from `x` is below one drawn from `y`, ties counting
/// half: `(#{x_i < y_j} + #{x_i = y_j} / 2) / (n m)`, the Mann-Whitney U statistic over `n m`.
/// With steps per episode (fewer is better) this is the probability of improvement of `x`
/// over `y` (Agarwal et al. 2021, Sec. 4.3). `None` when either side is empty.
pub fn probability_below(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.is_empty() || y.is_empty() {
        return None;
    }
    let mut u = 0.0;
    for &a in x {
        for &b in y {
            u += if a < b {
                1.0
            } else if a == b {
                0.5
            } else {
                0.0
            };
        }
    }
    Some(u / (x.len() * y.len()) as f64)
}

/// Stratified percentile bootstrap CI of `statistic` (Agarwal et al. 2021, Sec. 4.1): each
/// resample draws every stratum's values again with replacement, independently and at the
/// stratum's own size, and evaluates `statistic` on the resampled strata; the interval is the
/// `(1 - level) / 2` and `(1 + level) / 2` quantiles of those values. Strata are the groups
/// whose sizes the experiment fixed (the runs of one task, or of one agent on one task).
/// ChaCha8 seeded with `seed`; degenerate (flagged) when every stratum has one value; `None`
/// when a stratum is empty or the statistic is not finite on the data.
pub fn stratified_bootstrap_ci(
    strata: &[&[f64]],
    statistic: impl Fn(&[Vec<f64>]) -> Option<f64>,
    resamples: usize,
    level: f64,
    seed: u64,
) -> Option<ConfidenceInterval> {
    if strata.is_empty() || strata.iter().any(|s| s.is_empty()) {
        return None;
    }
    let data: Vec<Vec<f64>> = strata.iter().map(|s| s.to_vec()).collect();
    let point = statistic(&data).filter(|v| v.is_finite())?;
    if strata.iter().all(|s| s.len() == 1) {
        return Some(ConfidenceInterval {
            low: point,
            high: point,
            degenerate: true,
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sample = data.clone();
    let mut values = Vec::with_capacity(resamples.max(1));
    for _ in 0..resamples.max(1) {
        for (s, out) in strata.iter().zip(sample.iter_mut()) {
            for o in out.iter_mut() {
                *o = s[rng.random_range(0..s.len())];
            }
        }
        if let Some(v) = statistic(&sample).filter(|v| v.is_finite()) {
            values.push(v);
        }
    }
    values.sort_by(f64::total_cmp);
    let alpha = (1.0 - level) / 2.0;
    Some(ConfidenceInterval {
        low: quantile_sorted(&values, alpha)?,
        high: quantile_sorted(&values, 1.0 - alpha)?,
        degenerate: false,
    })
}
