//! The tf.json reader on arbitrary bytes (plain, or gzip when they start with its magic):
//! an error is the answer to bad input, a panic is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use robomem_core::tfjson::read_tfjson_bytes;
use robomem_core::OnError;

fuzz_target!(|data: &[u8]| {
    for on_error in [OnError::Raise, OnError::Skip] {
        if let Ok(records) = read_tfjson_bytes(data, "fuzz.json", on_error) {
            let _ = records.len();
        }
    }
});
