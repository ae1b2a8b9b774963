//! The `tf.json` reader: one mongoexport document of a `/tf` (or `/tf_static`) message a
//! line, plain or gzip-compressed (recognised by its magic bytes, not its name).
//!
//! A line looks like
//! `{"transforms": [{"header": {"stamp": {"$date": 1396512489123}, "frame_id": "/odom"},
//! "child_frame_id": "/base_footprint", "transform": {"translation": {"x": …},
//! "rotation": {"x": …, "w": …}}}], "__topic": "/tf", "__recorded": {"$date": …}}`.
//!
//! `$date` is milliseconds since the epoch, given as a number, as
//! `{"$numberLong": "…"}`, or as an ISO-8601 string; ROS-style stamps
//! (`{"secs": …, "nsecs": …}` or `{"sec": …, "nanosec": …}`) are accepted too. Numbers
//! may also be extended-JSON objects (`{"$numberDouble": "…"}`). Blank lines are
//! ignored. `__recorded` (the logger's clock) is never used: header stamps are.

use std::borrow::Cow;
use std::fmt;
use std::fs::File;
use std::io::{BufRead, BufReader, Read};

use serde::de::{self, Deserializer, IgnoredAny, MapAccess, Visitor};
use serde::Deserialize;

use crate::error::{handle, Error, OnError, Result};
use crate::records::TfRecords;

#[derive(Deserialize)]
struct Doc<'a> {
    #[serde(borrow, default)]
    transforms: Option<Vec<Stamped<'a>>>,
    #[serde(rename = "__topic", borrow, default)]
    topic: Option<Cow<'a, str>>,
}

#[derive(Deserialize)]
struct Stamped<'a> {
    #[serde(borrow)]
    header: Header<'a>,
    #[serde(borrow)]
    child_frame_id: Cow<'a, str>,
    transform: Tf,
}

#[derive(Deserialize)]
struct Header<'a> {
    stamp: Stamp,
    #[serde(borrow)]
    frame_id: Cow<'a, str>,
}

#[derive(Deserialize)]
struct Tf {
    translation: Vec3,
    rotation: Quat,
}

#[derive(Deserialize)]
struct Vec3 {
    x: Num,
    y: Num,
    z: Num,
}

#[derive(Deserialize)]
struct Quat {
    x: Num,
    y: Num,
    z: Num,
    w: Num,
}

/// A JSON number, or an extended-JSON number object.
struct Num(f64);

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Num;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number")
            }
            fn visit_f64<E>(self, v: f64) -> std::result::Result<Num, E> {
                Ok(Num(v))
            }
            fn visit_i64<E>(self, v: i64) -> std::result::Result<Num, E> {
                Ok(Num(v as f64))
            }
            fn visit_u64<E>(self, v: u64) -> std::result::Result<Num, E> {
                Ok(Num(v as f64))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> std::result::Result<Num, A::Error> {
                let mut out = None;
                while let Some(key) = m.next_key::<Cow<'de, str>>()? {
                    match key.as_ref() {
                        "$numberDouble" | "$numberInt" | "$numberLong" | "$numberDecimal" => {
                            let s: Cow<'de, str> = m.next_value()?;
                            out = Some(parse_extended_number(&s).map_err(de::Error::custom)?);
                        }
                        _ => {
                            m.next_value::<IgnoredAny>()?;
                        }
                    }
                }
                out.map(Num)
                    .ok_or_else(|| de::Error::custom("expected a number or {\"$numberDouble\": …}"))
            }
        }
        d.deserialize_any(V)
    }
}

fn parse_extended_number(s: &str) -> std::result::Result<f64, String> {
    match s {
        "NaN" => Ok(f64::NAN),
        "Infinity" => Ok(f64::INFINITY),
        "-Infinity" => Ok(f64::NEG_INFINITY),
        _ => s
            .parse::<f64>()
            .map_err(|_| format!("'{s}' is not a number")),
    }
}

/// A header stamp in integer nanoseconds.
struct Stamp(i64);

fn ms_to_ns(ms: f64) -> std::result::Result<i64, String> {
    if !ms.is_finite() || ms.abs() > 9.2e12 {
        return Err(format!("stamp {ms} ms is not a time"));
    }
    Ok((ms * 1e6).round() as i64)
}

fn parse_iso8601(s: &str) -> std::result::Result<i64, String> {
    chrono::DateTime::parse_from_rfc3339(s)
        .or_else(|_| {
            // mongoexport writes "2014-04-03T08:08:09.123Z"; accept a missing zone as UTC.
            chrono::NaiveDateTime::parse_from_str(s, "%Y-%m-%dT%H:%M:%S%.f")
                .map(|n| n.and_utc().fixed_offset())
        })
        .map_err(|e| format!("'{s}' is not an ISO-8601 time ({e})"))
        .and_then(|dt| {
            dt.timestamp_nanos_opt()
                .ok_or_else(|| format!("'{s}' is out of range"))
        })
}

impl<'de> Deserialize<'de> for Stamp {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        /// The value of `$date`.
        struct DateValue(i64);
        impl<'de> Deserialize<'de> for DateValue {
            fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
                struct V;
                impl<'de> Visitor<'de> for V {
                    type Value = DateValue;
                    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                        f.write_str("milliseconds, {\"$numberLong\": …} or an ISO-8601 string")
                    }
                    fn visit_i64<E: de::Error>(self, v: i64) -> std::result::Result<DateValue, E> {
                        v.checked_mul(1_000_000)
                            .map(DateValue)
                            .ok_or_else(|| E::custom("stamp out of range"))
                    }
                    fn visit_u64<E: de::Error>(self, v: u64) -> std::result::Result<DateValue, E> {
                        i64::try_from(v)
                            .map_err(E::custom)
                            .and_then(|v| self.visit_i64(v))
                    }
                    fn visit_f64<E: de::Error>(self, v: f64) -> std::result::Result<DateValue, E> {
                        ms_to_ns(v).map(DateValue).map_err(E::custom)
                    }
                    fn visit_str<E: de::Error>(self, v: &str) -> std::result::Result<DateValue, E> {
                        parse_iso8601(v).map(DateValue).map_err(E::custom)
                    }
                    fn visit_map<A: MapAccess<'de>>(
                        self,
                        mut m: A,
                    ) -> std::result::Result<DateValue, A::Error> {
                        let mut out = None;
                        while let Some(key) = m.next_key::<Cow<'de, str>>()? {
                            if key == "$numberLong" {
                                let s: Cow<'de, str> = m.next_value()?;
                                let ms: i64 = s.parse().map_err(|_| {
                                    de::Error::custom(format!(
                                        "'{s}' is not a whole number of milliseconds"
                                    ))
                                })?;
                                out = Some(DateValue(
                                    ms.checked_mul(1_000_000)
                                        .ok_or_else(|| de::Error::custom("stamp out of range"))?,
                                ));
                            } else {
                                m.next_value::<IgnoredAny>()?;
                            }
                        }
                        out.ok_or_else(|| de::Error::custom("expected {\"$numberLong\": \"…\"}"))
                    }
                }
                d.deserialize_any(V)
            }
        }

        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Stamp;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(
                    "a stamp: {\"$date\": …}, {\"secs\", \"nsecs\"} or {\"sec\", \"nanosec\"}",
                )
            }
            fn visit_map<A: MapAccess<'de>>(
                self,
                mut m: A,
            ) -> std::result::Result<Stamp, A::Error> {
                let mut date = None;
                let (mut sec, mut nsec) = (None, None);
                while let Some(key) = m.next_key::<Cow<'de, str>>()? {
                    match key.as_ref() {
                        "$date" => date = Some(m.next_value::<DateValue>()?.0),
                        "secs" | "sec" => sec = Some(m.next_value::<i64>()?),
                        "nsecs" | "nanosec" => nsec = Some(m.next_value::<i64>()?),
                        _ => {
                            m.next_value::<IgnoredAny>()?;
                        }
                    }
                }
                if let Some(ns) = date {
                    return Ok(Stamp(ns));
                }
                match (sec, nsec) {
                    (Some(s), n) => s
                        .checked_mul(1_000_000_000)
                        .and_then(|s| s.checked_add(n.unwrap_or(0)))
                        .map(Stamp)
                        .ok_or_else(|| de::Error::custom("stamp out of range")),
                    (None, _) => Err(de::Error::custom(
                        "expected a stamp with \"$date\" (or \"secs\"/\"nsecs\")",
                    )),
                }
            }
        }
        d.deserialize_map(V)
    }
}

/// Opens `path`, decompressing if it starts with the gzip magic bytes.
fn open(path: &str) -> Result<Box<dyn BufRead>> {
    let mut file = File::open(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => Error::NotFound {
            path: path.to_owned(),
        },
        _ => Error::Io {
            path: path.to_owned(),
            message: e.to_string(),
        },
    })?;
    let mut magic = [0u8; 2];
    let n = file.read(&mut magic).map_err(|e| Error::Io {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    let head = std::io::Cursor::new(magic[..n].to_vec());
    let chained = head.chain(file);
    const CAP: usize = 1 << 20;
    if n == 2 && magic == [0x1f, 0x8b] {
        let gz = flate2::read::MultiGzDecoder::new(BufReader::with_capacity(CAP, chained));
        Ok(Box::new(BufReader::with_capacity(CAP, gz)))
    } else {
        Ok(Box::new(BufReader::with_capacity(CAP, chained)))
    }
}

fn mentions_non_finite(line: &[u8]) -> bool {
    let text = String::from_utf8_lossy(line);
    text.contains("NaN") || text.contains("Infinity")
}

/// Reads a tf.json file (plain or gzip) into records.
pub fn read_tfjson(path: &str, on_error: OnError) -> Result<TfRecords> {
    read_lines(open(path)?, path, on_error)
}

/// Reads the content of a tf.json file (plain or gzip) held in memory, its errors
/// naming `source`: what [`read_tfjson`] reads from the file.
pub fn read_tfjson_bytes(data: &[u8], source: &str, on_error: OnError) -> Result<TfRecords> {
    let reader: Box<dyn BufRead + '_> = if data.starts_with(&[0x1f, 0x8b]) {
        Box::new(BufReader::new(flate2::read::MultiGzDecoder::new(data)))
    } else {
        Box::new(data)
    };
    read_lines(reader, source, on_error)
}

fn read_lines<'a>(
    mut reader: Box<dyn BufRead + 'a>,
    source: &str,
    on_error: OnError,
) -> Result<TfRecords> {
    let mut records = TfRecords::by_line(source);
    let mut buf = Vec::with_capacity(1 << 16);
    let mut rows = Vec::new();
    let mut line_no: u64 = 0;
    loop {
        buf.clear();
        match reader.read_until(b'\n', &mut buf) {
            Ok(0) => break,
            Ok(_) => {}
            Err(e) => {
                // A truncated or corrupt gzip stream: nothing after this point is readable.
                let err = Error::Format {
                    origin: records.line_origin(line_no + 1),
                    message: format!(
                        "cannot read past line {line_no}: {e} (a truncated or corrupt gzip file?)"
                    ),
                };
                handle(
                    on_error,
                    &mut records.skipped,
                    "unreadable rest of file",
                    err,
                )?;
                break;
            }
        }
        line_no += 1;
        let line = buf.trim_ascii();
        if line.is_empty() {
            continue;
        }
        let line32 = u32::try_from(line_no).map_err(|_| Error::Format {
            origin: records.line_origin(line_no),
            message: "more than 2^32 lines".into(),
        })?;
        if !fast_line(line, line32, &mut records, on_error, &mut rows)? {
            parse_line(line, line32, &mut records, on_error)?;
        }
    }
    records.shrink_to_fit();
    Ok(records)
}

/// One transform as [`fast_doc`] read it; frame names are byte ranges of the line.
struct FastRow {
    parent: (usize, usize),
    child: (usize, usize),
    stamp: i64,
    value: [f64; 7],
}

/// Reads a line in the fast path; `Ok(false)` hands it to [`parse_line`].
fn fast_line(
    line: &[u8],
    line_no: u32,
    records: &mut TfRecords,
    on_error: OnError,
    rows: &mut Vec<FastRow>,
) -> Result<bool> {
    let is_static = match fast_doc(line, rows) {
        Some(None) => false,
        Some(Some(topic)) => match topic {
            "/tf" | "tf" => false,
            "/tf_static" | "tf_static" => true,
            _ => return Ok(false),
        },
        None => return Ok(false),
    };
    for (k, r) in rows.iter().enumerate() {
        // The ranges were checked to be UTF-8 by `fast_doc`.
        let name = |(a, b): (usize, usize)| std::str::from_utf8(&line[a..b]).unwrap_or_default();
        records.push_line(
            line_no,
            k as u32,
            name(r.parent),
            name(r.child),
            r.stamp,
            r.value,
            is_static,
            on_error,
        )?;
    }
    Ok(true)
}

/// The fast path: a scanner for the layout mongoexport writes, about twice as fast as
/// the serde path because it builds nothing it does not keep.
///
/// It accepts only what the serde path would read to the same values: `$date` as a
/// whole number of milliseconds, plain JSON numbers, strings without escapes, each
/// known field once, and nothing after the document. Anything else (other stamp forms,
/// extended-JSON numbers, escapes, errors of every kind) gives `None`, and the line is
/// read again by [`parse_line`], which knows every variant and words the errors.
/// Returns the `__topic` (if any), with the transforms in `rows`.
fn fast_doc<'a>(line: &'a [u8], rows: &mut Vec<FastRow>) -> Option<Option<&'a str>> {
    rows.clear();
    let mut c = Cursor { s: line, i: 0 };
    let mut topic = None;
    let mut seen = false;
    c.object(|c, key| match key {
        b"transforms" if !seen => {
            seen = true;
            c.transforms(rows)
        }
        b"__topic" if topic.is_none() => {
            topic = Some(c.string()?);
            Some(())
        }
        b"transforms" | b"__topic" => None,
        _ => c.skip_value(0),
    })?;
    c.ws();
    (seen && c.i == line.len()).then_some(topic)
}

const MAX_DEPTH: u32 = 100;

struct Cursor<'a> {
    s: &'a [u8],
    i: usize,
}

impl<'a> Cursor<'a> {
    fn ws(&mut self) {
        while let Some(b' ' | b'\t' | b'\n' | b'\r') = self.s.get(self.i) {
            self.i += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.s.get(self.i).copied()
    }

    fn eat(&mut self, c: u8) -> Option<()> {
        (self.peek()? == c).then(|| self.i += 1)
    }

    /// The bytes of a string without escapes or control characters.
    fn raw_string(&mut self) -> Option<(usize, usize)> {
        self.eat(b'"')?;
        let start = self.i;
        loop {
            match *self.s.get(self.i)? {
                b'"' => break,
                b'\\' | 0..=0x1f => return None,
                _ => self.i += 1,
            }
        }
        self.i += 1;
        Some((start, self.i - 1))
    }

    fn string(&mut self) -> Option<&'a str> {
        let (a, b) = self.raw_string()?;
        std::str::from_utf8(&self.s[a..b]).ok()
    }

    /// `{ "key": value, … }`, calling `field` with the cursor on each value. The
    /// serde path rejects a key that is not UTF-8, so an unknown key is checked here.
    fn object(&mut self, mut field: impl FnMut(&mut Self, &'a [u8]) -> Option<()>) -> Option<()> {
        self.eat(b'{')?;
        if self.peek()? == b'}' {
            self.i += 1;
            return Some(());
        }
        loop {
            let (a, b) = self.raw_string()?;
            self.eat(b':')?;
            field(self, &self.s[a..b])?;
            match self.peek()? {
                b',' => self.i += 1,
                b'}' => {
                    self.i += 1;
                    return Some(());
                }
                _ => return None,
            }
        }
    }

    fn digits(&mut self) -> usize {
        let start = self.i;
        while let Some(b'0'..=b'9') = self.s.get(self.i) {
            self.i += 1;
        }
        self.i - start
    }

    /// A number in strict JSON grammar: its text and whether it is an integer.
    fn number(&mut self) -> Option<(&'a str, bool)> {
        self.ws();
        let start = self.i;
        if self.s.get(self.i) == Some(&b'-') {
            self.i += 1;
        }
        match self.s.get(self.i)? {
            b'0' => self.i += 1,
            b'1'..=b'9' => {
                self.digits();
            }
            _ => return None,
        }
        let mut integer = true;
        if self.s.get(self.i) == Some(&b'.') {
            integer = false;
            self.i += 1;
            (self.digits() > 0).then_some(())?;
        }
        if let Some(b'e' | b'E') = self.s.get(self.i) {
            integer = false;
            self.i += 1;
            if let Some(b'+' | b'-') = self.s.get(self.i) {
                self.i += 1;
            }
            (self.digits() > 0).then_some(())?;
        }
        let text = std::str::from_utf8(&self.s[start..self.i]).ok()?;
        Some((text, integer))
    }

    /// A finite number as [`Num`] reads it (an integer converts as serde's `u64`/`i64`).
    fn float(&mut self) -> Option<f64> {
        let (text, integer) = self.number()?;
        if integer {
            if let Ok(v) = text.parse::<u64>() {
                return Some(v as f64);
            }
            // serde_json reads "-0" as -0.0; beyond i64 it parses a float: leave that to it.
            return match text.parse::<i64>().ok()? {
                0 => Some(-0.0),
                v => Some(v as f64),
            };
        }
        text.parse::<f64>().ok().filter(|v| v.is_finite())
    }

    fn skip_value(&mut self, depth: u32) -> Option<()> {
        if depth > MAX_DEPTH {
            return None;
        }
        match self.peek()? {
            b'"' => self.raw_string().map(drop),
            b'{' => self.object(|c, key| {
                std::str::from_utf8(key).ok()?;
                c.skip_value(depth + 1)
            }),
            b'[' => {
                self.i += 1;
                if self.peek()? == b']' {
                    self.i += 1;
                    return Some(());
                }
                loop {
                    self.skip_value(depth + 1)?;
                    match self.peek()? {
                        b',' => self.i += 1,
                        b']' => {
                            self.i += 1;
                            return Some(());
                        }
                        _ => return None,
                    }
                }
            }
            b't' | b'f' | b'n' => {
                let rest = &self.s[self.i..];
                let n = [&b"true"[..], b"false", b"null"]
                    .iter()
                    .find(|w| rest.starts_with(w))?
                    .len();
                self.i += n;
                Some(())
            }
            _ => self.number().map(drop),
        }
    }

    fn transforms(&mut self, rows: &mut Vec<FastRow>) -> Option<()> {
        self.eat(b'[')?;
        if self.peek()? == b']' {
            self.i += 1;
            return Some(());
        }
        loop {
            rows.push(self.stamped()?);
            match self.peek()? {
                b',' => self.i += 1,
                b']' => {
                    self.i += 1;
                    return Some(());
                }
                _ => return None,
            }
        }
    }

    fn name(&mut self) -> Option<(usize, usize)> {
        let (a, b) = self.raw_string()?;
        std::str::from_utf8(&self.s[a..b]).ok()?;
        Some((a, b))
    }

    fn stamped(&mut self) -> Option<FastRow> {
        let (mut stamp, mut parent, mut child) = (None, None, None);
        let (mut t, mut q) = (None, None);
        let mut header = false;
        let mut transform = false;
        self.object(|c, key| match key {
            b"header" if !header => {
                header = true;
                c.object(|c, key| match key {
                    b"stamp" if stamp.is_none() => {
                        stamp = Some(c.stamp()?);
                        Some(())
                    }
                    b"frame_id" if parent.is_none() => {
                        parent = Some(c.name()?);
                        Some(())
                    }
                    b"stamp" | b"frame_id" => None,
                    _ => {
                        std::str::from_utf8(key).ok()?;
                        c.skip_value(1)
                    }
                })
            }
            b"child_frame_id" if child.is_none() => {
                child = Some(c.name()?);
                Some(())
            }
            b"transform" if !transform => {
                transform = true;
                c.object(|c, key| match key {
                    b"translation" if t.is_none() => {
                        t = Some(c.components::<3>([b"x", b"y", b"z"])?);
                        Some(())
                    }
                    b"rotation" if q.is_none() => {
                        q = Some(c.components::<4>([b"x", b"y", b"z", b"w"])?);
                        Some(())
                    }
                    b"translation" | b"rotation" => None,
                    _ => {
                        std::str::from_utf8(key).ok()?;
                        c.skip_value(1)
                    }
                })
            }
            b"header" | b"child_frame_id" | b"transform" => None,
            _ => {
                std::str::from_utf8(key).ok()?;
                c.skip_value(1)
            }
        })?;
        let (t, q) = (t?, q?);
        Some(FastRow {
            parent: parent?,
            child: child?,
            stamp: stamp?,
            value: [t[0], t[1], t[2], q[0], q[1], q[2], q[3]],
        })
    }

    /// `{"$date": <whole milliseconds>}` and nothing else.
    fn stamp(&mut self) -> Option<i64> {
        let mut ns = None;
        self.object(|c, key| {
            if key != b"$date" || ns.is_some() {
                return None;
            }
            let (text, integer) = c.number()?;
            ns = Some(
                text.parse::<i64>()
                    .ok()
                    .filter(|_| integer)?
                    .checked_mul(1_000_000)?,
            );
            Some(())
        })?;
        ns
    }

    /// An object with the numeric fields `names`, each exactly once.
    fn components<const N: usize>(&mut self, names: [&[u8]; N]) -> Option<[f64; N]> {
        let mut out = [None; N];
        self.object(|c, key| match names.iter().position(|n| *n == key) {
            Some(k) if out[k].is_none() => {
                out[k] = Some(c.float()?);
                Some(())
            }
            Some(_) => None,
            None => {
                std::str::from_utf8(key).ok()?;
                c.skip_value(1)
            }
        })?;
        let mut v = [0.0; N];
        for (v, o) in v.iter_mut().zip(out) {
            *v = o?;
        }
        Some(v)
    }
}

fn parse_line(line: &[u8], line_no: u32, records: &mut TfRecords, on_error: OnError) -> Result<()> {
    let origin = || records.line_origin(u64::from(line_no));
    let doc: Doc = match serde_json::from_slice(line) {
        Ok(doc) => doc,
        Err(e) => {
            let (reason, err) = match e.classify() {
                serde_json::error::Category::Data => (
                    "missing or mistyped field",
                    Error::Record {
                        origin: origin(),
                        message: format!(
                            "not a tf2_msgs/TFMessage document: {} (at column {})",
                            strip_position(&e),
                            e.column()
                        ),
                    },
                ),
                _ if mentions_non_finite(line) => (
                    "non-finite value",
                    Error::Record {
                        origin: origin(),
                        message: format!(
                            "a number is NaN or Infinity (column {}), expected finite numbers",
                            e.column()
                        ),
                    },
                ),
                _ => (
                    "malformed JSON",
                    Error::Format {
                        origin: origin(),
                        message: format!(
                            "malformed JSON at column {}: {}; expected one JSON document a line",
                            e.column(),
                            strip_position(&e)
                        ),
                    },
                ),
            };
            return handle(on_error, &mut records.skipped, reason, err);
        }
    };
    let is_static = match doc.topic.as_deref() {
        None | Some("/tf") | Some("tf") => false,
        Some("/tf_static") | Some("tf_static") => true,
        Some(other) => {
            let err = Error::Record {
                origin: origin(),
                message: format!(
                    "unknown message type: topic '{other}', expected a tf2_msgs/TFMessage on /tf or /tf_static"
                ),
            };
            return handle(on_error, &mut records.skipped, "unknown message type", err);
        }
    };
    let Some(transforms) = doc.transforms else {
        let err = Error::Record {
            origin: origin(),
            message: "unknown message type: expected a tf2_msgs/TFMessage document with a 'transforms' array".into(),
        };
        return handle(on_error, &mut records.skipped, "unknown message type", err);
    };
    for (k, t) in transforms.iter().enumerate() {
        let (tr, ro) = (&t.transform.translation, &t.transform.rotation);
        records.push_line(
            line_no,
            k as u32,
            &t.header.frame_id,
            &t.child_frame_id,
            t.header.stamp.0,
            [tr.x.0, tr.y.0, tr.z.0, ro.x.0, ro.y.0, ro.z.0, ro.w.0],
            is_static,
            on_error,
        )?;
    }
    Ok(())
}

/// serde_json appends "at line 1 column N"; we report the file's line ourselves.
fn strip_position(e: &serde_json::Error) -> String {
    let s = e.to_string();
    match s.rfind(" at line ") {
        Some(i) => s[..i].to_owned(),
        None => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn line(stamp: &str, parent: &str, child: &str, x: &str, w: &str, topic: &str) -> String {
        format!(
            r#"{{"_id":{{"$oid":"5"}},"transforms":[{{"header":{{"seq":0,"stamp":{stamp},"frame_id":"{parent}"}},"child_frame_id":"{child}","transform":{{"translation":{{"x":{x},"y":0.5,"z":-1}},"rotation":{{"x":0,"y":0,"z":0,"w":{w}}}}}}}],"__recorded":{{"$date":1}},"__topic":"{topic}"}}"#
        )
    }

    fn write(dir: &std::path::Path, name: &str, text: &str) -> String {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_string_lossy().into_owned()
    }

    fn tmpdir(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("robomem-tfjson-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn bytes_read_as_the_file_does_plain_and_gzip() {
        let d = tmpdir("bytes");
        let text = [
            line(
                r#"{"$date":1396512489123}"#,
                "/odom",
                "/base",
                "1.25",
                "1",
                "/tf",
            ),
            "not json".to_owned(),
            line(
                r#"{"$date":1396512489124}"#,
                "odom",
                "base",
                "2",
                "1",
                "/tf",
            ),
        ]
        .join("\n");
        let path = write(&d, "tf.json", &text);
        let from_file = read_tfjson(&path, OnError::Skip).unwrap();
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        gz.write_all(text.as_bytes()).unwrap();
        for data in [text.as_bytes().to_vec(), gz.finish().unwrap()] {
            let got = read_tfjson_bytes(&data, &path, OnError::Skip).unwrap();
            assert_eq!(got.len(), 2);
            assert_eq!(got.len(), from_file.len());
            assert_eq!(got.skipped, from_file.skipped);
            let err = read_tfjson_bytes(&data, "given.json", OnError::Raise).unwrap_err();
            assert!(err.to_string().contains("given.json, line 2"), "{err}");
        }
    }

    #[test]
    fn reads_every_stamp_form() {
        let d = tmpdir("forms");
        let text = [
            line(
                r#"{"$date":1396512489123}"#,
                "/odom",
                "/base",
                "1.25",
                "1",
                "/tf",
            ),
            line(
                r#"{"$date":{"$numberLong":"1396512489124"}}"#,
                "odom",
                "base",
                "2",
                "1",
                "/tf",
            ),
            line(
                r#"{"$date":"2014-04-03T08:08:09.125Z"}"#,
                "odom",
                "base",
                r#"{"$numberDouble":"3.5"}"#,
                "1",
                "/tf",
            ),
            line(
                r#"{"secs":1396512489,"nsecs":126000000}"#,
                "odom",
                "base",
                "4",
                "1",
                "/tf",
            ),
            String::new(),
            line(r#"{"$date":1}"#, "base", "cam", "0", "1", "/tf_static"),
        ]
        .join("\n");
        let r = read_tfjson(&write(&d, "tf.json", &text), OnError::Raise).unwrap();
        assert_eq!(r.len(), 5);
        assert_eq!(
            r.stamp[..4],
            [
                1_396_512_489_123_000_000,
                1_396_512_489_124_000_000,
                1_396_512_489_125_000_000,
                1_396_512_489_126_000_000
            ]
        );
        assert_eq!(r.value[0][..3], [1.25, 0.5, -1.0]);
        assert_eq!(r.value[2][0], 3.5);
        assert_eq!(r.is_static, [false, false, false, false, true]);
        assert_eq!(r.names(), ["odom", "base", "cam"]);
    }

    #[test]
    fn gzip_is_recognised_by_content_and_truncation_reported() {
        let d = tmpdir("gz");
        let text: String = (0..2000)
            .map(|i| line(&format!(r#"{{"$date":{i}}}"#), "a", "b", "1", "1", "/tf") + "\n")
            .collect();
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        enc.write_all(text.as_bytes()).unwrap();
        let bytes = enc.finish().unwrap();
        let p = d.join("motion.dat");
        std::fs::write(&p, &bytes).unwrap();
        let r = read_tfjson(p.to_str().unwrap(), OnError::Raise).unwrap();
        assert_eq!(r.len(), 2000);
        let cut = d.join("cut.json.gz");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let e = read_tfjson(cut.to_str().unwrap(), OnError::Raise).unwrap_err();
        assert!(matches!(e, Error::Format { .. }), "{e}");
        assert!(
            e.to_string().contains("cut.json.gz") && e.to_string().contains("gzip"),
            "{e}"
        );
    }

    /// The fast path reads the mongoexport layout to the serde path's values, and hands
    /// back every line it does not read exactly as the serde path would.
    #[test]
    fn fast_path_agrees_with_serde_or_declines() {
        let mongo = r#"{"_id":{"$oid":"533d"},"transforms":[{"header":{"seq":4,"stamp":{"$date":1396512402111},"frame_id":"/odom_combined"},"child_frame_id":"/base_footprint","transform":{"translation":{"x":5.3818913547462266e-06,"y":-5.5e-06,"z":0},"rotation":{"x":0.0,"y":-0,"z":1.253163182702706e-07,"w":0.9999999999999921}}},{"header":{"stamp":{"$date":1},"frame_id":"a"},"child_frame_id":"b","transform":{"rotation":{"w":1,"x":0,"y":0,"z":0},"translation":{"x":1E2,"y":-1.5e+1,"z":18446744073709551615}}}],"__recorded":{"$date":1396512402114},"__topic":"/tf","__host":"pr2", "extra": [1, [true, null], {"k": "v"}, false]}  "#;
        let mut rows = Vec::new();
        assert_eq!(fast_doc(mongo.as_bytes(), &mut rows), Some(Some("/tf")));
        let doc: Doc = serde_json::from_str(mongo).unwrap();
        let want = doc.transforms.unwrap();
        assert_eq!(rows.len(), want.len());
        for (r, w) in rows.iter().zip(&want) {
            let (tr, ro) = (&w.transform.translation, &w.transform.rotation);
            let v = [tr.x.0, tr.y.0, tr.z.0, ro.x.0, ro.y.0, ro.z.0, ro.w.0];
            assert_eq!(r.value.map(f64::to_bits), v.map(f64::to_bits));
            assert_eq!(r.stamp, w.header.stamp.0);
            assert_eq!(&mongo[r.parent.0..r.parent.1], w.header.frame_id);
            assert_eq!(&mongo[r.child.0..r.child.1], w.child_frame_id);
        }
        let ok = r#"{"header":{"stamp":{"$date":1},"frame_id":"a"},"child_frame_id":"b","transform":{"translation":{"x":1,"y":0,"z":0},"rotation":{"x":0,"y":0,"z":0,"w":1}}}"#;
        let wrap = |t: &str| format!(r#"{{"transforms":[{t}]}}"#);
        assert_eq!(fast_doc(wrap(ok).as_bytes(), &mut rows), Some(None));
        let declined = [
            ok.replace(r#"{"$date":1}"#, r#"{"$date":{"$numberLong":"1"}}"#),
            ok.replace(r#"{"$date":1}"#, r#"{"$date":1.5}"#),
            ok.replace(r#"{"$date":1}"#, r#"{"secs":1,"nsecs":2}"#),
            ok.replace(r#""x":1"#, r#""x":{"$numberDouble":"1"}"#),
            ok.replace(r#""x":1"#, r#""x":NaN"#),
            ok.replace(r#""x":1"#, r#""x":1e400"#),
            ok.replace(r#""x":1"#, r#""x":01"#),
            ok.replace(r#""x":1"#, r#""x":1.,"q":2"#),
            ok.replace(r#""x":1"#, r#""x":1,"x":2"#),
            ok.replace(r#""frame_id":"a""#, r#""frame_id":"\u0061""#),
            ok.replace(r#","child_frame_id":"b""#, ""),
            ok.replace(r#""w":1"#, r#""w":1.0,"#),
        ];
        for bad in &declined {
            assert_eq!(fast_doc(wrap(bad).as_bytes(), &mut rows), None, "{bad}");
        }
        for bad in [
            format!("{} x", wrap(ok)),
            "{}".into(),
            r#"{"transforms":null}"#.into(),
        ] {
            assert_eq!(fast_doc(bad.as_bytes(), &mut rows), None, "{bad}");
        }
    }

    #[test]
    fn bad_lines_name_file_and_line() {
        let d = tmpdir("bad");
        let good = line(r#"{"$date":1}"#, "a", "b", "1", "1", "/tf");
        let cases = [
            ("{not json", "malformed JSON"),
            (
                r#"{"transforms":[{"header":{"stamp":{"$date":1},"frame_id":"a"},"child_frame_id":"b","transform":{"translation":{"x":NaN,"y":0,"z":0},"rotation":{"x":0,"y":0,"z":0,"w":1}}}]}"#,
                "NaN",
            ),
            (
                r#"{"name":"/joint_states","__topic":"/joint_states"}"#,
                "unknown message type",
            ),
            (r#"{"position":[1,2]}"#, "unknown message type"),
            (
                r#"{"transforms":[{"header":{"frame_id":"a"},"child_frame_id":"b"}]}"#,
                "missing field",
            ),
        ];
        for (k, (bad, expect)) in cases.iter().enumerate() {
            let p = write(&d, &format!("bad{k}.json"), &format!("{good}\n{bad}\n"));
            let e = read_tfjson(&p, OnError::Raise).unwrap_err();
            let msg = e.to_string();
            assert!(msg.contains(&format!("bad{k}.json, line 2")), "{msg}");
            assert!(msg.contains(expect), "{msg}");
            let r = read_tfjson(&p, OnError::Skip).unwrap();
            assert_eq!((r.len(), r.skipped.total()), (1, 1), "{msg}");
        }
        let e = read_tfjson(d.join("absent.json").to_str().unwrap(), OnError::Raise).unwrap_err();
        assert!(matches!(e, Error::NotFound { .. }));
    }
}
