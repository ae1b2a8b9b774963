//! The DTW curve of a set of members: the polyline whose `L` evenly spaced points are,
//! by DTW, closest to the members.
//!
//! **Objective.** For vertices `v` (`L × d`, a polyline) let `e(v)` be its `L` points
//! evenly spaced along its path (the first and last vertices included), each a blend
//! `(1 − α_j) · v_{a_j} + α_j · v_{a_j + 1}` of two neighbouring vertices. With members
//! `x_k` of weights `w_k`, `J(v) = Σ_k w_k · √D_k(e(v)) / Σ_k w_k`, the weighted mean DTW
//! distance of [`crate::dtw`] (squared-Euclidean local cost with `cfg.weights`, band
//! `cfg.band`, never square-rooted per cell) from the evenly spaced points to the
//! members. Because `e` spaces the points evenly, `J` judges the path of the curve and
//! not how its points are distributed along it.
//!
//! **Rounds.** From `init` (whose first and last vertices are held throughout), each
//! round aligns every member to `e(v)` ([`crate::dtw::dtw_paths`], DBA's alignment), then
//! with those paths and blends fixed solves for the inner vertices the least squares
//! `Σ_k ω_k Σ_{(j, i) ∈ path_k} |e_j(v) − x_{k,i}|² + μ·s·|v − v_prev|² + λ·s·Σ_i |v_{i+1} − v_i|²`
//! (a tridiagonal system, solved coordinate by coordinate), where:
//! - `ω_k = w_k / max(√D_k, 10⁻⁹ · max_k √D_k)`: Weiszfeld's weights, so that the sum of
//!   the distances (not of their squares) is what the round lowers;
//! - `s` is the mean diagonal of the data term, `μ` = [`CurveOptions::step`] damps the
//!   round (the blends move with the vertices, so a full step can overshoot);
//! - `λ` is 0 unless the solution's path is longer than `budget` (the members' weighted
//!   mean path length): then `λ` grows (`10⁻³`, ×4, …; from 0 again each round, and
//!   [`CurveOptions::membrane_tries`] solves a round at most) until the path fits. Should
//!   it still not, the last solution is taken: by then the membrane has all but
//!   straightened the curve between its held ends, whose distance is no more than the
//!   budget when they are the members' mean ends. Without `λ` the objective rewards
//!   zig-zags: a longer path puts more evenly spaced points where the members linger (on
//!   the simulated grasps, the unconstrained curve traced paths 4–10× its members').
//!
//! **Stopping.** The rounds are not guaranteed to lower `J` (the blends change with `v`),
//! and on real motions `J` sometimes rises for a round and then falls below its earlier
//! lowest. The rounds stop, with `converged = true`, after [`PATIENCE`] rounds in a row
//! that did not lower the lowest `J` so far by more than `tol` (relative), or at a
//! `J` of 0 (an initial `J` of 0 makes no round); the curve returned is the one of lowest
//! `J` aligned, with its paths. `objective` holds every round's `J`.
//!
//! **Determinism.** The alignments run in parallel as in [`crate::dba`], and every sum is
//! then taken in member and path order: bit-identical for every thread count.

use crate::dba::{align_members, check, DbaOptions};
use crate::dtw::{DtwConfig, Series};
use crate::error::{Error, Result};
use crate::neighbors::thread_pool;

/// Rounds in a row without a new lowest objective (by more than `tol`) after which the
/// rounds stop. Measured on the stereotype benchmark (`benches/bench_average.py`): 2
/// brought ArticularyWordRecognition 0.6 % closer at 25 % more time, and 1 is what the
/// speed target leaves room for.
pub const PATIENCE: usize = 1;

/// The options of [`curve`] besides the DTW configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveOptions {
    /// The largest number of rounds (0: only align `init`).
    pub max_iter: usize,
    /// The relative decrease of the objective below which the rounds stop (`≥ 0`).
    pub tol: f64,
    /// `μ`, the weight of the proximal term relative to the data's mean diagonal (`> 0`).
    pub step: f64,
    /// How many solves a round may make (the first with `λ = 0`) to keep the path within
    /// the budget; at least 1.
    pub membrane_tries: usize,
}

impl Default for CurveOptions {
    /// 8 rounds at most, `tol = 3e-3`, `step = 0.1`, 12 tries.
    fn default() -> Self {
        Self {
            max_iter: 8,
            tol: 3e-3,
            step: 0.1,
            membrane_tries: 12,
        }
    }
}

/// What [`curve`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveResult {
    /// The best curve's evenly spaced points, `L × d` row-major.
    pub points: Vec<f64>,
    /// Its vertices, `L × d` row-major.
    pub vertices: Vec<f64>,
    /// `J` of `init` and of every round.
    pub objective: Vec<f64>,
    /// The number of rounds made.
    pub iterations: usize,
    /// Whether the stopping rule was met (rather than `max_iter` reached).
    pub converged: bool,
    /// Each member's alignment to [`CurveResult::points`]: pairs
    /// `(point index, member index)` from `(0, 0)` to `(L − 1, n_k − 1)`.
    pub paths: Vec<Vec<(usize, usize)>>,
}

/// The lengths of the segments of the polyline `v` (`d` values a vertex).
fn steps(v: &[f64], d: usize) -> Vec<f64> {
    v.chunks_exact(d)
        .zip(v.chunks_exact(d).skip(1))
        .map(|(a, b)| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (y - x) * (y - x))
                .sum::<f64>()
                .sqrt()
        })
        .collect()
}

fn path_length(v: &[f64], d: usize) -> f64 {
    steps(v, d).iter().sum()
}

/// `n` points evenly spaced along the polyline `v` (`≥ 2` vertices), as blends
/// `(a, α)`: `(1 − α) · v_a + α · v_{a+1}`, with `a ≤ len − 2`. A path of length 0 puts
/// every point on the first vertex.
pub fn evenly_along(v: &[f64], d: usize, n: usize) -> Vec<(usize, f64)> {
    let len = v.len() / d;
    let steps = steps(v, d);
    let total: f64 = steps.iter().sum();
    let mut out = Vec::with_capacity(n);
    let (mut a, mut along) = (0, 0.0);
    for j in 0..n {
        if j + 1 == n && n > 1 {
            out.push((len - 2, 1.0));
            break;
        }
        let at = total * j as f64 / (n - 1).max(1) as f64;
        // The segment that holds `at`: the last one starting at or before it.
        while a + 2 < len && along + steps[a] <= at {
            along += steps[a];
            a += 1;
        }
        let alpha = if steps[a] > 0.0 {
            ((at - along) / steps[a]).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push((a, alpha));
    }
    out
}

fn blend(v: &[f64], d: usize, blends: &[(usize, f64)]) -> Vec<f64> {
    let mut out = Vec::with_capacity(blends.len() * d);
    for &(a, alpha) in blends {
        for c in 0..d {
            out.push((1.0 - alpha) * v[a * d + c] + alpha * v[(a + 1) * d + c]);
        }
    }
    out
}

/// One round's least squares for the inner vertices (see the module docs), the first and
/// last held at `prev`'s: tridiagonal, symmetric positive definite (the proximal term
/// makes it so), solved by Thomas' algorithm for every coordinate at once.
fn solve(
    diag: &[f64],
    upper: &[f64],
    rhs: &[f64],
    prev: &[f64],
    d: usize,
    mu: f64,
    lambda: f64,
) -> Vec<f64> {
    let len = diag.len();
    let mut out = prev.to_vec();
    let inner = len - 2;
    // Row r of the inner system is vertex r + 1.
    let mut c_prime = vec![0.0; inner];
    let mut d_prime = vec![0.0; inner * d];
    for r in 0..inner {
        let v = r + 1;
        let main = diag[v] + mu + 2.0 * lambda;
        let below = upper[v - 1] - lambda; // coupling with vertex v − 1
        let above = upper[v] - lambda; // coupling with vertex v + 1
        let mut b: Vec<f64> = (0..d)
            .map(|c| rhs[v * d + c] + mu * prev[v * d + c])
            .collect();
        if r == 0 {
            for (c, x) in b.iter_mut().enumerate() {
                *x -= below * prev[c];
            }
        }
        if r + 1 == inner {
            for (c, x) in b.iter_mut().enumerate() {
                *x -= above * prev[(len - 1) * d + c];
            }
        }
        let (denominator, carried) = if r == 0 {
            (main, None)
        } else {
            (main - below * c_prime[r - 1], Some(below))
        };
        c_prime[r] = if r + 1 < inner {
            above / denominator
        } else {
            0.0
        };
        for c in 0..d {
            let from = carried.map_or(0.0, |l| l * d_prime[(r - 1) * d + c]);
            d_prime[r * d + c] = (b[c] - from) / denominator;
        }
    }
    for r in (0..inner).rev() {
        for c in 0..d {
            let next = if r + 1 < inner {
                c_prime[r] * out[(r + 2) * d + c]
            } else {
                0.0
            };
            out[(r + 1) * d + c] = d_prime[r * d + c] - next;
        }
    }
    out
}

/// The DTW curve of `members` from the vertices `init` (see the module docs), on
/// `threads` threads (0 for one per core). `weights`, one per member, default to 1.
///
/// # Errors
/// [`Error::InvalidArgument`] as for [`crate::dba::dba`], and for an `init` of fewer than
/// 2 vertices or a `step` that is not a positive number.
pub fn curve(
    members: &[Series<'_>],
    weights: Option<&[f64]>,
    init: Series<'_>,
    cfg: &DtwConfig,
    opts: &CurveOptions,
    threads: usize,
) -> Result<CurveResult> {
    let plain = DbaOptions {
        max_iter: opts.max_iter,
        tol: opts.tol,
        anchor_start: None,
        anchor_end: None,
    };
    let w = check(members, weights, init, cfg, &plain)?;
    if init.len < 2 {
        return Err(Error::InvalidArgument(format!(
            "init: a curve needs at least 2 vertices, not {}",
            init.len
        )));
    }
    if !(opts.step.is_finite() && opts.step > 0.0) {
        return Err(Error::InvalidArgument(format!(
            "step must be a number > 0, not {}",
            opts.step
        )));
    }
    let pool = if threads == 1 {
        None
    } else {
        Some(thread_pool(threads)?)
    };
    let (len, d) = (init.len, init.dim);
    let total: f64 = w.iter().sum();
    let budget = members
        .iter()
        .zip(&w)
        .map(|(x, wk)| wk * path_length(x.data, d))
        .sum::<f64>()
        / total;

    struct Aligned {
        objective: f64,
        blends: Vec<(usize, f64)>,
        points: Vec<f64>,
        found: Vec<(Vec<(usize, usize)>, f64)>,
    }
    let align = |v: &[f64]| -> Aligned {
        let blends = evenly_along(v, d, len);
        let points = blend(v, d, &blends);
        let found = align_members(members, Series::new(&points, d), cfg, pool.as_ref());
        let objective = found
            .iter()
            .zip(&w)
            .filter(|(_, &wk)| wk != 0.0)
            .map(|((_, cost), wk)| wk * cost.sqrt())
            .sum::<f64>()
            / total;
        Aligned {
            objective,
            blends,
            points,
            found,
        }
    };

    let mut vertices = init.data.to_vec();
    let mut current = align(&vertices);
    let mut history = vec![current.objective];
    let (mut best, mut best_vertices) = (None::<Aligned>, vertices.clone());
    let mut converged = current.objective == 0.0;
    let mut iterations = 0;
    let (mut lowest, mut stalled) = (current.objective, 0);
    while !converged && iterations < opts.max_iter && len > 2 {
        let largest = current
            .found
            .iter()
            .map(|(_, c)| c.sqrt())
            .fold(0.0, f64::max);
        let floor = (1e-9 * largest).max(f64::MIN_POSITIVE);
        let mut diag = vec![0.0; len];
        let mut upper = vec![0.0; len - 1];
        let mut rhs = vec![0.0; len * d];
        for (((path, cost), &wk), x) in current.found.iter().zip(&w).zip(members) {
            if wk == 0.0 {
                continue;
            }
            let omega = wk / cost.sqrt().max(floor);
            for &(j, i) in path {
                let (a, alpha) = current.blends[j];
                let (w0, w1) = (omega * (1.0 - alpha), omega * alpha);
                diag[a] += w0 * (1.0 - alpha);
                diag[a + 1] += w1 * alpha;
                upper[a] += w0 * alpha;
                for (c, &value) in x.point(i).iter().enumerate() {
                    rhs[a * d + c] += w0 * value;
                    rhs[(a + 1) * d + c] += w1 * value;
                }
            }
        }
        let scale = diag.iter().sum::<f64>() / len as f64;
        let mut membrane = 0.0;
        let mut proposal = Vec::new();
        for _ in 0..opts.membrane_tries.max(1) {
            proposal = solve(
                &diag,
                &upper,
                &rhs,
                &vertices,
                d,
                opts.step * scale,
                membrane * scale,
            );
            if path_length(&proposal, d) <= budget {
                break;
            }
            membrane = if membrane >= 1e-3 {
                4.0 * membrane
            } else {
                1e-3
            };
        }
        let next = align(&proposal);
        iterations += 1;
        history.push(next.objective);
        stalled = if next.objective < lowest - opts.tol * lowest {
            0
        } else {
            stalled + 1
        };
        lowest = lowest.min(next.objective);
        converged = stalled >= PATIENCE || next.objective == 0.0;
        let previous = std::mem::replace(&mut current, next);
        if best
            .as_ref()
            .is_none_or(|b| previous.objective < b.objective)
        {
            best = Some(previous);
            best_vertices = std::mem::replace(&mut vertices, proposal);
        } else {
            vertices = proposal;
        }
    }
    // The best of those aligned: the rounds' best, or the last one.
    let (winner, winner_vertices) = match best {
        Some(b) if b.objective <= current.objective => (b, best_vertices),
        _ => (current, vertices),
    };
    Ok(CurveResult {
        points: winner.points,
        vertices: winner_vertices,
        objective: history,
        iterations,
        converged,
        paths: winner.found.into_iter().map(|(p, _)| p).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dtw::dtw;
    use crate::dtw::tests::walk;

    fn cfg() -> DtwConfig {
        DtwConfig {
            band: None,
            weights: None,
            squared: true,
        }
    }

    #[test]
    fn evenly_along_a_hand_worked_polyline() {
        // (0,0) → (1,0), a repeated vertex, → (1,3): length 4, points 1 apart.
        let v = [0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 3.0];
        let points = blend(&v, 2, &evenly_along(&v, 2, 5));
        let expected = [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 2.0, 1.0, 3.0];
        for (p, e) in points.iter().zip(expected) {
            assert!((p - e).abs() < 1e-15, "{points:?}");
        }
        // A path of length 0: every point on the first vertex.
        let still = [2.0, 2.0, 2.0];
        assert_eq!(blend(&still, 1, &evenly_along(&still, 1, 4)), vec![2.0; 4]);
    }

    /// The inner system written out densely and solved by Gaussian elimination (indexed
    /// as the textbook writes it).
    #[allow(clippy::needless_range_loop)]
    fn dense_solve(
        diag: &[f64],
        upper: &[f64],
        rhs: &[f64],
        prev: &[f64],
        mu: f64,
        lambda: f64,
    ) -> Vec<f64> {
        let len = diag.len();
        let n = len - 2;
        let mut a = vec![vec![0.0; n + 1]; n];
        for r in 0..n {
            let v = r + 1;
            a[r][r] = diag[v] + mu + 2.0 * lambda;
            a[r][n] = rhs[v] + mu * prev[v];
            for (nb, coupling) in [(v - 1, upper[v - 1] - lambda), (v + 1, upper[v] - lambda)] {
                if nb == 0 || nb == len - 1 {
                    a[r][n] -= coupling * prev[nb];
                } else {
                    a[r][nb - 1] = coupling;
                }
            }
        }
        for col in 0..n {
            for row in col + 1..n {
                let f = a[row][col] / a[col][col];
                for k in col..=n {
                    a[row][k] -= f * a[col][k];
                }
            }
        }
        let mut x = vec![0.0; n];
        for row in (0..n).rev() {
            let s: f64 = (row + 1..n).map(|k| a[row][k] * x[k]).sum();
            x[row] = (a[row][n] - s) / a[row][row];
        }
        let mut out = prev.to_vec();
        out[1..len - 1].copy_from_slice(&x);
        out
    }

    #[test]
    fn the_tridiagonal_solve_equals_gaussian_elimination() {
        for len in [3, 4, 9] {
            let r = walk(len as u64, 3 * len, 1);
            let diag: Vec<f64> = (0..len).map(|i| 1.0 + r[i].abs()).collect();
            let upper: Vec<f64> = (0..len - 1).map(|i| 0.3 * r[len + i].abs()).collect();
            let rhs: Vec<f64> = r[2 * len..3 * len].to_vec();
            let prev: Vec<f64> = (0..len).map(|i| i as f64).collect();
            for lambda in [0.0, 0.7] {
                let got = solve(&diag, &upper, &rhs, &prev, 1, 0.2, lambda);
                let want = dense_solve(&diag, &upper, &rhs, &prev, 0.2, lambda);
                for (g, w) in got.iter().zip(&want) {
                    assert!((g - w).abs() < 1e-12, "len {len}: {got:?} vs {want:?}");
                }
                assert_eq!((got[0], got[len - 1]), (prev[0], prev[len - 1]));
            }
        }
    }

    #[test]
    fn identical_straight_members_give_their_segment_evenly_spaced() {
        // One segment from (0, 0) to (2, 1), lingering at both ends (smoothstep timing),
        // three times; the curve starts bent off it.
        let segment: Vec<f64> = (0..=20)
            .flat_map(|i| {
                let t = i as f64 / 20.0;
                let s = t * t * (3.0 - 2.0 * t);
                [2.0 * s, s]
            })
            .collect();
        let members = [Series::new(&segment, 2); 3];
        let init: Vec<f64> = (0..11)
            .flat_map(|i| {
                let t = i as f64 / 10.0;
                [2.0 * t * t, t * t + 0.4 * (std::f64::consts::PI * t).sin()]
            })
            .collect();
        let r = curve(
            &members,
            None,
            Series::new(&init, 2),
            &cfg(),
            &CurveOptions {
                max_iter: 40,
                tol: 0.0,
                ..CurveOptions::default()
            },
            1,
        )
        .unwrap();
        for (j, p) in r.points.chunks_exact(2).enumerate() {
            let t = j as f64 / 10.0;
            assert!(
                (p[0] - 2.0 * t).abs() < 1e-6 && (p[1] - t).abs() < 1e-6,
                "point {j}: {p:?}, objective {:?}",
                r.objective
            );
        }
        assert!(r.objective.last().unwrap() < &(0.5 * r.objective[0]));
    }

    fn grasps() -> (Vec<Vec<f64>>, Vec<f64>) {
        // Noisy 3-D motions that linger at both ends (smoothstep timing).
        let members: Vec<Vec<f64>> = (0..7)
            .map(|k| {
                let n = 30 + 5 * k;
                let noise = walk(100 + k as u64, n, 3);
                (0..n)
                    .flat_map(|i| {
                        let t = i as f64 / (n - 1) as f64;
                        let s = t * t * (3.0 - 2.0 * t);
                        let bump = 0.3 * (std::f64::consts::PI * s).sin();
                        [s, bump + 0.01 * k as f64, 0.0]
                            .into_iter()
                            .zip(&noise[i * 3..i * 3 + 3])
                            .map(|(v, e)| v + 0.002 * e)
                            .collect::<Vec<_>>()
                    })
                    .collect()
            })
            .collect();
        // From the straight segment joining the first member's ends.
        let (a, b) = (&members[0][..3], &members[0][members[0].len() - 3..]);
        let init = (0..30)
            .flat_map(|j| {
                let t = j as f64 / 29.0;
                (0..3).map(move |c| a[c] + t * (b[c] - a[c]))
            })
            .collect();
        (members, init)
    }

    #[test]
    fn objective_is_the_mean_dtw_distance_of_the_points_and_the_best_is_returned() {
        let (data, init) = grasps();
        let members: Vec<Series<'_>> = data.iter().map(|m| Series::new(m, 3)).collect();
        let w: Vec<f64> = (0..members.len()).map(|k| 1.0 + k as f64).collect();
        let r = curve(
            &members,
            Some(&w),
            Series::new(&init, 3),
            &cfg(),
            &CurveOptions::default(),
            1,
        )
        .unwrap();
        let mean_distance = |points: &[f64]| {
            let p = Series::new(points, 3);
            members
                .iter()
                .zip(&w)
                .map(|(m, wk)| wk * dtw(p, *m, &cfg()).sqrt())
                .sum::<f64>()
                / w.iter().sum::<f64>()
        };
        let init_points = blend(&init, 3, &evenly_along(&init, 3, 30));
        assert!((r.objective[0] - mean_distance(&init_points)).abs() < 1e-12);
        let best = r.objective.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!((mean_distance(&r.points) - best).abs() < 1e-12);
        assert!(best < 0.8 * r.objective[0], "{:?}", r.objective);
        assert!(r.iterations >= 1 && r.paths.len() == members.len());
        // The points are the vertices' evenly spaced points, from the held ends.
        assert_eq!(
            r.points,
            blend(&r.vertices, 3, &evenly_along(&r.vertices, 3, 30))
        );
        assert_eq!(r.vertices[..3], init[..3]);
        assert_eq!(r.vertices[87..], init[87..]);
    }

    #[test]
    fn the_path_stays_within_the_members_mean_length_and_threads_change_nothing() {
        let (data, init) = grasps();
        let members: Vec<Series<'_>> = data.iter().map(|m| Series::new(m, 3)).collect();
        let opts = CurveOptions {
            max_iter: 10,
            tol: 0.0,
            ..CurveOptions::default()
        };
        let one = curve(&members, None, Series::new(&init, 3), &cfg(), &opts, 1).unwrap();
        let two = curve(&members, None, Series::new(&init, 3), &cfg(), &opts, 2).unwrap();
        assert_eq!(one, two);
        assert!(one.iterations >= 1 && one.vertices != init);
        let budget = data.iter().map(|m| path_length(m, 3)).sum::<f64>() / data.len() as f64;
        assert!(path_length(&one.vertices, 3) <= budget, "{budget}");
    }

    #[test]
    fn bad_input_is_named() {
        let (data, init) = grasps();
        let members: Vec<Series<'_>> = data.iter().map(|m| Series::new(m, 3)).collect();
        let fails = |init: &[f64], opts: &CurveOptions, what: &str| {
            let e = curve(&members, None, Series::new(init, 3), &cfg(), opts, 1).unwrap_err();
            assert!(e.to_string().contains(what), "{e}");
        };
        fails(&init[..3], &CurveOptions::default(), "at least 2 vertices");
        for step in [0.0, -1.0, f64::NAN] {
            fails(
                &init,
                &CurveOptions {
                    step,
                    ..CurveOptions::default()
                },
                "step must be",
            );
        }
        fails(
            &init,
            &CurveOptions {
                tol: -1.0,
                ..CurveOptions::default()
            },
            "tol must be",
        );
    }
}
