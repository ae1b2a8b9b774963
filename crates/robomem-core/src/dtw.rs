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
//! may use columns `max(0, i − (n − m) − r) ..= min(m − 1, i + r)`.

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

/// The local cost `Σ_k w_k (a_k − b_k)²`.
#[inline]
pub fn local_cost(a: &[f64], b: &[f64], weights: Option<&[f64]>) -> f64 {
    match weights {
        None => a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum(),
        Some(w) => a
            .iter()
            .zip(b)
            .zip(w)
            .map(|((x, y), w)| w * (x - y) * (x - y))
            .sum(),
    }
}

/// The accumulated cost `D(n−1, m−1)` of aligning `a` with `b`, or `f64::INFINITY` as
/// soon as every cell of a row exceeds `cutoff` (early abandoning: the final cost can
/// only be larger). Pass `f64::INFINITY` to never abandon.
///
/// # Panics
/// If a series is empty or the dimensions differ.
pub fn dtw_cost(a: Series<'_>, b: Series<'_>, cfg: &DtwConfig, cutoff: f64) -> f64 {
    assert!(a.len > 0 && b.len > 0, "series must not be empty");
    assert_eq!(a.dim, b.dim, "series must have the same dimension");
    let (n, m) = (a.len, b.len);
    let w = cfg.weights.as_deref();
    let mut prev = vec![f64::INFINITY; m];
    let mut curr = vec![f64::INFINITY; m];
    for i in 0..n {
        let (lo, hi) = band_limits(i, n, m, cfg.band);
        let ai = a.point(i);
        let mut row_min = f64::INFINITY;
        // Cells outside this row's band stay infinite.
        if i > 0 {
            let (plo, phi) = band_limits(i - 1, n, m, cfg.band);
            for v in &mut curr[plo..=phi] {
                *v = f64::INFINITY;
            }
        }
        let mut left = f64::INFINITY;
        for j in lo..=hi {
            let c = local_cost(ai, b.point(j), w);
            let best = if i == 0 && j == 0 {
                0.0
            } else {
                let up = prev[j];
                let diag = if j > 0 { prev[j - 1] } else { f64::INFINITY };
                up.min(left).min(diag)
            };
            let d = c + best;
            curr[j] = d;
            left = d;
            row_min = row_min.min(d);
        }
        if row_min > cutoff {
            return f64::INFINITY;
        }
        std::mem::swap(&mut prev, &mut curr);
    }
    prev[m - 1]
}

/// The DTW distance of `a` and `b` (see the module docs).
pub fn dtw(a: Series<'_>, b: Series<'_>, cfg: &DtwConfig) -> f64 {
    cfg.finish(dtw_cost(a, b, cfg, f64::INFINITY))
}

#[cfg(test)]
mod tests {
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

    fn series(seed: u64, len: usize, d: usize) -> Vec<f64> {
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

    impl DtwConfig {
        fn with_band_opt(mut self, band: Option<usize>) -> Self {
            self.band = band;
            self
        }
    }
}
