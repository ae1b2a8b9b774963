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
    let (n, m) = (x.len(), y.map_or(x.len(), <[_]>::len));
    let ys = y.unwrap_or(x);
    let (groups, rest) = plan(x, y, isa.lanes());
    let band = cfg.band;
    let weights = cfg.weights.as_deref();
    let compute = |scratch: &mut Scratch, g: &Group| -> Vec<f64> {
        let (a, b): (Vec<Series<'_>>, Vec<Series<'_>>) = g
            .iter()
            .map(|&(i, j, swapped)| {
                if swapped {
                    (ys[j], x[i])
                } else {
                    (x[i], ys[j])
                }
            })
            .unzip();
        let mut out = vec![0.0; g.len()];
        dtw_lanes::run(isa, &a, &b, band, weights, scratch, &mut out);
        out
    };
    let scalar = |&(i, j, _): &(usize, usize, bool)| dtw_cost(x[i], ys[j], cfg, f64::INFINITY);
    let (lane_costs, rest_costs): (Vec<Vec<f64>>, Vec<f64>) = if threads == 1 {
        let mut scratch = Scratch::new();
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
                groups.par_iter().map_init(Scratch::new, compute).collect(),
                rest.par_iter().map(scalar).collect(),
            )
        })
    };
    let mut out = vec![0.0; n * m];
    let pairs = groups.iter().flatten().zip(lane_costs.iter().flatten());
    for (&(i, j, _), &c) in pairs.chain(rest.iter().zip(&rest_costs)) {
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

    /// `cargo test --release -p robomem-core -- --ignored --nocapture`: cells per second
    /// of each kernel on the benchmark's shape (300 random walks in 3-D, lengths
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

    /// CPU time of the calling thread (Linux `/proc/thread-self/schedstat`), else 0.
    fn thread_cpu_seconds() -> f64 {
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
            .map_or(0.0, |ns| ns * 1e-9)
    }
}
