//! Exact dynamic time warping of multivariate series, the scalar kernel.
//!
//! For series `a` (n × d) and `b` (m × d), row-major, the local cost of aligning point
//! `i` of `a` with point `j` of `b` is the weighted squared Euclidean distance
//! `c(i, j) = Σ_k w_k (a_ik − b_jk)²` (all `w_k = 1` by default). The accumulated cost
//! is `D(i, j) = c(i, j) + min(D(i−1, j), D(i, j−1), D(i−1, j−1))` with `D(0, 0) = c(0, 0)`;
//! the DTW distance is `√D(n−1, m−1)`, or `D(n−1, m−1)` itself with `squared`.
//!
//! **Band.** With a Sakoe-Chiba radius `r`, only cells near the diagonal are allowed.
//! For unequal lengths the band is widened by the length difference so that a path from
//! `(0, 0)` to `(n−1, m−1)` always exists, as tslearn defines it: for `n ≤ m`, row `i`
//! may use columns `max(0, i − r) ..= min(m − 1, i + (m − n) + r)`; for `n > m`, row `i`
//! may use columns `max(0, i − (n − m) − r) ..= min(m − 1, i + r)`. The band is
//! symmetric: cell `(i, j)` is allowed for `a` × `b` exactly when `(j, i)` is for `b` × `a`.
//! From one row to the next both limits grow by 0 or 1, which the kernels rely on.
//!
//! **Summation order.** Every kernel here and in [`crate::bounds`] sums the local cost
//! over `k = 0, 1, …, d−1` as `s += w_k · δ_k · δ_k` and accumulates along the path from
//! `(0, 0)`; that common order is what makes the lower bounds hold in floating point too,
//! not just in exact arithmetic (see `docs/dtw.md`).
//!
//! ```
//! use robomem_core::dtw::{dtw, DtwConfig, Series};
//! let a = [0.0, 1.0, 2.0];
//! let b = [0.0, 2.0];
//! let cfg = DtwConfig::new().squared(true);
//! assert_eq!(dtw(Series::new(&a, 1), Series::new(&b, 1), &cfg), 1.0);
//! ```

use crate::dtw_lanes::Isa;

/// One series: `len` points of `dim` coordinates, row-major.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// `len * dim` values, point after point.
    pub data: &'a [f64],
    /// Number of points.
    pub len: usize,
    /// Coordinates per point.
    pub dim: usize,
}

impl<'a> Series<'a> {
    /// A series over `data` with `dim` coordinates per point.
    ///
    /// # Panics
    /// If `data.len()` is not a multiple of `dim`, or `dim` is 0.
    pub fn new(data: &'a [f64], dim: usize) -> Self {
        assert!(
            dim > 0 && data.len() % dim == 0,
            "data must hold whole points"
        );
        Self {
            data,
            len: data.len() / dim,
            dim,
        }
    }

    /// Point `i`.
    #[inline]
    pub fn point(&self, i: usize) -> &'a [f64] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }
}

/// How DTW is computed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DtwConfig {
    /// Sakoe-Chiba radius (see the module docs), or `None` for no band.
    pub band: Option<usize>,
    /// Per-dimension weights of the local cost, or `None` for all ones.
    pub weights: Option<Vec<f64>>,
    /// Return the accumulated cost itself instead of its square root.
    pub squared: bool,
}

impl DtwConfig {
    /// The default: no band, unit weights, the square root of the cost.
    pub fn new() -> Self {
        Self::default()
    }

    /// With a Sakoe-Chiba radius.
    pub fn with_band(mut self, radius: usize) -> Self {
        self.band = Some(radius);
        self
    }

    /// With per-dimension weights.
    pub fn with_weights(mut self, weights: Vec<f64>) -> Self {
        self.weights = Some(weights);
        self
    }

    /// Returning the raw accumulated cost.
    pub fn squared(mut self, squared: bool) -> Self {
        self.squared = squared;
        self
    }

    /// The distance reported for an accumulated cost.
    #[inline]
    pub fn finish(&self, cost: f64) -> f64 {
        if self.squared {
            cost
        } else {
            cost.sqrt()
        }
    }
}

/// The columns row `i` may use, `(lo, hi)` inclusive, for lengths `n` × `m` (see the
/// module docs); everything when `radius` is `None`.
#[inline]
pub fn band_limits(i: usize, n: usize, m: usize, radius: Option<usize>) -> (usize, usize) {
    match radius {
        None => (0, m - 1),
        Some(r) if n <= m => (i.saturating_sub(r), (i + (m - n) + r).min(m - 1)),
        Some(r) => (i.saturating_sub((n - m) + r), (i + r).min(m - 1)),
    }
}

/// The local cost `Σ_k w_k (a_k − b_k)²`, summed over `k` in order.
#[inline]
pub fn local_cost(a: &[f64], b: &[f64], weights: Option<&[f64]>) -> f64 {
    match weights {
        None => unit_cost(a, b),
        Some(w) => weighted_cost(a, b, w),
    }
}

#[inline(always)]
fn unit_cost(a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for (x, y) in a.iter().zip(b) {
        let t = x - y;
        s += t * t;
    }
    s
}

#[inline(always)]
fn weighted_cost(a: &[f64], b: &[f64], w: &[f64]) -> f64 {
    let mut s = 0.0;
    for ((x, y), w) in a.iter().zip(b).zip(w) {
        let t = x - y;
        s += w * t * t;
    }
    s
}

#[inline(always)]
fn unit_cost3(a: &[f64], b: &[f64]) -> f64 {
    let (t0, t1, t2) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    let mut s = 0.0;
    s += t0 * t0;
    s += t1 * t1;
    s += t2 * t2;
    s
}

/// Calls `$body` with `$cost` bound to the local cost specialised for the dimension and
/// weights of `$cfg`, so that the kernels are monomorphised once per case and the inner
/// loop holds no branch on the configuration.
macro_rules! with_cost {
    ($cfg:expr, $dim:expr, |$cost:ident, $d:ident| $body:expr) => {
        match ($cfg.weights.as_deref(), $dim) {
            (None, 3) => {
                // A literal dimension: the point loop unrolls and its bounds checks go.
                let ($cost, $d) = (unit_cost3, 3);
                $body
            }
            (None, $d) => {
                let $cost = unit_cost;
                $body
            }
            (Some(w), $d) => {
                let $cost = |x: &[f64], y: &[f64]| weighted_cost(x, y, w);
                $body
            }
        }
    };
}

/// `min` for values that are never NaN (costs of finite data, or infinity): one
/// instruction, where `f64::min` also handles NaN. Exact, like any minimum.
#[inline(always)]
fn fmin(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

/// Reusable working memory of the row kernel: two rows of `m + 1` cells (a sentinel
/// column in front), so a range query allocates once per thread, not once per pair.
#[derive(Debug, Default, Clone)]
pub struct Rows {
    prev: Vec<f64>,
    curr: Vec<f64>,
}

impl Rows {
    /// Empty working memory; it grows to the longest series it meets.
    pub fn new() -> Self {
        Self::default()
    }
}

/// The accumulated cost `D(n−1, m−1)` of aligning `a` with `b`, or `f64::INFINITY` as
/// soon as every cell of a row exceeds `cutoff` (early abandoning: the final cost can
/// only be larger). Pass `f64::INFINITY` to never abandon.
///
/// # Panics
/// If a series is empty or the dimensions differ.
pub fn dtw_cost(a: Series<'_>, b: Series<'_>, cfg: &DtwConfig, cutoff: f64) -> f64 {
    dtw_cost_with(a, b, cfg, cutoff, None, &mut Rows::new())
}

/// [`dtw_cost`] with working memory `rows` and, optionally, a `tail` of lower bounds:
/// `tail[i]` must not exceed the cost any warping path accrues in rows `i..n` of `a`
/// (`tail.len() == n + 1`, `tail[n] == 0`), so that the kernel abandons after row `i` as
/// soon as every cell's `D(i, j) + tail[i + 1]` exceeds `cutoff`. The cost returned
/// when not abandoned is the same, bit for bit, as without a tail.
///
/// # Panics
/// If a series is empty, the dimensions differ, or `tail` has the wrong length.
pub fn dtw_cost_with(
    a: Series<'_>,
    b: Series<'_>,
    cfg: &DtwConfig,
    cutoff: f64,
    tail: Option<&[f64]>,
    rows: &mut Rows,
) -> f64 {
    assert!(a.len > 0 && b.len > 0, "series must not be empty");
    assert_eq!(a.dim, b.dim, "series must have the same dimension");
    if let Some(t) = tail {
        assert_eq!(t.len(), a.len + 1, "tail must have n + 1 entries");
    }
    with_cost!(cfg, a.dim, |cost, d| kernel(
        a, b, d, cfg.band, cutoff, tail, rows, cost
    ))
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn kernel<C: Fn(&[f64], &[f64]) -> f64>(
    a: Series<'_>,
    b: Series<'_>,
    d: usize,
    band: Option<usize>,
    cutoff: f64,
    tail: Option<&[f64]>,
    rows: &mut Rows,
    cost: C,
) -> f64 {
    let (n, m) = (a.len, b.len);
    // Cell j of a row lives at index j + 1; index j of the previous row, read as the
    // diagonal predecessor, is then always in range. Only the cells a row can read are
    // kept meaningful: the row's own band plus an infinite sentinel on each side, which
    // covers the next row's reads because the band limits grow by at most 1 per row.
    let Rows { prev, curr } = rows;
    prev.clear();
    prev.resize(m + 1, f64::INFINITY);
    curr.clear();
    curr.resize(m + 1, f64::INFINITY);
    prev[0] = 0.0; // the virtual D(−1, −1), so that D(0, 0) = c(0, 0)
    for i in 0..n {
        let (lo, hi) = band_limits(i, n, m, band);
        let ai = &a.data[i * d..(i + 1) * d];
        let bj = &b.data[lo * d..(hi + 1) * d];
        let up = &prev[lo..hi + 2];
        let out = &mut curr[lo..hi + 2];
        out[0] = f64::INFINITY;
        let mut left = f64::INFINITY;
        let mut row_min = f64::INFINITY;
        // Per cell: w[0] is D(i−1, j−1), w[1] is D(i−1, j). Their minimum does not
        // depend on the cell to the left, so only one min and one add are on the
        // dependency chain along the row.
        let cells = out[1..]
            .iter_mut()
            .zip(up.windows(2))
            .zip(bj.chunks_exact(d));
        for ((o, w), p) in cells {
            let v = cost(ai, p) + fmin(fmin(w[0], w[1]), left);
            *o = v;
            left = v;
            row_min = fmin(row_min, v);
        }
        if hi + 2 <= m {
            curr[hi + 2] = f64::INFINITY;
        }
        let rest = match tail {
            Some(t) => t[i + 1],
            None => 0.0,
        };
        if row_min + rest > cutoff {
            return f64::INFINITY;
        }
        std::mem::swap(prev, curr);
    }
    prev[m]
}

/// The DTW distance of `a` and `b` (see the module docs).
pub fn dtw(a: Series<'_>, b: Series<'_>, cfg: &DtwConfig) -> f64 {
    cfg.finish(dtw_cost(a, b, cfg, f64::INFINITY))
}

/// An optimal warping path of `a` and `b` from `(0, 0)` to `(n−1, m−1)` and its
/// accumulated cost `D(n−1, m−1)` (always the raw cost; apply [`DtwConfig::finish`]).
///
/// The accumulated costs of every cell in the band are kept (`O(n · band width)`
/// memory), then the path is traced back from `(n−1, m−1)`: from `(i, j)` it steps to
/// the predecessor of least accumulated cost, preferring on ties the diagonal
/// `(i−1, j−1)`, then `(i−1, j)`, then `(i, j−1)` — tslearn's rule. On the first row or
/// column there is only one predecessor.
///
/// # Panics
/// If a series is empty or the dimensions differ.
pub fn dtw_path(a: Series<'_>, b: Series<'_>, cfg: &DtwConfig) -> (Vec<(usize, usize)>, f64) {
    assert!(a.len > 0 && b.len > 0, "series must not be empty");
    assert_eq!(a.dim, b.dim, "series must have the same dimension");
    if cfg.band.is_none() {
        return full_path(a, b, cfg);
    }
    let (n, m) = (a.len, b.len);
    let limits: Vec<(usize, usize)> = (0..n).map(|i| band_limits(i, n, m, cfg.band)).collect();
    let mut offsets = Vec::with_capacity(n + 1);
    offsets.push(0usize);
    for &(lo, hi) in &limits {
        offsets.push(offsets.last().copied().unwrap_or(0) + hi - lo + 1);
    }
    let mut acc = vec![f64::INFINITY; offsets[n]];
    // D(i, j), infinite outside the band.
    let at = |acc: &[f64], i: usize, j: usize| -> f64 {
        let (lo, hi) = limits[i];
        if j < lo || j > hi {
            f64::INFINITY
        } else {
            acc[offsets[i] + j - lo]
        }
    };
    with_cost!(cfg, a.dim, |cost, _d| {
        for i in 0..n {
            let (lo, hi) = limits[i];
            let ai = a.point(i);
            let mut left = f64::INFINITY;
            for j in lo..=hi {
                let best = if i == 0 {
                    if j == 0 {
                        0.0
                    } else {
                        left
                    }
                } else {
                    let up = at(&acc, i - 1, j);
                    let diag = if j > 0 {
                        at(&acc, i - 1, j - 1)
                    } else {
                        f64::INFINITY
                    };
                    up.min(left).min(diag)
                };
                let v = cost(ai, b.point(j)) + best;
                acc[offsets[i] + j - lo] = v;
                left = v;
            }
        }
    });
    backtrack(n, m, |i, j| at(&acc, i, j))
}

/// [`dtw_path`] without a band: the same values and tie rule on a matrix padded with a
/// row and a column of `+∞` (and `D(−1, −1) = 0`), so that no cell needs a branch.
fn full_path(a: Series<'_>, b: Series<'_>, cfg: &DtwConfig) -> (Vec<(usize, usize)>, f64) {
    let (n, m) = (a.len, b.len);
    let w = m + 1;
    let mut acc = vec![f64::INFINITY; (n + 1) * w];
    acc[0] = 0.0;
    with_cost!(cfg, a.dim, |cost, _d| {
        for i in 0..n {
            let ai = a.point(i);
            let (above, here) = acc[i * w..(i + 2) * w].split_at_mut(w);
            let mut left = here[0];
            for j in 0..m {
                // The minimum of up, left and diag: exact in any order, so `left`, the
                // one on the critical path, comes last.
                let best = fmin(left, fmin(above[j + 1], above[j]));
                let v = cost(ai, b.point(j)) + best;
                here[j + 1] = v;
                left = v;
            }
        }
    });
    // D(i, j) is acc[(i + 1) * w + j + 1].
    backtrack(n, m, |i, j| acc[(i + 1) * w + j + 1])
}

/// Above this many cells per matrix, [`dtw_paths`] aligns one series at a time.
const GROUP_CELLS: usize = 1 << 22;

/// [`dtw_path`] of `a` against each series of `bs`, in order: the same paths and costs,
/// bit for bit. Without a band, the series share sweeps over the rows of `a`,
/// [`Isa::lanes`] at a time in SIMD lanes ([`crate::dtw_lanes::paths`]), so that the
/// additions and minima of independent matrices overlap instead of waiting on one
/// another (the recurrence of one matrix is a chain of dependent operations). Memory is
/// that many matrices of `(len(a) + 1) · (max len(b) + 1)` values.
///
/// # Panics
/// If a series is empty or the dimensions differ.
pub fn dtw_paths(
    a: Series<'_>,
    bs: &[Series<'_>],
    cfg: &DtwConfig,
) -> Vec<(Vec<(usize, usize)>, f64)> {
    let longest = bs.iter().map(|b| b.len).max().unwrap_or(0);
    if cfg.band.is_some() || (a.len + 1) * (longest + 1) > GROUP_CELLS {
        return bs.iter().map(|&b| dtw_path(a, b, cfg)).collect();
    }
    let isa = Isa::detect();
    let mut out = Vec::with_capacity(bs.len());
    for chunk in bs.chunks(isa.lanes()) {
        crate::dtw_lanes::paths(isa, a, chunk, cfg.weights.as_deref(), &mut out);
    }
    out
}

/// The path ending at `(n − 1, m − 1)` of the matrix `at`, by [`dtw_path`]'s tie rule
/// (diagonal, then up, then left), and its cost.
pub(crate) fn backtrack(
    n: usize,
    m: usize,
    at: impl Fn(usize, usize) -> f64,
) -> (Vec<(usize, usize)>, f64) {
    let total = at(n - 1, m - 1);
    let mut path = Vec::with_capacity(n + m - 1);
    let (mut i, mut j) = (n - 1, m - 1);
    path.push((i, j));
    while (i, j) != (0, 0) {
        (i, j) = if i == 0 {
            (0, j - 1)
        } else if j == 0 {
            (i - 1, 0)
        } else {
            let diag = at(i - 1, j - 1);
            let up = at(i - 1, j);
            let left = at(i, j - 1);
            if diag <= up && diag <= left {
                (i - 1, j - 1)
            } else if up <= left {
                (i - 1, j)
            } else {
                (i, j - 1)
            }
        };
        path.push((i, j));
    }
    path.reverse();
    (path, total)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The textbook O(nm) recurrence over a full matrix with a mask.
    fn naive(a: &[f64], b: &[f64], d: usize, band: Option<usize>) -> f64 {
        let (n, m) = (a.len() / d, b.len() / d);
        let mut acc = vec![vec![f64::INFINITY; m + 1]; n + 1];
        acc[0][0] = 0.0;
        for i in 0..n {
            for j in 0..m {
                let (lo, hi) = band_limits(i, n, m, band);
                if j < lo || j > hi {
                    continue;
                }
                let c: f64 = (0..d).map(|k| (a[i * d + k] - b[j * d + k]).powi(2)).sum();
                acc[i + 1][j + 1] = c + acc[i][j + 1].min(acc[i + 1][j]).min(acc[i][j]);
            }
        }
        acc[n][m].sqrt()
    }

    /// A random walk: `len` points of `d` coordinates with uniform steps in ±0.5
    /// (xorshift, deterministic per seed), shared by the DTW tests of several modules.
    pub(crate) fn walk(seed: u64, len: usize, d: usize) -> Vec<f64> {
        let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut acc = vec![0.0; d];
        let mut out = Vec::with_capacity(len * d);
        for _ in 0..len {
            for a in acc.iter_mut() {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                *a += (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                out.push(*a);
            }
        }
        out
    }

    pub(crate) fn series(seed: u64, len: usize, d: usize) -> Vec<f64> {
        let mut x = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (0..len * d)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect()
    }

    #[test]
    fn matches_the_naive_recurrence() {
        for (k, &(n, m)) in [(1, 1), (1, 7), (5, 5), (9, 4), (13, 30)]
            .iter()
            .enumerate()
        {
            for band in [None, Some(0), Some(2), Some(40)] {
                let a = series(k as u64, n, 3);
                let b = series(k as u64 + 100, m, 3);
                let got = dtw(
                    Series::new(&a, 3),
                    Series::new(&b, 3),
                    &DtwConfig::new().with_band_opt(band),
                );
                let want = naive(&a, &b, 3, band);
                assert!(
                    (got - want).abs() <= 1e-12 * want.max(1.0),
                    "{n}x{m} {band:?}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn hand_worked_example() {
        // a = 0, 1, 2 and b = 0, 2: the best path aligns 1 with either, cost 1.
        let (a, b) = ([0.0, 1.0, 2.0], [0.0, 2.0]);
        let cfg = DtwConfig::new().squared(true);
        assert_eq!(dtw(Series::new(&a, 1), Series::new(&b, 1), &cfg), 1.0);
    }

    #[test]
    fn abandons_above_the_cutoff_only() {
        let a = series(1, 20, 2);
        let b = series(2, 25, 2);
        let cfg = DtwConfig::new();
        let full = dtw_cost(Series::new(&a, 2), Series::new(&b, 2), &cfg, f64::INFINITY);
        assert_eq!(
            dtw_cost(Series::new(&a, 2), Series::new(&b, 2), &cfg, full),
            full
        );
        assert!(dtw_cost(Series::new(&a, 2), Series::new(&b, 2), &cfg, full * 0.5).is_infinite());
    }

    #[test]
    fn kernel_with_scratch_and_weights_matches_naive() {
        let mut rows = Rows::new();
        for (k, &(n, m)) in [(3, 17), (17, 3), (8, 8), (1, 5), (5, 1)]
            .iter()
            .enumerate()
        {
            for band in [None, Some(0), Some(1), Some(3)] {
                for d in [1, 2, 3, 4] {
                    let a = series(7 * k as u64 + d as u64, n, d);
                    let b = series(7 * k as u64 + 50, m, d);
                    let cfg = DtwConfig::new().with_band_opt(band).squared(true);
                    let got = dtw_cost_with(
                        Series::new(&a, d),
                        Series::new(&b, d),
                        &cfg,
                        f64::INFINITY,
                        None,
                        &mut rows,
                    );
                    let want = naive(&a, &b, d, band).powi(2);
                    assert!((got - want).abs() <= 1e-12 * want.max(1.0));
                    // Unit weights are the unweighted cost, bit for bit.
                    let w = cfg.clone().with_weights(vec![1.0; d]);
                    assert_eq!(dtw(Series::new(&a, d), Series::new(&b, d), &w), got);
                }
            }
        }
    }

    #[test]
    fn path_is_optimal_monotone_and_contiguous() {
        for (k, &(n, m)) in [(1, 1), (1, 6), (6, 1), (9, 14), (14, 9), (10, 10)]
            .iter()
            .enumerate()
        {
            for band in [None, Some(0), Some(2)] {
                let a = series(k as u64 + 11, n, 3);
                let b = series(k as u64 + 99, m, 3);
                let cfg = DtwConfig::new().with_band_opt(band);
                let (sa, sb) = (Series::new(&a, 3), Series::new(&b, 3));
                let (path, cost) = dtw_path(sa, sb, &cfg);
                assert_eq!(cost, dtw_cost(sa, sb, &cfg, f64::INFINITY));
                assert_eq!(path[0], (0, 0));
                assert_eq!(*path.last().unwrap(), (n - 1, m - 1));
                let mut along = 0.0;
                for (s, &(i, j)) in path.iter().enumerate() {
                    let (lo, hi) = band_limits(i, n, m, band);
                    assert!(lo <= j && j <= hi);
                    along += local_cost(sa.point(i), sb.point(j), None);
                    if s > 0 {
                        let (pi, pj) = path[s - 1];
                        assert!((i - pi, j - pj) != (0, 0) && i - pi <= 1 && j - pj <= 1);
                    }
                }
                assert!((along - cost).abs() <= 1e-12 * cost.max(1.0));
            }
        }
    }

    #[test]
    fn unbanded_path_equals_the_banded_sweep_over_the_whole_matrix() {
        // A radius past both lengths allows every cell: the banded implementation then
        // computes the unbanded problem, and both must agree bit for bit, ties included.
        for (k, &(n, m, d)) in [(1, 1, 1), (1, 7, 2), (7, 1, 3), (13, 21, 3), (30, 30, 5)]
            .iter()
            .enumerate()
        {
            let a = series(k as u64 + 5, n, d);
            let mut b = series(k as u64 + 50, m, d);
            b[..d].copy_from_slice(&a[..d]); // some exact ties
            let (sa, sb) = (Series::new(&a, d), Series::new(&b, d));
            for weights in [None, Some((0..d).map(|c| 1.0 + c as f64).collect())] {
                let full = DtwConfig {
                    band: None,
                    weights: weights.clone(),
                    squared: false,
                };
                let wide = DtwConfig {
                    band: Some(n + m),
                    weights,
                    squared: false,
                };
                let (p1, c1) = dtw_path(sa, sb, &full);
                let (p2, c2) = dtw_path(sa, sb, &wide);
                assert_eq!(p1, p2);
                assert_eq!(c1.to_bits(), c2.to_bits());
            }
        }
        let flat = [0.0; 12];
        let (p1, _) = dtw_path(
            Series::new(&flat[..4], 1),
            Series::new(&flat, 1),
            &DtwConfig::new(),
        );
        let wide = DtwConfig::new().with_band_opt(Some(100));
        let (p2, _) = dtw_path(Series::new(&flat[..4], 1), Series::new(&flat, 1), &wide);
        assert_eq!(p1, p2);
    }

    #[test]
    fn grouped_paths_equal_one_at_a_time() {
        // Mixed lengths (padding inside a group), a partial last group, ties, weights.
        for d in [1, 2, 3, 5] {
            let a = series(d as u64, 17, d);
            let mut bs: Vec<Vec<f64>> = (0..7)
                .map(|k| series(100 + k as u64 + d as u64, 3 + 5 * k, d))
                .collect();
            bs.push(vec![0.0; d]);
            bs[1][..d].copy_from_slice(&a[..d]);
            let views: Vec<Series<'_>> = bs.iter().map(|b| Series::new(b, d)).collect();
            for weights in [None, Some((0..d).map(|c| 0.5 + c as f64).collect())] {
                for band in [None, Some(2)] {
                    let cfg = DtwConfig {
                        band,
                        weights: weights.clone(),
                        squared: false,
                    };
                    let got = dtw_paths(Series::new(&a, d), &views, &cfg);
                    assert_eq!(got.len(), views.len());
                    for (g, &b) in got.iter().zip(&views) {
                        let want = dtw_path(Series::new(&a, d), b, &cfg);
                        assert_eq!(g.0, want.0);
                        assert_eq!(g.1.to_bits(), want.1.to_bits());
                    }
                }
            }
        }
    }

    #[test]
    fn path_breaks_ties_diagonal_first() {
        // Constant series: every path costs 0, so the tie rule alone decides.
        let (a, b) = ([1.0; 3], [1.0; 5]);
        let (path, cost) = dtw_path(Series::new(&a, 1), Series::new(&b, 1), &DtwConfig::new());
        assert_eq!(cost, 0.0);
        assert_eq!(path, vec![(0, 0), (0, 1), (0, 2), (1, 3), (2, 4)]);
    }

    #[test]
    fn tail_bound_abandons_without_changing_the_cost() {
        let a = series(3, 30, 3);
        let b = series(4, 40, 3);
        let cfg = DtwConfig::new();
        let (sa, sb) = (Series::new(&a, 3), Series::new(&b, 3));
        let full = dtw_cost(sa, sb, &cfg, f64::INFINITY);
        let zero = vec![0.0; 31];
        let mut rows = Rows::new();
        assert_eq!(
            dtw_cost_with(sa, sb, &cfg, full, Some(&zero), &mut rows),
            full
        );
        let big = vec![f64::INFINITY; 31];
        let mut big = big;
        big[30] = 0.0;
        assert!(dtw_cost_with(sa, sb, &cfg, full, Some(&big), &mut rows).is_infinite());
    }

    impl DtwConfig {
        fn with_band_opt(mut self, band: Option<usize>) -> Self {
            self.band = band;
            self
        }
    }
}
