//! The full matrix of DTW distances between two collections of series.
//!
//! `cdist(x, y)[i·m + j] = dtw(x_i, y_j)` (row-major, `n × m`), with the definition of
//! [`crate::dtw`]. With `y = None` the matrix of `x` against itself is symmetric with a
//! zero diagonal, and only the pairs `i < j` are computed.
//!
//! **Plan.** DTW is symmetric bit for bit (`(a − b)² = (b − a)²` exactly, and the band of
//! `n × m` is the transpose of the band of `m × n`), so each pair is oriented longer
//! series first. Pairs are then packed into lane groups for [`crate::dtw_lanes`]:
//! 1. pairs with exactly the same lengths `(n, m)`, `L` at a time: every lane does useful
//!    work and no band mask is needed;
//! 2. what is left of each exact-length class, sorted by `(n, m)` and cut into runs of
//!    `L`: lanes of nearly equal lengths share one sweep of the largest rectangle (exact,
//!    see [`crate::dtw_lanes`]), wasting only the cells outside each lane's own
//!    rectangle;
//! 3. the last fewer-than-`L` pairs go through the scalar kernel [`crate::dtw::dtw_cost`].
//!
//! With 300 series of random lengths 150–300 (the benchmark), step 1 holds few pairs
//! (each length occurs about twice), step 2 nearly all of them with a few per cent of
//! extra cells; [`plan_stats`] reports the split. Groups are computed in parallel with
//! rayon in a pool of `threads` workers.

use rayon::prelude::*;

use crate::dtw::{dtw_cost, DtwConfig, Series};
use crate::dtw_lanes::{self, Isa, Scratch};
use crate::Error;

/// One lane group: the pairs `(i, j, swapped)` it holds (`swapped`: `y_j` is the longer
/// series and goes in the first slot).
type Group = Vec<(usize, usize, bool)>;

/// How the pairs of a matrix were split, for benchmarks and reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlanStats {
    /// Pairs computed.
    pub pairs: usize,
    /// Pairs in full lane groups of exactly equal lengths (step 1).
    pub exact_lanes: usize,
    /// Pairs in full lane groups of sorted, nearly equal lengths (step 2).
    pub packed_lanes: usize,
    /// Pairs left to the scalar kernel (step 3).
    pub scalar: usize,
    /// Cells of the pairs' own DP rectangles, `Σ n_k m_k` (no band).
    pub cells: u64,
    /// Cells swept, counting every lane of every group over its group's rectangle.
    pub swept_cells: u64,
}

/// The DTW matrix of `x` against `y` (or against itself), row-major `n × m`, computed
/// with the best lane kernel of this CPU on `threads` workers (0: one per CPU).
///
/// # Panics
/// If a series is empty, the dimensions differ, or the weights do not match them.
///
/// # Examples
/// ```
/// use robomem_core::cdist::cdist;
/// use robomem_core::dtw::{DtwConfig, Series};
/// let (a, b, c) = ([0.0, 1.0, 2.0], [0.0, 2.0], [5.0]);
/// let x = [Series::new(&a, 1), Series::new(&b, 1), Series::new(&c, 1)];
/// let d = cdist(&x, None, &DtwConfig::new().squared(true), 1);
/// assert_eq!(d, vec![0.0, 1.0, 50.0, 1.0, 0.0, 34.0, 50.0, 34.0, 0.0]);
/// ```
pub fn cdist(
    x: &[Series<'_>],
    y: Option<&[Series<'_>]>,
    cfg: &DtwConfig,
    threads: usize,
) -> Vec<f64> {
    cdist_with_isa(x, y, cfg, threads, Isa::detect())
}

/// [`cdist`] with a given lane kernel, to compare them (benchmarks and tests).
///
/// # Panics
/// As [`cdist`], and if `isa` is not available on this CPU.
pub fn cdist_with_isa(
    x: &[Series<'_>],
    y: Option<&[Series<'_>]>,
    cfg: &DtwConfig,
    threads: usize,
    isa: Isa,
) -> Vec<f64> {
    check(x, y, cfg);
    let ys = y.unwrap_or(x);
    let (groups, rest) = plan(x, y, isa.lanes());
    let band = cfg.band;
    let weights = cfg.weights.as_deref();
    let compute = |scratch: &mut Scratch, g: &Group| -> Vec<f64> {
        let (a, b) = oriented(x, ys, g);
        let mut out = vec![0.0; g.len()];
        dtw_lanes::run(isa, &a, &b, band, weights, scratch, &mut out);
        out
    };
    let scalar = |&(i, j, _): &(usize, usize, bool)| dtw_cost(x[i], ys[j], cfg, f64::INFINITY);
    let (lane_costs, rest_costs) = costs(&groups, &rest, threads, compute, scalar);
    assemble(x, y, cfg, &groups, &lane_costs, &rest, &rest_costs)
}

/// [`cdist`] in single precision ([`crate::dtw_lanes::run_f32`]): `isa.lanes_f32()`
/// pairs per group (16 with AVX-512, 8 with AVX2), the last pairs in one partial group
/// rather than the scalar kernel, so that every entry is computed the same way. The
/// costs are returned as `f64` (the `f32` cost converted exactly, then its square root
/// in `f64` unless `cfg.squared`), within the bound of the module docs of
/// [`crate::dtw_lanes`] of the exact ones.
///
/// # Errors
/// [`Error::InvalidArgument`] if a value of `x` or `y` is beyond `f32`'s range
/// (`|v| > 3.4e38`), or if a pair's cost overflows it (then no result is returned, rather
/// than `+∞` for a finite distance).
///
/// # Panics
/// As [`cdist`], and if a series has 2²⁴ points or more.
pub fn cdist_f32(
    x: &[Series<'_>],
    y: Option<&[Series<'_>]>,
    cfg: &DtwConfig,
    threads: usize,
) -> Result<Vec<f64>, Error> {
    cdist_f32_with_isa(x, y, cfg, threads, Isa::detect())
}

/// [`cdist_f32`] with a given lane kernel, to compare them (benchmarks and tests).
///
/// # Errors
/// As [`cdist_f32`].
///
/// # Panics
/// As [`cdist_f32`], and if `isa` is not available on this CPU.
pub fn cdist_f32_with_isa(
    x: &[Series<'_>],
    y: Option<&[Series<'_>]>,
    cfg: &DtwConfig,
    threads: usize,
    isa: Isa,
) -> Result<Vec<f64>, Error> {
    check(x, y, cfg);
    for (what, set) in [("X", x), ("Y", y.unwrap_or(&[]))] {
        for (k, s) in set.iter().enumerate() {
            if let Some(at) = s
                .data
                .iter()
                .position(|v| v.is_nan() || v.abs() > f32::MAX as f64)
            {
                return Err(Error::InvalidArgument(format!(
                    "{what}[{k}]: value {:e} at point {} is beyond single precision \
                     (|v| <= {:e}); use precision \"f64\"",
                    s.data[at],
                    at / s.dim,
                    f32::MAX
                )));
            }
        }
    }
    let ys = y.unwrap_or(x);
    let (mut groups, rest) = plan(x, y, isa.lanes_f32());
    if !rest.is_empty() {
        groups.push(rest);
    }
    let band = cfg.band;
    let weights = cfg.weights.as_deref();
    let compute = |scratch: &mut Scratch<f32>, g: &Group| -> Vec<f64> {
        let (a, b) = oriented(x, ys, g);
        let mut out = vec![0.0; g.len()];
        dtw_lanes::run_f32(isa, &a, &b, band, weights, scratch, &mut out);
        out.into_iter().map(f64::from).collect()
    };
    let (lane_costs, _) = costs(&groups, &[], threads, compute, |_| 0.0);
    let pairs = groups.iter().flatten().zip(lane_costs.iter().flatten());
    let overflow = pairs
        .filter(|(_, c)| !c.is_finite())
        .map(|(&(i, j, _), _)| (i, j));
    if let Some((i, j)) = overflow.min() {
        return Err(Error::InvalidArgument(format!(
            "the DTW cost of X[{i}] and {}[{j}] overflows single precision \
             (> {:e}); use precision \"f64\"",
            if y.is_some() { "Y" } else { "X" },
            f32::MAX
        )));
    }
    Ok(assemble(x, y, cfg, &groups, &lane_costs, &[], &[]))
}

/// The pairs of group `g` as the lane kernels take them, the longer series first.
fn oriented<'a>(
    x: &[Series<'a>],
    ys: &[Series<'a>],
    g: &Group,
) -> (Vec<Series<'a>>, Vec<Series<'a>>) {
    g.iter()
        .map(|&(i, j, swapped)| {
            if swapped {
                (ys[j], x[i])
            } else {
                (x[i], ys[j])
            }
        })
        .unzip()
}

/// The accumulated costs of the groups (by `compute`, with one scratch per worker) and
/// of the pairs left (by `scalar`), on `threads` workers.
fn costs<S: Default + Send>(
    groups: &[Group],
    rest: &[(usize, usize, bool)],
    threads: usize,
    compute: impl Fn(&mut S, &Group) -> Vec<f64> + Sync + Send,
    scalar: impl Fn(&(usize, usize, bool)) -> f64 + Sync + Send,
) -> (Vec<Vec<f64>>, Vec<f64>) {
    if threads == 1 {
        let mut scratch = S::default();
        (
            groups.iter().map(|g| compute(&mut scratch, g)).collect(),
            rest.iter().map(scalar).collect(),
        )
    } else {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a rayon thread pool");
        pool.install(|| {
            (
                groups.par_iter().map_init(S::default, compute).collect(),
                rest.par_iter().map(scalar).collect(),
            )
        })
    }
}

/// The row-major matrix of the distances of the costs (mirrored when `y` is `None`).
fn assemble(
    x: &[Series<'_>],
    y: Option<&[Series<'_>]>,
    cfg: &DtwConfig,
    groups: &[Group],
    lane_costs: &[Vec<f64>],
    rest: &[(usize, usize, bool)],
    rest_costs: &[f64],
) -> Vec<f64> {
    let (n, m) = (x.len(), y.map_or(x.len(), <[_]>::len));
    let mut out = vec![0.0; n * m];
    let pairs = groups.iter().flatten().zip(lane_costs.iter().flatten());
    for (&(i, j, _), &c) in pairs.chain(rest.iter().zip(rest_costs)) {
        let v = cfg.finish(c);
        out[i * m + j] = v;
        if y.is_none() {
            out[j * m + i] = v;
        }
    }
    out
}

/// The split of the pairs of `cdist(x, y)` into lane groups of `lanes` pairs.
pub fn plan_stats(x: &[Series<'_>], y: Option<&[Series<'_>]>, lanes: usize) -> PlanStats {
    let ys = y.unwrap_or(x);
    let (groups, rest) = plan(x, y, lanes);
    let lens = |&(i, j, swapped): &(usize, usize, bool)| {
        if swapped {
            (ys[j].len, x[i].len)
        } else {
            (x[i].len, ys[j].len)
        }
    };
    let mut stats = PlanStats {
        scalar: rest.len(),
        ..PlanStats::default()
    };
    for g in &groups {
        let l: Vec<(usize, usize)> = g.iter().map(lens).collect();
        let uniform = l.iter().all(|&p| p == l[0]);
        if uniform {
            stats.exact_lanes += g.len();
        } else {
            stats.packed_lanes += g.len();
        }
        let rn = l.iter().map(|p| p.0).max().unwrap_or(0) as u64;
        let rm = l.iter().map(|p| p.1).max().unwrap_or(0) as u64;
        stats.swept_cells += rn * rm * lanes as u64;
        stats.cells += l.iter().map(|&(a, b)| (a * b) as u64).sum::<u64>();
    }
    for p in &rest {
        let (a, b) = lens(p);
        stats.cells += (a * b) as u64;
        stats.swept_cells += (a * b) as u64;
    }
    stats.pairs = stats.exact_lanes + stats.packed_lanes + stats.scalar;
    stats
}

fn check(x: &[Series<'_>], y: Option<&[Series<'_>]>, cfg: &DtwConfig) {
    let mut all = x.iter().chain(y.unwrap_or(&[]));
    if let Some(first) = all.clone().next() {
        let dim = first.dim;
        assert!(
            all.all(|s| s.dim == dim && s.len > 0),
            "series must be non-empty and of the same dimension"
        );
        if let Some(w) = &cfg.weights {
            assert_eq!(w.len(), dim, "one weight per dimension");
        }
    }
}

/// Lane groups of exactly `lanes` pairs (steps 1 and 2 of the module docs) and the
/// pairs left for the scalar kernel (step 3).
fn plan(x: &[Series<'_>], y: Option<&[Series<'_>]>, lanes: usize) -> (Vec<Group>, Group) {
    let ys = y.unwrap_or(x);
    let mut pairs: Vec<(usize, usize, usize, usize, bool)> = Vec::new();
    for (i, a) in x.iter().enumerate() {
        let js = if y.is_none() { i + 1 } else { 0 };
        for (j, b) in ys.iter().enumerate().skip(js) {
            let swapped = b.len > a.len;
            let (n, m) = if swapped {
                (b.len, a.len)
            } else {
                (a.len, b.len)
            };
            pairs.push((n, m, i, j, swapped));
        }
    }
    // Sorted by lengths, so that exact-length classes are contiguous runs.
    pairs.sort_unstable();
    let mut groups = Vec::with_capacity(pairs.len() / lanes.max(1) + 1);
    let mut leftover = Vec::new();
    let mut start = 0;
    while start < pairs.len() {
        let key = (pairs[start].0, pairs[start].1);
        let mut end = start;
        while end < pairs.len() && (pairs[end].0, pairs[end].1) == key {
            end += 1;
        }
        let class = &pairs[start..end];
        let full = class.len() / lanes * lanes;
        for chunk in class[..full].chunks_exact(lanes) {
            groups.push(chunk.iter().map(|p| (p.2, p.3, p.4)).collect());
        }
        leftover.extend_from_slice(&class[full..]);
        start = end;
    }
    // `leftover` is still sorted by (n, m).
    let full = leftover.len() / lanes * lanes;
    for chunk in leftover[..full].chunks_exact(lanes) {
        groups.push(chunk.iter().map(|p| (p.2, p.3, p.4)).collect());
    }
    let rest = leftover[full..].iter().map(|p| (p.2, p.3, p.4)).collect();
    (groups, rest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dtw::dtw;
    use crate::dtw::tests::walk;

    fn data(count: usize, seed: u64, lo: usize, hi: usize, d: usize) -> Vec<Vec<f64>> {
        (0..count)
            .map(|k| {
                let len = lo + (k * 7919 + seed as usize * 31) % (hi - lo + 1);
                walk(seed * 10_000 + k as u64, len, d)
            })
            .collect()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(f64::MIN_POSITIVE)
    }

    #[test]
    fn self_matrix_is_symmetric_with_zero_diagonal_and_matches_scalar() {
        let d = 3;
        let raw = data(41, 1, 5, 30, d);
        let x: Vec<Series> = raw.iter().map(|v| Series::new(v, d)).collect();
        let configs = [
            DtwConfig::new(),
            DtwConfig::new().with_band(3).squared(true),
            DtwConfig::new().with_weights(vec![0.5, 2.0, 1.5]),
            DtwConfig::new()
                .with_band(0)
                .with_weights(vec![1.0, 0.1, 3.0]),
        ];
        for cfg in &configs {
            for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512] {
                if !isa.available() {
                    continue;
                }
                for threads in [1, 2] {
                    let got = cdist_with_isa(&x, None, cfg, threads, isa);
                    let n = x.len();
                    for i in 0..n {
                        assert_eq!(got[i * n + i], 0.0);
                        for j in 0..n {
                            assert_eq!(got[i * n + j], got[j * n + i]);
                            if i != j {
                                let want = dtw(x[i], x[j], cfg);
                                assert!(
                                    close(got[i * n + j], want),
                                    "{isa:?} {cfg:?} ({i}, {j}): {} vs {want}",
                                    got[i * n + j]
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn cross_matrix_matches_scalar() {
        let d = 2;
        let rx = data(23, 2, 1, 25, d);
        let ry = data(17, 3, 1, 40, d);
        let x: Vec<Series> = rx.iter().map(|v| Series::new(v, d)).collect();
        let y: Vec<Series> = ry.iter().map(|v| Series::new(v, d)).collect();
        for cfg in [DtwConfig::new(), DtwConfig::new().with_band(2)] {
            let got = cdist(&x, Some(&y), &cfg, 2);
            assert_eq!(got.len(), x.len() * y.len());
            for (i, a) in x.iter().enumerate() {
                for (j, b) in y.iter().enumerate() {
                    let want = dtw(*a, *b, &cfg);
                    assert!(close(got[i * y.len() + j], want), "({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn equal_lengths_fill_exact_lanes() {
        let raw: Vec<Vec<f64>> = (0..20).map(|k| walk(k + 1, 12, 1)).collect();
        let x: Vec<Series> = raw.iter().map(|v| Series::new(v, 1)).collect();
        let s = plan_stats(&x, None, 8);
        assert_eq!(s.pairs, 190);
        assert_eq!(s.exact_lanes, 184);
        assert_eq!(s.scalar, 6);
        assert_eq!(s.cells, s.swept_cells);
    }

    #[test]
    fn empty_inputs() {
        let cfg = DtwConfig::new();
        assert!(cdist(&[], None, &cfg, 1).is_empty());
        let a = [1.0, 2.0];
        let x = [Series::new(&a, 1)];
        assert_eq!(cdist(&x, None, &cfg, 1), vec![0.0]);
        assert!(cdist(&x, Some(&[]), &cfg, 1).is_empty());
    }

    fn gamma(k: usize, u: f64) -> f64 {
        let k = k as f64;
        k * u / (1.0 - k * u)
    }

    /// The bound of the `dtw_lanes` module docs on `|D_f32 − D_f64|` for a pair of
    /// lengths `n`, `m` in `d` dimensions, largest `|x_k|` `s`, weights summing to `w`,
    /// from the `f64` cost: the exact cost is at most `d64 / (1 − γ64)`, and the `f64`
    /// kernel's own error `γ64·D` is added. A relative 1e-12 covers evaluating it in `f64`.
    fn f32_bound(n: usize, m: usize, d: usize, s: f64, w: f64, d64: f64) -> f64 {
        let k = n + m + d + 2;
        let (g32, g64) = (gamma(k, 2f64.powi(-24)), gamma(k, 2f64.powi(-53)));
        let exact = d64 / (1.0 - g64);
        let e = 2.0 * 2f64.powi(-24) * s * (w * (n + m - 1) as f64).sqrt();
        (g32 * exact + (1.0 + g32) * e * (2.0 * exact.sqrt() + e) + g64 * exact) * (1.0 + 1e-12)
    }

    /// The single-precision matrix against the exact one, on random walks of varied
    /// lengths (1–70), dimensions, scales and offsets (1e3 and −5e4 with small motions,
    /// where rounding the inputs costs the most), with and without bands and weights:
    /// every entry within the a-priori bound, squared or not. Prints how far below it.
    #[test]
    fn f32_matrix_is_within_the_error_bound() {
        let mut ratios = Vec::new();
        for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512] {
            if !isa.available() {
                continue;
            }
            let mut case = 0u64;
            for d in [1, 3, 7] {
                for (scale, offset) in [
                    (1.0, 0.0),
                    (1e-3, 0.0),
                    (1e3, 0.0),
                    (1.0, 1e3),
                    (0.01, -5e4),
                ] {
                    for band in [None, Some(0), Some(4)] {
                        for weights in [None, Some((0..d).map(|k| 0.2 + k as f64).collect())] {
                            case += 1;
                            let count = 9 + (case as usize * 7) % 15;
                            let raw: Vec<Vec<f64>> = data(count, case, 1, 70, d)
                                .into_iter()
                                .map(|v| v.into_iter().map(|x| x * scale + offset).collect())
                                .collect();
                            let x: Vec<Series> = raw.iter().map(|v| Series::new(v, d)).collect();
                            let cfg = DtwConfig {
                                band,
                                weights: weights.clone(),
                                squared: true,
                            };
                            let wsum = weights.as_ref().map_or(d as f64, |w| w.iter().sum());
                            let got =
                                cdist_f32_with_isa(&x, None, &cfg, 1, isa).expect("no overflow");
                            let dist = DtwConfig {
                                squared: false,
                                ..cfg.clone()
                            };
                            let got_dist =
                                cdist_f32_with_isa(&x, None, &dist, 2, isa).expect("no overflow");
                            let n = x.len();
                            for i in 0..n {
                                assert_eq!(got[i * n + i], 0.0);
                                for j in i + 1..n {
                                    let exact = dtw_cost(x[i], x[j], &cfg, f64::INFINITY);
                                    let s = raw[i]
                                        .iter()
                                        .chain(&raw[j])
                                        .fold(0.0f64, |a, &v| a.max(v.abs()));
                                    let bound = f32_bound(x[i].len, x[j].len, d, s, wsum, exact);
                                    let err = (got[i * n + j] - exact).abs();
                                    let what = format!(
                                        "{isa:?} d={d} scale {scale} offset {offset} {band:?} \
                                         {weights:?} ({i}, {j}): {} vs {exact}",
                                        got[i * n + j]
                                    );
                                    assert!(
                                        err <= bound,
                                        "{what}: error {err:e} > bound {bound:e}"
                                    );
                                    assert_eq!(got[j * n + i], got[i * n + j]);
                                    // The distance: within min(√B, B/√D), and the rounding of
                                    // the square root.
                                    let e_dist = (got_dist[i * n + j] - exact.sqrt()).abs();
                                    let b_dist = bound.sqrt().min(bound / exact.sqrt())
                                        + 2f64.powi(-52) * exact.sqrt();
                                    assert!(e_dist <= b_dist, "{what}: distance {e_dist:e}");
                                    ratios.push(err / bound);
                                }
                            }
                        }
                    }
                }
            }
        }
        ratios.sort_by(f64::total_cmp);
        let q = |p: f64| ratios[((ratios.len() - 1) as f64 * p) as usize];
        println!(
            "f32 error / bound over {} pairs: median {:.2e}, 90th percentile {:.2e}, max {:.2e}",
            ratios.len(),
            q(0.5),
            q(0.9),
            q(1.0)
        );
        assert!(q(1.0) > 0.0, "single precision did round somewhere");
    }

    /// Inputs beyond `f32`'s range, and costs that overflow it, are errors naming the
    /// series or the pair, never a silent `+∞`; the same series are finite in `f64`.
    #[test]
    fn f32_overflow_is_an_error() {
        let cfg = DtwConfig::new().squared(true);
        let (a, b, c) = ([0.0, 1.0], [1e39, 2.0], [1e20, 1e20]);
        let ok = [Series::new(&a, 1)];
        let err = cdist_f32(&ok, Some(&[Series::new(&b, 1)]), &cfg, 1).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("Y[0]") && msg.contains("point 0"), "{msg}");
        let x = [Series::new(&a, 1), Series::new(&c, 1)];
        let err = cdist_f32(&x, None, &cfg, 1).unwrap_err().to_string();
        assert!(
            err.contains("X[0] and X[1]") && err.contains("overflows"),
            "{err}"
        );
        assert!(cdist(&x, None, &cfg, 1)[1].is_finite());
        // Large but representable: fine.
        let big = [1e17, -1e17];
        let x = [Series::new(&a, 1), Series::new(&big, 1)];
        let got = cdist_f32(&x, None, &cfg, 1).expect("no overflow");
        let want = cdist(&x, None, &cfg, 1);
        assert!((got[1] - want[1]).abs() <= 1e-6 * want[1]);
    }

    /// `cargo test --release -p robomem-core -- --ignored --nocapture`: cells per second
    /// of each kernel (f64, then f32 on one thread) on the benchmark's shape (300 random walks in 3-D, lengths
    /// 150–300).
    #[test]
    #[ignore]
    fn throughput() {
        let d = 3;
        let raw = data(300, 7, 150, 300, d);
        let x: Vec<Series> = raw.iter().map(|v| Series::new(v, d)).collect();
        let cfg = DtwConfig::new();
        let cells: f64 = (0..x.len())
            .flat_map(|i| (i + 1..x.len()).map(move |j| (i, j)))
            .map(|(i, j)| (x[i].len * x[j].len) as f64)
            .sum();
        for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512] {
            if !isa.available() {
                continue;
            }
            let s = plan_stats(&x, None, isa.lanes());
            println!("{isa:?}: {s:?}");
            for threads in [1, 2] {
                let cpu = thread_cpu_seconds();
                let start = std::time::Instant::now();
                let got = cdist_with_isa(&x, None, &cfg, threads, isa);
                let t = start.elapsed().as_secs_f64();
                // One thread runs on this one: its CPU time is immune to other load.
                let c = thread_cpu_seconds() - cpu;
                println!(
                    "{isa:?} L={} threads={threads}: {t:.3} s, {:.3e} cells/s \
                     (per CPU second of this thread: {:.3e}) ({})",
                    isa.lanes(),
                    cells / t,
                    cells / c,
                    got[1]
                );
            }
            let s = plan_stats(&x, None, isa.lanes_f32());
            println!("{isa:?} f32: {s:?}");
            let cpu = thread_cpu_seconds();
            let start = std::time::Instant::now();
            let got = cdist_f32_with_isa(&x, None, &cfg, 1, isa).expect("no overflow");
            let t = start.elapsed().as_secs_f64();
            let c = thread_cpu_seconds() - cpu;
            println!(
                "{isa:?} f32 L={} threads=1: {t:.3} s, {:.3e} cells/s (per CPU second of this \
                 thread: {:.3e}) ({})",
                isa.lanes_f32(),
                cells / t,
                cells / c,
                got[1]
            );
        }
        let cpu = thread_cpu_seconds();
        let mut acc = 0.0;
        for i in 0..60 {
            for j in i + 1..x.len() {
                acc += dtw_cost(x[i], x[j], &cfg, f64::INFINITY);
            }
        }
        let t = thread_cpu_seconds() - cpu;
        let sc: f64 = (0..60)
            .flat_map(|i| (i + 1..x.len()).map(move |j| (i, j)))
            .map(|(i, j)| (x[i].len * x[j].len) as f64)
            .sum();
        println!("scalar: {:.3e} cells per CPU second ({acc})", sc / t);
    }

    /// `cargo test --release -p robomem-core -- --ignored --nocapture f32_speedup`: the
    /// best kernel of this CPU in f64 and in f32 on the benchmark's shape, one thread,
    /// alternated 5 times, best of each (CPU time of this thread).
    #[test]
    #[ignore]
    fn f32_speedup() {
        let d = 3;
        let raw = data(300, 7, 150, 300, d);
        let x: Vec<Series> = raw.iter().map(|v| Series::new(v, d)).collect();
        let cfg = DtwConfig::new();
        let cells: f64 = (0..x.len())
            .flat_map(|i| (i + 1..x.len()).map(move |j| (i, j)))
            .map(|(i, j)| (x[i].len * x[j].len) as f64)
            .sum();
        let isa = Isa::detect();
        let (mut t64, mut t32) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..5 {
            let cpu = thread_cpu_seconds();
            let a = cdist_with_isa(&x, None, &cfg, 1, isa);
            t64 = t64.min(thread_cpu_seconds() - cpu);
            let cpu = thread_cpu_seconds();
            let b = cdist_f32_with_isa(&x, None, &cfg, 1, isa).expect("no overflow");
            t32 = t32.min(thread_cpu_seconds() - cpu);
            assert!((a[1] - b[1]).abs() < 1e-3 * a[1]);
        }
        println!(
            "{isa:?}: f64 {:.3e} cells/s, f32 {:.3e} cells/s, ratio {:.2}",
            cells / t64,
            cells / t32,
            t64 / t32
        );
    }

    /// CPU time of the calling thread (Linux `/proc/thread-self/schedstat`), else 0.
    fn thread_cpu_seconds() -> f64 {
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
            .map_or(0.0, |ns| ns * 1e-9)
    }
}
