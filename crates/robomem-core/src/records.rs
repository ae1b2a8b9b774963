//! Transforms as read from a source, column by column and in stream order, before they
//! enter a [`crate::tf::TransformBuffer`].
//!
//! Every row is validated on the way in: frame names are non-empty (a leading `/` is
//! dropped, as tf2 does), a frame is not its own parent, all seven numbers are finite and
//! the quaternion's norm is within [`QUAT_NORM_TOLERANCE`] of 1 (it is then normalised).

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use crate::error::{handle, Error, OnError, Origin, Result, SkipReport};

/// How far from 1 a quaternion's norm may be before the record is rejected.
pub const QUAT_NORM_TOLERANCE: f64 = 1e-3;

/// FNV-1a: frame names are short and trusted enough that SipHash's flooding resistance
/// is not worth its cost, paid twice per transform when names are interned.
#[derive(Clone, Copy)]
pub struct FnvHasher(u64);

impl Default for FnvHasher {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Hasher for FnvHasher {
    fn write(&mut self, bytes: &[u8]) {
        let mut h = self.0;
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        self.0 = h;
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

/// A map from frame name to id, hashed with [`FnvHasher`].
pub type NameIndex = HashMap<String, u32, BuildHasherDefault<FnvHasher>>;

/// Frame names interned to dense ids `0, 1, …` in the order first seen; reads as the
/// slice of names, indexed by id.
#[derive(Debug, Clone, Default)]
pub struct FrameNames {
    names: Vec<String>,
    index: NameIndex,
}

impl FrameNames {
    /// The id of `name`, given a new one if it was not seen before.
    pub fn intern(&mut self, name: &str) -> u32 {
        if let Some(&id) = self.index.get(name) {
            return id;
        }
        let id = u32::try_from(self.names.len()).expect("fewer than 2^32 frames");
        self.names.push(name.to_owned());
        self.index.insert(name.to_owned(), id);
        id
    }

    /// The id of `name`, if it was seen.
    pub fn get(&self, name: &str) -> Option<u32> {
        self.index.get(name).copied()
    }
}

impl std::ops::Deref for FrameNames {
    type Target = [String];
    fn deref(&self) -> &[String] {
        &self.names
    }
}

/// Where each row came from.
#[derive(Debug, Clone)]
enum Locations {
    /// 1-based line numbers with the index of the transform in the line's message.
    Lines(Vec<(u32, u32)>),
    /// Free-form labels such as `message 17 on /tf`.
    Labels(Vec<String>),
}

/// Columnar transform records from one source.
#[derive(Debug, Clone)]
pub struct TfRecords {
    source: String,
    names: FrameNames,
    /// Parent frame of each row, an index into [`TfRecords::names`].
    pub parent: Vec<u32>,
    /// Child frame of each row.
    pub child: Vec<u32>,
    /// Header stamp, integer nanoseconds.
    pub stamp: Vec<i64>,
    /// `[x, y, z, qx, qy, qz, qw]`, the quaternion normalised.
    pub value: Vec<[f64; 7]>,
    /// True for rows from `/tf_static`.
    pub is_static: Vec<bool>,
    locations: Locations,
    /// Rows skipped on the way in, by reason.
    pub skipped: SkipReport,
}

/// Drops leading slashes: tf2 treats `/base_link` and `base_link` as one frame.
pub fn canonical_frame(name: &str) -> &str {
    name.trim_start_matches('/')
}

impl TfRecords {
    fn with_locations(source: impl Into<String>, locations: Locations) -> Self {
        Self {
            source: source.into(),
            names: FrameNames::default(),
            parent: Vec::new(),
            child: Vec::new(),
            stamp: Vec::new(),
            value: Vec::new(),
            is_static: Vec::new(),
            locations,
            skipped: SkipReport::default(),
        }
    }

    /// Empty records whose rows are located by line number (text formats).
    pub fn by_line(source: impl Into<String>) -> Self {
        Self::with_locations(source, Locations::Lines(Vec::new()))
    }

    /// Empty records whose rows are located by a label (bags: `message 17 on /tf`).
    pub fn by_label(source: impl Into<String>) -> Self {
        Self::with_locations(source, Locations::Labels(Vec::new()))
    }

    /// The source name (a file path).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Frame names, indexed by the ids in `parent` and `child`.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.stamp.len()
    }

    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.stamp.is_empty()
    }

    /// The origin of row `i`.
    pub fn origin(&self, i: usize) -> Origin {
        let location = match &self.locations {
            Locations::Lines(v) => {
                let (line, k) = v[i];
                format!("line {line}, transform {k}")
            }
            Locations::Labels(v) => v[i].clone(),
        };
        Origin::new(self.source.clone(), location)
    }

    /// The origin of a line (for text formats), for errors before a row exists.
    pub fn line_origin(&self, line: u64) -> Origin {
        Origin::new(self.source.clone(), format!("line {line}"))
    }

    /// Validates a row; returns the reason and the error for a bad one.
    fn check(
        parent: &str,
        child: &str,
        value: &mut [f64; 7],
        origin: impl FnOnce() -> Origin,
    ) -> std::result::Result<(), (&'static str, Error)> {
        let record = |reason: &'static str, message: String| {
            (
                reason,
                Error::Record {
                    origin: origin(),
                    message,
                },
            )
        };
        if parent.is_empty() || child.is_empty() {
            return Err(record(
                "empty frame name",
                format!(
                    "expected non-empty frame names, got parent '{parent}' and child '{child}'"
                ),
            ));
        }
        if parent == child {
            return Err(record(
                "frame is its own parent",
                format!("frame '{child}' is given as its own parent"),
            ));
        }
        if let Some(k) = value.iter().position(|v| !v.is_finite()) {
            let field = ["x", "y", "z", "qx", "qy", "qz", "qw"][k];
            return Err(record(
                "non-finite value",
                format!(
                    "transform {parent} → {child}: {field} is {}, expected a finite number",
                    value[k]
                ),
            ));
        }
        let n =
            (value[3] * value[3] + value[4] * value[4] + value[5] * value[5] + value[6] * value[6])
                .sqrt();
        if (n - 1.0).abs() > QUAT_NORM_TOLERANCE {
            return Err(record(
                "quaternion not of unit norm",
                format!(
                    "transform {parent} → {child}: rotation quaternion has norm {n:.6}, expected 1 (± {QUAT_NORM_TOLERANCE})"
                ),
            ));
        }
        for v in &mut value[3..] {
            *v /= n;
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn push_checked(
        &mut self,
        parent: &str,
        child: &str,
        stamp: i64,
        mut value: [f64; 7],
        is_static: bool,
        on_error: OnError,
        origin: impl FnOnce(&str) -> Origin,
    ) -> Result<bool> {
        let parent = canonical_frame(parent);
        let child = canonical_frame(child);
        let source = &self.source;
        if let Err((reason, err)) = Self::check(parent, child, &mut value, || origin(source)) {
            handle(on_error, &mut self.skipped, reason, err)?;
            return Ok(false);
        }
        let p = self.names.intern(parent);
        let c = self.names.intern(child);
        self.parent.push(p);
        self.child.push(c);
        self.stamp.push(stamp);
        self.value.push(value);
        self.is_static.push(is_static);
        Ok(true)
    }

    /// Appends a row read from `line` (1-based), transform `k` of that line's message.
    #[allow(clippy::too_many_arguments)]
    pub fn push_line(
        &mut self,
        line: u32,
        k: u32,
        parent: &str,
        child: &str,
        stamp: i64,
        value: [f64; 7],
        is_static: bool,
        on_error: OnError,
    ) -> Result<()> {
        // The origin is built only for a bad row: cloning the source name per row would
        // be an allocation per transform.
        let origin = |source: &str| Origin::new(source, format!("line {line}, transform {k}"));
        if self.push_checked(parent, child, stamp, value, is_static, on_error, origin)? {
            if let Locations::Lines(v) = &mut self.locations {
                v.push((line, k));
            }
        }
        Ok(())
    }

    /// Appends a row located by `label`.
    #[allow(clippy::too_many_arguments)]
    pub fn push_labelled(
        &mut self,
        label: &str,
        parent: &str,
        child: &str,
        stamp: i64,
        value: [f64; 7],
        is_static: bool,
        on_error: OnError,
    ) -> Result<()> {
        let origin = |source: &str| Origin::new(source, label);
        if self.push_checked(parent, child, stamp, value, is_static, on_error, origin)? {
            match &mut self.locations {
                Locations::Labels(v) => v.push(label.to_owned()),
                Locations::Lines(v) => v.push((0, 0)),
            }
        }
        Ok(())
    }

    /// Releases spare capacity once reading is done.
    pub fn shrink_to_fit(&mut self) {
        self.parent.shrink_to_fit();
        self.child.shrink_to_fit();
        self.stamp.shrink_to_fit();
        self.value.shrink_to_fit();
        self.is_static.shrink_to_fit();
        match &mut self.locations {
            Locations::Lines(v) => v.shrink_to_fit(),
            Locations::Labels(v) => v.shrink_to_fit(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ID: [f64; 7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];

    #[test]
    fn leading_slashes_name_the_same_frame() {
        let mut r = TfRecords::by_line("t");
        r.push_line(1, 0, "/odom", "/base", 0, ID, false, OnError::Raise)
            .unwrap();
        r.push_line(2, 0, "odom", "base", 1, ID, false, OnError::Raise)
            .unwrap();
        assert_eq!(r.names(), ["odom", "base"]);
        assert_eq!(r.parent, [0, 0]);
    }

    #[test]
    fn bad_rows_raise_or_are_counted() {
        let mut nan = ID;
        nan[1] = f64::NAN;
        let mut r = TfRecords::by_line("f.json");
        let err = r
            .push_line(7, 2, "a", "b", 0, nan, false, OnError::Raise)
            .unwrap_err();
        assert!(
            err.to_string().contains("f.json, line 7, transform 2"),
            "{err}"
        );
        assert!(err.to_string().contains("y is NaN"), "{err}");
        r.push_line(7, 2, "a", "b", 0, nan, false, OnError::Skip)
            .unwrap();
        let mut long = ID;
        long[6] = 2.0;
        r.push_line(9, 0, "a", "b", 0, long, false, OnError::Skip)
            .unwrap();
        r.push_line(9, 1, "a", "a", 0, ID, false, OnError::Skip)
            .unwrap();
        assert!(r.is_empty());
        assert_eq!(r.skipped.total(), 3);
        let reasons: Vec<_> = r.skipped.entries().map(|e| e.0).collect();
        assert_eq!(
            reasons,
            [
                "frame is its own parent",
                "non-finite value",
                "quaternion not of unit norm"
            ]
        );
    }

    #[test]
    fn nearly_unit_quaternions_are_normalised() {
        let mut r = TfRecords::by_label("bag");
        let mut q = ID;
        q[6] = 1.0005;
        r.push_labelled("message 0", "a", "b", 0, q, false, OnError::Raise)
            .unwrap();
        assert_eq!(r.value[0][6], 1.0);
        assert_eq!(r.origin(0).to_string(), "bag, message 0");
    }
}
