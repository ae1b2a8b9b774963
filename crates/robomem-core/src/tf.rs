//! A time-indexed transform tree, as tf2 keeps one, done with full SE(3) algebra.
//!
//! Each frame has at most one parent. The edge `parent → child` holds either one static
//! transform, valid at all times, or a time series of transforms (`child2parent` at
//! integer-nanosecond stamps, strictly increasing). The pose of frame F in frame R at time
//! t is found through their nearest common ancestor A:
//!
//! `F2R(t) = A2R(t)⁻¹ ∘ F2A(t)`, with `F2A = e_k ∘ … ∘ e_1` the edges from F up to A.
//!
//! An edge is evaluated at t by linear interpolation of the translation and slerp of the
//! rotation between the bracketing stamps. A time before an edge's first stamp, or after
//! its last by more than the `hold` the caller allows, is an extrapolation error; the
//! buffer never extrapolates silently and never returns an identity for a missing edge.

use crate::error::{handle, Error, OnError, Origin, Result, SkipReport};
use crate::records::{canonical_frame, FrameNames, TfRecords};
use crate::se3::Transform;

/// Seconds for messages, from integer nanoseconds.
pub fn secs(ns: i64) -> f64 {
    let s = ns.div_euclid(1_000_000_000);
    let frac = ns.rem_euclid(1_000_000_000);
    s as f64 + frac as f64 * 1e-9
}

/// Integer nanoseconds from float seconds, exact for the whole seconds and as exact as
/// the float allows for the fraction.
pub fn nanos(t: f64) -> Result<i64> {
    if !t.is_finite() || t.abs() > 9.2e9 {
        return Err(Error::InvalidArgument(format!(
            "time must be finite seconds within ±9.2e9, got {t}"
        )));
    }
    let whole = t.floor();
    Ok(whole as i64 * 1_000_000_000 + ((t - whole) * 1e9).round() as i64)
}

#[derive(Debug, Clone)]
struct Edge {
    parent: u32,
    is_static: bool,
    stamps: Vec<i64>,
    values: Vec<[f64; 7]>,
    /// Where the last value came from, for time-order errors.
    last_origin: LastOrigin,
}

/// Where an edge's last value came from. While records are being added it is only their
/// row index: building an [`Origin`] (two strings) for every transform would cost more
/// than storing it.
#[derive(Debug, Clone)]
enum LastOrigin {
    /// Row of the records now being added.
    Row(usize),
    /// From an earlier `extend`.
    Stored(Origin),
}

impl LastOrigin {
    fn resolve(&self, records: &TfRecords) -> Origin {
        match self {
            Self::Row(i) => records.origin(*i),
            Self::Stored(o) => o.clone(),
        }
    }
}

/// The chain between two frames, resolved once and evaluated at many times.
#[derive(Debug, Clone)]
pub struct Chain {
    frame: u32,
    reference: u32,
    /// Child ids whose edges lead from the frame up to the common ancestor.
    up_from_frame: Vec<u32>,
    /// Child ids whose edges lead from the reference up to the common ancestor.
    up_from_reference: Vec<u32>,
}

impl Chain {
    /// The edges `(parent, child)` of the chain, from the frame's side first.
    pub fn edges<'a>(&'a self, buffer: &'a TransformBuffer) -> Vec<(&'a str, &'a str)> {
        self.up_from_frame
            .iter()
            .chain(self.up_from_reference.iter())
            .map(|&c| {
                let e = buffer.edges[c as usize]
                    .as_ref()
                    .expect("chain edges exist");
                (
                    buffer.names[e.parent as usize].as_str(),
                    buffer.names[c as usize].as_str(),
                )
            })
            .collect()
    }
}

/// The transform tree over time.
#[derive(Debug, Clone, Default)]
pub struct TransformBuffer {
    names: FrameNames,
    /// `edges[child]`: the edge to the child's parent, if it has one.
    edges: Vec<Option<Edge>>,
    n_transforms: usize,
}

impl TransformBuffer {
    /// An empty buffer.
    pub fn new() -> Self {
        Self::default()
    }

    fn intern(&mut self, name: &str) -> u32 {
        let id = self.names.intern(name);
        if id as usize == self.edges.len() {
            self.edges.push(None);
        }
        id
    }

    /// Number of stored transforms (a static edge counts once).
    pub fn len(&self) -> usize {
        self.n_transforms
    }

    /// True when nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.n_transforms == 0
    }

    /// Frame names in the order first seen.
    pub fn frames(&self) -> &[String] {
        &self.names
    }

    fn id(&self, frame: &str) -> Result<u32> {
        let name = canonical_frame(frame);
        self.names.get(name).ok_or_else(|| {
            let mut known: Vec<&str> = self.names.iter().map(String::as_str).collect();
            known.sort_unstable();
            let shown = if known.len() > 12 {
                format!("{}, … ({} in all)", known[..12].join(", "), known.len())
            } else {
                known.join(", ")
            };
            Error::UnknownFrame {
                frame: name.to_owned(),
                message: format!(
                    "unknown frame '{name}': the transform tree has no such frame (it has: {shown})"
                ),
            }
        })
    }

    /// The parent of `frame`, or `None` for a root.
    pub fn parent(&self, frame: &str) -> Result<Option<&str>> {
        let id = self.id(frame)?;
        Ok(self.edges[id as usize]
            .as_ref()
            .map(|e| self.names[e.parent as usize].as_str()))
    }

    /// True when the edge from `frame` to its parent is static.
    pub fn is_static(&self, frame: &str) -> Result<bool> {
        let id = self.id(frame)?;
        Ok(self.edges[id as usize]
            .as_ref()
            .is_some_and(|e| e.is_static))
    }

    /// The earliest and latest stamp of any non-static edge, in nanoseconds.
    pub fn time_range(&self) -> Option<(i64, i64)> {
        self.edges
            .iter()
            .flatten()
            .filter(|e| !e.is_static)
            .filter_map(|e| Some((*e.stamps.first()?, *e.stamps.last()?)))
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
    }

    /// Heap bytes held by the stored transforms and frame names.
    pub fn memory_bytes(&self) -> usize {
        let edges: usize = self
            .edges
            .iter()
            .flatten()
            .map(|e| {
                e.stamps.capacity() * std::mem::size_of::<i64>()
                    + e.values.capacity() * std::mem::size_of::<[f64; 7]>()
                    + match &e.last_origin {
                        LastOrigin::Stored(o) => o.source.capacity() + o.location.capacity(),
                        LastOrigin::Row(_) => 0,
                    }
            })
            .sum();
        let names: usize = self.names.iter().map(|n| 2 * n.capacity() + 40).sum();
        edges + names + self.edges.capacity() * std::mem::size_of::<Option<Edge>>()
    }

    /// Adds records in their stream order. Per edge, stamps must strictly increase;
    /// a frame keeps one parent; an edge is static or dynamic, not both. Returns what
    /// was skipped (with `OnError::Skip`), including the records' own skips.
    pub fn extend(&mut self, records: &TfRecords, on_error: OnError) -> Result<SkipReport> {
        let mut skipped = records.skipped.clone();
        let map: Vec<u32> = records.names().iter().map(|n| self.intern(n)).collect();
        // Reserve each edge's rows up front: growing by doubling would copy the series
        // and leave up to half of it as spare capacity (or a shrinking copy) at the end.
        let mut incoming = vec![0usize; self.edges.len()];
        for (&c, &st) in records.child.iter().zip(&records.is_static) {
            if !st {
                incoming[map[c as usize] as usize] += 1;
            }
        }
        for (e, &n) in self.edges.iter_mut().zip(&incoming) {
            if let Some(e) = e {
                e.stamps.reserve_exact(n);
                e.values.reserve_exact(n);
            }
        }
        let result = self.insert_all(records, &map, &incoming, on_error, &mut skipped);
        // Even after an error, the edges touched must not keep row indices of `records`.
        for e in self.edges.iter_mut().flatten() {
            if let LastOrigin::Row(i) = e.last_origin {
                e.last_origin = LastOrigin::Stored(records.origin(i));
            }
            e.stamps.shrink_to_fit();
            e.values.shrink_to_fit();
        }
        result?;
        Ok(skipped)
    }

    fn insert_all(
        &mut self,
        records: &TfRecords,
        map: &[u32],
        incoming: &[usize],
        on_error: OnError,
        skipped: &mut SkipReport,
    ) -> Result<()> {
        for i in 0..records.len() {
            let parent = map[records.parent[i] as usize];
            let child = map[records.child[i] as usize];
            let result = self.insert(
                parent,
                child,
                records.stamp[i],
                records.value[i],
                records.is_static[i],
                records,
                i,
                incoming[child as usize],
            );
            if let Err((reason, err)) = result {
                handle(on_error, skipped, reason, err)?;
            }
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn insert(
        &mut self,
        parent: u32,
        child: u32,
        stamp: i64,
        value: [f64; 7],
        is_static: bool,
        records: &TfRecords,
        row: usize,
        expected_rows: usize,
    ) -> std::result::Result<(), (&'static str, Error)> {
        let origin = || records.origin(row);
        let names = &self.names;
        let slot = &mut self.edges[child as usize];
        let Some(edge) = slot else {
            let mut stamps = Vec::with_capacity(expected_rows.max(1));
            let mut values = Vec::with_capacity(expected_rows.max(1));
            stamps.push(stamp);
            values.push(value);
            *slot = Some(Edge {
                parent,
                is_static,
                stamps,
                values,
                last_origin: LastOrigin::Row(row),
            });
            self.n_transforms += 1;
            return Ok(());
        };
        let record = |reason, message| {
            Err((
                reason,
                Error::Record {
                    origin: origin(),
                    message,
                },
            ))
        };
        if edge.parent != parent {
            return record(
                "conflicting parent",
                format!(
                    "frame '{}' is given parent '{}', but earlier (at {}) its parent was '{}'; a frame has one parent",
                    names[child as usize],
                    names[parent as usize],
                    edge.last_origin.resolve(records),
                    names[edge.parent as usize]
                ),
            );
        }
        if edge.is_static != is_static {
            let (now, before) = if is_static {
                ("static", "dynamic")
            } else {
                ("dynamic", "static")
            };
            return record(
                "edge both static and dynamic",
                format!(
                    "edge {} → {} arrives as {now} here but was {before} earlier (at {})",
                    names[parent as usize],
                    names[child as usize],
                    edge.last_origin.resolve(records)
                ),
            );
        }
        if is_static {
            // A republished static transform replaces the old one, as tf2 does.
            edge.stamps[0] = stamp;
            edge.values[0] = value;
            edge.last_origin = LastOrigin::Row(row);
            return Ok(());
        }
        let last = *edge.stamps.last().expect("an edge has a stamp");
        if stamp <= last {
            let (reason, what) = if stamp == last {
                ("duplicate stamp", "repeats")
            } else {
                ("out-of-order stamp", "is earlier than")
            };
            return Err((
                reason,
                Error::TimeOrder {
                    origin: origin(),
                    message: format!(
                        "time runs backwards on edge {} → {}: stamp {:.9} {what} the previous stamp {:.9} (at {})",
                        names[parent as usize],
                        names[child as usize],
                        secs(stamp),
                        secs(last),
                        edge.last_origin.resolve(records)
                    ),
                },
            ));
        }
        edge.stamps.push(stamp);
        edge.values.push(value);
        edge.last_origin = LastOrigin::Row(row);
        self.n_transforms += 1;
        Ok(())
    }

    /// Frames from `id` up to its root, inclusive; a cycle is an error.
    fn ancestry(&self, id: u32) -> Result<Vec<u32>> {
        let mut path = vec![id];
        let mut current = id;
        while let Some(edge) = &self.edges[current as usize] {
            current = edge.parent;
            if let Some(pos) = path.iter().position(|&p| p == current) {
                let mut cycle: Vec<&str> = path[pos..]
                    .iter()
                    .map(|&p| self.names[p as usize].as_str())
                    .collect();
                cycle.push(&self.names[current as usize]);
                return Err(Error::Cycle {
                    message: format!(
                        "the transform tree has a cycle: {} (each frame is the child of the next); starting from frame '{}'",
                        cycle.join(" → "),
                        self.names[id as usize]
                    ),
                });
            }
            path.push(current);
        }
        Ok(path)
    }

    /// Resolves the chain that expresses `frame` in `reference`.
    pub fn chain(&self, frame: &str, reference: &str) -> Result<Chain> {
        let f = self.id(frame)?;
        let r = self.id(reference)?;
        let up_f = self.ancestry(f)?;
        let up_r = self.ancestry(r)?;
        let Some((i, j)) = up_f
            .iter()
            .enumerate()
            .find_map(|(i, a)| up_r.iter().position(|b| b == a).map(|j| (i, j)))
        else {
            return Err(Error::NotConnected {
                message: format!(
                    "frames '{}' and '{}' are not connected: '{}' is in the tree rooted at '{}', '{}' in the tree rooted at '{}'",
                    self.names[f as usize],
                    self.names[r as usize],
                    self.names[f as usize],
                    self.names[*up_f.last().expect("non-empty") as usize],
                    self.names[r as usize],
                    self.names[*up_r.last().expect("non-empty") as usize]
                ),
            });
        };
        Ok(Chain {
            frame: f,
            reference: r,
            up_from_frame: up_f[..i].to_vec(),
            up_from_reference: up_r[..j].to_vec(),
        })
    }

    fn edge_at(&self, child: u32, t: i64, hold: i64, chain: &Chain) -> Result<Transform> {
        let e = self.edges[child as usize]
            .as_ref()
            .expect("chain edges exist");
        if e.is_static {
            return Ok(Transform::from_array(&e.values[0]));
        }
        let first = e.stamps[0];
        let last = *e.stamps.last().expect("an edge has a stamp");
        if t < first || t > last.saturating_add(hold) {
            let (dir, by) = if t < first {
                ("into the past", first - t)
            } else {
                ("into the future", t - last)
            };
            return Err(Error::Extrapolation {
                message: format!(
                    "cannot look up '{}' in '{}' at t = {:.6}: edge {} → {} has transforms from {:.6} to {:.6} only (extrapolation {dir} by {:.6} s{})",
                    self.names[chain.frame as usize],
                    self.names[chain.reference as usize],
                    secs(t),
                    self.names[e.parent as usize],
                    self.names[child as usize],
                    secs(first),
                    secs(last),
                    secs(by),
                    if hold > 0 && t > last {
                        format!(", more than the {:.6} s hold allowed", secs(hold))
                    } else {
                        String::new()
                    }
                ),
            });
        }
        let i = e.stamps.partition_point(|&s| s < t);
        if i == e.stamps.len() {
            return Ok(Transform::from_array(&e.values[i - 1]));
        }
        if e.stamps[i] == t || i == 0 {
            return Ok(Transform::from_array(&e.values[i]));
        }
        let (s0, s1) = (e.stamps[i - 1], e.stamps[i]);
        let alpha = (t - s0) as f64 / (s1 - s0) as f64;
        Ok(Transform::interpolate(
            &Transform::from_array(&e.values[i - 1]),
            &Transform::from_array(&e.values[i]),
            alpha,
        ))
    }

    /// The pose of the chain's frame in its reference at `t` (`frame2reference`).
    /// `hold` lets a lookup use an edge's last transform up to that many nanoseconds
    /// after its last stamp.
    pub fn lookup_chain(&self, chain: &Chain, t: i64, hold: i64) -> Result<Transform> {
        let mut frame2ancestor = Transform::IDENTITY;
        for &c in &chain.up_from_frame {
            frame2ancestor = self.edge_at(c, t, hold, chain)?.compose(&frame2ancestor);
        }
        let mut reference2ancestor = Transform::IDENTITY;
        for &c in &chain.up_from_reference {
            reference2ancestor = self
                .edge_at(c, t, hold, chain)?
                .compose(&reference2ancestor);
        }
        Ok(reference2ancestor.inverse().compose(&frame2ancestor))
    }

    /// The pose of `frame` in `reference` at `t` nanoseconds.
    pub fn lookup(&self, frame: &str, reference: &str, t: i64, hold: i64) -> Result<Transform> {
        let chain = self.chain(frame, reference)?;
        self.lookup_chain(&chain, t, hold)
    }

    /// The stamps in `[start, end]` at which any non-static edge of the chain changed,
    /// sorted and without repeats.
    pub fn chain_stamps(&self, chain: &Chain, start: i64, end: i64) -> Vec<i64> {
        let mut out = Vec::new();
        for &c in chain.up_from_frame.iter().chain(&chain.up_from_reference) {
            let e = self.edges[c as usize].as_ref().expect("chain edges exist");
            if e.is_static {
                continue;
            }
            let lo = e.stamps.partition_point(|&s| s < start);
            let hi = e.stamps.partition_point(|&s| s <= end);
            out.extend_from_slice(&e.stamps[lo..hi]);
        }
        out.sort_unstable();
        out.dedup();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::se3::normalize;

    fn about_z(angle: f64) -> [f64; 4] {
        [0.0, 0.0, (angle / 2.0).sin(), (angle / 2.0).cos()]
    }

    fn tf(t: [f64; 3], q: [f64; 4]) -> [f64; 7] {
        [t[0], t[1], t[2], q[0], q[1], q[2], q[3]]
    }

    fn buffer(rows: &[(&str, &str, i64, [f64; 7], bool)]) -> TransformBuffer {
        let mut r = TfRecords::by_line("test");
        for (k, (p, c, s, v, st)) in rows.iter().enumerate() {
            r.push_line(k as u32 + 1, 0, p, c, *s, *v, *st, OnError::Raise)
                .unwrap();
        }
        let mut b = TransformBuffer::new();
        b.extend(&r, OnError::Raise).unwrap();
        b
    }

    fn close(a: &[f64], b: &[f64]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn composes_rotations_not_just_translations() {
        // The seed summed translations and applied only the parent's rotation; with
        // two 90° turns the grandchild's offset must be turned twice.
        let q = about_z(std::f64::consts::FRAC_PI_2);
        let b = buffer(&[
            ("world", "a", 0, tf([1.0, 0.0, 0.0], q), true),
            ("a", "b", 0, tf([1.0, 0.0, 0.0], q), true),
            ("b", "c", 0, tf([1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]), true),
        ]);
        let p = b.lookup("c", "world", 0, 0).unwrap();
        assert!(close(&p.t, &[0.0, 1.0, 0.0]), "{:?}", p.t);
        // and through a common ancestor: c seen from a
        let p = b.lookup("c", "a", 0, 0).unwrap();
        assert!(close(&p.t, &[1.0, 1.0, 0.0]), "{:?}", p.t);
        // the inverse direction
        let p = b.lookup("world", "c", 0, 0).unwrap();
        let back = b.lookup("c", "world", 0, 0).unwrap().inverse();
        assert!(close(&p.to_array(), &back.to_array()));
    }

    #[test]
    fn interpolates_between_stamps() {
        let b = buffer(&[
            ("w", "x", 0, tf([0.0, 0.0, 0.0], about_z(0.0)), false),
            ("w", "x", 10, tf([2.0, 4.0, 0.0], about_z(1.0)), false),
        ]);
        let p = b.lookup("x", "w", 5, 0).unwrap();
        assert!(close(&p.t, &[1.0, 2.0, 0.0]));
        assert!(close(&p.q, &about_z(0.5)));
    }

    #[test]
    fn refuses_to_extrapolate_unless_holding() {
        let b = buffer(&[
            ("w", "x", 1_000_000_000, tf([0.0; 3], about_z(0.0)), false),
            (
                "w",
                "x",
                2_000_000_000,
                tf([1.0, 0.0, 0.0], about_z(0.0)),
                false,
            ),
        ]);
        let e = b.lookup("x", "w", 500_000_000, 0).unwrap_err();
        assert!(matches!(e, Error::Extrapolation { .. }));
        assert!(e.to_string().contains("into the past by 0.5"), "{e}");
        let e = b.lookup("x", "w", 2_000_000_001, 0).unwrap_err();
        assert!(e.to_string().contains("into the future"), "{e}");
        let held = b.lookup("x", "w", 2_500_000_000, 1_000_000_000).unwrap();
        assert!(close(&held.t, &[1.0, 0.0, 0.0]));
    }

    #[test]
    fn errors_name_the_frames() {
        let b = buffer(&[
            ("w", "x", 0, tf([0.0; 3], about_z(0.0)), true),
            ("v", "y", 0, tf([0.0; 3], about_z(0.0)), true),
        ]);
        let e = b.lookup("x", "y", 0, 0).unwrap_err();
        assert!(matches!(e, Error::NotConnected { .. }));
        assert!(e.to_string().contains("rooted at 'w'"), "{e}");
        let e = b.lookup("nope", "w", 0, 0).unwrap_err();
        assert!(matches!(e, Error::UnknownFrame { .. }));
        assert!(e.to_string().contains("'nope'") && e.to_string().contains("v, w, x, y"));
    }

    #[test]
    fn detects_cycles() {
        let b = buffer(&[
            ("a", "b", 0, tf([0.0; 3], about_z(0.0)), true),
            ("b", "c", 0, tf([0.0; 3], about_z(0.0)), true),
            ("c", "a", 0, tf([0.0; 3], about_z(0.0)), true),
            ("c", "d", 0, tf([0.0; 3], about_z(0.0)), true),
        ]);
        let e = b.lookup("d", "a", 0, 0).unwrap_err();
        assert!(matches!(e, Error::Cycle { .. }));
        assert!(e.to_string().contains("c → b → a → c"), "{e}");
    }

    #[test]
    fn time_must_move_forward_per_edge() {
        let mut r = TfRecords::by_line("f");
        let v = tf([0.0; 3], about_z(0.0));
        r.push_line(1, 0, "w", "x", 10, v, false, OnError::Raise)
            .unwrap();
        r.push_line(2, 0, "w", "y", 5, v, false, OnError::Raise)
            .unwrap();
        r.push_line(3, 0, "w", "x", 10, v, false, OnError::Raise)
            .unwrap();
        r.push_line(4, 0, "w", "x", 9, v, false, OnError::Raise)
            .unwrap();
        let e = TransformBuffer::new()
            .extend(&r, OnError::Raise)
            .unwrap_err();
        assert!(matches!(e, Error::TimeOrder { .. }));
        assert!(e.to_string().contains("f, line 3"), "{e}");
        assert!(e.to_string().contains("(at f, line 1, transform 0)"), "{e}");
        let mut b = TransformBuffer::new();
        let skipped = b.extend(&r, OnError::Skip).unwrap();
        assert_eq!(skipped.total(), 2);
        assert_eq!(b.len(), 2);
    }

    #[test]
    fn chain_stamps_merge_both_sides() {
        let v = tf([0.0; 3], normalize(&[0.0, 0.0, 0.0, 1.0]));
        let b = buffer(&[
            ("w", "a", 1, v, false),
            ("w", "b", 2, v, false),
            ("w", "a", 3, v, false),
            ("w", "b", 3, v, false),
            ("w", "a", 9, v, false),
        ]);
        let c = b.chain("a", "b").unwrap();
        assert_eq!(b.chain_stamps(&c, 2, 8), vec![2, 3]);
        assert_eq!(c.edges(&b), vec![("w", "a"), ("w", "b")]);
    }

    #[test]
    fn nanos_round_trip() {
        assert_eq!(nanos(1396512489.25).unwrap(), 1_396_512_489_250_000_000);
        assert_eq!(nanos(-0.5).unwrap(), -500_000_000);
        assert!((secs(1_396_512_489_250_000_000) - 1396512489.25).abs() < 1e-6);
        assert!(nanos(f64::NAN).is_err());
    }
}
