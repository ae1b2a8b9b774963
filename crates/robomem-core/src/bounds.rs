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

impl Envelope {
    /// The envelope without a band for `n` rows, from the bounding box `lo`, `hi` of
    /// `b` (per dimension; see [`bounding_box`]): what [`Envelope::compute`] gives with
    /// `band = None`, without scanning `b`.
    pub fn fill_box(&mut self, lo: &[f64], hi: &[f64], n: usize) {
        self.lower.clear();
        self.upper.clear();
        for _ in 0..n {
            self.lower.extend_from_slice(lo);
            self.upper.extend_from_slice(hi);
        }
    }

    /// `a` projected onto the envelope last computed (for `a.len` rows): each
    /// coordinate clamped to `[L_ik, U_ik]`, written to `out` (row-major, as `a`).
    pub fn project(&self, a: Series<'_>, out: &mut Vec<f64>) {
        assert_eq!(
            self.lower.len(),
            a.len * a.dim,
            "envelope computed for another length"
        );
        out.clear();
        out.extend(a.data.iter().zip(self.lower.iter().zip(&self.upper)).map(
            |(&x, (&lo, &hi))| {
                if x > hi {
                    hi
                } else if x < lo {
                    lo
                } else {
                    x
                }
            },
        ));
    }
}

/// A bounding box, per-dimension minima and maxima.
pub type BoxRef<'a> = (&'a [f64], &'a [f64]);

/// The per-dimension minimum and maximum of `b`.
pub fn bounding_box(b: Series<'_>) -> (Vec<f64>, Vec<f64>) {
    let mut lo = vec![f64::INFINITY; b.dim];
    let mut hi = vec![f64::NEG_INFINITY; b.dim];
    for p in b.data.chunks_exact(b.dim) {
        for k in 0..b.dim {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// The bounding boxes of consecutive blocks of the points of many series, side by side
/// in flat arrays, for [`Blocks::bound`].
#[derive(Debug, Clone, Default)]
pub struct Blocks {
    /// Per block, the per-dimension minimum (`blocks × d`, row-major).
    lo: Vec<f64>,
    /// Per block, the per-dimension maximum.
    hi: Vec<f64>,
    /// Points in each block.
    counts: Vec<f64>,
    /// Series `s` has the blocks `offsets[s] .. offsets[s + 1]`.
    offsets: Vec<usize>,
    dim: usize,
}

impl Blocks {
    /// The boxes of each series' points in blocks of `size` (its last one shorter).
    ///
    /// # Panics
    /// If `size` is 0 or the dimensions differ.
    pub fn new(series: &[Series<'_>], size: usize) -> Self {
        assert!(size > 0, "blocks must hold points");
        let d = series.first().map_or(1, |s| s.dim);
        let mut out = Self {
            dim: d,
            offsets: vec![0],
            ..Self::default()
        };
        for s in series {
            assert_eq!(s.dim, d, "series must have the same dimension");
            for block in s.data.chunks(size * d) {
                let (lo, hi) = bounding_box(Series::new(block, d));
                out.lo.extend(lo);
                out.hi.extend(hi);
                out.counts.push((block.len() / d) as f64);
            }
            out.offsets.push(out.counts.len());
        }
        out
    }

    /// A coarse envelope bound of series `s` against the box `lo`, `hi` (no band): each
    /// point's term of [`box_bound_rows`] is at least its block's box's squared distance
    /// to the box, so `Σ_blocks count · dist²` shrunk by a relative 2⁻³⁰ (for the
    /// multiplication standing in for repeated addition) bounds [`box_bound_rows`] and
    /// so the DTW cost from below, in a `1/size` of its work.
    pub fn bound(&self, s: usize, lo: &[f64], hi: &[f64], weights: Option<&[f64]>) -> f64 {
        let d = self.dim;
        assert!(lo.len() == d && hi.len() == d, "one interval per dimension");
        let blocks = self.offsets[s]..self.offsets[s + 1];
        let mut total = 0.0;
        for ((bl, bh), &count) in self.lo[blocks.start * d..blocks.end * d]
            .chunks_exact(d)
            .zip(self.hi[blocks.start * d..blocks.end * d].chunks_exact(d))
            .zip(&self.counts[blocks])
        {
            let mut s = 0.0;
            for k in 0..d {
                // At most one gap is positive (the boxes' intervals are ordered).
                let t = (bl[k] - hi[k]).max(0.0) + (lo[k] - bh[k]).max(0.0);
                s += weights.map_or(1.0, |w| w[k]) * t * t;
            }
            total += count * s;
        }
        total * (1.0 - f64::powi(2.0, -30))
    }
}

/// The points a block of the box bounds holds.
const BOX_BLOCK: usize = 16;

/// Adds a block of [`BOX_BLOCK`] terms into the four running sums of the box bounds and
/// returns their total, by one fixed tree of additions (zeros past a short block add
/// nothing), so that the row and column layouts sum bit for bit alike.
#[inline(always)]
fn fold_block(acc: &mut [f64; 4], buf: &[f64; BOX_BLOCK]) -> f64 {
    for q in 0..4 {
        acc[q] += (buf[q] + buf[4 + q]) + (buf[8 + q] + buf[12 + q]);
    }
    total_of(acc)
}

#[inline(always)]
fn total_of(acc: &[f64; 4]) -> f64 {
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// The envelope bound of `a` against one box `lo`, `hi` for every row (the envelope
/// without a band, see [`bounding_box`]): the same terms as [`Envelope::bound_rows`]
/// after [`Envelope::fill_box`], bit for bit, but summed in another order (each block of
/// 16 terms by a fixed tree into four running sums: the sequential sum's chain of
/// additions was the bound's cost) and so shrunk by a relative 2⁻³⁰, like every
/// reordered sum here (`docs/dtw.md`). Stops after the first
/// block of 16 points whose running sum exceeds `limit` and returns it (a lower bound
/// still, the terms being `≥ 0`); `rows`, if given, receives the terms (all of them when
/// the sum is returned in full).
pub fn box_bound_rows(
    a: Series<'_>,
    lo: &[f64],
    hi: &[f64],
    cfg: &DtwConfig,
    limit: f64,
    mut rows: Option<&mut Vec<f64>>,
) -> f64 {
    let d = a.dim;
    assert!(lo.len() == d && hi.len() == d, "one interval per dimension");
    if let Some(r) = rows.as_deref_mut() {
        r.clear();
    }
    let shrink = 1.0 - f64::powi(2.0, -30);
    // `max(x − U, 0) + min(x − L, 0)`: at most one operand is non-zero (L ≤ U) and adding
    // 0 is exact, so this is the nearest-end difference of `bound_rows`, bit for bit,
    // without branches.
    let term = |x: f64, k: usize| (x - hi[k]).max(0.0) + (x - lo[k]).min(0.0);
    let mut acc = [0.0f64; 4];
    let mut buf = [0.0f64; BOX_BLOCK];
    for block in a.data.chunks(BOX_BLOCK * d) {
        let count = block.len() / d;
        let points = block.chunks_exact(d).zip(buf.iter_mut());
        match (cfg.weights.as_deref(), d) {
            (None, 3) => {
                for (ai, out) in points {
                    let (t0, t1, t2) = (term(ai[0], 0), term(ai[1], 1), term(ai[2], 2));
                    let mut s = 0.0;
                    s += t0 * t0;
                    s += t1 * t1;
                    s += t2 * t2;
                    *out = s;
                }
            }
            (None, _) => {
                for (ai, out) in points {
                    let mut s = 0.0;
                    for (k, &x) in ai.iter().enumerate() {
                        let t = term(x, k);
                        s += t * t;
                    }
                    *out = s;
                }
            }
            (Some(w), _) => {
                for (ai, out) in points {
                    let mut s = 0.0;
                    for (k, &x) in ai.iter().enumerate() {
                        let t = term(x, k);
                        s += w[k] * t * t;
                    }
                    *out = s;
                }
            }
        }
        buf[count..].fill(0.0);
        if let Some(r) = rows.as_deref_mut() {
            r.extend_from_slice(&buf[..count]);
        }
        let total = fold_block(&mut acc, &buf) * shrink;
        if total > limit {
            return total;
        }
    }
    total_of(&acc) * shrink
}

/// A series' coordinates dimension by dimension (`[dim][point]`), the layout in which
/// [`box_bound_soa`] vectorises.
pub fn to_columns(a: Series<'_>, out: &mut Vec<f64>) {
    for k in 0..a.dim {
        out.extend(a.data.iter().skip(k).step_by(a.dim));
    }
}

/// [`box_bound_rows`] of a series given by [`to_columns`] (`n` points), the same terms
/// and the same sum bit for bit, on `isa`'s vector registers (`cfg.band` is ignored:
/// there is none).
///
/// # Panics
/// If `columns` does not hold `n` points of `lo.len()` dimensions, or `isa` is not
/// available.
#[allow(clippy::too_many_arguments)]
pub fn box_bound_soa(
    isa: crate::dtw_lanes::Isa,
    columns: &[f64],
    n: usize,
    lo: &[f64],
    hi: &[f64],
    cfg: &DtwConfig,
    limit: f64,
    rows: Option<&mut Vec<f64>>,
) -> f64 {
    assert_eq!(lo.len(), hi.len(), "one interval per dimension");
    assert_eq!(columns.len(), n * lo.len(), "n points per dimension");
    crate::dtw_lanes::box_bound_dispatch(
        isa,
        columns,
        n,
        lo,
        hi,
        cfg.weights.as_deref(),
        limit,
        rows,
    )
}

/// The body of [`box_bound_soa`], inlined into each instruction set's wrapper.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn box_bound_columns<const W: bool>(
    columns: &[f64],
    n: usize,
    lo: &[f64],
    hi: &[f64],
    w: &[f64],
    limit: f64,
    mut rows: Option<&mut Vec<f64>>,
) -> f64 {
    let d = lo.len();
    if let Some(r) = rows.as_deref_mut() {
        r.clear();
    }
    let shrink = 1.0 - f64::powi(2.0, -30);
    let mut acc = [0.0f64; 4];
    let mut start = 0;
    while start < n {
        let count = BOX_BLOCK.min(n - start);
        let mut buf = [0.0f64; BOX_BLOCK];
        for k in 0..d {
            let xs = &columns[k * n + start..k * n + start + count];
            let (l, h) = (lo[k], hi[k]);
            if count == BOX_BLOCK {
                let xs: &[f64; BOX_BLOCK] = xs.try_into().expect("a full chunk");
                for p in 0..BOX_BLOCK {
                    // The same operations as `box_bound_rows`, point by point.
                    let t = (xs[p] - h).max(0.0) + (xs[p] - l).min(0.0);
                    buf[p] += if W { w[k] * t * t } else { t * t };
                }
            } else {
                for p in 0..count {
                    let t = (xs[p] - h).max(0.0) + (xs[p] - l).min(0.0);
                    buf[p] += if W { w[k] * t * t } else { t * t };
                }
            }
        }
        if let Some(r) = rows.as_deref_mut() {
            r.extend_from_slice(&buf[..count]);
        }
        let total = fold_block(&mut acc, &buf) * shrink;
        if total > limit {
            return total;
        }
        start += count;
    }
    total_of(&acc) * shrink
}

/// The bounding box of `a′`, `a` projected onto `b`'s envelope without a band: `a`'s box
/// clamped into `b`'s (clamping is exact and monotone), for LB_Improved.
pub fn clamped_box(a: BoxRef<'_>, b: BoxRef<'_>, lo: &mut Vec<f64>, hi: &mut Vec<f64>) {
    let ((alo, ahi), (blo, bhi)) = (a, b);
    let clamp = |x: f64, k: usize| {
        if x > bhi[k] {
            bhi[k]
        } else if x < blo[k] {
            blo[k]
        } else {
            x
        }
    };
    lo.clear();
    hi.clear();
    lo.extend(alo.iter().enumerate().map(|(k, &x)| clamp(x, k)));
    hi.extend(ahi.iter().enumerate().map(|(k, &x)| clamp(x, k)));
}

/// LB_Improved (Lemire 2009) for unequal lengths and any band, shrunk by a relative
/// 2⁻³⁰ to absorb rounding (see `docs/dtw.md`): `LB(a, b) + LB(b, a′)`, `a′` the
/// projection of `a` onto `b`'s envelope. `forward` must be `LB(a, b)` as
/// [`Envelope::bound_rows`] computed it. `env` and `proj` are working memory; `terms`
/// receives the per-row terms of `LB(b, a′)` (one per point of `b`). (Without a band
/// the ε-graph computes it from the boxes alone: [`clamped_box`].)
///
/// # Panics
/// If a series is empty or the dimensions differ.
#[allow(clippy::too_many_arguments)]
pub fn lb_improved_with(
    a: Series<'_>,
    b: Series<'_>,
    cfg: &DtwConfig,
    forward: f64,
    env: &mut Envelope,
    proj: &mut Vec<f64>,
    terms: &mut Vec<f64>,
) -> f64 {
    let shrink = 1.0 - f64::powi(2.0, -30);
    env.compute(b, a.len, cfg.band);
    env.project(a, proj);
    env.compute(Series::new(proj, a.dim), b.len, cfg.band);
    let second = env.bound_rows(b, cfg, terms);
    (forward + second) * shrink
}

/// [`lb_improved_with`] with fresh working memory.
///
/// # Panics
/// If a series is empty or the dimensions differ.
pub fn lb_improved(a: Series<'_>, b: Series<'_>, cfg: &DtwConfig) -> f64 {
    let forward = lb_envelope(a, b, cfg);
    let (mut env, mut proj, mut terms) = (Envelope::new(), Vec::new(), Vec::new());
    lb_improved_with(a, b, cfg, forward, &mut env, &mut proj, &mut terms)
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
    fn column_bound_equals_the_row_bound() {
        use crate::dtw_lanes::Isa;
        for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512] {
            if !isa.available() {
                continue;
            }
            for (seed, dim) in [(1u64, 3usize), (2, 3), (3, 1), (4, 2), (5, 7)] {
                for n in [1, 5, 16, 17, 33, 100] {
                    let mut a = series(seed * 1000 + n as u64, n, dim);
                    for (i, v) in a.iter_mut().enumerate() {
                        *v += (i % 5) as f64;
                    }
                    let b = series(seed + 77, 9, dim);
                    let (sa, sb) = (Series::new(&a, dim), Series::new(&b, dim));
                    let (lo, hi) = bounding_box(sb);
                    let mut columns = Vec::new();
                    to_columns(sa, &mut columns);
                    let weights: Vec<f64> = (0..dim).map(|k| (k % 3) as f64 * 0.75).collect();
                    for cfg in [DtwConfig::new(), DtwConfig::new().with_weights(weights)] {
                        for limit in [f64::INFINITY, 3.0, 0.0] {
                            let (mut r1, mut r2) = (Vec::new(), Vec::new());
                            let want = box_bound_rows(sa, &lo, &hi, &cfg, limit, Some(&mut r1));
                            let got = box_bound_soa(
                                isa,
                                &columns,
                                n,
                                &lo,
                                &hi,
                                &cfg,
                                limit,
                                Some(&mut r2),
                            );
                            assert_eq!(got.to_bits(), want.to_bits(), "{isa:?} {dim} {n} {limit}");
                            assert_eq!(r1, r2);
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn block_bound_is_below_the_box_bound() {
        let cfg = DtwConfig::new();
        let weighted = DtwConfig::new().with_weights(vec![0.5, 0.0, 2.0]);
        for seed in 0..40u64 {
            let (n, m) = (5 + (seed as usize * 7) % 40, 3 + (seed as usize * 5) % 30);
            let mut a = series(seed, n, 3);
            // Shift a away from b in some cases, so that the bounds are not all 0.
            for (i, v) in a.iter_mut().enumerate() {
                *v += (seed % 3) as f64 * (i % 3) as f64;
            }
            let b = series(seed + 100, m, 3);
            let (sa, sb) = (Series::new(&a, 3), Series::new(&b, 3));
            let (lo, hi) = bounding_box(sb);
            for size in [1, 3, 8, 64] {
                let blocks = Blocks::new(&[sb, sa], size);
                for c in [&cfg, &weighted] {
                    let coarse = blocks.bound(1, &lo, &hi, c.weights.as_deref());
                    let fine = box_bound_rows(sa, &lo, &hi, c, f64::INFINITY, None);
                    // Both shrunk by 2⁻³⁰, their sums of equal terms rounded differently.
                    assert!(
                        coarse <= fine * (1.0 + 1e-12),
                        "{seed} {size}: {coarse} > {fine}"
                    );
                    assert!(coarse <= dtw_cost(sa, sb, c, f64::INFINITY));
                    if size == 1 {
                        assert!(coarse >= fine * (1.0 - 1e-9));
                    }
                }
            }
        }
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
                    let imp = lb_improved(sa, sb, &cfg).max(lb_improved(sb, sa, &cfg));
                    assert!(imp <= cost, "improved {imp} > {cost}");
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
