//! ROS 1 message bytes written at once: a `nav_msgs/Path` of one `PoseStamped` a point,
//! as genpy serialises it (little-endian, unaligned; a string is its `u32` length and
//! its UTF-8 bytes; a `time` is `u32` seconds and `u32` nanoseconds).

const NS: i64 = 1_000_000_000;

/// The stamp genpy gives a pose `offset` seconds after `now_ns`
/// (`now + Duration.from_sec(offset)`): the whole seconds truncated, then the rest's
/// nanoseconds truncated, each toward zero.
fn stamp(now_ns: i64, offset: f64) -> (u32, u32) {
    let whole = offset.trunc();
    let ns = now_ns + (whole as i64) * NS + ((offset - whole) * NS as f64) as i64;
    // u32 fields, as genpy's struct.pack('<2I') would need (and numpy's cast writes)
    (ns.div_euclid(NS) as u32, ns.rem_euclid(NS) as u32)
}

fn string(out: &mut Vec<u8>, s: &[u8]) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s);
}

/// A `nav_msgs/Path` (header seq 0, `frame`, stamp `now_ns`) whose poses are `xyz`
/// (`n` rows of 3) and `quat` (`n` rows of 4, x y z w), pose `i` stamped
/// `times[i] − times[0]` after `now_ns`, in `frame`.
///
/// # Panics
/// When `xyz` or `quat` is not of `times.len()` rows.
pub fn path_message(
    frame: &[u8],
    now_ns: i64,
    times: &[f64],
    xyz: &[f64],
    quat: &[f64],
) -> Vec<u8> {
    let n = times.len();
    assert!(
        xyz.len() == 3 * n && quat.len() == 4 * n,
        "path_message: rows of other lengths"
    );
    let mut out = Vec::with_capacity(24 + frame.len() + n * (16 + frame.len() + 56));
    out.extend_from_slice(&0u32.to_le_bytes());
    let (secs, nsecs) = stamp(now_ns, 0.0);
    out.extend_from_slice(&secs.to_le_bytes());
    out.extend_from_slice(&nsecs.to_le_bytes());
    string(&mut out, frame);
    out.extend_from_slice(&(n as u32).to_le_bytes());
    for i in 0..n {
        let (secs, nsecs) = stamp(now_ns, times[i] - times[0]);
        out.extend_from_slice(&0u32.to_le_bytes());
        out.extend_from_slice(&secs.to_le_bytes());
        out.extend_from_slice(&nsecs.to_le_bytes());
        string(&mut out, frame);
        for v in &xyz[3 * i..3 * i + 3] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in &quat[4 * i..4 * i + 4] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_pose_by_hand() {
        // now = 7 s + 5 ns; the pose's stamp is now + 1.25 s
        let got = path_message(b"ab", 7 * NS + 5, &[2.0, 3.25], &[1.0; 6], &[0.5; 8]);
        let mut want = Vec::new();
        for v in [0u32, 7, 5, 2] {
            want.extend_from_slice(&v.to_le_bytes());
        }
        want.extend_from_slice(b"ab");
        want.extend_from_slice(&2u32.to_le_bytes());
        for (secs, nsecs) in [(7u32, 5u32), (8, 250_000_005)] {
            for v in [0u32, secs, nsecs, 2] {
                want.extend_from_slice(&v.to_le_bytes());
            }
            want.extend_from_slice(b"ab");
            for v in [1.0f64, 1.0, 1.0, 0.5, 0.5, 0.5, 0.5] {
                want.extend_from_slice(&v.to_le_bytes());
            }
        }
        assert_eq!(got, want);
        assert_eq!(path_message(b"", 0, &[], &[], &[]).len(), 20);
    }
}
