//! Lower bounds of the accumulated DTW cost, for pruning range queries exactly.
//!
//! Both bounds are of the raw accumulated cost `D(n−1, m−1)` (squared units) under the
//! same configuration (band, weights) as [`crate::dtw`]; `docs/dtw.md` proves them.
//!
//! - **LB_Kim** ([`lb_kim`]): every warping path starts at `(0, 0)` and ends at
//!   `(n−1, m−1)`, two distinct cells unless `n = m = 1`, so
//!   `c(0, 0) + c(n−1, m−1) ≤ D(n−1, m−1)` (just `c(0, 0)` when `n = m = 1`). Both cells
//!   are inside every Sakoe-Chiba band.
//! - **Envelope bound** ([`lb_envelope`]), LB_Keogh generalised to `d` dimensions and
//!   unequal lengths: for row `i` of `a`, let `[L_ik, U_ik]` be the range of `b_jk` over
//!   the columns `j` that row `i` may use (all of `b` without a band). Every warping
//!   path visits each row at least once, at a cell whose cost is at least the weighted
//!   squared distance of `a_i` to the box `Π_k [L_ik, U_ik]`, so
//!   `Σ_i Σ_k w_k · dist(a_ik, [L_ik, U_ik])² ≤ D(n−1, m−1)`. The bound is not symmetric;
//!   `max(LB(a, b), LB(b, a))` is tighter and the band is symmetric, so both are valid.
//!
//! Each bound is summed in the order the kernel sums the path, term by term no larger
//! than the path's, and floating-point addition and multiplication are monotone; so the
//! computed bound never exceeds the computed DTW cost, not just in exact arithmetic.
//!
//! ```
//! use robomem_core::bounds::{lb_envelope, lb_kim};
//! use robomem_core::dtw::{dtw_cost, DtwConfig, Series};
//! let a = [0.0, 0.0, 1.0, 2.0, 0.5, 0.0];
//! let b = [3.0, 0.0, 2.5, 1.0];
//! let (a, b) = (Series::new(&a, 2), Series::new(&b, 2));
//! let cfg = DtwConfig::new();
//! let cost = dtw_cost(a, b, &cfg, f64::INFINITY);
//! assert!(lb_kim(a, b, &cfg) <= cost);
//! assert!(lb_envelope(a, b, &cfg) <= cost);
//! ```

use crate::dtw::{band_limits, local_cost, DtwConfig, Series};

/// LB_Kim on the first and last points: `c(0, 0) + c(n−1, m−1)`, or `c(0, 0)` when
/// both series have one point.
///
/// # Panics
/// If a series is empty or the dimensions differ.
pub fn lb_kim(a: Series<'_>, b: Series<'_>, cfg: &DtwConfig) -> f64 {
    assert!(a.len > 0 && b.len > 0, "series must not be empty");
    assert_eq!(a.dim, b.dim, "series must have the same dimension");
    let w = cfg.weights.as_deref();
    let first = local_cost(a.point(0), b.point(0), w);
    if a.len == 1 && b.len == 1 {
        first
    } else {
        first + local_cost(a.point(a.len - 1), b.point(b.len - 1), w)
    }
}

/// Working memory of the envelope bound, reused from pair to pair.
#[derive(Debug, Default, Clone)]
pub struct Envelope {
    /// `L_ik`, row-major `n × d`.
    pub lower: Vec<f64>,
    /// `U_ik`, row-major `n × d`.
    pub upper: Vec<f64>,
    deque: Vec<usize>,
}

impl Envelope {
    /// Empty working memory.
    pub fn new() -> Self {
        Self::default()
    }

    /// Fills `lower` and `upper` with the envelope of `b` over the columns each of the
    /// `n` rows of a series of length `n` may use under `band`.
    ///
    /// Sliding-window minimum and maximum with a monotone queue, `O((n + m) · d)`: the
    /// windows `band_limits(i, …)` move right monotonically as `i` grows.
    pub fn compute(&mut self, b: Series<'_>, n: usize, band: Option<usize>) {
        let (m, d) = (b.len, b.dim);
        self.lower.clear();
        self.lower.resize(n * d, 0.0);
        self.upper.clear();
        self.upper.resize(n * d, 0.0);
        if band.is_none() {
            // Every row sees all of b: one box, repeated.
            for k in 0..d {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for j in 0..m {
                    let v = b.data[j * d + k];
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
                for i in 0..n {
                    self.lower[i * d + k] = lo;
                    self.upper[i * d + k] = hi;
                }
            }
            return;
        }
        for k in 0..d {
            for upper in [false, true] {
                // Indices of b in the window, their values monotone (decreasing for the
                // maximum, increasing for the minimum); a Vec with a moving head, since
                // each index is pushed once.
                self.deque.clear();
                let mut head = 0;
                let mut next = 0; // the next column to push
                for i in 0..n {
                    let (lo, hi) = band_limits(i, n, m, band);
                    while next <= hi {
                        let v = b.data[next * d + k];
                        while self.deque.len() > head {
                            let last = b.data[self.deque[self.deque.len() - 1] * d + k];
                            let dominated = if upper { last <= v } else { last >= v };
                            if !dominated {
                                break;
                            }
                            self.deque.pop();
                        }
                        self.deque.push(next);
                        next += 1;
                    }
                    while self.deque[head] < lo {
                        head += 1;
                    }
                    let v = b.data[self.deque[head] * d + k];
                    if upper {
                        self.upper[i * d + k] = v;
                    } else {
                        self.lower[i * d + k] = v;
                    }
                }
            }
        }
    }

    /// The envelope bound of `a` against the envelope last computed (for `a.len` rows),
    /// writing each row's term to `rows` (`a.len` entries) and returning their sum in
    /// row order.
    pub fn bound_rows(&self, a: Series<'_>, cfg: &DtwConfig, rows: &mut Vec<f64>) -> f64 {
        let d = a.dim;
        assert_eq!(
            self.lower.len(),
            a.len * d,
            "envelope computed for another length"
        );
        rows.clear();
        let w = cfg.weights.as_deref();
        let mut total = 0.0;
        for i in 0..a.len {
            let ai = a.point(i);
            let (lo, hi) = (
                &self.lower[i * d..(i + 1) * d],
                &self.upper[i * d..(i + 1) * d],
            );
            // The same expression as the local cost, with b_jk replaced by the nearest
            // end of [L_ik, U_ik]: term by term no larger in floating point too.
            let mut s = 0.0;
            for k in 0..d {
                let x = ai[k];
                let t = if x > hi[k] {
                    x - hi[k]
                } else if x < lo[k] {
                    x - lo[k]
                } else {
                    0.0
                };
                s += match w {
                    None => t * t,
                    Some(w) => w[k] * t * t,
                };
            }
            rows.push(s);
            total += s;
        }
        total
    }
}

/// The envelope bound `LB(a, b)` (see the module docs). For repeated use, keep an
/// [`Envelope`] and call [`Envelope::compute`] and [`Envelope::bound_rows`].
///
/// # Panics
/// If a series is empty or the dimensions differ.
pub fn lb_envelope(a: Series<'_>, b: Series<'_>, cfg: &DtwConfig) -> f64 {
    assert!(a.len > 0 && b.len > 0, "series must not be empty");
    assert_eq!(a.dim, b.dim, "series must have the same dimension");
    let mut env = Envelope::new();
    env.compute(b, a.len, cfg.band);
    env.bound_rows(a, cfg, &mut Vec::new())
}

/// `max(LB(a, b), LB(b, a))`, the symmetric envelope bound.
///
/// # Panics
/// If a series is empty or the dimensions differ.
pub fn lb_envelope_symmetric(a: Series<'_>, b: Series<'_>, cfg: &DtwConfig) -> f64 {
    lb_envelope(a, b, cfg).max(lb_envelope(b, a, cfg))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dtw::dtw_cost;
    use crate::dtw::tests::series;

    /// The envelope by brute force: min and max of b over each row's columns.
    fn brute_envelope(b: Series<'_>, n: usize, band: Option<usize>) -> (Vec<f64>, Vec<f64>) {
        let d = b.dim;
        let (mut lo, mut hi) = (vec![f64::INFINITY; n * d], vec![f64::NEG_INFINITY; n * d]);
        for i in 0..n {
            let (l, h) = band_limits(i, n, b.len, band);
            for j in l..=h {
                for k in 0..d {
                    lo[i * d + k] = lo[i * d + k].min(b.data[j * d + k]);
                    hi[i * d + k] = hi[i * d + k].max(b.data[j * d + k]);
                }
            }
        }
        (lo, hi)
    }

    #[test]
    fn envelope_matches_brute_force() {
        let mut env = Envelope::new();
        for (n, m) in [(1, 1), (1, 9), (9, 1), (7, 20), (20, 7), (12, 12)] {
            for band in [None, Some(0), Some(1), Some(4), Some(50)] {
                let b = series((n * 31 + m) as u64, m, 3);
                let sb = Series::new(&b, 3);
                env.compute(sb, n, band);
                let (lo, hi) = brute_envelope(sb, n, band);
                assert_eq!(env.lower, lo, "{n}x{m} {band:?}");
                assert_eq!(env.upper, hi, "{n}x{m} {band:?}");
            }
        }
    }

    #[test]
    fn bounds_never_exceed_the_cost() {
        let mut checked = 0;
        for seed in 0..300u64 {
            let n = 1 + (seed as usize * 7) % 23;
            let m = 1 + (seed as usize * 13) % 19;
            let d = 1 + (seed as usize) % 4;
            let a = series(seed, n, d);
            // Shifted so that some pairs are close and some far.
            let b: Vec<f64> = series(seed + 1000, m, d)
                .iter()
                .map(|v| v * 0.3 + (seed % 3) as f64 * 0.2)
                .collect();
            let (sa, sb) = (Series::new(&a, d), Series::new(&b, d));
            for band in [None, Some(0), Some(2)] {
                for weights in [None, Some((0..d).map(|k| 0.5 + k as f64).collect())] {
                    let cfg = DtwConfig {
                        band,
                        weights,
                        squared: true,
                    };
                    let cost = dtw_cost(sa, sb, &cfg, f64::INFINITY);
                    let kim = lb_kim(sa, sb, &cfg);
                    let env = lb_envelope_symmetric(sa, sb, &cfg);
                    // Exact in floating point, no tolerance.
                    assert!(kim <= cost, "kim {kim} > {cost}");
                    assert!(env <= cost, "envelope {env} > {cost}");
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 1800);
    }

    #[test]
    fn kim_is_tight_on_two_points() {
        // With one point against two, the path is exactly the two cells.
        let (a, b) = ([0.0], [1.0, 3.0]);
        let (sa, sb) = (Series::new(&a, 1), Series::new(&b, 1));
        let cfg = DtwConfig::new().squared(true);
        assert_eq!(lb_kim(sa, sb, &cfg), 10.0);
        assert_eq!(dtw_cost(sa, sb, &cfg, f64::INFINITY), 10.0);
        let one = [2.0];
        assert_eq!(lb_kim(sa, Series::new(&one, 1), &cfg), 4.0);
    }
}
