//! The bag reader on arbitrary files (as MCAP and as sqlite3): errors or warnings only.
#![no_main]

use libfuzzer_sys::fuzz_target;
use trav_rosbag::mcap_bag::BagReader;

fuzz_target!(|data: &[u8]| {
    let dir = std::env::temp_dir().join(format!("trav-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    for name in ["input.mcap", "input.db3"] {
        let path = dir.join(name);
        if std::fs::write(&path, data).is_ok() {
            if let Ok(reader) = BagReader::open(&path) {
                let _ = reader.for_each(None, None, |m| {
                    let _ = m.decode::<trav_rosbag::msg::TfMessage>();
                    Ok(())
                });
            }
        }
    }
});
