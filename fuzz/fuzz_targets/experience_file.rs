//! The experience loader on arbitrary bytes, the checksum made right so that the
//! damage reaches the decoder: an error, or a model that answers with finite distances.
#![no_main]

use libfuzzer_sys::fuzz_target;
use trav_birch::Birch;

fuzz_target!(|data: &[u8]| {
    let mut bytes = data.to_vec();
    if bytes.len() >= 24 {
        let crc = crc32fast::hash(&bytes[24..]);
        bytes[20..24].copy_from_slice(&crc.to_le_bytes());
    }
    if let Ok(model) = Birch::from_bytes(&bytes, std::path::Path::new("fuzzed.birch")) {
        let query = vec![0.5; model.dim()];
        if let Ok(Some((_, d2))) = model.nearest(&query) {
            assert!(d2.is_finite());
        }
    }
});
