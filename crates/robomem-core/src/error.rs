//! The one error type of the core. Each variant maps to exactly one Python exception
//! class in `robomem.errors` (see `crates/robomem-py/src/errors.rs`).

use thiserror::Error;

/// Where a piece of input came from: a source (file path) and a location in it.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Origin {
    /// The file, or another name for the source.
    pub source: String,
    /// A line (`"line 17"`), a message index (`"message 3 on /tf"`), or empty.
    pub location: String,
}

impl Origin {
    /// An origin at `location` in `source`.
    pub fn new(source: impl Into<String>, location: impl Into<String>) -> Self {
        Self {
            source: source.into(),
            location: location.into(),
        }
    }
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.source.is_empty(), self.location.is_empty()) {
            (false, false) => write!(f, "{}, {}", self.source, self.location),
            (false, true) => write!(f, "{}", self.source),
            (true, false) => write!(f, "{}", self.location),
            (true, true) => write!(f, "<input>"),
        }
    }
}

/// Everything that can go wrong in the core.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    /// A named file does not exist.
    #[error("{path}: no such file")]
    NotFound { path: String },
    /// A file exists but cannot be read.
    #[error("{path}: cannot read: {message}")]
    Io { path: String, message: String },
    /// The data is not of the expected format (bad JSON, truncated gzip, …).
    #[error("{origin}: {message}")]
    Format { origin: Origin, message: String },
    /// A record was read but is invalid (NaN, non-unit quaternion, unknown type, …).
    #[error("{origin}: {message}")]
    Record { origin: Origin, message: String },
    /// A stamp repeats or goes backwards on one edge of the tree.
    #[error("{origin}: {message}")]
    TimeOrder { origin: Origin, message: String },
    /// A frame the tree has never seen.
    #[error("{message}")]
    UnknownFrame { frame: String, message: String },
    /// Two frames without a common ancestor.
    #[error("{message}")]
    NotConnected { message: String },
    /// A lookup outside the recorded time range of an edge.
    #[error("{message}")]
    Extrapolation { message: String },
    /// Parent links that loop.
    #[error("{message}")]
    Cycle { message: String },
    /// An argument out of range.
    #[error("{0}")]
    InvalidArgument(String),
}

/// The core's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What to do with a bad record: stop, or skip it and count why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnError {
    /// Stop at the first bad record with its error.
    #[default]
    Raise,
    /// Skip the bad record, counting it by reason.
    Skip,
}

impl std::str::FromStr for OnError {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "raise" => Ok(Self::Raise),
            "skip" => Ok(Self::Skip),
            other => Err(Error::InvalidArgument(format!(
                "on_error must be 'raise' or 'skip', got '{other}'"
            ))),
        }
    }
}

/// Records skipped, by reason: how many, and where the first one was.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SkipReport {
    entries: std::collections::BTreeMap<String, (u64, String)>,
}

impl SkipReport {
    /// Counts one skipped record.
    pub fn add(&mut self, reason: &str, origin: &Origin) {
        self.entries
            .entry(reason.to_owned())
            .and_modify(|e| e.0 += 1)
            .or_insert_with(|| (1, origin.to_string()));
    }
    /// Counts `count` records skipped for `reason`, the first at `first`.
    pub fn add_count(&mut self, reason: &str, count: u64, first: &str) {
        self.entries
            .entry(reason.to_owned())
            .and_modify(|e| e.0 += count)
            .or_insert_with(|| (count, first.to_owned()));
    }
    /// Adds another report's counts to this one.
    pub fn merge(&mut self, other: &SkipReport) {
        for (reason, (count, first)) in &other.entries {
            self.entries
                .entry(reason.clone())
                .and_modify(|e| e.0 += count)
                .or_insert_with(|| (*count, first.clone()));
        }
    }
    /// Total number of records skipped.
    pub fn total(&self) -> u64 {
        self.entries.values().map(|e| e.0).sum()
    }
    /// `reason → (count, first location)`, sorted by reason.
    pub fn entries(&self) -> impl Iterator<Item = (&str, u64, &str)> {
        self.entries
            .iter()
            .map(|(r, (c, l))| (r.as_str(), *c, l.as_str()))
    }
    /// True when nothing was skipped.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

/// Either raises `err` or counts it under `reason`, depending on `on_error`.
pub(crate) fn handle(
    on_error: OnError,
    skipped: &mut SkipReport,
    reason: &str,
    err: Error,
) -> Result<()> {
    match on_error {
        OnError::Raise => Err(err),
        OnError::Skip => {
            let origin = match &err {
                Error::Format { origin, .. }
                | Error::Record { origin, .. }
                | Error::TimeOrder { origin, .. } => origin.clone(),
                _ => Origin::default(),
            };
            skipped.add(reason, &origin);
            Ok(())
        }
    }
}
