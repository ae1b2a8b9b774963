//! DTW of many pairs at once, one pair per SIMD lane.
//!
//! A *lane group* holds `L` pairs `(a_k, b_k)`, `k < L`. Their points are gathered into
//! interleaved buffers `[point][dim][lane]`, so that one step of the recurrence of
//! [`crate::dtw`] loads `L` contiguous values and computes the same cell `(i, j)` of all
//! `L` dynamic programmes with the same sequence of operations: no data-dependent branch
//! in the inner loop, and per lane exactly the operations of [`crate::dtw::dtw_cost`]
//! (`Σ_k w_k (a_ik − b_jk)²` summed left to right, `(w·δ)·δ` with weights, then
//! `c + min(up, left, diag)`). Rust never contracts `a * b + c` into a fused multiply-add,
//! and `min` is exact whatever the order of its operands, so every lane returns the
//! scalar kernel's value bit for bit (on finite inputs).
//!
//! **Unequal lengths without padding.** `D(i, j)` depends only on `a[..=i]` and `b[..=j]`,
//! so lanes of different lengths `(n_k, m_k)` can share one sweep over the
//! `max n_k × max m_k` rectangle: lane `k`'s distance is read at cell `(n_k − 1, m_k − 1)`
//! when the sweep passes row `n_k − 1`, and whatever its lane holds beyond its own ends
//! (zeros) never reaches that cell. The only price is the cells swept outside a lane's
//! own rectangle; [`crate::cdist`] keeps it small by packing pairs sorted by length.
//! With a Sakoe-Chiba band the band depends on `(n_k, m_k)`: the sweep covers the union
//! of the lanes' bands and a per-lane mask (a compare and a blend, still branch-free)
//! keeps cells outside lane `k`'s own band infinite, exactly as in the scalar kernel.
//! When all lanes have the same lengths the mask is not needed and not computed.
//!
//! **Single precision, opt-in.** [`run_f32`] runs the same kernel on `f32` elements
//! ([`Element`]; the kernel is generic over it and with `f64` compiles to what it was):
//! 16 lanes per AVX-512 register, 8 per AVX2 one, so twice the cells per instruction.
//! Each input value and weight is rounded to `f32` once, when gathered into a group's
//! buffers, and everything after runs in `f32`, with the operations above in the same
//! order (accumulation included: that is what makes it fast). Its error against the
//! exact cost `D` (of the `f64` inputs, in real arithmetic) is bounded a priori. With
//! `u = 2⁻²⁴`, `γ_k = k·u / (1 − k·u)`, a pair of lengths `n` and `m` in `d` dimensions,
//! `S` the largest `|x_k|` of the two series, `W = Σ_k w_k` (`d` without weights),
//! `N = n + m − 1` (the most cells on a warping path) and `E = 2·u·S·√(W·N)`:
//!
//! ```text
//! |D_f32 − D| ≤ γ_{n+m+d+2}·D + (1 + γ_{n+m+d+2})·E·(2·√D + E)
//! ```
//!
//! provided nothing overflows `f32` (`|x| ≤ 3.4e38`; [`crate::cdist::cdist_f32`] reports
//! an overflow as an error) and no intermediate is subnormal (nonzero but below
//! 1.2e-38). The first term is relative; the second is what rounding the inputs costs:
//! it grows with the offset `S`, not with the motion, so series far from the origin
//! (coordinates of 1e3 moving by 1) lose the most. The `f64` kernel's own error is
//! `γ_{n+m+d+2}·D` with `u = 2⁻⁵³` (its inputs are exact), so `|D_f32 − D_f64|` is within
//! the sum of the two. The distance `√D` moves by at most `min(√B, B / √D)` for a bound
//! `B` of the cost. Derivation, in the standard model `fl(x ∘ y) = (x ∘ y)(1 + ε)`,
//! `|ε| ≤ u` (Higham, *Accuracy and Stability of Numerical Algorithms*, ch. 3):
//! 1. *Inputs and difference.* `x̂ = x(1 + ε)`, so the computed difference `t` of
//!    `a − b = δ` has `|t − δ| ≤ u(|a| + |b|)(1 + u) + u|δ| ≤ A + u|δ|`, `A = 2uS(1 + u)`;
//!    then `|t² − δ²| ≤ |t − δ|(2|δ| + |t − δ|) ≤ A² + 2A(1 + u)|δ| + u(2 + u)δ²`.
//! 2. *Square and weight.* `q = fl(t·t)`, or `fl(fl(ŵ·t)·t)` with `ŵ = fl(w)`:
//!    `q = w·t²·(1 + θ)`, `|θ| ≤ γ₃`.
//! 3. *Sum over the dimensions.* `d` non-negative terms summed left to right are within
//!    `γ_{d−1}` of their exact sum. With Cauchy–Schwarz, `Σ_k w_k|δ_k| ≤ √(W·c)`, the
//!    computed local cost `ĉ` of a cell of exact cost `c` has
//!    `|ĉ − c| ≤ γ_{d+4}·c + β·√c + α`, `β = 2E(1 + γ_{d+4})/√N`, `α = E²(1 + γ_{d+4})/N`.
//! 4. *The minimum over paths.* For any `μ > 0`, `√c ≤ (c/μ + μ)/2`, so `ĉ` is within
//!    `ρ·c + ν` of `c` (`ρ = γ_{d+4} + β/(2μ)`, `ν = α + βμ/2`) and the computed costs
//!    of a path `P` of at most `N` cells sum to within `ρ·C_P + N·ν` of its exact cost
//!    `C_P`. Both limits are increasing in `C_P`, so `L`, the least sum of computed
//!    costs over the paths, is within `ρ·D + N·ν` of `D`, the least exact one; with
//!    `μ = √(D/N)`, `|L − D| ≤ γ_{d+4}·D + (1 + γ_{d+4})·E·(2√D + E)`.
//! 5. *Accumulation.* `D̂(i, j) = fl(ĉ + min(…))`, the minimum exact, so by induction
//!    over the cells `(1 − u)^(i+j)·L(i, j) ≤ D̂(i, j) ≤ (1 + u)^(i+j)·L(i, j)`, and
//!    `|D̂ − L| ≤ γ_{n+m−2}·L`. With `(1 + γ_a)(1 + γ_b) ≤ 1 + γ_{a+b}`, steps 4 and 5
//!    give the bound.
//!
//! The bound adds every rounding at its worst; observed errors are typically 100 to 200
//! times below it (median error / bound 0.004 on the benchmark's walks, 0.01 on the
//! tests' short series with offsets), and the largest seen was 0.36 of it (series of a
//! few points, where the input rounding dominates). See `docs/benchmarks.md`.
//!
//! **Vectorisation and `unsafe`.** The kernel is written once, generically over the
//! lane count `L` (`[f64; L]` arrays and plain loops, which LLVM turns into vector
//! instructions) and the element type, and compiled three times: as is (the baseline target, SSE2 on x86-64,
//! NEON on aarch64), and inlined into `#[target_feature(enable = "avx2")]` and
//! `#[target_feature(enable = "avx512f")]` wrappers, chosen at run time with
//! `is_x86_feature_detected!`. Since Rust 1.86 a `#[target_feature]` function is a safe
//! function, but calling it from code not compiled with those features still needs an
//! `unsafe` block (the compiler cannot know the CPU has them); neither the standard
//! library nor a dependency-free idiom offers a fully safe run-time dispatch (the
//! `multiversion` crate hides the same `unsafe` in its macro expansion). So this module,
//! and only this module, allows `unsafe_code` (the workspace denies it); the calls to
//! the AVX2 and AVX-512 wrappers in the dispatching functions ([`run`], [`run_f32`],
//! [`run_abandoning`], [`run_stream`], [`paths`] and the box bound's) are the only
//! `unsafe` blocks, each right after the run-time check that makes it sound. The module
//! also compiles [`crate::bounds::box_bound_soa`]'s body for each instruction set, for
//! the same reason.
#![allow(unsafe_code)]

use crate::dtw::{backtrack, band_limits, Series};

/// Lanes of the AVX-512 kernel: one 8 × f64 register per step. Measured on the
/// benchmark's Xeon, 16 lanes (two registers) were no faster (the vector ALUs, not the
/// `left` → `min` → `add` latency, bound a step) and sweep more padding cells.
pub const LANES_AVX512: usize = 8;
/// Lanes of the AVX2 kernel: two 4 × f64 registers per step, so that two independent
/// `left` → `min` → `add` dependency chains hide each other's latency.
pub const LANES_AVX2: usize = 8;
/// Lanes of the baseline kernel (SSE2 on x86-64, NEON on aarch64).
pub const LANES_BASELINE: usize = 4;
/// Lanes of the AVX-512 kernel in single precision ([`run_f32`]): one 16 × f32 register
/// per step, the same instructions per step as [`LANES_AVX512`] f64 lanes.
pub const LANES_F32_AVX512: usize = 16;
/// Lanes of the AVX2 kernel in single precision: one 8 × f32 register per step.
pub const LANES_F32_AVX2: usize = 8;
/// Lanes of the baseline kernel in single precision: two 4 × f32 registers per step
/// (as the f64 AVX2 kernel, two independent dependency chains).
pub const LANES_F32_BASELINE: usize = 8;

mod sealed {
    pub trait Sealed {}
    impl Sealed for f64 {}
    impl Sealed for f32 {}
}

/// The element type of the lanes, `f64` (exact, the default) or `f32` ([`run_f32`]):
/// the kernel is written once over it, and with `f64` it is the same code as before it
/// was generic. Implemented for those two types only.
pub trait Element:
    sealed::Sealed
    + Copy
    + Default
    + PartialOrd
    + std::fmt::Debug
    + Send
    + Sync
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
{
    /// 0.
    const ZERO: Self;
    /// +∞.
    const INFINITY: Self;
    /// `v` rounded to the nearest element (`±∞` beyond the largest finite one).
    fn from_f64(v: f64) -> Self;
    /// `v` rounded to the nearest element (exact below 2⁵³ for `f64`, 2²⁴ for `f32`).
    fn from_usize(v: usize) -> Self;
}

impl Element for f64 {
    const ZERO: Self = 0.0;
    const INFINITY: Self = f64::INFINITY;
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn from_usize(v: usize) -> Self {
        v as f64
    }
}

impl Element for f32 {
    const ZERO: Self = 0.0;
    const INFINITY: Self = f32::INFINITY;
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    #[inline(always)]
    fn from_usize(v: usize) -> Self {
        v as f32
    }
}

/// Which compiled form of the lane kernel [`run`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// The baseline target of the build.
    Baseline,
    /// AVX2 (4 × f64 registers).
    Avx2,
    /// AVX-512F (8 × f64 registers).
    Avx512,
}

impl Isa {
    /// The best kernel this CPU can run.
    pub fn detect() -> Self {
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Isa::Avx2;
            }
        }
        Isa::Baseline
    }

    /// Whether this CPU can run the kernel.
    pub fn available(self) -> bool {
        match self {
            Isa::Baseline => true,
            #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
            Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
            _ => false,
        }
    }

    /// Pairs per lane group.
    pub fn lanes(self) -> usize {
        match self {
            Isa::Baseline => LANES_BASELINE,
            Isa::Avx2 => LANES_AVX2,
            Isa::Avx512 => LANES_AVX512,
        }
    }

    /// Pairs per lane group of the single-precision kernel [`run_f32`].
    pub fn lanes_f32(self) -> usize {
        match self {
            Isa::Baseline => LANES_F32_BASELINE,
            Isa::Avx2 => LANES_F32_AVX2,
            Isa::Avx512 => LANES_F32_AVX512,
        }
    }
}

/// Reusable buffers of one worker: the interleaved series, the weights and the DP row,
/// of elements `T` (`f64`, or `f32` for [`run_f32`]).
#[derive(Debug, Default)]
pub struct Scratch<T = f64> {
    a: Vec<T>,
    b: Vec<T>,
    row: Vec<T>,
    w: Vec<T>,
}

impl<T: Element> Scratch<T> {
    /// Empty buffers; they grow to the largest group seen.
    pub fn new() -> Self {
        Self::default()
    }
}

/// The accumulated costs `D(n_k − 1, m_k − 1)` of the pairs `(a[k], b[k])`, the same
/// values as [`crate::dtw::dtw_cost`] with no cutoff, computed `isa.lanes()` at a time.
/// `band` and `weights` are those of [`crate::dtw::DtwConfig`].
///
/// # Panics
/// If `a` and `b` differ in length or hold more than `isa.lanes()` pairs, if a series
/// is empty, if dimensions differ, or if `isa` is not [`Isa::available`].
pub fn run(
    isa: Isa,
    a: &[Series<'_>],
    b: &[Series<'_>],
    band: Option<usize>,
    weights: Option<&[f64]>,
    scratch: &mut Scratch,
    out: &mut [f64],
) {
    assert!(isa.available(), "{isa:?} is not available on this CPU");
    match isa {
        Isa::Baseline => {
            group::<f64, LANES_BASELINE, false>(a, b, band, weights, None, scratch, out)
        }
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `isa.available()` checked above that the CPU supports AVX2.
        Isa::Avx2 => unsafe { x86::avx2(a, b, band, weights, scratch, out) },
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `isa.available()` checked above that the CPU supports AVX-512F.
        Isa::Avx512 => unsafe { x86::avx512(a, b, band, weights, scratch, out) },
        #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
        _ => unreachable!("only the baseline kernel exists on this target"),
    }
}

/// [`run`] in single precision, `isa.lanes_f32()` pairs at a time: every input value
/// and weight is rounded to `f32` once, when gathered into the group's buffers, and the
/// whole recurrence (differences, squares, the sum over dimensions, the accumulation)
/// runs in `f32` with the operations of [`run`]. `out[k]` is that `f32` cost, within the
/// bound of the module docs of the exact one; `+∞` where an intermediate overflowed
/// `f32` (the caller decides what that means: [`crate::cdist::cdist_f32`] reports it).
///
/// # Panics
/// As [`run`] with `isa.lanes_f32()`, and if a series has 2²⁴ points or more (the band
/// limits are compared as `f32`).
pub fn run_f32(
    isa: Isa,
    a: &[Series<'_>],
    b: &[Series<'_>],
    band: Option<usize>,
    weights: Option<&[f64]>,
    scratch: &mut Scratch<f32>,
    out: &mut [f32],
) {
    assert!(isa.available(), "{isa:?} is not available on this CPU");
    assert!(
        a.iter().chain(b).all(|s| s.len < 1 << 24),
        "series of 2^24 points or more are not supported in f32"
    );
    match isa {
        Isa::Baseline => {
            group::<f32, LANES_F32_BASELINE, false>(a, b, band, weights, None, scratch, out)
        }
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `isa.available()` checked above that the CPU supports AVX2.
        Isa::Avx2 => unsafe { x86::avx2_f32(a, b, band, weights, scratch, out) },
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `isa.available()` checked above that the CPU supports AVX-512F.
        Isa::Avx512 => unsafe { x86::avx512_f32(a, b, band, weights, scratch, out) },
        #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
        _ => unreachable!("only the baseline kernel exists on this target"),
    }
}

/// Early abandoning and cell pruning for [`run_abandoning`]: a cell `(i, j)` of lane `k`
/// is dead when `D(i, j) + tails[k][i + 1]` exceeds `cutoff`, and the lane stops after
/// the first row with no live cell. `tails[k][i]` must be a lower bound of what every
/// path through a cell of row `i − 1` still pays, in floating point (see `docs/dtw.md`).
#[derive(Debug, Clone, Copy)]
pub struct Cutoff<'t> {
    /// The cost above which a lane is abandoned.
    pub cutoff: f64,
    /// Per pair, `n_k + 1` lower bounds of what a path still pays in rows `i..n_k`
    /// (`tails[k][n_k] == 0`), as for [`crate::dtw::dtw_cost_with`].
    pub tails: &'t [&'t [f64]],
}

/// [`run`] with early abandoning, lane by lane, and PrunedDTW (Silva & Batista 2016)
/// inside the rows: a cell `(i, j)` of lane `k` whose `D(i, j) + tails[k][i + 1]`
/// exceeds `cutoff` is *dead* (no path through it ends within the cutoff); each row only
/// sweeps the columns the running lanes' live cells of the row above can reach, and the
/// cells not swept are `+∞`. A lane is abandoned (`out[k] = f64::INFINITY`) when a row
/// has no live cell, the test of [`crate::dtw::dtw_cost_with`] on the swept cells.
///
/// The contract: if the pair's cost (as [`crate::dtw::dtw_cost`] computes it) is
/// `≤ cutoff`, `out[k]` is that cost bit for bit, and the scalar abandoning kernel does
/// not abandon it either; otherwise `out[k]` is some value `> cutoff` (`+∞` or a finite
/// cost of paths through live cells, not necessarily the scalar kernel's). The sweep
/// stops when every lane is abandoned or finished, and narrows to the rows of the lanes
/// still running. Sort the pairs of a group by their lower bound, so that they tend to
/// be abandoned together.
///
/// # Panics
/// As [`run`], and if `cut.tails` does not hold one tail of `n_k + 1` values per pair.
#[allow(clippy::too_many_arguments)]
pub fn run_abandoning(
    isa: Isa,
    a: &[Series<'_>],
    b: &[Series<'_>],
    band: Option<usize>,
    weights: Option<&[f64]>,
    cut: Cutoff<'_>,
    scratch: &mut Scratch,
    out: &mut [f64],
) {
    assert!(isa.available(), "{isa:?} is not available on this CPU");
    assert_eq!(cut.tails.len(), a.len(), "one tail per pair");
    for (t, s) in cut.tails.iter().zip(a) {
        assert_eq!(t.len(), s.len + 1, "tail must have n + 1 entries");
    }
    let cut = Some(cut);
    match isa {
        Isa::Baseline => group::<f64, LANES_BASELINE, true>(a, b, band, weights, cut, scratch, out),
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `isa.available()` checked above that the CPU supports AVX2.
        Isa::Avx2 => unsafe { x86::avx2_abandoning(a, b, band, weights, cut, scratch, out) },
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `isa.available()` checked above that the CPU supports AVX-512F.
        Isa::Avx512 => unsafe { x86::avx512_abandoning(a, b, band, weights, cut, scratch, out) },
        #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
        _ => unreachable!("only the baseline kernel exists on this target"),
    }
}

/// One pair for [`run_stream`]: the swept series `a` (rows), the other series `b`, and
/// `a.len + 1` lower bounds of what a path still pays from each row on, as for
/// [`Cutoff::tails`].
#[derive(Debug, Clone, Copy)]
pub struct Pair<'t> {
    /// The series whose points are the rows.
    pub a: Series<'t>,
    /// The series whose points are the columns.
    pub b: Series<'t>,
    /// `tail[i]` bounds what every path through a cell of row `i − 1` still pays, `i`
    /// counted in the order swept.
    pub tail: &'t [f64],
    /// Sweep both series from their last points: the DTW of the reversed series, the
    /// same sum of the same costs in the other order.
    pub reversed: bool,
}

/// [`run_abandoning`] without a band for any number of pairs, streamed through the
/// lanes: when a lane's pair is abandoned or finished, the next pair takes the lane at
/// once and starts at its row 0 while the other lanes go on at their own rows. A group
/// of [`run_abandoning`] sweeps until its last lane stops, so that lanes abandoned early
/// idle (40 % of the lane cells on the ε-graph's random walks); here a lane idles only
/// when no pair is left. The sweep of a step covers the union of the running lanes'
/// live columns, and column 0 while a lane is at its row 0.
///
/// The contract is [`run_abandoning`]'s, pair by pair: `out[p]` is pair `p`'s cost as
/// [`crate::dtw::dtw_cost`] computes it (of the two series reversed, with
/// [`Pair::reversed`]), bit for bit, when that is `≤ cutoff`, and otherwise some value
/// `> cutoff` (`+∞` when abandoned). The order of the pairs only changes the speed (the
/// ε-graph's, sorted by bound, measured faster than sorted by length).
///
/// # Panics
/// If a series is empty, the dimensions differ, `out` does not hold one value per pair,
/// a tail does not hold `a.len + 1` values, or `isa` is not [`Isa::available`].
pub fn run_stream(
    isa: Isa,
    pairs: &[Pair<'_>],
    weights: Option<&[f64]>,
    cutoff: f64,
    scratch: &mut Scratch,
    out: &mut [f64],
) {
    assert!(isa.available(), "{isa:?} is not available on this CPU");
    assert_eq!(out.len(), pairs.len(), "one output per pair");
    let Some(first) = pairs.first() else {
        return;
    };
    let dim = first.a.dim;
    for p in pairs {
        assert!(p.a.len > 0 && p.b.len > 0, "series must not be empty");
        assert!(
            p.a.dim == dim && p.b.dim == dim,
            "series must have the same dimension"
        );
        assert_eq!(p.tail.len(), p.a.len + 1, "tail must have n + 1 entries");
    }
    if let Some(w) = weights {
        assert_eq!(w.len(), dim, "one weight per dimension");
    }
    match isa {
        Isa::Baseline => stream_dispatch::<LANES_BASELINE>(pairs, weights, cutoff, scratch, out),
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `isa.available()` checked above that the CPU supports AVX2.
        Isa::Avx2 => unsafe { x86::avx2_stream(pairs, weights, cutoff, scratch, out) },
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `isa.available()` checked above that the CPU supports AVX-512F.
        Isa::Avx512 => unsafe { x86::avx512_stream(pairs, weights, cutoff, scratch, out) },
        #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
        _ => unreachable!("only the baseline kernel exists on this target"),
    }
}

/// [`crate::bounds::box_bound_soa`] compiled for `isa`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn box_bound_dispatch(
    isa: Isa,
    columns: &[f64],
    n: usize,
    lo: &[f64],
    hi: &[f64],
    weights: Option<&[f64]>,
    limit: f64,
    rows: Option<&mut Vec<f64>>,
) -> f64 {
    assert!(isa.available(), "{isa:?} is not available on this CPU");
    match isa {
        Isa::Baseline => box_bound_any(columns, n, lo, hi, weights, limit, rows),
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `isa.available()` checked above that the CPU supports AVX2.
        Isa::Avx2 => unsafe { x86::avx2_box_bound(columns, n, lo, hi, weights, limit, rows) },
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `isa.available()` checked above that the CPU supports AVX-512F.
        Isa::Avx512 => unsafe { x86::avx512_box_bound(columns, n, lo, hi, weights, limit, rows) },
        #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
        _ => unreachable!("only the baseline kernel exists on this target"),
    }
}

/// [`crate::bounds::box_bound_columns`] with or without weights.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn box_bound_any(
    columns: &[f64],
    n: usize,
    lo: &[f64],
    hi: &[f64],
    weights: Option<&[f64]>,
    limit: f64,
    rows: Option<&mut Vec<f64>>,
) -> f64 {
    match weights {
        Some(w) => crate::bounds::box_bound_columns::<true>(columns, n, lo, hi, w, limit, rows),
        None => crate::bounds::box_bound_columns::<false>(columns, n, lo, hi, &[], limit, rows),
    }
}

/// [`crate::dtw::dtw_path`] without a band of the shared series `a` (rows) against each
/// of `bs` (at most `isa.lanes()`), appended to `out` in order: the same paths and
/// costs, bit for bit. The full matrices of all lanes are swept together, row by row,
/// then each lane is traced back.
///
/// # Panics
/// If `bs` holds more than `isa.lanes()` series, a series is empty, dimensions differ,
/// or `isa` is not [`Isa::available`].
pub fn paths(
    isa: Isa,
    a: Series<'_>,
    bs: &[Series<'_>],
    weights: Option<&[f64]>,
    out: &mut Vec<(Vec<(usize, usize)>, f64)>,
) {
    assert!(bs.len() <= isa.lanes(), "more series than lanes");
    assert!(isa.available(), "this CPU cannot run the {isa:?} kernel");
    match isa {
        Isa::Baseline => path_group::<LANES_BASELINE>(a, bs, weights, out),
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `isa.available()` checked above that the CPU supports AVX2.
        Isa::Avx2 => unsafe { x86::avx2_paths(a, bs, weights, out) },
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `isa.available()` checked above that the CPU supports AVX-512F.
        Isa::Avx512 => unsafe { x86::avx512_paths(a, bs, weights, out) },
        #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
        _ => unreachable!("only the baseline kernel exists on this target"),
    }
}

/// The kernel of [`paths`] for `L` lanes.
#[inline(always)]
fn path_group<const L: usize>(
    a: Series<'_>,
    bs: &[Series<'_>],
    weights: Option<&[f64]>,
    out: &mut Vec<(Vec<(usize, usize)>, f64)>,
) {
    assert!(a.len > 0, "series must not be empty");
    for b in bs {
        assert!(b.len > 0, "series must not be empty");
        assert_eq!(a.dim, b.dim, "series must have the same dimension");
    }
    let (n, d) = (a.len, a.dim);
    let m = bs.iter().map(|b| b.len).max().unwrap_or(0);
    // The points side by side, padded with 0 past each one's end: the cells of lane l
    // right of its last column only feed cells to their right and below, never its own
    // path, so their values do not matter.
    let mut pts = vec![[0.0; L]; m * d];
    for (l, b) in bs.iter().enumerate() {
        for (k, &v) in b.data.iter().enumerate() {
            pts[k][l] = v;
        }
    }
    let w = m + 1;
    let mut cells = vec![[f64::INFINITY; L]; (n + 1) * w];
    cells[0] = [0.0; L];
    for i in 0..n {
        let ai = a.point(i);
        let (above, here) = cells[i * w..(i + 2) * w].split_at_mut(w);
        let mut left = here[0];
        for j in 0..m {
            let x = &pts[j * d..(j + 1) * d];
            let mut c = [0.0; L];
            match weights {
                None => {
                    for (xk, &ak) in x.iter().zip(ai) {
                        for l in 0..L {
                            let t = ak - xk[l];
                            c[l] += t * t;
                        }
                    }
                }
                Some(wd) => {
                    for ((xk, &ak), &wk) in x.iter().zip(ai).zip(wd) {
                        for l in 0..L {
                            let t = ak - xk[l];
                            c[l] += wk * t * t;
                        }
                    }
                }
            }
            let (up, diag) = (above[j + 1], above[j]);
            let mut v = [0.0; L];
            for l in 0..L {
                // The minimum of up, left and diag: exact in any order, so `left`, the
                // one on the critical path, comes last.
                let best = if diag[l] < up[l] { diag[l] } else { up[l] };
                v[l] = c[l] + if left[l] < best { left[l] } else { best };
            }
            here[j + 1] = v;
            left = v;
        }
    }
    for (l, b) in bs.iter().enumerate() {
        out.push(backtrack(n, b.len, |i, j| cells[(i + 1) * w + j + 1][l]));
    }
}

#[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
mod x86 {
    use super::{
        box_bound_any, group, path_group, stream_dispatch, Cutoff, Pair, Scratch, LANES_AVX2,
        LANES_AVX512, LANES_F32_AVX2, LANES_F32_AVX512,
    };
    use crate::dtw::Series;

    /// The path kernel compiled for AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) fn avx2_paths(
        a: Series<'_>,
        bs: &[Series<'_>],
        weights: Option<&[f64]>,
        out: &mut Vec<(Vec<(usize, usize)>, f64)>,
    ) {
        path_group::<LANES_AVX2>(a, bs, weights, out);
    }

    /// The path kernel compiled for AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) fn avx512_paths(
        a: Series<'_>,
        bs: &[Series<'_>],
        weights: Option<&[f64]>,
        out: &mut Vec<(Vec<(usize, usize)>, f64)>,
    ) {
        path_group::<LANES_AVX512>(a, bs, weights, out);
    }

    /// The generic kernel compiled for AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) fn avx2(
        a: &[Series<'_>],
        b: &[Series<'_>],
        band: Option<usize>,
        weights: Option<&[f64]>,
        scratch: &mut Scratch,
        out: &mut [f64],
    ) {
        group::<f64, LANES_AVX2, false>(a, b, band, weights, None, scratch, out);
    }

    /// The abandoning kernel compiled for AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) fn avx2_abandoning(
        a: &[Series<'_>],
        b: &[Series<'_>],
        band: Option<usize>,
        weights: Option<&[f64]>,
        cut: Option<Cutoff<'_>>,
        scratch: &mut Scratch,
        out: &mut [f64],
    ) {
        group::<f64, LANES_AVX2, true>(a, b, band, weights, cut, scratch, out);
    }

    /// The abandoning kernel compiled for AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) fn avx512_abandoning(
        a: &[Series<'_>],
        b: &[Series<'_>],
        band: Option<usize>,
        weights: Option<&[f64]>,
        cut: Option<Cutoff<'_>>,
        scratch: &mut Scratch,
        out: &mut [f64],
    ) {
        group::<f64, LANES_AVX512, true>(a, b, band, weights, cut, scratch, out);
    }

    /// The column box bound compiled for AVX2.
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn avx2_box_bound(
        columns: &[f64],
        n: usize,
        lo: &[f64],
        hi: &[f64],
        weights: Option<&[f64]>,
        limit: f64,
        rows: Option<&mut Vec<f64>>,
    ) -> f64 {
        box_bound_any(columns, n, lo, hi, weights, limit, rows)
    }

    /// The column box bound compiled for AVX-512F.
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn avx512_box_bound(
        columns: &[f64],
        n: usize,
        lo: &[f64],
        hi: &[f64],
        weights: Option<&[f64]>,
        limit: f64,
        rows: Option<&mut Vec<f64>>,
    ) -> f64 {
        box_bound_any(columns, n, lo, hi, weights, limit, rows)
    }

    /// The streaming kernel compiled for AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) fn avx2_stream(
        pairs: &[Pair<'_>],
        weights: Option<&[f64]>,
        cutoff: f64,
        scratch: &mut Scratch,
        out: &mut [f64],
    ) {
        stream_dispatch::<LANES_AVX2>(pairs, weights, cutoff, scratch, out);
    }

    /// The streaming kernel compiled for AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) fn avx512_stream(
        pairs: &[Pair<'_>],
        weights: Option<&[f64]>,
        cutoff: f64,
        scratch: &mut Scratch,
        out: &mut [f64],
    ) {
        stream_dispatch::<LANES_AVX512>(pairs, weights, cutoff, scratch, out);
    }

    /// The single-precision kernel compiled for AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) fn avx2_f32(
        a: &[Series<'_>],
        b: &[Series<'_>],
        band: Option<usize>,
        weights: Option<&[f64]>,
        scratch: &mut Scratch<f32>,
        out: &mut [f32],
    ) {
        group::<f32, LANES_F32_AVX2, false>(a, b, band, weights, None, scratch, out);
    }

    /// The single-precision kernel compiled for AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) fn avx512_f32(
        a: &[Series<'_>],
        b: &[Series<'_>],
        band: Option<usize>,
        weights: Option<&[f64]>,
        scratch: &mut Scratch<f32>,
        out: &mut [f32],
    ) {
        group::<f32, LANES_F32_AVX512, false>(a, b, band, weights, None, scratch, out);
    }

    /// The generic kernel compiled for AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) fn avx512(
        a: &[Series<'_>],
        b: &[Series<'_>],
        band: Option<usize>,
        weights: Option<&[f64]>,
        scratch: &mut Scratch,
        out: &mut [f64],
    ) {
        group::<f64, LANES_AVX512, false>(a, b, band, weights, None, scratch, out);
    }
}

/// Gather a group into `scratch` and dispatch on the dimension, weights and mask, so that
/// each combination gets its own straight-line inner loop.
#[inline(always)]
fn group<T: Element, const L: usize, const AB: bool>(
    a: &[Series<'_>],
    b: &[Series<'_>],
    band: Option<usize>,
    weights: Option<&[f64]>,
    cut: Option<Cutoff<'_>>,
    scratch: &mut Scratch<T>,
    out: &mut [T],
) {
    let count = a.len();
    assert_eq!(count, b.len(), "as many left as right series");
    assert!(count <= L, "at most {L} pairs per group");
    assert_eq!(out.len(), count, "one output per pair");
    if count == 0 {
        return;
    }
    let dim = a[0].dim;
    for s in a.iter().chain(b) {
        assert!(s.len > 0, "series must not be empty");
        assert_eq!(s.dim, dim, "series must have the same dimension");
    }
    if let Some(w) = weights {
        assert_eq!(w.len(), dim, "one weight per dimension");
    }
    let mut ns = [0usize; L];
    let mut ms = [0usize; L];
    // Unused lanes repeat pair 0: their lengths stay within the rectangle.
    for k in 0..L {
        let p = if k < count { k } else { 0 };
        ns[k] = a[p].len;
        ms[k] = b[p].len;
    }
    let n = ns.iter().copied().max().unwrap_or(1);
    let m = ms.iter().copied().max().unwrap_or(1);
    interleave::<T, L>(a, n, dim, T::ZERO, &mut scratch.a);
    // Abandoning takes each lane's row minimum over the whole swept row: infinite points
    // past the end of b_k make the cells beyond lane k's own rectangle infinite (a_k's
    // padding stays 0, so no ∞ − ∞), and they never reach the lane's own cells.
    interleave::<T, L>(
        b,
        m,
        dim,
        if AB { T::INFINITY } else { T::ZERO },
        &mut scratch.b,
    );
    // Lanes that still have rows to sweep; unused lanes never run.
    let mut live = [false; L];
    live[..count].fill(true);
    let (cutoff, tails) = match cut {
        Some(c) => (c.cutoff, c.tails),
        None => (f64::INFINITY, &[][..]),
    };
    let mut lane_tails: [&[f64]; L] = [&[]; L];
    if AB {
        for k in 0..L {
            lane_tails[k] = tails[if k < count { k } else { 0 }];
        }
    }
    let ab = Abandon {
        cutoff,
        tails: &lane_tails,
        live,
    };
    let uniform = ns.iter().all(|&x| x == ns[0]) && ms.iter().all(|&x| x == ms[0]);
    let mask = band.is_some() && !uniform;
    scratch.w.clear();
    scratch
        .w
        .extend(weights.unwrap_or(&[]).iter().map(|&v| T::from_f64(v)));
    let w = &scratch.w[..];
    let mut res = [T::ZERO; L];
    let sa = &scratch.a;
    let sb = &scratch.b;
    let row = &mut scratch.row;
    macro_rules! go {
        ($d:literal) => {
            match (weights.is_some(), mask) {
                (false, false) => sweep::<T, L, $d, false, false, AB>(
                    sa, sb, dim, &ns, &ms, band, w, &ab, row, &mut res,
                ),
                (false, true) => sweep::<T, L, $d, false, true, AB>(
                    sa, sb, dim, &ns, &ms, band, w, &ab, row, &mut res,
                ),
                (true, false) => sweep::<T, L, $d, true, false, AB>(
                    sa, sb, dim, &ns, &ms, band, w, &ab, row, &mut res,
                ),
                (true, true) => sweep::<T, L, $d, true, true, AB>(
                    sa, sb, dim, &ns, &ms, band, w, &ab, row, &mut res,
                ),
            }
        };
    }
    match dim {
        1 => go!(1),
        2 => go!(2),
        3 => go!(3),
        _ => go!(0),
    }
    out.copy_from_slice(&res[..count]);
}

/// `[point][dim][lane]` of up to `L` series over `len` points; lanes past a series' end,
/// and lanes past the last series, hold `pad` (never read into a lane's own result).
/// Each value is rounded to `T` here, once per group, never per cell.
#[inline(always)]
fn interleave<T: Element, const L: usize>(
    series: &[Series<'_>],
    len: usize,
    dim: usize,
    pad: T,
    buf: &mut Vec<T>,
) {
    buf.clear();
    buf.resize(len * dim * L, pad);
    // Value `q = p·dim + d` of lane `k` goes to `q·L + k`, through chunks: indexing the
    // `Vec` reloaded its pointer after every store (13 % of the f32 kernel's time on the
    // benchmark), and a strided iterator became AVX-512 scatters, slower still.
    for (k, s) in series.iter().enumerate() {
        for (slots, &v) in buf.chunks_exact_mut(L).zip(s.data) {
            slots[k] = T::from_f64(v);
        }
    }
}

/// `a < b ? a : b`: the same value as `f64::min` on non-NaN operands, and a single
/// `minpd` on x86 (`f64::min`'s NaN rules cost a compare and a blend more).
#[inline(always)]
fn min<T: Element, const L: usize>(a: [T; L], b: [T; L]) -> [T; L] {
    let mut r = [T::ZERO; L];
    for k in 0..L {
        r[k] = if a[k] < b[k] { a[k] } else { b[k] };
    }
    r
}

/// The local costs of `L` cells: `Σ_d w_d (a_d − b_d)²`, summed as
/// [`crate::dtw::local_cost`] does (left to right; `(w·δ)·δ` with weights). `ai` holds
/// the row's point, one `[f64; L]` per dimension; `bj` the column's, `[dim][lane]`.
#[inline(always)]
fn cost<T: Element, const L: usize, const W: bool>(ai: &[[T; L]], bj: &[T], w: &[T]) -> [T; L] {
    let mut c = [T::ZERO; L];
    for (d, (x, y)) in ai.iter().zip(bj.chunks_exact(L)).enumerate() {
        // The terms first, then their sum: written as one loop, LLVM's SLP vectoriser
        // (rustc 1.95) assembled the 16 f32 lanes from scalar pieces and shuffles,
        // slower than the 8 f64 ones (the f64 code is the same either way).
        let mut t = [T::ZERO; L];
        for k in 0..L {
            let delta = x[k] - y[k];
            t[k] = if W {
                w[d] * delta * delta
            } else {
                delta * delta
            };
        }
        for k in 0..L {
            c[k] = if d == 0 { t[k] } else { c[k] + t[k] };
        }
    }
    c
}

/// The per-lane band limits of row `i`, as `T` for a branch-free compare (exact below
/// 2²⁴ in `f32`, which [`run_f32`] checks); lanes whose
/// rows are over accept everything (their result is already read).
#[inline(always)]
fn lane_limits<T: Element, const L: usize>(
    i: usize,
    ns: &[usize; L],
    ms: &[usize; L],
    r: Option<usize>,
) -> ([T; L], [T; L]) {
    let mut lo = [T::ZERO; L];
    let mut hi = [T::INFINITY; L];
    for k in 0..L {
        if i < ns[k] {
            let (l, h) = band_limits(i, ns[k], ms[k], r);
            lo[k] = T::from_usize(l);
            hi[k] = T::from_usize(h);
        }
    }
    (lo, hi)
}

/// What [`sweep`] needs to abandon lanes (unused when `AB` is false).
struct Abandon<'t, const L: usize> {
    cutoff: f64,
    tails: &'t [&'t [f64]; L],
    /// Lanes that take part; unused lanes of a partial group are not.
    live: [bool; L],
}

/// The sweep over the `max n × max m` rectangle (see the module docs). `D` is the
/// dimension, or 0 for "read `dim`"; `W` says weights are used; `MASK` that the lanes'
/// bands differ; `AB` that lanes are abandoned early and dead cells pruned, which
/// [`sweep_pruned`] does (see [`run_abandoning`]). The DP
/// row is kept in place: `row[j]` holds `D(i−1, j)` until cell `(i, j)` overwrites it.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn sweep<
    T: Element,
    const L: usize,
    const D: usize,
    const W: bool,
    const MASK: bool,
    const AB: bool,
>(
    a: &[T],
    b: &[T],
    dim: usize,
    ns: &[usize; L],
    ms: &[usize; L],
    band: Option<usize>,
    w: &[T],
    ab: &Abandon<'_, L>,
    row: &mut Vec<T>,
    res: &mut [T; L],
) {
    if AB {
        return sweep_pruned::<T, L, D, W, MASK>(a, b, dim, ns, ms, band, w, ab, row, res);
    }
    let dims = if D == 0 { dim } else { D };
    let stride = dims * L;
    let n = a.len() / stride;
    let m = b.len() / stride;
    // The union of the lanes' bands: limits of the same shape as `band_limits`
    // (lo = max(0, i − s), hi = min(m − 1, i + t)), which the in-place row relies on.
    let (s, t) = union_band(n, m, ns, ms, band);
    row.clear();
    row.resize(m * L, T::INFINITY);
    let inf = [T::INFINITY; L];
    // The row's point on the stack for a known dimension, so that it stays in registers
    // (on the heap, LLVM reloaded it at every cell of the 16 f32 lanes).
    let mut ai_stack = [[T::ZERO; L]; D];
    let mut ai_heap = vec![[T::ZERO; L]; if D == 0 { dims } else { 0 }];
    let ai: &mut [[T; L]] = if D == 0 { &mut ai_heap } else { &mut ai_stack };
    let mut prev_lo = 0;
    for i in 0..n {
        let (lo, hi) = (i.saturating_sub(s), (i + t).min(m - 1));
        for (x, v) in ai
            .iter_mut()
            .zip(a[i * stride..(i + 1) * stride].chunks_exact(L))
        {
            x.copy_from_slice(v);
        }
        let (llo, lhi) = if MASK {
            lane_limits(i, ns, ms, band)
        } else {
            (inf, inf)
        };
        // D(i−1, lo−1) before the cells left of this row's band become infinite.
        let diag: [T; L] = if i > 0 && lo > 0 {
            row[(lo - 1) * L..lo * L].try_into().expect("L values")
        } else {
            inf
        };
        row[prev_lo * L..lo * L].fill(T::INFINITY);
        prev_lo = lo;
        let cols = b[lo * stride..(hi + 1) * stride].chunks_exact(stride);
        let cells = row[lo * L..(hi + 1) * L].chunks_exact_mut(L);
        if i == 0 {
            // No row above: D(0, 0) = c(0, 0), then D(0, j) = c(0, j) + D(0, j − 1),
            // which is the scalar kernel's min(∞, left, ∞) = left bit for bit.
            let mut left = [T::ZERO; L];
            for (j, (bj, cell)) in (lo..).zip(cols.zip(cells)) {
                let c = cost::<T, L, W>(ai, bj, w);
                let mut d = [T::ZERO; L];
                for k in 0..L {
                    d[k] = c[k] + left[k];
                }
                if MASK {
                    mask(&mut d, j, &llo, &lhi);
                }
                cell.copy_from_slice(&d);
                left = d;
            }
        } else {
            let mut diag = diag;
            let mut left = inf;
            for (j, (bj, cell)) in (lo..).zip(cols.zip(cells)) {
                let c = cost::<T, L, W>(ai, bj, w);
                let up: [T; L] = (&*cell).try_into().expect("L values");
                // min(up, diag) does not wait for `left`: the loop-carried chain is one
                // min and one add.
                let best = min(min(up, diag), left);
                let mut d = [T::ZERO; L];
                for k in 0..L {
                    d[k] = c[k] + best[k];
                }
                if MASK {
                    mask(&mut d, j, &llo, &lhi);
                }
                cell.copy_from_slice(&d);
                diag = up;
                left = d;
            }
        }
        for k in 0..L {
            if ns[k] == i + 1 {
                res[k] = row[(ms[k] - 1) * L + k];
            }
        }
    }
}

/// The shape `(s, t)` of the union of the lanes' bands: row `i` sweeps columns
/// `max(0, i − s) ..= min(m − 1, i + t)`, limits of the same shape as `band_limits`.
#[inline(always)]
fn union_band<const L: usize>(
    n: usize,
    m: usize,
    ns: &[usize; L],
    ms: &[usize; L],
    band: Option<usize>,
) -> (usize, usize) {
    match band {
        None => (n, m),
        Some(r) => {
            let mut s = 0;
            let mut t = 0;
            for k in 0..L {
                let (nk, mk) = (ns[k], ms[k]);
                let (sk, tk) = if nk <= mk {
                    (r, (mk - nk) + r)
                } else {
                    ((nk - mk) + r, r)
                };
                s = s.max(sk);
                t = t.max(tk);
            }
            (s, t)
        }
    }
}

/// One cell of all lanes: `D(i, j) = c(i, j) + min(up, diag, left)` (the scalar
/// kernel's operations), masked to lane `k`'s own band with `MASK`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn step<T: Element, const L: usize, const W: bool, const MASK: bool>(
    ai: &[[T; L]],
    bj: &[T],
    w: &[T],
    up: [T; L],
    diag: [T; L],
    left: [T; L],
    j: usize,
    llo: &[T; L],
    lhi: &[T; L],
) -> [T; L] {
    let c = cost::<T, L, W>(ai, bj, w);
    let best = min(min(up, diag), left);
    let mut d = [T::ZERO; L];
    for k in 0..L {
        d[k] = c[k] + best[k];
    }
    if MASK {
        mask(&mut d, j, llo, lhi);
    }
    d
}

/// The abandoning sweep with PrunedDTW (Silva & Batista 2016): a cell `(i, j)` of lane
/// `k` is *live* when `D(i, j) + tails[k][i + 1] ≤ cutoff`. Row `i + 1` only sweeps from
/// the first live column of row `i` (over the running lanes) to one past its last,
/// and further only while some running lane's cell stays live; every other cell is
/// `+∞`. A lane with no live cell in a row is abandoned. See `docs/dtw.md` for why a
/// lane whose cost is `≤ cutoff` still returns the scalar kernel's value bit for bit.
/// `row[j]` holds `D(i, j)` for every `j` after row `i` (`+∞` where not swept).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn sweep_pruned<T: Element, const L: usize, const D: usize, const W: bool, const MASK: bool>(
    a: &[T],
    b: &[T],
    dim: usize,
    ns: &[usize; L],
    ms: &[usize; L],
    band: Option<usize>,
    w: &[T],
    ab: &Abandon<'_, L>,
    row: &mut Vec<T>,
    res: &mut [T; L],
) {
    let dims = if D == 0 { dim } else { D };
    let stride = dims * L;
    let n = a.len() / stride;
    let m = b.len() / stride;
    let (s, t) = union_band(n, m, ns, ms, band);
    row.clear();
    row.resize(m * L, T::INFINITY);
    let inf = [T::INFINITY; L];
    let cutoff = T::from_f64(ab.cutoff);
    let mut ai = vec![[T::ZERO; L]; dims];
    let mut live = ab.live;
    let mut n_end = n;
    let mut m_end = m;
    // The swept columns of the previous row, `prev_lo .. prev_stop` (all else is +∞),
    // and the columns row i must sweep: from `first` to at least `reach`.
    let (mut prev_lo, mut prev_stop) = (0usize, 0usize);
    let (mut first, mut reach) = (0usize, 0usize);
    for i in 0..n {
        if i >= n_end {
            break;
        }
        let hi = (i + t).min(m_end - 1);
        let lo = i.saturating_sub(s).max(first);
        for (x, v) in ai
            .iter_mut()
            .zip(a[i * stride..(i + 1) * stride].chunks_exact(L))
        {
            x.copy_from_slice(v);
        }
        let (llo, lhi) = if MASK {
            lane_limits(i, ns, ms, band)
        } else {
            (inf, inf)
        };
        let mut next = [T::ZERO; L];
        for k in 0..L {
            next[k] = if live[k] {
                T::from_f64(ab.tails[k][i + 1])
            } else {
                T::INFINITY
            };
        }
        // D(i−1, lo−1) before the cells left of this row's sweep become infinite; the
        // virtual D(−1, −1) = 0 makes D(0, 0) = c(0, 0) + 0 = c(0, 0).
        let mut diag: [T; L] = if i == 0 {
            [T::ZERO; L]
        } else if lo > 0 {
            row[(lo - 1) * L..lo * L].try_into().expect("L values")
        } else {
            inf
        };
        row[(prev_lo * L).min(m * L)..(lo * L).min(m * L)].fill(T::INFINITY);
        prev_lo = lo;
        let run: [bool; L] = live;
        let alive = |d: &[T]| any_live(d, &run, &next, cutoff);
        let mut row_min = inf;
        let mut left = inf;
        let mut stop = lo;
        if lo <= hi {
            let main_hi = reach.min(hi).max(lo);
            let cols = b[lo * stride..(main_hi + 1) * stride].chunks_exact(stride);
            let cells = row[lo * L..(main_hi + 1) * L].chunks_exact_mut(L);
            for (j, (bj, cell)) in (lo..).zip(cols.zip(cells)) {
                let up: [T; L] = (&*cell).try_into().expect("L values");
                let d = step::<T, L, W, MASK>(&ai, bj, w, up, diag, left, j, &llo, &lhi);
                cell.copy_from_slice(&d);
                row_min = min(row_min, d);
                diag = up;
                left = d;
            }
            stop = main_hi + 1;
            // Past `reach` a cell is reached only from its left neighbour: go on while
            // some running lane's cell is live.
            let mut going = alive(&left);
            while going && stop <= hi {
                let j = stop;
                let bj = &b[j * stride..(j + 1) * stride];
                let cell = &mut row[j * L..(j + 1) * L];
                let up: [T; L] = (&*cell).try_into().expect("L values");
                let d = step::<T, L, W, MASK>(&ai, bj, w, up, diag, left, j, &llo, &lhi);
                cell.copy_from_slice(&d);
                row_min = min(row_min, d);
                going = alive(&d);
                diag = up;
                left = d;
                stop += 1;
            }
        }
        // Columns this row did not sweep are +∞ (those past `prev_stop` already are).
        if stop < prev_stop {
            row[stop * L..prev_stop * L].fill(T::INFINITY);
        }
        prev_stop = stop;
        let mut changed = false;
        for k in 0..L {
            if !live[k] {
                continue;
            }
            // The scalar kernel's test: no live cell in this row.
            if row_min[k] + next[k] > cutoff {
                res[k] = T::INFINITY;
                live[k] = false;
                changed = true;
            } else if ns[k] == i + 1 {
                res[k] = row[(ms[k] - 1) * L + k];
                live[k] = false;
                changed = true;
            }
        }
        if changed {
            n_end = 0;
            m_end = 0;
            for k in 0..L {
                if live[k] {
                    n_end = n_end.max(ns[k]);
                    m_end = m_end.max(ms[k]);
                }
            }
            if n_end == 0 {
                break;
            }
        }
        // The next row's columns: from the first live column of a running lane to one
        // past the last (some running lane has one, or it would have been abandoned).
        let mut j = lo;
        while j < stop && !any_live(&row[j * L..(j + 1) * L], &live, &next, cutoff) {
            j += 1;
        }
        first = j;
        let mut j = stop;
        while j > first && !any_live(&row[(j - 1) * L..j * L], &live, &next, cutoff) {
            j -= 1;
        }
        reach = j.max(first);
    }
}

/// [`stream`] for the dimension and weights of `pairs`.
#[inline(always)]
fn stream_dispatch<const L: usize>(
    pairs: &[Pair<'_>],
    weights: Option<&[f64]>,
    cutoff: f64,
    scratch: &mut Scratch,
    out: &mut [f64],
) {
    let dim = pairs[0].a.dim;
    let w = weights.unwrap_or(&[]);
    macro_rules! go {
        ($d:literal) => {
            if weights.is_some() {
                stream::<L, $d, true>(pairs, dim, w, cutoff, scratch, out)
            } else {
                stream::<L, $d, false>(pairs, dim, w, cutoff, scratch, out)
            }
        };
    }
    match dim {
        1 => go!(1),
        2 => go!(2),
        3 => go!(3),
        _ => go!(0),
    }
}

/// Puts pair `p` into lane `k`: its columns into `b` (`+∞` past its end, up to `old`, the
/// previous pair's length, beyond which the lane already holds `+∞`), and `+∞` into the
/// lane's DP row (no row above row 0).
#[inline(always)]
fn load_lane<const L: usize>(
    pair: &Pair<'_>,
    k: usize,
    old: usize,
    dims: usize,
    b: &mut [f64],
    row: &mut [f64],
) {
    let s = pair.b;
    for j in 0..s.len.max(old) {
        let at = if pair.reversed {
            s.len.wrapping_sub(j + 1)
        } else {
            j
        };
        for d in 0..dims {
            b[(j * dims + d) * L + k] = if j < s.len {
                s.data[at * dims + d]
            } else {
                f64::INFINITY
            };
        }
    }
    for cell in row.chunks_exact_mut(L) {
        cell[k] = f64::INFINITY;
    }
}

/// The streaming sweep of [`run_stream`], PrunedDTW as in [`sweep_pruned`]: lane `k` is at
/// its own row `at[k]`; a step computes one row of every running lane over the columns
/// `lo ..` that the running lanes' live cells of their rows above can reach (from 0
/// while some lane is at its row 0, whose row above is all `+∞` but for the virtual
/// `D(−1, −1) = 0`). `row` holds each lane's last row, `+∞` outside the columns swept.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn stream<const L: usize, const D: usize, const W: bool>(
    pairs: &[Pair<'_>],
    dim: usize,
    w: &[f64],
    cutoff: f64,
    scratch: &mut Scratch,
    out: &mut [f64],
) {
    const IDLE: usize = usize::MAX;
    let dims = if D == 0 { dim } else { D };
    let stride = dims * L;
    let m = pairs.iter().map(|p| p.b.len).max().unwrap_or(1);
    let Scratch { b, row, .. } = scratch;
    b.clear();
    b.resize(m * stride, f64::INFINITY);
    row.clear();
    row.resize(m * L, f64::INFINITY);
    let inf = [f64::INFINITY; L];
    let (no_lo, no_hi) = (inf, inf);
    let mut who = [IDLE; L];
    let mut at = [0usize; L];
    let mut ms = [0usize; L];
    let mut queue = 0;
    for k in 0..L.min(pairs.len()) {
        load_lane::<L>(&pairs[queue], k, 0, dims, b, row);
        who[k] = queue;
        ms[k] = pairs[queue].b.len;
        queue += 1;
    }
    let mut ai = vec![[0.0; L]; dims];
    let (mut prev_lo, mut prev_stop) = (0usize, 0usize);
    let (mut first, mut reach) = (0usize, 0usize);
    loop {
        let mut running = [false; L];
        let mut fresh = false;
        let mut m_end = 0;
        let mut next = inf;
        for k in 0..L {
            let p = who[k];
            if p == IDLE {
                for x in ai.iter_mut() {
                    x[k] = 0.0;
                }
                continue;
            }
            running[k] = true;
            fresh |= at[k] == 0;
            m_end = m_end.max(ms[k]);
            let pair = &pairs[p];
            let r = if pair.reversed {
                pair.a.len - 1 - at[k]
            } else {
                at[k]
            };
            let a = &pair.a.data[r * dims..(r + 1) * dims];
            for (x, &v) in ai.iter_mut().zip(a) {
                x[k] = v;
            }
            next[k] = pairs[p].tail[at[k] + 1];
        }
        if m_end == 0 {
            break;
        }
        let lo = if fresh { 0 } else { first };
        let hi = m_end - 1;
        let mut diag = inf;
        if lo == 0 {
            for k in 0..L {
                if running[k] && at[k] == 0 {
                    diag[k] = 0.0;
                }
            }
        } else {
            diag.copy_from_slice(&row[(lo - 1) * L..lo * L]);
        }
        if lo > prev_lo {
            row[prev_lo * L..lo * L].fill(f64::INFINITY);
        }
        prev_lo = lo;
        let run = running;
        let alive = |d: &[f64]| any_live(d, &run, &next, cutoff);
        let mut row_min = inf;
        let mut left = inf;
        let mut stop = lo;
        // The row's sweep is `sweep_pruned`'s, written out again: factored into one
        // shared function the streaming kernel measured 15 % slower on the ε-graph bench.
        // `lo > hi` only when the lanes that go on have no live cell of their own left
        // (zero weights make their padding cells NaN, which abandons nothing): they stop
        // below, their row minimum +∞.
        if lo <= hi {
            let main_hi = reach.min(hi).max(lo);
            let cols = b[lo * stride..(main_hi + 1) * stride].chunks_exact(stride);
            let cells = row[lo * L..(main_hi + 1) * L].chunks_exact_mut(L);
            for (j, (bj, cell)) in (lo..).zip(cols.zip(cells)) {
                let up: [f64; L] = (&*cell).try_into().expect("L values");
                let d = step::<f64, L, W, false>(&ai, bj, w, up, diag, left, j, &no_lo, &no_hi);
                cell.copy_from_slice(&d);
                row_min = min(row_min, d);
                diag = up;
                left = d;
            }
            stop = main_hi + 1;
            // Past `reach` a cell is reached only from its left neighbour.
            let mut going = alive(&left);
            while going && stop <= hi {
                let j = stop;
                let bj = &b[j * stride..(j + 1) * stride];
                let cell = &mut row[j * L..(j + 1) * L];
                let up: [f64; L] = (&*cell).try_into().expect("L values");
                let d = step::<f64, L, W, false>(&ai, bj, w, up, diag, left, j, &no_lo, &no_hi);
                cell.copy_from_slice(&d);
                row_min = min(row_min, d);
                going = alive(&d);
                diag = up;
                left = d;
                stop += 1;
            }
        }
        if stop < prev_stop {
            row[stop * L..prev_stop * L].fill(f64::INFINITY);
        }
        prev_stop = stop;
        // Lanes that stop here, and the rows of those that go on.
        let mut cont = [false; L];
        let mut done = [false; L];
        for k in 0..L {
            if !running[k] {
                continue;
            }
            let p = who[k];
            if row_min[k] + next[k] > cutoff {
                out[p] = f64::INFINITY;
                done[k] = true;
            } else if at[k] + 1 == pairs[p].a.len {
                out[p] = row[(ms[k] - 1) * L + k];
                done[k] = true;
            } else {
                at[k] += 1;
                cont[k] = true;
            }
        }
        // The next step's columns, for the lanes that go on (as in `sweep_pruned`).
        if cont.iter().any(|&c| c) {
            let mut j = lo;
            while j < stop && !any_live(&row[j * L..(j + 1) * L], &cont, &next, cutoff) {
                j += 1;
            }
            first = j;
            let mut j = stop;
            while j > first && !any_live(&row[(j - 1) * L..j * L], &cont, &next, cutoff) {
                j -= 1;
            }
            reach = j.max(first);
        } else {
            first = 0;
            reach = 0;
        }
        for k in 0..L {
            if !done[k] {
                continue;
            }
            let old = ms[k];
            if queue < pairs.len() {
                load_lane::<L>(&pairs[queue], k, old, dims, b, row);
                who[k] = queue;
                at[k] = 0;
                ms[k] = pairs[queue].b.len;
                queue += 1;
            } else {
                who[k] = IDLE;
                ms[k] = 0;
            }
        }
    }
}

/// Whether cell `d` is live (`d[k] + next[k] ≤ cutoff`) in some lane `k` of `run`.
#[inline(always)]
fn any_live<T: Element, const L: usize>(
    d: &[T],
    run: &[bool; L],
    next: &[T; L],
    cutoff: T,
) -> bool {
    let mut any = false;
    for k in 0..L {
        any |= run[k] & (d[k] + next[k] <= cutoff);
    }
    any
}
/// Cells outside lane `k`'s own band `lo[k] ..= hi[k]` become infinite.
#[inline(always)]
fn mask<T: Element, const L: usize>(d: &mut [T; L], j: usize, lo: &[T; L], hi: &[T; L]) {
    let jf = T::from_usize(j);
    for k in 0..L {
        let inside = jf >= lo[k] && jf <= hi[k];
        d[k] = if inside { d[k] } else { T::INFINITY };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dtw::tests::series;
    use crate::dtw::tests::walk as random;
    use crate::dtw::{dtw_cost, DtwConfig};

    fn check(isa: Isa, dim: usize, band: Option<usize>, weights: Option<Vec<f64>>, seed: u64) {
        let lanes = isa.lanes();
        for count in [1, lanes / 2 + 1, lanes] {
            let lens: Vec<(usize, usize)> = (0..count)
                .map(|k| {
                    let h = (seed as usize + 7 * k) * 2_654_435_761 % 1000;
                    (1 + h % 37, 1 + (h / 37) % 29)
                })
                .collect();
            let da: Vec<Vec<f64>> = lens
                .iter()
                .enumerate()
                .map(|(k, &(n, _))| random(seed * 1000 + k as u64, n, dim))
                .collect();
            let db: Vec<Vec<f64>> = lens
                .iter()
                .enumerate()
                .map(|(k, &(_, m))| random(seed * 1000 + 500 + k as u64, m, dim))
                .collect();
            let sa: Vec<Series> = da.iter().map(|v| Series::new(v, dim)).collect();
            let sb: Vec<Series> = db.iter().map(|v| Series::new(v, dim)).collect();
            let mut out = vec![0.0; count];
            run(
                isa,
                &sa,
                &sb,
                band,
                weights.as_deref(),
                &mut Scratch::new(),
                &mut out,
            );
            let cfg = DtwConfig {
                band,
                weights: weights.clone(),
                squared: true,
            };
            for k in 0..count {
                let want = dtw_cost(sa[k], sb[k], &cfg, f64::INFINITY);
                assert!(
                    (out[k] - want).abs() <= 1e-12 * want.abs().max(f64::MIN_POSITIVE),
                    "{isa:?} d={dim} {band:?} lane {k} {:?}: {} vs {want}",
                    lens[k],
                    out[k]
                );
            }
        }
    }

    #[test]
    fn path_lanes_equal_dtw_path_on_every_isa() {
        use crate::dtw::{dtw_path, DtwConfig};
        for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512] {
            if !isa.available() {
                continue;
            }
            for d in [1, 3, 9] {
                let a = series(7 + d as u64, 23, d);
                let mut bs: Vec<Vec<f64>> = (0..isa.lanes())
                    .map(|k| series(40 + k as u64, 2 + 7 * k, d))
                    .collect();
                bs[0][..d].copy_from_slice(&a[..d]); // an exact tie at (0, 0)
                let views: Vec<Series<'_>> = bs.iter().map(|b| Series::new(b, d)).collect();
                for weights in [
                    None,
                    Some((0..d).map(|c| 0.25 + c as f64).collect::<Vec<_>>()),
                ] {
                    let cfg = DtwConfig {
                        band: None,
                        weights: weights.clone(),
                        squared: false,
                    };
                    for take in [1, views.len()] {
                        let mut out = Vec::new();
                        paths(
                            isa,
                            Series::new(&a, d),
                            &views[..take],
                            weights.as_deref(),
                            &mut out,
                        );
                        assert_eq!(out.len(), take);
                        for (got, &b) in out.iter().zip(&views) {
                            let want = dtw_path(Series::new(&a, d), b, &cfg);
                            assert_eq!(got.0, want.0, "{isa:?}, d = {d}");
                            assert_eq!(got.1.to_bits(), want.1.to_bits(), "{isa:?}, d = {d}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn lanes_equal_the_scalar_kernel() {
        for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512] {
            if !isa.available() {
                continue;
            }
            for dim in [1, 2, 3, 5] {
                for band in [None, Some(0), Some(1), Some(4), Some(100)] {
                    for weights in [None, Some((0..dim).map(|k| 0.5 + k as f64).collect())] {
                        for seed in 1..4 {
                            check(isa, dim, band, weights.clone(), seed);
                        }
                    }
                }
            }
        }
    }

    /// Lanes that finish within the cutoff return the scalar cost bit for bit (pruned
    /// cells never lie on the optimal path); the others return a value above the
    /// cutoff or `+∞`; the scalar abandoning kernel's lanes within the cutoff are never
    /// lost. Cutoffs at every quantile of the costs, with and without bands and
    /// weights, make the cell pruning trigger.
    #[test]
    fn abandoning_lanes_equal_the_abandoning_scalar_kernel() {
        use crate::bounds::Envelope;
        use crate::dtw::{dtw_cost_with, Rows};
        let dim = 3;
        let mut pruned_finite = 0;
        for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512] {
            if !isa.available() {
                continue;
            }
            let lanes = isa.lanes();
            for band in [None, Some(0), Some(3), Some(9)] {
                for weights in [None, Some(vec![0.5, 0.0, 2.0])] {
                    for seed in 1..8u64 {
                        let count = 1 + (seed as usize * 5) % lanes;
                        let long = if seed % 2 == 0 { 40 } else { 0 };
                        let da: Vec<Vec<f64>> = (0..count)
                            .map(|k| {
                                random(seed * 100 + k as u64, 5 + long + (k * 7 + 3) % 23, dim)
                            })
                            .collect();
                        let db: Vec<Vec<f64>> = (0..count)
                            .map(|k| {
                                random(seed * 100 + 50 + k as u64, 5 + long + (k * 11) % 19, dim)
                            })
                            .collect();
                        let sa: Vec<Series> = da.iter().map(|v| Series::new(v, dim)).collect();
                        let sb: Vec<Series> = db.iter().map(|v| Series::new(v, dim)).collect();
                        let cfg = DtwConfig {
                            band,
                            weights: weights.clone(),
                            ..DtwConfig::default()
                        };
                        // Envelope tails, as the ε-graph builds them.
                        let tails: Vec<Vec<f64>> = (0..count)
                            .map(|k| {
                                let mut env = Envelope::new();
                                env.compute(sb[k], sa[k].len, band);
                                let mut terms = Vec::new();
                                env.bound_rows(sa[k], &cfg, &mut terms);
                                let mut t = vec![0.0; terms.len() + 1];
                                for r in (0..terms.len()).rev() {
                                    t[r] = (t[r + 1] + terms[r]) * 0.5;
                                }
                                t
                            })
                            .collect();
                        let tails: Vec<&[f64]> = tails.iter().map(Vec::as_slice).collect();
                        let exact: Vec<f64> = (0..count)
                            .map(|k| dtw_cost(sa[k], sb[k], &cfg, f64::INFINITY))
                            .collect();
                        let mut costs = exact.clone();
                        costs.sort_by(f64::total_cmp);
                        let mut cutoffs = vec![0.0, f64::INFINITY];
                        for &c in &costs {
                            cutoffs.extend([c, c * 0.9, c * 1.1]);
                        }
                        for cutoff in cutoffs {
                            let mut out = vec![0.0; count];
                            let cut = Cutoff {
                                cutoff,
                                tails: &tails,
                            };
                            let mut scratch = Scratch::new();
                            let w = weights.as_deref();
                            run_abandoning(isa, &sa, &sb, band, w, cut, &mut scratch, &mut out);
                            for k in 0..count {
                                let scalar = dtw_cost_with(
                                    sa[k],
                                    sb[k],
                                    &cfg,
                                    cutoff,
                                    Some(tails[k]),
                                    &mut Rows::new(),
                                );
                                let what = format!(
                                    "{isa:?} {band:?} {weights:?} seed {seed} lane {k} \
                                     cutoff {cutoff}"
                                );
                                if exact[k] <= cutoff {
                                    assert_eq!(out[k].to_bits(), exact[k].to_bits(), "{what}");
                                    assert_eq!(scalar.to_bits(), exact[k].to_bits(), "{what}");
                                } else {
                                    assert!(out[k] > cutoff, "{what}: {}", out[k]);
                                    if out[k].is_finite() && out[k] != scalar {
                                        pruned_finite += 1;
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        // Pruning changed some finishing lane's value above the cutoff: it triggered.
        assert!(pruned_finite > 0);
    }

    /// The streaming kernel keeps [`run_abandoning`]'s contract pair by pair, on more
    /// pairs than lanes, of mixed lengths (one-point series too), at cutoffs from every
    /// pair's own cost, so that lanes are refilled at every row.
    #[test]
    fn streamed_lanes_equal_the_abandoning_scalar_kernel() {
        use crate::bounds::{bounding_box, box_bound_rows};
        use crate::dtw::{dtw_cost_with, Rows};
        for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512] {
            if !isa.available() {
                continue;
            }
            for (dim, weights) in [
                (3, None),
                (3, Some(vec![0.5, 0.0, 2.0])),
                (2, None),
                (5, None),
            ] {
                let cfg = DtwConfig {
                    weights: weights.clone(),
                    ..DtwConfig::default()
                };
                let count = 37;
                let len = |k: usize, salt: usize| 1 + (k * 13 + salt) % 29;
                let da: Vec<Vec<f64>> = (0..count)
                    .map(|k| random(k as u64 + 1, len(k, 0), dim))
                    .collect();
                let db: Vec<Vec<f64>> = (0..count)
                    .map(|k| random(k as u64 + 500, len(k, 7), dim))
                    .collect();
                let sa: Vec<Series> = da.iter().map(|v| Series::new(v, dim)).collect();
                let sb: Vec<Series> = db.iter().map(|v| Series::new(v, dim)).collect();
                let tails: Vec<Vec<f64>> = (0..count)
                    .map(|k| {
                        let (lo, hi) = bounding_box(sb[k]);
                        let mut terms = Vec::new();
                        box_bound_rows(sa[k], &lo, &hi, &cfg, f64::INFINITY, Some(&mut terms));
                        let mut t = vec![0.0; terms.len() + 1];
                        for r in (0..terms.len()).rev() {
                            t[r] = (t[r + 1] + terms[r]) * 0.5;
                        }
                        t
                    })
                    .collect();
                let pairs: Vec<Pair> = (0..count)
                    .map(|k| Pair {
                        a: sa[k],
                        b: sb[k],
                        tail: &tails[k],
                        reversed: false,
                    })
                    .collect();
                let exact: Vec<f64> = (0..count)
                    .map(|k| dtw_cost(sa[k], sb[k], &cfg, f64::INFINITY))
                    .collect();
                let mut cutoffs = vec![0.0, f64::INFINITY];
                for &c in &exact {
                    cutoffs.extend([c, c * 0.8, c * 1.25]);
                }
                let mut scratch = Scratch::new();
                let mut abandoned = 0;
                for cutoff in cutoffs {
                    let mut out = vec![0.0; count];
                    run_stream(
                        isa,
                        &pairs,
                        weights.as_deref(),
                        cutoff,
                        &mut scratch,
                        &mut out,
                    );
                    for k in 0..count {
                        let what =
                            format!("{isa:?} dim {dim} {weights:?} pair {k} cutoff {cutoff}");
                        if exact[k] <= cutoff {
                            assert_eq!(out[k].to_bits(), exact[k].to_bits(), "{what}");
                        } else {
                            assert!(out[k] > cutoff, "{what}: {}", out[k]);
                            let scalar = dtw_cost_with(
                                sa[k],
                                sb[k],
                                &cfg,
                                cutoff,
                                Some(&tails[k]),
                                &mut Rows::new(),
                            );
                            assert!(scalar > cutoff, "{what}");
                            abandoned += usize::from(out[k].is_infinite());
                        }
                    }
                }
                assert!(abandoned > 0);
            }
        }
    }

    /// A naive single-precision DTW over the full matrix, with the kernel's operations:
    /// the inputs and weights rounded to `f32`, `(w·t)·t` summed left to right, then
    /// `c + min(up, left, diag)`.
    fn naive_f32(a: Series<'_>, b: Series<'_>, band: Option<usize>, w: Option<&[f64]>) -> f32 {
        let (n, m, d) = (a.len, b.len, a.dim);
        let mut acc = vec![f32::INFINITY; n * m];
        for i in 0..n {
            let (lo, hi) = band_limits(i, n, m, band);
            for j in lo..=hi {
                let mut c = 0.0f32;
                for k in 0..d {
                    let t = a.point(i)[k] as f32 - b.point(j)[k] as f32;
                    let q = match w {
                        None => t * t,
                        Some(w) => w[k] as f32 * t * t,
                    };
                    c = if k == 0 { q } else { c + q };
                }
                let at = |i: usize, j: usize| acc[i * m + j];
                let prev = match (i, j) {
                    (0, 0) => 0.0,
                    (0, _) => at(0, j - 1),
                    (_, 0) => at(i - 1, 0),
                    _ => at(i - 1, j).min(at(i, j - 1)).min(at(i - 1, j - 1)),
                };
                acc[i * m + j] = c + prev;
            }
        }
        acc[n * m - 1]
    }

    /// The single-precision lanes are the naive `f32` recurrence bit for bit, on every
    /// instruction set, with full and partial groups of unequal lengths, bands (masked
    /// per lane) and weights.
    #[test]
    fn f32_lanes_equal_a_naive_f32_recurrence() {
        let mut differs = 0;
        for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512] {
            if !isa.available() {
                continue;
            }
            let lanes = isa.lanes_f32();
            for dim in [1, 2, 3, 5] {
                for band in [None, Some(0), Some(2), Some(50)] {
                    for weights in [None, Some((0..dim).map(|k| 0.3 + k as f64).collect())] {
                        let w: Option<&[f64]> = weights.as_deref();
                        for (seed, count) in [(1u64, lanes), (2, lanes / 2 + 1), (3, 1)] {
                            let len = |k: usize, salt: usize| 1 + (k * 17 + salt * 5) % 31;
                            let da: Vec<Vec<f64>> = (0..count)
                                .map(|k| random(seed * 100 + k as u64, len(k, 0), dim))
                                .collect();
                            let db: Vec<Vec<f64>> = (0..count)
                                .map(|k| random(seed * 100 + 50 + k as u64, len(k, 3), dim))
                                .collect();
                            let sa: Vec<Series> = da.iter().map(|v| Series::new(v, dim)).collect();
                            let sb: Vec<Series> = db.iter().map(|v| Series::new(v, dim)).collect();
                            let mut out = vec![0.0f32; count];
                            let mut scratch = Scratch::new();
                            run_f32(isa, &sa, &sb, band, w, &mut scratch, &mut out);
                            let cfg = DtwConfig {
                                band,
                                weights: weights.clone(),
                                squared: true,
                            };
                            for k in 0..count {
                                let want = naive_f32(sa[k], sb[k], band, w);
                                assert_eq!(
                                    out[k].to_bits(),
                                    want.to_bits(),
                                    "{isa:?} d={dim} {band:?} {weights:?} lane {k}: {} vs {want}",
                                    out[k]
                                );
                                let exact = dtw_cost(sa[k], sb[k], &cfg, f64::INFINITY);
                                differs += usize::from(f64::from(out[k]) != exact);
                            }
                        }
                    }
                }
            }
        }
        // Single precision did round: the comparison is not of f64 with itself.
        assert!(differs > 0);
    }

    /// `cargo test --release -p robomem-core -- --ignored --nocapture lane_kernel_f32`:
    /// the best kernel of this CPU on 16 pairs of random walks in 3-D, 225 × 225 points
    /// each, in f64 (two groups of 8) and in f32 (one group of 16), the gather included;
    /// best of 5 runs of 40 repeats each, alternated (CPU time of this thread).
    #[test]
    #[ignore]
    fn lane_kernel_f32_speedup() {
        let (dim, len, pairs) = (3, 225, 16);
        let da: Vec<Vec<f64>> = (0..pairs).map(|k| random(k as u64 + 1, len, dim)).collect();
        let db: Vec<Vec<f64>> = (0..pairs)
            .map(|k| random(k as u64 + 99, len, dim))
            .collect();
        let sa: Vec<Series> = da.iter().map(|v| Series::new(v, dim)).collect();
        let sb: Vec<Series> = db.iter().map(|v| Series::new(v, dim)).collect();
        let isa = Isa::detect();
        let cpu = || {
            std::fs::read_to_string("/proc/thread-self/schedstat")
                .ok()
                .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
                .map_or(0.0, |ns| ns * 1e-9)
        };
        let (mut s64, mut s32) = (Scratch::new(), Scratch::new());
        let (mut o64, mut o32) = (vec![0.0f64; pairs], vec![0.0f32; pairs]);
        let (mut t64, mut t32) = (f64::INFINITY, f64::INFINITY);
        let (l64, l32) = (isa.lanes(), isa.lanes_f32());
        for _ in 0..5 {
            let t = cpu();
            for _ in 0..40 {
                for g in (0..pairs).step_by(l64) {
                    let r = g..(g + l64).min(pairs);
                    run(
                        isa,
                        &sa[r.clone()],
                        &sb[r.clone()],
                        None,
                        None,
                        &mut s64,
                        &mut o64[r],
                    );
                }
            }
            t64 = t64.min(cpu() - t);
            let t = cpu();
            for _ in 0..40 {
                for g in (0..pairs).step_by(l32) {
                    let r = g..(g + l32).min(pairs);
                    run_f32(
                        isa,
                        &sa[r.clone()],
                        &sb[r.clone()],
                        None,
                        None,
                        &mut s32,
                        &mut o32[r],
                    );
                }
            }
            t32 = t32.min(cpu() - t);
        }
        let cells = (40 * pairs * len * len) as f64;
        println!(
            "{isa:?} lane kernel: f64 {:.3e} cells/s, f32 {:.3e} cells/s, ratio {:.2} ({} {})",
            cells / t64,
            cells / t32,
            t64 / t32,
            o64[0],
            o32[0]
        );
    }

    #[test]
    fn equal_lengths_use_no_mask_and_still_match() {
        let dim = 3;
        let da: Vec<Vec<f64>> = (0..16).map(|k| random(k + 1, 20, dim)).collect();
        let db: Vec<Vec<f64>> = (0..16).map(|k| random(k + 100, 13, dim)).collect();
        let sa: Vec<Series> = da.iter().map(|v| Series::new(v, dim)).collect();
        let sb: Vec<Series> = db.iter().map(|v| Series::new(v, dim)).collect();
        let isa = Isa::detect();
        let l = isa.lanes();
        for band in [None, Some(2)] {
            let mut out = vec![0.0; l];
            run(
                isa,
                &sa[..l],
                &sb[..l],
                band,
                None,
                &mut Scratch::new(),
                &mut out,
            );
            let cfg = DtwConfig {
                band,
                ..DtwConfig::default()
            };
            for k in 0..l {
                assert_eq!(out[k], dtw_cost(sa[k], sb[k], &cfg, f64::INFINITY));
            }
        }
    }
}
