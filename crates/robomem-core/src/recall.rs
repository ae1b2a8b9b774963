//! Recall's two kernels: ranking the stored motions of a key for a new move, and
//! blending a motion onto a new start and goal.
//!
//! Both compute exactly what robomem's numpy definitions compute (`MotionKB.query`'s
//! ranking and `robomem.recall.adapt`'s blend; see `python/robomem/recall.py`), in the
//! same order of operations, so their results are equal to the last bit: a service
//! answering recall calls them to take the per-call cost from tens of numpy calls to
//! one pass over the data.

use std::cmp::Ordering;

/// The motions of one key, sorted by Δ (the start-to-end distance) then id.
#[derive(Debug, Clone, Copy)]
pub struct KeyIndex<'a> {
    /// Δ of each motion, ascending.
    pub delta: &'a [f64],
    /// Ids, in the same order.
    pub ids: &'a [i64],
    /// Start x, y, z and end x, y, z: six rows of `delta.len()` values.
    pub points: [&'a [f64]; 6],
}

/// One ranked candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ranked {
    pub id: i64,
    /// `start_distance + end_distance`: lower is better.
    pub score: f64,
    /// The stored motion's Δ.
    pub delta: f64,
    /// `|Δ − Δ'|`.
    pub delta_difference: f64,
    pub start_distance: f64,
    pub end_distance: f64,
}

fn norm3(x: f64, y: f64, z: f64) -> f64 {
    ((x * x + y * y) + z * z).sqrt()
}

fn order(a: &Ranked, b: &Ranked) -> Ordering {
    a.score
        .total_cmp(&b.score)
        .then(a.delta_difference.total_cmp(&b.delta_difference))
        .then(a.id.cmp(&b.id))
}

/// The at most `limit` motions of `index` with `|Δ − given| ≤ eps`, best first: by
/// score, then `|Δ − Δ'|`, then id.
///
/// The window is found by bisection a little wider than `eps` (by
/// `1e-9 · (1 + given + eps)`), then the exact test is applied to each motion in it.
pub fn rank(
    index: &KeyIndex<'_>,
    start: [f64; 3],
    goal: [f64; 3],
    given: f64,
    eps: f64,
    limit: usize,
) -> Vec<Ranked> {
    let delta = index.delta;
    let margin = 1e-9 * (1.0 + given + eps);
    let (low, high) = (given - eps - margin, given + eps + margin);
    let lo = delta.partition_point(|&d| d < low);
    let hi = delta.partition_point(|&d| d <= high);
    let mut found = Vec::with_capacity(hi.saturating_sub(lo));
    let [sx, sy, sz, gx, gy, gz] = index.points;
    for i in lo..hi {
        let dd = (given - delta[i]).abs();
        if dd > eps || dd.is_nan() {
            continue;
        }
        let sd = norm3(sx[i] - start[0], sy[i] - start[1], sz[i] - start[2]);
        let ed = norm3(gx[i] - goal[0], gy[i] - goal[1], gz[i] - goal[2]);
        found.push(Ranked {
            id: index.ids[i],
            score: sd + ed,
            delta: delta[i],
            delta_difference: dd,
            start_distance: sd,
            end_distance: ed,
        });
    }
    if limit == 0 {
        found.clear();
    } else if found.len() > limit {
        found.select_nth_unstable_by(limit - 1, order);
        found.truncate(limit);
    }
    found.sort_unstable_by(order);
    found
}

/// The fraction of the path's length covered at each point (`robomem.preprocess.progress`):
/// `L_i / L`, the last exactly 1; a path of zero length gives `i · (1 / (n − 1))`, a
/// single point `[0]`. `points` holds `n` rows of 3.
pub fn progress(points: &[f64]) -> Vec<f64> {
    let n = points.len() / 3;
    if n <= 1 {
        return vec![0.0; n];
    }
    let mut out = Vec::with_capacity(n);
    let mut total = 0.0;
    out.push(0.0);
    for i in 1..n {
        let (a, b) = (&points[3 * (i - 1)..3 * i], &points[3 * i..3 * i + 3]);
        total += norm3(b[0] - a[0], b[1] - a[1], b[2] - a[2]);
        out.push(total);
    }
    if total > 0.0 {
        for v in &mut out {
            *v /= total;
        }
    } else {
        let step = 1.0 / (n - 1) as f64;
        for (i, v) in out.iter_mut().enumerate() {
            *v = i as f64 * step;
        }
    }
    out[n - 1] = 1.0;
    out
}

/// The blend of `adapt` (`python/robomem/recall.py`): every point of `points` (`n` rows
/// of 3, already rotated when rotating) moved by `p_i · (goal − last) + (1 − p_i) ·
/// (start − first)`, the first and last set to `start` and `goal`; and the farthest
/// any point ended from the same point of `original` (the motion as stored).
///
/// # Panics
/// When `points` is empty or `original` is of another length.
pub fn blend(points: &[f64], original: &[f64], start: [f64; 3], goal: [f64; 3]) -> (Vec<f64>, f64) {
    let n = points.len() / 3;
    assert!(n > 0 && points.len() == 3 * n, "blend needs n rows of 3");
    assert_eq!(
        original.len(),
        points.len(),
        "blend: original of another length"
    );
    let frac = progress(points);
    let t_start = [
        start[0] - original[0],
        start[1] - original[1],
        start[2] - original[2],
    ];
    let last = &points[3 * (n - 1)..];
    let t_end = [goal[0] - last[0], goal[1] - last[1], goal[2] - last[2]];
    let mut out = Vec::with_capacity(points.len());
    for (i, &f) in frac.iter().enumerate() {
        for k in 0..3 {
            out.push(points[3 * i + k] + f * t_end[k] + (1.0 - f) * t_start[k]);
        }
    }
    out[..3].copy_from_slice(&start);
    if n > 1 {
        out[3 * (n - 1)..].copy_from_slice(&goal);
    }
    let mut max_shift = f64::NEG_INFINITY;
    for i in 0..n {
        let (a, o) = (&out[3 * i..3 * i + 3], &original[3 * i..3 * i + 3]);
        max_shift = max_shift.max(norm3(a[0] - o[0], a[1] - o[1], a[2] - o[2]));
    }
    (out, max_shift)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_by_hand() {
        // 1 then 3 metres: a quarter of the way at the middle point
        assert_eq!(
            progress(&[0., 0., 0., 1., 0., 0., 1., 3., 0.]),
            vec![0.0, 0.25, 1.0]
        );
        assert_eq!(
            progress(&[2., 2., 2., 2., 2., 2., 2., 2., 2.]),
            vec![0.0, 0.5, 1.0]
        );
        assert_eq!(progress(&[5., 5., 5.]), vec![0.0]);
    }

    #[test]
    fn blend_moves_only_the_end() {
        // the end moves by (0, 1, 0); the middle point, halfway along, half as far
        let p = [0., 0., 0., 1., 0., 0., 2., 0., 0.];
        let (out, shift) = blend(&p, &p, [0., 0., 0.], [2., 1., 0.]);
        assert_eq!(out, vec![0., 0., 0., 1., 0.5, 0., 2., 1., 0.]);
        assert_eq!(shift, 1.0);
    }

    #[test]
    fn rank_window_and_order() {
        // Δ 0.9, 1.0, 1.0, 1.2: a move of 1.0 ± 0.15 takes the first three; the two at
        // the same distance are ordered by id
        let delta = [0.9, 1.0, 1.0, 1.2];
        let ids = [7, 5, 3, 1];
        let zeros = [0.0; 4];
        let ends = [0.9, 1.0, 1.0, 1.2];
        let index = KeyIndex {
            delta: &delta,
            ids: &ids,
            points: [&zeros, &zeros, &zeros, &ends, &zeros, &zeros],
        };
        let got = rank(&index, [0.0; 3], [1.0, 0.0, 0.0], 1.0, 0.15, 5);
        let order: Vec<i64> = got.iter().map(|r| r.id).collect();
        assert_eq!(order, vec![3, 5, 7]);
        assert!((got[2].score - 0.1).abs() < 1e-15);
        assert_eq!(
            rank(&index, [0.0; 3], [1.0, 0.0, 0.0], 1.0, 0.15, 1).len(),
            1
        );
        assert!(rank(&index, [0.0; 3], [1.0, 0.0, 0.0], 3.0, 0.15, 5).is_empty());
    }
}
