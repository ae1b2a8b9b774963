//! The transform buffer fed arbitrary records, then asked for chains and lookups
//! between its frames at arbitrary times: an error is an answer, a panic a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use robomem_core::{OnError, TfRecords, TransformBuffer};

const FRAMES: [&str; 5] = ["map", "odom", "base", "hand", "/hand"];
const ROW: usize = 2 + 8 + 7 * 8 + 1;

fn f64_at(b: &[u8]) -> f64 {
    f64::from_le_bytes(b[..8].try_into().unwrap())
}

fuzz_target!(|data: &[u8]| {
    let mut records = TfRecords::by_label("fuzz");
    for (k, row) in data.chunks_exact(ROW).enumerate().take(512) {
        let parent = FRAMES[row[0] as usize % FRAMES.len()];
        let child = FRAMES[row[1] as usize % FRAMES.len()];
        let stamp = i64::from_le_bytes(row[2..10].try_into().unwrap());
        let mut value = [0.0; 7];
        if row[66] & 2 == 0 {
            // the floats as given: mostly rejected (not finite, not a unit quaternion)
            for (i, v) in value.iter_mut().enumerate() {
                *v = f64_at(&row[10 + 8 * i..]);
            }
        } else {
            // a plausible transform from the same bytes: small translation, unit rotation
            for (i, v) in value.iter_mut().enumerate() {
                *v = (row[10 + i] as f64 - 127.5) / 64.0;
            }
            let n = value[3..].iter().map(|x| x * x).sum::<f64>().sqrt();
            for v in &mut value[3..] {
                *v /= n;
            }
        }
        let stamp = if row[66] & 4 == 0 {
            stamp
        } else {
            stamp.rem_euclid(10_000_000_000)
        };
        let label = format!("row {k}");
        let is_static = row[66] & 1 == 1;
        let _ = records.push_labelled(
            &label,
            parent,
            child,
            stamp,
            value,
            is_static,
            OnError::Skip,
        );
    }
    let mut buffer = TransformBuffer::new();
    if buffer.extend(&records, OnError::Skip).is_err() {
        return;
    }
    let range = buffer.time_range();
    for a in FRAMES {
        for b in FRAMES {
            if let Ok(chain) = buffer.chain(a, b) {
                if let Some((lo, hi)) = range {
                    for t in [lo, hi, lo / 2 + hi / 2, i64::MIN, i64::MAX] {
                        let _ = buffer.lookup_chain(&chain, t, 1_000_000_000);
                        let _ = buffer.lookup_chain(&chain, t, 0);
                    }
                    let _ = buffer.chain_stamps(&chain, lo, hi);
                }
            }
        }
    }
});
