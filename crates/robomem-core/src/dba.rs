//! DTW barycenter averaging (DBA; Petitjean, Ketterlin & Gançarski, 2011): the series
//! of `L` points that minimises, approximately, the weighted sum of DTW costs to a set of
//! members.
//!
//! **Objective.** For a barycenter `b` (`L × d`) and members `x_k` (`n_k × d`) with
//! weights `w_k ≥ 0`, `J(b) = Σ_k w_k · D_k(b)`, where `D_k` is the *raw* accumulated DTW
//! cost of `b` × `x_k` of [`crate::dtw`]: the local cost is the squared Euclidean
//! distance with the per-dimension weights `cfg.weights`, the band is `cfg.band`
//! (widened for unequal lengths as there), and `cfg.squared` is ignored (the objective is
//! never square-rooted). Member weights default to 1.
//!
//! **Iteration.** `b₀` is `init` (with the anchors, below, applied). Every member is
//! aligned to the current barycenter with [`crate::dtw::dtw_path`] (its tie rule included; [`dtw_paths`] computes the same paths several members at a time), which
//! gives `J`; then each point `p` is replaced, coordinate by coordinate, by the weighted
//! mean of the member points aligned with it,
//! `b_p = Σ_k w_k Σ_{(p, i) ∈ path_k} x_{k,i} / Σ_k w_k · #{(p, i) ∈ path_k}`,
//! and the members are aligned again. For fixed alignments that update is the exact
//! minimiser of `J` (whatever the per-dimension weights), and re-aligning can only lower
//! `J` further, so the objective history is non-increasing up to rounding. Every
//! barycenter point lies on every path, so the denominator is at least `Σ_k w_k > 0`.
//!
//! **Stopping.** After update `t` (`t = 1, …, max_iter`), with `prev = J(b_{t−1})` and
//! `cur = J(b_t)`, the loop stops with `converged = true` when
//! `prev − cur ≤ tol · prev` (which includes `cur ≥ prev`) or `cur == 0`. An initial
//! objective of exactly 0 is already the global minimum: then no update is made
//! (`iterations = 0`, `converged = true`). Otherwise `converged = false` after
//! `max_iter` updates; `max_iter = 0` returns the (anchored) `init` and its alignment.
//! The barycenter returned is always the last one aligned, with those paths and with
//! `objective.last()` as its objective, even when the last update raised `J` by a
//! rounding error.
//!
//! **Anchors.** `anchor_start` (`d` values) replaces the first point of the barycenter,
//! in `b₀` already and in every update; `anchor_end` likewise the last point. The
//! objective is a sum over points once the alignments are fixed, so keeping some points
//! fixed and updating the others as above is still the exact constrained minimiser, and
//! the history stays non-increasing. With `L = 1` both anchors concern the same point:
//! they are accepted only if equal, and rejected otherwise.
//!
//! **Paths.** `paths[k]` is the final alignment of member `k` as pairs
//! `(barycenter index, member index)`, in order along the path from `(0, 0)` to
//! `(L − 1, n_k − 1)`.
//!
//! **Determinism.** The members are aligned in parallel (rayon, `threads` workers, 0 for
//! one per core), each with its own per-point sums of the aligned points (in path order)
//! and counts; these are then reduced over members in member order, and the objective
//! too. The results are therefore bit-identical for every thread count. A member of
//! weight 0 is left out of both sums, so it changes nothing, bit for bit.
//!
//! ```
//! use robomem_core::dba::{dba, DbaOptions};
//! use robomem_core::dtw::{DtwConfig, Series};
//! let (a, b) = ([0.0, 2.0], [0.0, 1.0, 2.0]);
//! let members = [Series::new(&a, 1), Series::new(&b, 1)];
//! let r = dba(&members, None, Series::new(&a, 1), &DtwConfig::new(), &DbaOptions::default(), 1)
//!     .unwrap();
//! // The 1 of the second member is aligned with the first point: (0 + 0 + 1) / 3.
//! assert_eq!(r.barycenter, vec![1.0 / 3.0, 2.0]);
//! assert_eq!(r.objective[0], 1.0);
//! assert!(r.converged);
//! ```

use rayon::prelude::*;

use crate::dtw::{dtw_paths, DtwConfig, Series};
use crate::dtw_lanes::Isa;

use crate::error::{Error, Result};
use crate::neighbors::{check_config, thread_pool};

/// The options of [`dba`] besides the DTW configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct DbaOptions {
    /// The largest number of updates (0: only align `init`).
    pub max_iter: usize,
    /// The relative decrease of the objective below which the loop stops (`≥ 0`).
    pub tol: f64,
    /// A fixed first point of the barycenter (`d` values), if any.
    pub anchor_start: Option<Vec<f64>>,
    /// A fixed last point of the barycenter (`d` values), if any.
    pub anchor_end: Option<Vec<f64>>,
}

impl Default for DbaOptions {
    /// 30 updates at most, `tol = 1e-5`, no anchors.
    fn default() -> Self {
        Self {
            max_iter: 30,
            tol: 1e-5,
            anchor_start: None,
            anchor_end: None,
        }
    }
}

/// What [`dba`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct DbaResult {
    /// The barycenter, `L × d` row-major.
    pub barycenter: Vec<f64>,
    /// The objective of every barycenter aligned: entry 0 for `init`, entry `t` after
    /// update `t`; the last entry is that of [`DbaResult::barycenter`].
    pub objective: Vec<f64>,
    /// The number of updates made (`objective.len() − 1`).
    pub iterations: usize,
    /// Whether the stopping rule was met (rather than `max_iter` reached).
    pub converged: bool,
    /// The alignment of each member to the barycenter returned: pairs
    /// `(barycenter index, member index)` from `(0, 0)` to `(L − 1, n_k − 1)`.
    pub paths: Vec<Vec<(usize, usize)>>,
}

/// One member aligned to the current barycenter.
struct Alignment {
    path: Vec<(usize, usize)>,
    /// The raw accumulated cost.
    cost: f64,
    /// Per barycenter point, the sum of the member points aligned with it (`L × d`).
    sums: Vec<f64>,
    /// Per barycenter point, how many member points are aligned with it.
    counts: Vec<f64>,
}

/// The sums and counts of member `x` along `path` against a barycenter of `len` points.
fn alignment(path: Vec<(usize, usize)>, cost: f64, len: usize, x: Series<'_>) -> Alignment {
    let d = x.dim;
    let mut sums = vec![0.0; len * d];
    let mut counts = vec![0.0; len];
    for &(p, i) in &path {
        counts[p] += 1.0;
        for (s, v) in sums[p * d..(p + 1) * d].iter_mut().zip(x.point(i)) {
            *s += v;
        }
    }
    Alignment {
        path,
        cost,
        sums,
        counts,
    }
}

/// Every member's DTW path to `b` and its raw cost, in member order: a few members per
/// task, as many as [`dtw_paths`] sweeps together; on the caller's thread without a
/// `pool` (handing every round of a small alignment to a pool costs more than it saves).
pub(crate) fn align_members(
    members: &[Series<'_>],
    b: Series<'_>,
    cfg: &DtwConfig,
    pool: Option<&rayon::ThreadPool>,
) -> Vec<(Vec<(usize, usize)>, f64)> {
    let group = Isa::detect().lanes();
    match pool {
        None => members
            .chunks(group)
            .flat_map(|chunk| dtw_paths(b, chunk, cfg))
            .collect(),
        Some(pool) => pool.install(|| {
            members
                .par_chunks(group)
                .flat_map_iter(|chunk| dtw_paths(b, chunk, cfg))
                .collect()
        }),
    }
}

fn check_point(values: &[f64], dim: usize, what: &str) -> Result<()> {
    if values.len() != dim {
        return Err(Error::InvalidArgument(format!(
            "{what}: {} values for {dim} dimensions",
            values.len()
        )));
    }
    if let Some(j) = values.iter().position(|v| !v.is_finite()) {
        return Err(Error::InvalidArgument(format!(
            "{what}[{j}]: must be finite, not {}",
            values[j]
        )));
    }
    Ok(())
}

fn check_finite(s: Series<'_>, what: &str) -> Result<()> {
    if let Some(at) = s.data.iter().position(|v| !v.is_finite()) {
        let point = at / s.dim;
        return Err(Error::InvalidArgument(format!(
            "{what}: non-finite value at point {point}: {:?}",
            s.point(point)
        )));
    }
    Ok(())
}

/// Checks everything [`dba`] is given; returns the member weights.
pub(crate) fn check(
    members: &[Series<'_>],
    weights: Option<&[f64]>,
    init: Series<'_>,
    cfg: &DtwConfig,
    opts: &DbaOptions,
) -> Result<Vec<f64>> {
    if init.len == 0 {
        return Err(Error::InvalidArgument("init: empty series".into()));
    }
    check_finite(init, "init")?;
    let dim = init.dim;
    if members.is_empty() {
        return Err(Error::InvalidArgument("members: no series given".into()));
    }
    for (k, m) in members.iter().enumerate() {
        if m.len == 0 {
            return Err(Error::InvalidArgument(format!(
                "members[{k}]: empty series"
            )));
        }
        if m.dim != dim {
            return Err(Error::InvalidArgument(format!(
                "members[{k}]: {} dimensions, but init has {dim}",
                m.dim
            )));
        }
        check_finite(*m, &format!("members[{k}]"))?;
    }
    check_config(cfg, dim)?;
    let w = match weights {
        None => vec![1.0; members.len()],
        Some(w) => {
            if w.len() != members.len() {
                return Err(Error::InvalidArgument(format!(
                    "weights: {} values for {} members",
                    w.len(),
                    members.len()
                )));
            }
            if let Some(k) = w.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
                return Err(Error::InvalidArgument(format!(
                    "weights[{k}]: must be finite and >= 0, not {}",
                    w[k]
                )));
            }
            let total: f64 = w.iter().sum();
            if total == 0.0 {
                return Err(Error::InvalidArgument(
                    "weights: all zero, at least one must be > 0".into(),
                ));
            }
            if !total.is_finite() {
                return Err(Error::InvalidArgument(
                    "weights: their sum overflows".into(),
                ));
            }
            w.to_vec()
        }
    };
    if opts.tol.is_nan() || opts.tol < 0.0 {
        return Err(Error::InvalidArgument(format!(
            "tol must be a number >= 0, not {}",
            opts.tol
        )));
    }
    if let Some(a) = &opts.anchor_start {
        check_point(a, dim, "anchor_start")?;
    }
    if let Some(a) = &opts.anchor_end {
        check_point(a, dim, "anchor_end")?;
    }
    if let (1, Some(s), Some(e)) = (init.len, &opts.anchor_start, &opts.anchor_end) {
        if s != e {
            return Err(Error::InvalidArgument(
                "anchor_start and anchor_end differ, but the barycenter has a single point".into(),
            ));
        }
    }
    Ok(w)
}

/// The DTW barycenter of `members` from `init` (see the module docs for the objective,
/// the update, the anchors and the stopping rule), on `threads` threads (0 for one per
/// core). `weights`, one per member, default to 1.
///
/// # Errors
/// [`Error::InvalidArgument`] for an empty `init`, no members, an empty member, a member
/// whose dimension differs from `init`'s, a non-finite value in `init` or a member,
/// `cfg.weights` of the wrong length or negative, member weights of the wrong length,
/// negative, non-finite, all zero or summing to infinity, a negative or NaN `tol`,
/// anchors of the wrong length or non-finite (or different, for a barycenter of one
/// point), or a thread pool that cannot be started.
pub fn dba(
    members: &[Series<'_>],
    weights: Option<&[f64]>,
    init: Series<'_>,
    cfg: &DtwConfig,
    opts: &DbaOptions,
    threads: usize,
) -> Result<DbaResult> {
    let w = check(members, weights, init, cfg, opts)?;
    let pool = if threads == 1 {
        None
    } else {
        Some(thread_pool(threads)?)
    };
    let (len, d) = (init.len, init.dim);
    let mut b = init.data.to_vec();
    if let Some(a) = &opts.anchor_end {
        b[(len - 1) * d..].copy_from_slice(a);
    }
    // With L = 1 and both anchors they are equal; the start anchor wins in any case.
    if let Some(a) = &opts.anchor_start {
        b[..d].copy_from_slice(a);
    }
    let fixed = |p: usize| {
        (p == 0 && opts.anchor_start.is_some()) || (p == len - 1 && opts.anchor_end.is_some())
    };

    let align_all = |b: &[f64]| -> (Vec<Alignment>, f64) {
        let found = align_members(members, Series::new(b, d), cfg, pool.as_ref());
        let aligned: Vec<Alignment> = found
            .into_iter()
            .zip(members)
            .map(|((path, cost), &x)| alignment(path, cost, len, x))
            .collect();
        let mut objective = 0.0;
        for (a, &wk) in aligned.iter().zip(&w) {
            if wk != 0.0 {
                objective += wk * a.cost;
            }
        }
        (aligned, objective)
    };

    let (mut aligned, first) = align_all(&b);
    let mut history = vec![first];
    let mut converged = first == 0.0;
    let mut iterations = 0;
    while !converged && iterations < opts.max_iter {
        let mut num = vec![0.0; len * d];
        let mut den = vec![0.0; len];
        for (a, &wk) in aligned.iter().zip(&w) {
            if wk == 0.0 {
                continue;
            }
            for (t, c) in den.iter_mut().zip(&a.counts) {
                *t += wk * c;
            }
            for (t, s) in num.iter_mut().zip(&a.sums) {
                *t += wk * s;
            }
        }
        for p in (0..len).filter(|&p| !fixed(p)) {
            for (v, s) in b[p * d..(p + 1) * d]
                .iter_mut()
                .zip(&num[p * d..(p + 1) * d])
            {
                *v = s / den[p];
            }
        }
        let (next, cur) = align_all(&b);
        aligned = next;
        iterations += 1;
        let prev = history[history.len() - 1];
        history.push(cur);
        converged = prev - cur <= opts.tol * prev || cur == 0.0;
    }
    Ok(DbaResult {
        barycenter: b,
        objective: history,
        iterations,
        converged,
        paths: aligned.into_iter().map(|a| a.path).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dtw::tests::walk;
    use crate::dtw::{band_limits, dtw_path};

    fn cfg(band: Option<usize>, weights: Option<Vec<f64>>) -> DtwConfig {
        DtwConfig {
            band,
            weights,
            squared: false,
        }
    }

    /// Random walks of lengths `lo..=hi`.
    fn walks(seed: u64, count: usize, d: usize, lo: usize, hi: usize) -> Vec<Vec<f64>> {
        (0..count)
            .map(|k| {
                let len = lo + (k * 7 + seed as usize) % (hi - lo + 1);
                walk(seed * 1000 + k as u64, len, d)
            })
            .collect()
    }

    fn views(data: &[Vec<f64>], d: usize) -> Vec<Series<'_>> {
        data.iter().map(|s| Series::new(s, d)).collect()
    }

    // --- the reference: a full (n + 1) × (m + 1) matrix and the plain mean update -------

    fn naive_path(
        a: &[f64],
        b: &[f64],
        d: usize,
        band: Option<usize>,
        w: Option<&[f64]>,
    ) -> (Vec<(usize, usize)>, f64) {
        let (n, m) = (a.len() / d, b.len() / d);
        let mut acc = vec![vec![f64::INFINITY; m + 1]; n + 1];
        acc[0][0] = 0.0;
        for i in 0..n {
            let (lo, hi) = band_limits(i, n, m, band);
            for j in lo..=hi {
                let mut c = 0.0;
                for k in 0..d {
                    let t = a[i * d + k] - b[j * d + k];
                    c += w.map_or(1.0, |w| w[k]) * t * t;
                }
                acc[i + 1][j + 1] = c + acc[i][j].min(acc[i][j + 1]).min(acc[i + 1][j]);
            }
        }
        // Back from (n, m) in matrix coordinates; ties: diagonal, up, left.
        let (mut i, mut j) = (n, m);
        let mut path = vec![(n - 1, m - 1)];
        while (i, j) != (1, 1) {
            let (diag, up, left) = (acc[i - 1][j - 1], acc[i - 1][j], acc[i][j - 1]);
            (i, j) = if diag <= up && diag <= left {
                (i - 1, j - 1)
            } else if up <= left {
                (i - 1, j)
            } else {
                (i, j - 1)
            };
            path.push((i - 1, j - 1));
        }
        path.reverse();
        (path, acc[n][m])
    }

    struct Naive {
        b: Vec<f64>,
        history: Vec<f64>,
        iterations: usize,
        paths: Vec<Vec<(usize, usize)>>,
    }

    fn naive_dba(
        xs: &[Vec<f64>],
        init: &[f64],
        d: usize,
        band: Option<usize>,
        dw: Option<&[f64]>,
        max_iter: usize,
        tol: f64,
    ) -> Naive {
        let len = init.len() / d;
        let mut b = init.to_vec();
        let align = |b: &[f64]| {
            let paths: Vec<_> = xs.iter().map(|x| naive_path(b, x, d, band, dw)).collect();
            let j: f64 = paths.iter().map(|p| p.1).fold(0.0, |s, c| s + c);
            (paths.into_iter().map(|p| p.0).collect::<Vec<_>>(), j)
        };
        let (mut paths, j0) = align(&b);
        let mut history = vec![j0];
        let mut iterations = 0;
        while j0 != 0.0 && iterations < max_iter {
            for p in 0..len {
                for k in 0..d {
                    let (mut num, mut den) = (0.0, 0.0);
                    for (x, path) in xs.iter().zip(&paths) {
                        let (mut s, mut c) = (0.0, 0.0);
                        for &(q, i) in path {
                            if q == p {
                                s += x[i * d + k];
                                c += 1.0;
                            }
                        }
                        num += s;
                        den += c;
                    }
                    b[p * d + k] = num / den;
                }
            }
            let (next, cur) = align(&b);
            paths = next;
            iterations += 1;
            let prev = history[history.len() - 1];
            history.push(cur);
            if prev - cur <= tol * prev || cur == 0.0 {
                break;
            }
        }
        Naive {
            b,
            history,
            iterations,
            paths,
        }
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
    }

    #[test]
    fn matches_the_naive_reference() {
        let d = 3;
        for (seed, band, dw) in [
            (1, None, None),
            (2, Some(2), None),
            (3, None, Some(vec![1.0, 0.5, 2.0])),
            (4, Some(0), Some(vec![0.0, 1.0, 1.0])),
        ] {
            let xs = walks(seed, 6, d, 8, 20);
            for init in [xs[0].clone(), walk(seed + 77, 12, d)] {
                let c = cfg(band, dw.clone());
                let opts = DbaOptions {
                    max_iter: 15,
                    tol: 1e-9,
                    ..DbaOptions::default()
                };
                let got = dba(&views(&xs, d), None, Series::new(&init, d), &c, &opts, 2).unwrap();
                let want = naive_dba(&xs, &init, d, band, dw.as_deref(), 15, 1e-9);
                assert_eq!(got.iterations, want.iterations, "seed {seed}");
                assert_eq!(got.objective.len(), got.iterations + 1);
                assert_eq!(got.paths, want.paths, "seed {seed}");
                for (g, w) in got.barycenter.iter().zip(&want.b) {
                    assert!(close(*g, *w), "seed {seed}: {g} vs {w}");
                }
                for (g, w) in got.objective.iter().zip(&want.history) {
                    assert!(close(*g, *w), "seed {seed}: {g} vs {w}");
                }
                assert!(got.iterations > 1, "seed {seed}: a trivial case");
            }
        }
    }

    fn assert_monotone(history: &[f64]) {
        for w in history.windows(2) {
            assert!(w[1] <= w[0] + 1e-12 * w[0], "{history:?}");
        }
    }

    #[test]
    fn objective_never_increases_and_matches_the_paths() {
        for seed in 0..12u64 {
            let d = 1 + (seed as usize % 4);
            let xs = walks(seed + 10, 5 + seed as usize % 3, d, 5, 40);
            let init = walk(seed + 500, 6 + 3 * seed as usize, d);
            let band = [None, Some(1), Some(4)][seed as usize % 3];
            let c = cfg(band, None);
            let weights: Vec<f64> = (0..xs.len()).map(|k| 0.5 + k as f64).collect();
            let opts = DbaOptions {
                max_iter: 40,
                tol: 0.0,
                ..DbaOptions::default()
            };
            let series = views(&xs, d);
            let r = dba(&series, Some(&weights), Series::new(&init, d), &c, &opts, 0).unwrap();
            assert_monotone(&r.objective);
            // The last entry is the objective of the barycenter returned, by its paths.
            let b = Series::new(&r.barycenter, d);
            let mut total = 0.0;
            for ((x, path), wk) in series.iter().zip(&r.paths).zip(&weights) {
                assert_eq!(path[0], (0, 0));
                assert_eq!(*path.last().unwrap(), (b.len - 1, x.len - 1));
                total += wk * dtw_path(b, *x, &c).1;
            }
            assert_eq!(total, *r.objective.last().unwrap());
        }
    }

    #[test]
    fn bit_identical_for_any_thread_count() {
        let d = 3;
        let xs = walks(5, 24, d, 10, 60);
        let init = walk(900, 30, d);
        let weights: Vec<f64> = (0..xs.len()).map(|k| 1.0 / (1.0 + k as f64)).collect();
        let c = cfg(Some(8), Some(vec![1.0, 0.3, 2.5]));
        let opts = DbaOptions {
            anchor_start: Some(vec![0.0, 0.0, 0.0]),
            ..DbaOptions::default()
        };
        let run = |threads| {
            dba(
                &views(&xs, d),
                Some(&weights),
                Series::new(&init, d),
                &c,
                &opts,
                threads,
            )
            .unwrap()
        };
        let one = run(1);
        assert!(one.iterations > 1);
        for threads in [2, 3, 0] {
            let other = run(threads);
            // Bit for bit, NaN-safe.
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&one.barycenter), bits(&other.barycenter));
            assert_eq!(bits(&one.objective), bits(&other.objective));
            assert_eq!(one, other);
        }
    }

    #[test]
    fn identical_members_are_their_own_barycenter() {
        let d = 2;
        let s = walk(42, 17, d);
        let xs = vec![s.clone(), s.clone(), s.clone()];
        let c = cfg(None, None);
        let r = dba(
            &views(&xs, d),
            Some(&[1.0, 2.0, 0.5]),
            Series::new(&s, d),
            &c,
            &DbaOptions::default(),
            1,
        )
        .unwrap();
        assert_eq!(r.barycenter, s);
        assert_eq!(r.objective, vec![0.0]);
        assert_eq!((r.iterations, r.converged), (0, true));
        let diagonal: Vec<_> = (0..17).map(|i| (i, i)).collect();
        assert!(r.paths.iter().all(|p| *p == diagonal));

        // From a slightly perturbed start: back onto them, objective down to ~0.
        let init: Vec<f64> = s.iter().map(|v| v + 1e-3).collect();
        let r = dba(
            &views(&xs, d),
            None,
            Series::new(&init, d),
            &c,
            &DbaOptions::default(),
            1,
        )
        .unwrap();
        assert!(r.converged);
        for (g, w) in r.barycenter.iter().zip(&s) {
            assert!((g - w).abs() <= 1e-12, "{g} vs {w}");
        }
        assert!(*r.objective.last().unwrap() <= 1e-24);
    }

    #[test]
    fn hand_worked_cases() {
        let c = cfg(None, None);
        // Members 0, 2 and 0, 0, 2 from 0, 2: both align at cost 0, nothing to do.
        let (x0, x1, init) = ([0.0, 2.0], [0.0, 0.0, 2.0], [0.0, 2.0]);
        let members = [Series::new(&x0, 1), Series::new(&x1, 1)];
        let r = dba(
            &members,
            None,
            Series::new(&init, 1),
            &c,
            &DbaOptions::default(),
            1,
        )
        .unwrap();
        assert_eq!(r.barycenter, vec![0.0, 2.0]);
        assert_eq!(r.objective, vec![0.0]);
        assert_eq!((r.iterations, r.converged), (0, true));
        assert_eq!(
            r.paths,
            vec![vec![(0, 0), (1, 1)], vec![(0, 0), (0, 1), (1, 2)]]
        );

        // Members 0, 2 and 0, 1, 2 from 0, 2. The second aligns as (0,0) (0,1) (1,2) at
        // cost 1 (D(1,2) = min(D(0,2) = 5, D(1,1) = 1, D(0,1) = 1) + 0, diagonal on the
        // tie), so J₀ = 1 and b₁ = ((0 + 0 + 1) / 3, (2 + 2) / 2) = (1/3, 2). Aligned
        // again, the paths are the same: costs (1/3)² = 1/9 and (1/3)² + (2/3)² = 5/9,
        // J₁ = 2/3; the second update changes nothing, J₂ = J₁, converged.
        let x1 = [0.0, 1.0, 2.0];
        let members = [Series::new(&x0, 1), Series::new(&x1, 1)];
        let r = dba(
            &members,
            None,
            Series::new(&init, 1),
            &c,
            &DbaOptions::default(),
            1,
        )
        .unwrap();
        assert_eq!(r.barycenter, vec![1.0 / 3.0, 2.0]);
        assert_eq!((r.iterations, r.converged), (2, true));
        assert_eq!(r.objective[0], 1.0);
        assert!((r.objective[1] - 2.0 / 3.0).abs() <= 1e-15);
        assert_eq!(r.objective[1], r.objective[2]);
        assert_eq!(
            r.paths,
            vec![vec![(0, 0), (1, 1)], vec![(0, 0), (0, 1), (1, 2)]]
        );

        // Weights 3 and 1: b₁ = ((3·0 + 0 + 1) / (3 + 2), (3·2 + 2) / (3 + 1)) = (1/5, 2).
        let r = dba(
            &members,
            Some(&[3.0, 1.0]),
            Series::new(&init, 1),
            &c,
            &DbaOptions {
                max_iter: 1,
                ..DbaOptions::default()
            },
            1,
        )
        .unwrap();
        assert_eq!(r.barycenter, vec![1.0 / 5.0, 2.0]);
        assert_eq!((r.iterations, r.converged), (1, false));
    }

    #[test]
    fn max_iter_zero_returns_the_anchored_init() {
        let d = 2;
        let xs = walks(8, 4, d, 6, 12);
        let init = walk(81, 9, d);
        let c = cfg(Some(3), None);
        let opts = DbaOptions {
            max_iter: 0,
            anchor_end: Some(vec![5.0, -5.0]),
            ..DbaOptions::default()
        };
        let series = views(&xs, d);
        let r = dba(&series, None, Series::new(&init, d), &c, &opts, 1).unwrap();
        let mut want = init.clone();
        want[16..].copy_from_slice(&[5.0, -5.0]);
        assert_eq!(r.barycenter, want);
        assert_eq!(
            (r.iterations, r.converged, r.objective.len()),
            (0, false, 1)
        );
        let b = Series::new(&want, d);
        let mut total = 0.0;
        for (x, path) in series.iter().zip(&r.paths) {
            let (p, cost) = dtw_path(b, *x, &c);
            assert_eq!(*path, p);
            total += cost;
        }
        assert_eq!(r.objective[0], total);
    }

    #[test]
    fn anchors_are_kept_and_the_objective_still_falls() {
        for seed in 0..6u64 {
            let d = 3;
            let xs = walks(seed + 30, 6, d, 8, 30);
            let init = walk(seed + 300, 15, d);
            let (start, end) = (vec![0.0, 0.1, -0.2], vec![1.5, 2.0, -1.0]);
            let opts = DbaOptions {
                max_iter: 25,
                tol: 0.0,
                anchor_start: Some(start.clone()),
                anchor_end: Some(end.clone()),
            };
            let c = cfg([None, Some(3)][seed as usize % 2], None);
            let series = views(&xs, d);
            let r = dba(&series, None, Series::new(&init, d), &c, &opts, 2).unwrap();
            assert_eq!(r.barycenter[..d], start[..]);
            assert_eq!(r.barycenter[14 * d..], end[..]);
            assert_monotone(&r.objective);
            assert!(r.iterations >= 1);
            // Entry 0 is the objective of init with the anchors applied.
            let mut anchored = init.clone();
            anchored[..d].copy_from_slice(&start);
            anchored[14 * d..].copy_from_slice(&end);
            let j0: f64 = series
                .iter()
                .map(|x| dtw_path(Series::new(&anchored, d), *x, &c).1)
                .fold(0.0, |s, v| s + v);
            assert_eq!(r.objective[0], j0);
            // The free points did move.
            assert_ne!(r.barycenter[d..14 * d], anchored[d..14 * d]);
        }
        // A single point: equal anchors are fine, different ones are not.
        let xs = walks(1, 3, 1, 4, 6);
        let init = [0.3];
        let both = |s: f64, e: f64| DbaOptions {
            anchor_start: Some(vec![s]),
            anchor_end: Some(vec![e]),
            ..DbaOptions::default()
        };
        let c = cfg(None, None);
        let r = dba(
            &views(&xs, 1),
            None,
            Series::new(&init, 1),
            &c,
            &both(1.0, 1.0),
            1,
        )
        .unwrap();
        assert_eq!(r.barycenter, vec![1.0]);
        assert_eq!(r.iterations, 1); // nothing can move: the second entry equals the first
        let err = dba(
            &views(&xs, 1),
            None,
            Series::new(&init, 1),
            &c,
            &both(1.0, 2.0),
            1,
        );
        assert!(matches!(err, Err(Error::InvalidArgument(m)) if m.contains("single point")));
    }

    #[test]
    fn a_member_of_weight_zero_is_dropped() {
        let d = 2;
        let xs = walks(12, 7, d, 10, 25);
        let init = walk(120, 14, d);
        let c = cfg(Some(5), None);
        let opts = DbaOptions::default();
        let series = views(&xs, d);
        let mut weights = vec![1.0, 0.5, 2.0, 1.0, 0.25, 1.0, 3.0];
        let full = dba(&series, Some(&weights), Series::new(&init, d), &c, &opts, 2).unwrap();
        for drop in [0, 3, 6] {
            let original = weights[drop];
            weights[drop] = 0.0;
            let with_zero =
                dba(&series, Some(&weights), Series::new(&init, d), &c, &opts, 2).unwrap();
            let kept: Vec<Series<'_>> = (0..xs.len())
                .filter(|&k| k != drop)
                .map(|k| series[k])
                .collect();
            let kept_w: Vec<f64> = (0..xs.len())
                .filter(|&k| k != drop)
                .map(|k| weights[k])
                .collect();
            let without = dba(&kept, Some(&kept_w), Series::new(&init, d), &c, &opts, 1).unwrap();
            assert_eq!(with_zero.barycenter, without.barycenter);
            assert_eq!(with_zero.objective, without.objective);
            assert_eq!(with_zero.iterations, without.iterations);
            let mut paths = with_zero.paths.clone();
            paths.remove(drop);
            assert_eq!(paths, without.paths);
            assert_ne!(with_zero.barycenter, full.barycenter);
            weights[drop] = original;
        }
        // Scaling every weight by 2 changes nothing but the objective, doubled exactly.
        let doubled: Vec<f64> = weights.iter().map(|w| 2.0 * w).collect();
        let r = dba(&series, Some(&doubled), Series::new(&init, d), &c, &opts, 1).unwrap();
        assert_eq!(r.barycenter, full.barycenter);
        let twice: Vec<f64> = full.objective.iter().map(|j| 2.0 * j).collect();
        assert_eq!(r.objective, twice);
        // Unit weights are the default, bit for bit.
        let ones = vec![1.0; xs.len()];
        assert_eq!(
            dba(&series, Some(&ones), Series::new(&init, d), &c, &opts, 1).unwrap(),
            dba(&series, None, Series::new(&init, d), &c, &opts, 1).unwrap()
        );
    }

    #[test]
    fn rejects_bad_arguments() {
        let (a, b) = (vec![0.0, 1.0, 2.0, 3.0], vec![1.0, 2.0]);
        let ok = [Series::new(&a, 2), Series::new(&b, 2)];
        let init = Series::new(&b, 2);
        let c = cfg(None, None);
        let opts = DbaOptions::default();
        let fails = |members: &[Series<'_>],
                     weights: Option<&[f64]>,
                     init: Series<'_>,
                     c: &DtwConfig,
                     opts: &DbaOptions,
                     needle: &str| {
            match dba(members, weights, init, c, opts, 1) {
                Err(Error::InvalidArgument(m)) => {
                    assert!(m.contains(needle), "{m:?} lacks {needle:?}")
                }
                other => panic!("expected an error about {needle:?}, got {other:?}"),
            }
        };
        let empty: [f64; 0] = [];
        fails(&[], None, init, &c, &opts, "members: no series");
        fails(&ok, None, Series::new(&empty, 2), &c, &opts, "init: empty");
        fails(
            &[ok[0], Series::new(&empty, 2)],
            None,
            init,
            &c,
            &opts,
            "members[1]: empty",
        );
        let one_d = [0.0, 1.0];
        fails(
            &[ok[0], Series::new(&one_d, 1)],
            None,
            init,
            &c,
            &opts,
            "members[1]: 1 dimensions, but init has 2",
        );
        let nan = [0.0, 1.0, f64::NAN, 0.0];
        fails(
            &[ok[0], Series::new(&nan, 2)],
            None,
            init,
            &c,
            &opts,
            "members[1]: non-finite value at point 1",
        );
        fails(
            &ok,
            None,
            Series::new(&nan, 2),
            &c,
            &opts,
            "init: non-finite",
        );
        fails(
            &ok,
            Some(&[1.0]),
            init,
            &c,
            &opts,
            "weights: 1 values for 2 members",
        );
        fails(
            &ok,
            Some(&[1.0, -1.0]),
            init,
            &c,
            &opts,
            "weights[1]: must be finite",
        );
        fails(&ok, Some(&[f64::NAN, 1.0]), init, &c, &opts, "weights[0]");
        fails(
            &ok,
            Some(&[f64::INFINITY, 1.0]),
            init,
            &c,
            &opts,
            "weights[0]",
        );
        fails(&ok, Some(&[0.0, 0.0]), init, &c, &opts, "all zero");
        fails(
            &ok,
            Some(&[f64::MAX, f64::MAX]),
            init,
            &c,
            &opts,
            "overflows",
        );
        fails(
            &ok,
            None,
            init,
            &cfg(None, Some(vec![1.0])),
            &opts,
            "weights: 1 values",
        );
        fails(
            &ok,
            None,
            init,
            &cfg(None, Some(vec![1.0, -2.0])),
            &opts,
            "weights[1]",
        );
        for tol in [-1.0, f64::NAN] {
            let o = DbaOptions {
                tol,
                ..DbaOptions::default()
            };
            fails(&ok, None, init, &c, &o, "tol must be");
        }
        let o = DbaOptions {
            anchor_start: Some(vec![0.0]),
            ..DbaOptions::default()
        };
        fails(
            &ok,
            None,
            init,
            &c,
            &o,
            "anchor_start: 1 values for 2 dimensions",
        );
        let o = DbaOptions {
            anchor_end: Some(vec![0.0, f64::INFINITY]),
            ..DbaOptions::default()
        };
        fails(&ok, None, init, &c, &o, "anchor_end[1]: must be finite");
    }
}
