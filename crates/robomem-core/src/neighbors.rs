//! The ε-graph of a set of series under DTW: every pair at distance `≤ ε`, found
//! exactly but without computing most distances.
//!
//! Each pair `i < j` goes through a cascade, cheapest first; a stage discards the pair
//! as soon as a lower bound of the accumulated cost exceeds the threshold `T`, the
//! largest cost whose distance ([`DtwConfig::finish`]) is `≤ ε`:
//!
//! 1. LB_Kim on the first and last points ([`crate::bounds::lb_kim`]);
//! 2. without a band, the coarse block bounds ([`crate::bounds::Blocks`]) both ways;
//! 3. the envelope bound `LB(a, b)` ([`crate::bounds::Envelope`]; without a band
//!    [`crate::bounds::box_bound_soa`], vectorised on a column-major copy);
//! 4. optionally the reverse envelope bound `LB(b, a)` (the two together are the
//!    symmetric bound), then LB_Improved ([`crate::bounds::lb_improved_with`]) of the
//!    orientation with the larger bound;
//! 5. DTW abandoned early when every cell of a row plus the envelope bound of the rows
//!    still to come exceeds `T`, swept from the end of the pair when its last points
//!    differ more than its first (the reversed pair has the same cost), in the SIMD
//!    lanes ([`crate::dtw_lanes::run_stream`] without a band, which hands a freed lane
//!    the next pair at once; [`crate::dtw_lanes::run_abandoning`] in groups with one),
//!    which also skip the cells that fail the same test (PrunedDTW);
//! 6. the pairs that survive have their cost, compared with `T`.
//!
//! [`range_test`] runs the same cascade on one pair with the scalar kernel
//! ([`crate::dtw::dtw_cost_with`]), without LB_Improved, forward.
//!
//! Stages 1–4 and the row test of stage 5 are exact in floating point (see
//! [`crate::bounds`]; the reordered sums are shrunk by a relative 2⁻³⁰); the
//! remaining-rows term of stage 5 is shrunk by 2⁻³⁰ as well, far more than the
//! rounding of sums of fewer than a million terms, and lowered by
//! `(n + m + 1)·2⁻⁵²·T` for the rounding of the path's additions near `T`
//! (`docs/dtw.md`). A pair swept from its end adds the same costs in the other order;
//! two thresholds around `T` keep its verdict exact. So the graph equals the full
//! distance matrix thresholded at `ε`, edge for edge; the distance of a pair swept
//! forward is [`crate::dtw::dtw`]'s bit for bit, of one swept from its end within
//! `4·(n + m)` units of the last place of it.
//!
//! Only the pairs `i < j` are examined, in parallel over rows; the result is mirrored
//! into a symmetric CSR matrix with the diagonal stored explicitly as 0. Nothing of size
//! `N × N` is ever held.
//!
//! ```
//! use robomem_core::dtw::{DtwConfig, Series};
//! use robomem_core::neighbors::eps_graph;
//! let data = [vec![0.0, 1.0, 2.0], vec![0.0, 1.0, 2.5], vec![5.0, 5.0]];
//! let series: Vec<Series> = data.iter().map(|s| Series::new(s, 1)).collect();
//! let g = eps_graph(&series, 1.0, &DtwConfig::new(), true, 1).unwrap();
//! assert_eq!(g.indptr, vec![0, 2, 4, 5]);
//! assert_eq!(g.indices, vec![0, 1, 0, 1, 2]);
//! assert_eq!(g.distances, vec![0.0, 0.5, 0.5, 0.0, 0.0]);
//! assert_eq!(g.stats.accepted, 1);
//! ```

use rayon::prelude::*;
use std::sync::{Mutex, PoisonError};

use crate::bounds::{
    bounding_box, box_bound_soa, clamped_box, lb_improved_with, lb_kim, to_columns, Blocks,
    Envelope,
};
use crate::dtw::{dtw_cost_with, local_cost, DtwConfig, Rows, Series};
use crate::dtw_lanes::{self, Cutoff, Isa, Scratch as LaneScratch};
use crate::error::{Error, Result};

/// How many pairs each stage of the cascade settled.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PruneStats {
    /// Pairs `i < j` examined.
    pub pairs: u64,
    /// Discarded by LB_Kim.
    pub kim: u64,
    /// Discarded by the envelope bound `LB(a, b)`.
    pub envelope: u64,
    /// Discarded by the reverse envelope bound `LB(b, a)` or, in [`eps_graph`], by
    /// LB_Improved after it.
    pub envelope_reverse: u64,
    /// Discarded by early abandoning of DTW.
    pub abandoned: u64,
    /// DTW computed to the last cell and above the threshold (in [`eps_graph`] the
    /// cost of the live cells only, which is then also above it).
    pub rejected: u64,
    /// DTW computed in full and within the threshold: the edges `i < j`.
    pub accepted: u64,
}

impl PruneStats {
    /// Adds another's counts (of other rows) to these.
    pub fn add(&mut self, other: &Self) {
        self.pairs += other.pairs;
        self.kim += other.kim;
        self.envelope += other.envelope;
        self.envelope_reverse += other.envelope_reverse;
        self.abandoned += other.abandoned;
        self.rejected += other.rejected;
        self.accepted += other.accepted;
    }
}

/// What the cascade decided for one pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// LB_Kim exceeds the threshold.
    Kim,
    /// The envelope bound exceeds the threshold.
    Envelope,
    /// The reverse envelope bound exceeds the threshold.
    EnvelopeReverse,
    /// DTW was abandoned.
    Abandoned,
    /// The full cost, above the threshold.
    Rejected(f64),
    /// The full cost, within the threshold.
    Accepted(f64),
}

/// Working memory of the cascade, one per thread.
#[derive(Debug, Default, Clone)]
pub struct Scratch {
    env: Envelope,
    terms: Vec<f64>,
    reverse: Vec<f64>,
    tail: Vec<f64>,
    rows: Rows,
    proj: Vec<f64>,
    improved: Vec<f64>,
}

impl Scratch {
    /// Empty working memory.
    pub fn new() -> Self {
        Self::default()
    }
}

/// The largest accumulated cost `T` whose reported distance is `≤ eps`: `eps` itself
/// with `squared`, otherwise the largest `T` with `√T ≤ eps` (`eps²` nudged by an ulp or
/// two, so that the test `cost ≤ T` is exactly `√cost ≤ eps`).
pub fn cost_threshold(eps: f64, cfg: &DtwConfig) -> f64 {
    if cfg.squared || !eps.is_finite() || eps < 0.0 {
        return if eps < 0.0 { -1.0 } else { eps };
    }
    let up = |t: f64| f64::from_bits(t.to_bits() + 1);
    let down = |t: f64| f64::from_bits(t.to_bits() - 1);
    let mut t = eps * eps;
    while t > 0.0 && t.sqrt() > eps {
        t = down(t);
    }
    while up(t).is_finite() && up(t).sqrt() <= eps {
        t = up(t);
    }
    t
}

/// Runs the cascade on one pair against the cost threshold `threshold` (see
/// [`cost_threshold`]); with `symmetric`, stage 3 runs too.
///
/// # Panics
/// If a series is empty or the dimensions differ.
pub fn range_test(
    a: Series<'_>,
    b: Series<'_>,
    cfg: &DtwConfig,
    threshold: f64,
    symmetric: bool,
    s: &mut Scratch,
) -> Outcome {
    if lb_kim(a, b, cfg) > threshold {
        return Outcome::Kim;
    }
    s.env.compute(b, a.len, cfg.band);
    if s.env.bound_rows(a, cfg, &mut s.terms) > threshold {
        return Outcome::Envelope;
    }
    if symmetric {
        s.env.compute(a, b.len, cfg.band);
        if s.env.bound_rows(b, cfg, &mut s.reverse) > threshold {
            return Outcome::EnvelopeReverse;
        }
    }
    // The envelope terms of the rows after i bound what the path still has to pay.
    let shrink = 1.0 - f64::powi(2.0, -30);
    s.tail.clear();
    s.tail.resize(a.len + 1, 0.0);
    for i in (0..a.len).rev() {
        s.tail[i] = s.tail[i + 1] + s.terms[i];
    }
    for t in &mut s.tail {
        *t *= shrink;
    }
    let cost = dtw_cost_with(a, b, cfg, threshold, Some(&s.tail), &mut s.rows);
    if cost.is_infinite() {
        Outcome::Abandoned
    } else if cost <= threshold {
        Outcome::Accepted(cost)
    } else {
        Outcome::Rejected(cost)
    }
}

/// A symmetric sparse graph in CSR form, rows sorted by column.
#[derive(Debug, Clone, PartialEq)]
pub struct EpsGraph {
    /// Row `i` is `indices[indptr[i]..indptr[i + 1]]`; `N + 1` entries.
    pub indptr: Vec<usize>,
    /// Column of each stored entry.
    pub indices: Vec<usize>,
    /// Distance of each stored entry (as [`DtwConfig::finish`] reports it; 0 on the
    /// diagonal).
    pub distances: Vec<f64>,
    /// What the cascade did.
    pub stats: PruneStats,
}

/// Checks that `series` is non-empty, each series non-empty, all of one dimension.
pub(crate) fn check_series(series: &[Series<'_>], what: &str) -> Result<usize> {
    let Some(first) = series.first() else {
        return Err(Error::InvalidArgument(format!("{what}: no series given")));
    };
    for (i, s) in series.iter().enumerate() {
        if s.len == 0 {
            return Err(Error::InvalidArgument(format!("{what}[{i}]: empty series")));
        }
        if s.dim != first.dim {
            return Err(Error::InvalidArgument(format!(
                "{what}[{i}]: {} dimensions, but {what}[0] has {}",
                s.dim, first.dim
            )));
        }
    }
    Ok(first.dim)
}

/// A thread pool of `threads` threads (0 for one per core).
pub fn thread_pool(threads: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::InvalidArgument(format!("cannot start {threads} threads: {e}")))
}

/// The ε-graph of `series`: all pairs with DTW distance `≤ eps` (inclusive), the
/// diagonal included as 0, computed on `threads` threads (0 for one per core).
///
/// # Errors
/// [`Error::InvalidArgument`] for no series, an empty series, mixed dimensions, weights
/// of the wrong length or negative, or a negative or NaN `eps`.
pub fn eps_graph(
    series: &[Series<'_>],
    eps: f64,
    cfg: &DtwConfig,
    symmetric: bool,
    threads: usize,
) -> Result<EpsGraph> {
    let rows = eps_rows(series, eps, cfg, symmetric, threads, 0..series.len())?;
    Ok(assemble(series.len(), &rows))
}

/// One row of the ε-graph: its neighbours `(j, distance)` after it, and what the
/// cascade did for it.
pub type Row = (Vec<(usize, f64)>, PruneStats);

/// The pairs `(i, j)` with `i` in `rows` and `j > i` at DTW distance `≤ eps`, as
/// [`eps_graph`] finds them: row by row, each row's `(j, distance)` in increasing `j`,
/// with what the cascade did for each row. A row's result does not depend on which
/// other rows are computed with it, so the rows of a graph may be computed in blocks,
/// anywhere, and put together by [`assemble`] into the same graph, bit for bit.
///
/// # Errors
/// As [`eps_graph`]; and a range of rows that is not within `0..series.len()`.
pub fn eps_rows(
    series: &[Series<'_>],
    eps: f64,
    cfg: &DtwConfig,
    symmetric: bool,
    threads: usize,
    rows: std::ops::Range<usize>,
) -> Result<Vec<Row>> {
    let dim = check_series(series, "series")?;
    check_config(cfg, dim)?;
    if eps.is_nan() || eps < 0.0 {
        return Err(Error::InvalidArgument(format!(
            "eps must be a number >= 0, not {eps}"
        )));
    }
    if rows.start > rows.end || rows.end > series.len() {
        return Err(Error::InvalidArgument(format!(
            "rows {}..{} of {} series",
            rows.start,
            rows.end,
            series.len()
        )));
    }
    let threshold = cost_threshold(eps, cfg);
    let pool = thread_pool(threads)?;
    let isa = Isa::detect();
    let summary = Summary::new(series, cfg.band.is_none());
    // Every series with its points in reverse order, for the pairs swept from the end.
    // (The streaming lanes read them backwards in place; the banded group kernel needs
    // them reversed.)
    let flipped: Vec<Vec<f64>> = if cfg.band.is_some() {
        series.iter().map(|&s| reversed_points(s)).collect()
    } else {
        Vec::new()
    };
    let reversed: Vec<Series<'_>> = flipped.iter().map(|d| Series::new(d, dim)).collect();
    let longest = series.iter().map(|s| s.len).max().unwrap_or(0);
    let ends = Ends::new(threshold, longest);
    // One scratch a pool thread, kept for all its rows: rayon calls a `map_init`
    // initialiser once a job, and here every row is a job, so its buffers (the tails
    // alone are up to a megabyte a row) would be allocated and freed at every row.
    let scratch: Vec<Mutex<RowScratch>> = (0..pool.current_num_threads())
        .map(|_| Mutex::new(RowScratch::default()))
        .collect();
    Ok(pool.install(|| {
        // Row i holds n − 1 − i pairs: one row per task, so that idle threads steal
        // the short rows at the end.
        rows.into_par_iter()
            .with_max_len(1)
            .map(|i| {
                let sets = Sets {
                    series,
                    reversed: &reversed,
                    summary: &summary,
                };
                let k = rayon::current_thread_index().unwrap_or(0) % scratch.len();
                // Only this thread takes its own lock; a panic in a row leaves buffers
                // that are cleared before use anyway.
                let mut s = scratch[k].lock().unwrap_or_else(PoisonError::into_inner);
                row_neighbors(&sets, i, cfg, ends, symmetric, isa, &mut s)
            })
            .collect()
    }))
}

/// The symmetric CSR graph of `n` series from the rows of [`eps_rows`] over `0..n`:
/// the diagonal as 0, each pair in both its rows, every row sorted by column.
///
/// # Panics
/// When `rows` is not of `n` rows.
pub fn assemble(n: usize, rows: &[Row]) -> EpsGraph {
    assert_eq!(
        rows.len(),
        n,
        "assemble: {} rows for {n} series",
        rows.len()
    );
    let mut stats = PruneStats::default();
    let mut degree = vec![1usize; n];
    for (i, (found, st)) in rows.iter().enumerate() {
        stats.add(st);
        degree[i] += found.len();
        for &(j, _) in found {
            degree[j] += 1;
        }
    }
    let mut indptr = Vec::with_capacity(n + 1);
    indptr.push(0);
    for d in &degree {
        indptr.push(indptr[indptr.len() - 1] + d);
    }
    let nnz = indptr[n];
    let mut indices = vec![0usize; nnz];
    let mut distances = vec![0.0; nnz];
    let mut cursor = indptr[..n].to_vec();
    // Row i's entries below the diagonal arrive from rows 0..i in order, before row i
    // places its diagonal and the entries above it: each row ends up sorted.
    for (i, (found, _)) in rows.iter().enumerate() {
        indices[cursor[i]] = i;
        distances[cursor[i]] = 0.0;
        cursor[i] += 1;
        for &(j, dist) in found {
            indices[cursor[i]] = j;
            distances[cursor[i]] = dist;
            cursor[i] += 1;
            indices[cursor[j]] = i;
            distances[cursor[j]] = dist;
            cursor[j] += 1;
        }
    }
    EpsGraph {
        indptr,
        indices,
        distances,
        stats,
    }
}

/// Candidates are grouped by orientation, direction and the length of series `j` in
/// buckets of this many points, then sorted by bound. At 1000 that is in effect by bound
/// alone, which measured fastest on the bench's lengths 100–300, in groups (buckets of 4
/// to 1000 the same) and streamed (buckets of 10 or 40 were 3–5 % slower).
const BUCKET: usize = 1000;

/// Points per block of [`Blocks`]: on the random walks of `bench_dtw.py` blocks of 16
/// settle 74 % of the pairs the envelope bounds discard (8: 83 %, 32: 62 %); 8, 16 and
/// 32 ran equally fast there, within the machine's noise.
const BLOCK: usize = 16;

/// What the cheap stages of the cascade read of every series, side by side in flat
/// arrays (pair after pair of row `i` streams through them, not through the series).
#[derive(Debug)]
struct Summary {
    dim: usize,
    /// Per series, its first point then its last (`2d` values).
    ends: Vec<f64>,
    /// Without a band, per series its bounding box: `lo` then `hi` (`2d` values).
    boxes: Vec<f64>,
    /// Without a band, the [`Blocks`] of every series.
    blocks: Option<Blocks>,
    /// Without a band, every series dimension by dimension ([`to_columns`]), series `s`
    /// from `starts[s]`.
    columns: Vec<f64>,
    starts: Vec<usize>,
}

impl Summary {
    fn new(series: &[Series<'_>], unbanded: bool) -> Self {
        let dim = series[0].dim;
        let mut ends = Vec::with_capacity(series.len() * 2 * dim);
        let mut boxes = Vec::new();
        let mut columns = Vec::new();
        let mut starts = Vec::new();
        for &s in series {
            if unbanded {
                starts.push(columns.len());
                to_columns(s, &mut columns);
            }
            ends.extend_from_slice(s.point(0));
            ends.extend_from_slice(s.point(s.len - 1));
            if unbanded {
                let (lo, hi) = bounding_box(s);
                boxes.extend(lo);
                boxes.extend(hi);
            }
        }
        let blocks = unbanded.then(|| Blocks::new(series, BLOCK));
        Self {
            dim,
            ends,
            boxes,
            blocks,
            columns,
            starts,
        }
    }

    /// Series `s` dimension by dimension, for [`box_bound_soa`].
    fn columns(&self, s: usize, len: usize) -> &[f64] {
        &self.columns[self.starts[s]..self.starts[s] + len * self.dim]
    }

    /// Series `s`'s bounding box, `(lo, hi)`.
    fn bx(&self, s: usize) -> (&[f64], &[f64]) {
        let d = self.dim;
        let b = &self.boxes[2 * d * s..2 * d * (s + 1)];
        (&b[..d], &b[d..])
    }

    /// `(c(0, 0), c(n − 1, m − 1))` of series `i` against `j`.
    fn end_costs(&self, i: usize, j: usize, w: Option<&[f64]>) -> (f64, f64) {
        let d = self.dim;
        let (x, y) = (&self.ends[2 * d * i..], &self.ends[2 * d * j..]);
        (
            local_cost(&x[..d], &y[..d], w),
            local_cost(&x[d..2 * d], &y[d..2 * d], w),
        )
    }
}

/// The points of `s` in reverse order.
fn reversed_points(s: Series<'_>) -> Vec<f64> {
    s.data
        .chunks_exact(s.dim)
        .rev()
        .flatten()
        .copied()
        .collect()
}

/// The series of an ε-graph, as given and reversed, and their summary.
#[derive(Debug, Clone, Copy)]
struct Sets<'s, 'a> {
    series: &'s [Series<'a>],
    /// With a band, every series reversed (else empty).
    reversed: &'s [Series<'a>],
    summary: &'s Summary,
}

/// The thresholds a pair's swept cost is compared with.
///
/// A pair swept from the end computes the same sum of the same local costs as the
/// forward recurrence, but added in the other order: the two roundings differ by at most
/// `2γ` of the cost, `γ = (n + m)·2⁻⁵³` for a path of at most `n + m − 1` cells. So a
/// reversed pair is abandoned only above `high = T·(1 + margin)`, accepted with its own
/// cost only up to `low = T·(1 − margin)`, and swept forward again by the scalar kernel
/// in between, with `margin = 4·(2·longest + 2)·2⁻⁵²`, more than `4γ` for every pair
/// (`docs/dtw.md`).
#[derive(Debug, Clone, Copy)]
struct Ends {
    threshold: f64,
    low: f64,
    high: f64,
}

impl Ends {
    fn new(threshold: f64, longest: usize) -> Self {
        let margin = 4.0 * (2 * longest + 2) as f64 * f64::EPSILON;
        Self {
            threshold,
            low: threshold * (1.0 - margin),
            high: threshold * (1.0 + margin),
        }
    }
}

/// A pair of row `i` that survived the bounds, waiting for DTW.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    /// The other series.
    j: usize,
    /// Whether `j` goes first (its rows are swept; the tail is of its rows).
    swapped: bool,
    /// Whether both series are swept from their last points (the end where they differ
    /// more, so that the cost crosses the threshold sooner).
    reversed: bool,
    /// The larger envelope bound, for ordering.
    bound: f64,
    /// Where its tail starts in [`RowScratch::tails`].
    tail: usize,
}

/// Working memory of one thread for [`row_neighbors`].
#[derive(Debug, Default)]
struct RowScratch {
    pair: Scratch,
    lanes: LaneScratch,
    candidates: Vec<Candidate>,
    tails: Vec<f64>,
    // The buffers of the lane pass, kept from row to row: a row's are as long as its
    // candidates (10,000 series: half a MB), and an allocation that size a row costs a
    // third more time where glibc maps and unmaps it each time (Dask's nannies set
    // `MALLOC_TRIM_THRESHOLD_`, which fixes the mmap threshold at 128 KiB).
    pairs: Vec<dtw_lanes::Pair<'static>>,
    out: Vec<f64>,
}

/// An emptied buffer of pairs, its allocation kept, for pairs of any lifetime.
fn recycled<'t>(pairs: Vec<dtw_lanes::Pair<'_>>) -> Vec<dtw_lanes::Pair<'t>> {
    // Empty, so the closure never runs; collecting a `Vec`'s own `into_iter` into
    // items of the same layout reuses its allocation.
    let mut pairs = pairs;
    pairs.clear();
    pairs.into_iter().map(|_| unreachable!()).collect()
}

/// The remaining-rows bounds of `terms` (see [`range_test`]) appended to `out`, each
/// shrunk by a relative 2⁻³⁰ and lowered by `slack` (at least 0): see `docs/dtw.md`.
/// `reversed`: of the rows swept from the last, `terms` still in the series' order (the
/// rows still to come are then the first ones: prefix sums).
fn push_tail(terms: &[f64], reversed: bool, slack: f64, out: &mut Vec<f64>) {
    let shrink = 1.0 - f64::powi(2.0, -30);
    let n = terms.len();
    let start = out.len();
    out.resize(start + n + 1, 0.0);
    let tail = &mut out[start..];
    if reversed {
        // Swept row r is row n − 1 − r: tail[r] = Σ_{k < n − r} terms[k].
        let mut sum = 0.0;
        for (k, &t) in terms.iter().enumerate() {
            sum += t;
            tail[n - 1 - k] = sum;
        }
    } else {
        for r in (0..n).rev() {
            tail[r] = tail[r + 1] + terms[r];
        }
    }
    for t in tail.iter_mut() {
        *t = (*t * shrink - slack).max(0.0);
    }
}

/// The pairs `(i, j > i)` within the threshold and what the cascade did with the rest.
///
/// Stages 1–4 run pair by pair; the survivors are sorted by orientation, direction and
/// bound and their DTW computed in the lanes: streamed ([`dtw_lanes::run_stream`])
/// without a band, in groups of [`Isa::lanes`] ([`dtw_lanes::run_abandoning`]) with one.
/// Each pair is oriented so that the swept series is the one of the larger envelope
/// bound, whose terms make the stronger tail, and swept from its end when its last
/// points differ more than its first. A pair of cost `≤ T` gets its cost (the scalar
/// kernel's bit for bit when swept forward); any other pair a value `> T` (`+∞` when
/// abandoned), so [`range_test`] and this agree on every edge, though a pair above `T`
/// may count as abandoned in one and rejected in the other.
fn row_neighbors(
    sets: &Sets<'_, '_>,
    i: usize,
    cfg: &DtwConfig,
    ends: Ends,
    symmetric: bool,
    isa: Isa,
    s: &mut RowScratch,
) -> (Vec<(usize, f64)>, PruneStats) {
    let Sets {
        series,
        reversed,
        summary,
    } = *sets;
    let unbanded = cfg.band.is_none();
    let w = cfg.weights.as_deref();
    let threshold = ends.threshold;
    let mut st = PruneStats::default();
    let RowScratch {
        pair,
        lanes,
        candidates,
        tails,
        pairs: kept_pairs,
        out,
    } = s;
    candidates.clear();
    tails.clear();
    let a = series[i];
    for (j, &b) in series.iter().enumerate().skip(i + 1) {
        st.pairs += 1;
        // LB_Kim ([`lb_kim`], bit for bit) from the summary.
        let (first, last) = summary.end_costs(i, j, w);
        let kim = if a.len == 1 && b.len == 1 {
            first
        } else {
            first + last
        };
        if kim > threshold {
            st.kim += 1;
            continue;
        }
        if let Some(bl) = &summary.blocks {
            // The coarse block bounds first: most of the pairs the envelope bounds
            // discard, for a sixteenth of the work and no read of series j.
            let (lo, hi) = summary.bx(j);
            if bl.bound(i, lo, hi, w) > threshold {
                st.envelope += 1;
                continue;
            }
            let (lo, hi) = summary.bx(i);
            if symmetric && bl.bound(j, lo, hi, w) > threshold {
                st.envelope_reverse += 1;
                continue;
            }
        }
        let forward = if unbanded {
            let (lo, hi) = summary.bx(j);
            let cols = summary.columns(i, a.len);
            box_bound_soa(
                isa,
                cols,
                a.len,
                lo,
                hi,
                cfg,
                threshold,
                Some(&mut pair.terms),
            )
        } else {
            pair.env.compute(b, a.len, cfg.band);
            pair.env.bound_rows(a, cfg, &mut pair.terms)
        };
        if forward > threshold {
            st.envelope += 1;
            continue;
        }
        let mut candidate = Candidate {
            j,
            swapped: false,
            reversed: false,
            bound: forward,
            tail: tails.len(),
        };
        if symmetric {
            let reverse = if unbanded {
                let (lo, hi) = summary.bx(i);
                let cols = summary.columns(j, b.len);
                box_bound_soa(
                    isa,
                    cols,
                    b.len,
                    lo,
                    hi,
                    cfg,
                    threshold,
                    Some(&mut pair.reverse),
                )
            } else {
                pair.env.compute(a, b.len, cfg.band);
                pair.env.bound_rows(b, cfg, &mut pair.reverse)
            };
            if reverse > threshold {
                st.envelope_reverse += 1;
                continue;
            }
            if reverse > forward {
                candidate.swapped = true;
                candidate.bound = reverse;
            }
            // LB_Improved of the stronger orientation (it reuses that bound).
            let (x, y) = if candidate.swapped { (b, a) } else { (a, b) };
            let improved = if unbanded {
                // Its second term: y against the box of x projected onto y's, that is
                // x's box clamped into y's ([`lb_improved_with`] without a band).
                let (xi, yi) = if candidate.swapped { (j, i) } else { (i, j) };
                let (lo, hi) = (&mut pair.proj, &mut pair.improved);
                clamped_box(summary.bx(xi), summary.bx(yi), lo, hi);
                let shrink = 1.0 - f64::powi(2.0, -30);
                let cols = summary.columns(yi, y.len);
                let limit = threshold / shrink - candidate.bound;
                let second = box_bound_soa(isa, cols, y.len, lo, hi, cfg, limit, None);
                (candidate.bound + second) * shrink
            } else {
                lb_improved_with(
                    x,
                    y,
                    cfg,
                    candidate.bound,
                    &mut pair.env,
                    &mut pair.proj,
                    &mut pair.improved,
                )
            };
            if improved > threshold {
                st.envelope_reverse += 1;
                continue;
            }
            candidate.bound = improved;
        }
        let (x, y) = if candidate.swapped { (b, a) } else { (a, b) };
        let slack = (x.len + y.len + 1) as f64 * f64::EPSILON * threshold;
        let terms = if candidate.swapped {
            &pair.reverse
        } else {
            &pair.terms
        };
        // (The end costs do not depend on the orientation.)
        candidate.reversed = last > first;
        push_tail(terms, candidate.reversed, slack, tails);
        candidates.push(candidate);
    }
    // Smallest bound first: lanes of similar bounds abandon together, and the scalar
    // leftovers are the pairs of largest bound, the quickest to abandon.
    let bucket = |c: &Candidate| {
        // Series i is on one side of every pair: same orientation and a similar
        // length of series j make both lengths of the lanes nearly equal.
        (c.swapped, c.reversed, series[c.j].len / BUCKET)
    };
    candidates.sort_unstable_by(|x, y| {
        bucket(x)
            .cmp(&bucket(y))
            .then(x.bound.total_cmp(&y.bound))
            .then(x.j.cmp(&y.j))
    });
    let mut found = Vec::new();
    let mut settle = |c: &Candidate, cost: f64, st: &mut PruneStats| {
        let cost = if cost.is_infinite() || !c.reversed || cost <= ends.low || cost > ends.high {
            cost
        } else {
            // Too close to the threshold to trust the reversed sum: the forward one.
            dtw_cost_with(a, series[c.j], cfg, f64::INFINITY, None, &mut pair.rows)
        };
        if cost.is_infinite() {
            st.abandoned += 1;
        } else if cost <= threshold {
            st.accepted += 1;
            found.push((c.j, cfg.finish(cost)));
        } else {
            st.rejected += 1;
        }
    };
    let orient = |c: &Candidate| {
        let set = if c.reversed { reversed } else { series };
        if c.swapped {
            (set[c.j], set[i])
        } else {
            (set[i], set[c.j])
        }
    };
    if cfg.band.is_none() {
        // Without a band, all of them through the streaming lanes: a lane freed by an
        // abandoned pair takes the next at once.
        let mut pairs = recycled(std::mem::take(kept_pairs));
        pairs.extend(candidates.iter().map(|c| {
            let (x, y) = if c.swapped {
                (series[c.j], a)
            } else {
                (a, series[c.j])
            };
            dtw_lanes::Pair {
                a: x,
                b: y,
                tail: &tails[c.tail..c.tail + x.len + 1],
                reversed: c.reversed,
            }
        }));
        out.clear();
        out.resize(pairs.len(), 0.0);
        let w = cfg.weights.as_deref();
        dtw_lanes::run_stream(isa, &pairs, w, ends.high, lanes, out);
        *kept_pairs = recycled(pairs);
        for (c, &cost) in candidates.iter().zip(out.iter()) {
            settle(c, cost, &mut st);
        }
        found.sort_unstable_by_key(|&(j, _)| j);
        return (found, st);
    }
    // Every group goes to the lane kernel, the last one partial: a group of even one
    // pair costs less than the scalar kernel (about 10× slower per cell).
    let width = isa.lanes();
    out.clear();
    out.resize(width, 0.0);
    let mut xs = Vec::with_capacity(width);
    let mut ys = Vec::with_capacity(width);
    let mut ts: Vec<&[f64]> = Vec::with_capacity(width);
    for chunk in candidates.chunks(width) {
        xs.clear();
        ys.clear();
        ts.clear();
        for c in chunk {
            let (x, y) = orient(c);
            xs.push(x);
            ys.push(y);
            ts.push(&tails[c.tail..c.tail + x.len + 1]);
        }
        let cut = Cutoff {
            cutoff: ends.high,
            tails: &ts,
        };
        let out = &mut out[..chunk.len()];
        dtw_lanes::run_abandoning(
            isa,
            &xs,
            &ys,
            cfg.band,
            cfg.weights.as_deref(),
            cut,
            lanes,
            out,
        );
        for (c, &cost) in chunk.iter().zip(out.iter()) {
            settle(c, cost, &mut st);
        }
    }
    found.sort_unstable_by_key(|&(j, _)| j);
    (found, st)
}

/// Checks the weights of `cfg` against the dimension.
pub fn check_config(cfg: &DtwConfig, dim: usize) -> Result<()> {
    if let Some(w) = &cfg.weights {
        if w.len() != dim {
            return Err(Error::InvalidArgument(format!(
                "weights: {} values for {dim} dimensions",
                w.len()
            )));
        }
        if let Some(k) = w.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(Error::InvalidArgument(format!(
                "weights[{k}]: must be finite and >= 0, not {}",
                w[k]
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dtw::dtw;
    use crate::dtw::tests::series;

    fn random_walks(count: usize, d: usize) -> Vec<Vec<f64>> {
        (0..count)
            .map(|s| {
                let len = 3 + (s * 7) % 17;
                let steps = series(s as u64 + 5, len, d);
                let mut acc = vec![0.0; d];
                steps
                    .chunks(d)
                    .flat_map(|p| {
                        for k in 0..d {
                            acc[k] += p[k];
                        }
                        acc.clone()
                    })
                    .collect()
            })
            .collect()
    }

    fn check_against_full_matrix(data: &[Vec<f64>], d: usize, cfg: &DtwConfig, eps: f64) {
        let series: Vec<Series> = data.iter().map(|s| Series::new(s, d)).collect();
        for symmetric in [false, true] {
            let g = eps_graph(&series, eps, cfg, symmetric, 2).unwrap();
            let n = series.len();
            let mut edges = 0;
            for i in 0..n {
                let row = &g.indices[g.indptr[i]..g.indptr[i + 1]];
                let want: Vec<usize> = (0..n)
                    .filter(|&j| j == i || dtw(series[i], series[j], cfg) <= eps)
                    .collect();
                assert_eq!(row, want.as_slice(), "row {i}, eps {eps}");
                for (k, &j) in row.iter().enumerate() {
                    let got = g.distances[g.indptr[i] + k];
                    let exact = if i == j {
                        0.0
                    } else {
                        dtw(series[i], series[j], cfg)
                    };
                    // A pair swept from its end sums the same costs in the other order.
                    let cells = (series[i].len + series[j].len) as f64;
                    let tol = 4.0 * cells * f64::EPSILON * exact;
                    assert!((got - exact).abs() <= tol, "{i} {j}: {got} vs {exact}");
                }
                edges += row.len() - 1;
            }
            assert_eq!(g.stats.accepted as usize * 2, edges);
            let st = g.stats;
            assert_eq!(st.pairs as usize, n * (n - 1) / 2);
            assert_eq!(
                st.kim
                    + st.envelope
                    + st.envelope_reverse
                    + st.abandoned
                    + st.rejected
                    + st.accepted,
                st.pairs
            );
        }
    }

    #[test]
    fn graph_equals_the_thresholded_matrix() {
        let d = 3;
        let data = random_walks(40, d);
        let series: Vec<Series> = data.iter().map(|s| Series::new(s, d)).collect();
        for cfg in [
            DtwConfig::new(),
            DtwConfig::new().with_band(1),
            DtwConfig::new()
                .with_weights(vec![1.0, 0.0, 2.5])
                .squared(true),
        ] {
            let mut all: Vec<f64> = (0..series.len())
                .flat_map(|i| (i + 1..series.len()).map(move |j| (i, j)))
                .map(|(i, j)| dtw(series[i], series[j], &cfg))
                .collect();
            all.sort_by(f64::total_cmp);
            // Quantiles of the distances themselves: the boundary is inclusive.
            for q in [0, 10, 100, 400, all.len() - 1] {
                check_against_full_matrix(&data, d, &cfg, all[q]);
            }
            check_against_full_matrix(&data, d, &cfg, 0.0);
        }
    }

    #[test]
    fn threshold_is_exact_for_the_square_root() {
        let cfg = DtwConfig::new();
        for &eps in &[0.1, 0.3, 1.0, 2.0f64.sqrt(), 7.77, 1e-200, 1e150] {
            let t = cost_threshold(eps, &cfg);
            assert!(t.sqrt() <= eps);
            assert!(f64::from_bits(t.to_bits() + 1).sqrt() > eps);
        }
        assert_eq!(cost_threshold(0.0, &cfg), 0.0);
        assert_eq!(cost_threshold(2.5, &cfg.clone().squared(true)), 2.5);
    }

    #[test]
    fn rejects_bad_input() {
        let (a, b) = ([0.0, 1.0], [0.0, 1.0, 2.0]);
        let mixed = [Series::new(&a, 2), Series::new(&b, 3)];
        assert!(eps_graph(&mixed, 1.0, &DtwConfig::new(), true, 1).is_err());
        assert!(eps_graph(&[], 1.0, &DtwConfig::new(), true, 1).is_err());
        let one = [Series::new(&a, 2)];
        assert!(eps_graph(&one, f64::NAN, &DtwConfig::new(), true, 1).is_err());
        let w = DtwConfig::new().with_weights(vec![1.0, -1.0]);
        assert!(eps_graph(&one, 1.0, &w, true, 1).is_err());
    }
}
