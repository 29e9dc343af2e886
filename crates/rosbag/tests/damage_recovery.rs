//! A damaged MCAP file is read past its damage: a chunk hit by a flipped byte is
//! skipped and the chunks after it are read; a broken record length is skipped over to
//! the next chunk; every loss is said in a warning, and no damaged message is delivered.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use trav_rosbag::mcap_bag::BagReader;

const MESSAGES: u64 = 400;

/// The payload of message `i`: CDR-sized noise that does not compress, so chunks are
/// many and their boundaries predictable.
fn payload(i: u64) -> Vec<u8> {
    let mut state = i.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..120)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state as u8
        })
        .collect()
}

/// An MCAP file of `MESSAGES` messages on one CDR channel in chunks of ≈ 2 KiB (zstd),
/// with the byte offsets of its chunks.
fn recording() -> (Vec<u8>, Vec<u64>) {
    let mut out = Cursor::new(Vec::new());
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(2048))
        .create(&mut out)
        .unwrap();
    let schema = writer
        .add_schema("std_msgs/msg/ByteMultiArray", "ros2msg", b"uint8[] data")
        .unwrap();
    let channel = writer
        .add_channel(schema, "/noise", "cdr", &BTreeMap::new())
        .unwrap();
    for i in 0..MESSAGES {
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: i as u32,
            log_time: (i + 1) * 1_000_000,
            publish_time: (i + 1) * 1_000_000,
        };
        writer.write_to_known_channel(&header, &payload(i)).unwrap();
    }
    writer.finish().unwrap();
    drop(writer);
    let bytes = out.into_inner();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let chunks = summary
        .chunk_indexes
        .iter()
        .map(|c| c.chunk_start_offset)
        .collect();
    (bytes, chunks)
}

/// Reads `bytes` as a bag file: the indices of the messages delivered (each checked to
/// be the message written) and the warnings.
fn read(dir: &Path, name: &str, bytes: &[u8]) -> (Vec<u64>, Vec<String>) {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    let mut seen = Vec::new();
    let report = BagReader::open(&path)
        .unwrap()
        .for_each(None, None, |m| {
            let i = m.log_time_ns / 1_000_000 - 1;
            assert_eq!(m.data, payload(i), "message {i} delivered damaged");
            seen.push(i);
            Ok(())
        })
        .unwrap();
    (seen, report.warnings)
}

fn scratch(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("trav-damage-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn a_flipped_byte_loses_one_chunk_and_says_so() {
    let dir = scratch("flip");
    let (bytes, chunks) = recording();
    assert!(chunks.len() >= 10, "{} chunks", chunks.len());
    let (whole, warnings) = read(&dir, "whole.mcap", &bytes);
    assert_eq!(whole.len() as u64, MESSAGES);
    assert!(warnings.is_empty(), "{warnings:?}");

    // A byte in the middle of the compressed data of a chunk a fifth into the file.
    let k = chunks.len() / 5;
    let at = ((chunks[k] + chunks[k + 1]) / 2) as usize;
    let mut damaged = bytes.clone();
    damaged[at] ^= 0x5A;
    let (seen, warnings) = read(&dir, "flipped.mcap", &damaged);
    let lost = MESSAGES - seen.len() as u64;
    assert!(lost > 0 && lost < MESSAGES / 5, "lost {lost} of {MESSAGES}");
    assert!(
        seen.contains(&(MESSAGES - 1)),
        "the chunks after it are read"
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    let w = &warnings[0];
    assert!(
        w.contains(&format!("the chunk at byte {} is damaged", chunks[k]))
            && w.contains("log times"),
        "{w}"
    );
}

#[test]
fn a_broken_record_length_is_skipped_to_the_next_chunk() {
    let dir = scratch("length");
    let (bytes, chunks) = recording();
    let k = chunks.len() / 2;
    let mut damaged = bytes.clone();
    // The chunk record's u64 length: its top byte set.
    damaged[chunks[k] as usize + 8] = 0x7F;
    let (seen, warnings) = read(&dir, "length.mcap", &damaged);
    let lost = MESSAGES - seen.len() as u64;
    assert!(lost > 0 && lost < MESSAGES / 5, "lost {lost}");
    assert!(seen.contains(&(MESSAGES - 1)));
    assert!(
        warnings
            .iter()
            .any(|w| w.contains(&format!("damaged at byte {}", chunks[k]))
                && w.contains("reading on from the next chunk")),
        "{warnings:?}"
    );
}

#[test]
fn a_file_cut_short_yields_what_comes_before_the_cut() {
    let dir = scratch("cut");
    let (bytes, _) = recording();
    for share in [0.5, 0.75, 0.99] {
        let cut = (bytes.len() as f64 * share) as usize;
        let (seen, warnings) = read(&dir, "cut.mcap", &bytes[..cut]);
        assert!(!seen.is_empty());
        assert!(seen.windows(2).all(|w| w[1] == w[0] + 1), "a prefix");
        assert!(
            warnings.iter().any(|w| w.contains("cut off")),
            "{share}: {warnings:?}"
        );
    }
}

/// Damage anywhere, one byte at 60 offsets through the file: never a panic, never a
/// damaged message, and a loss is always said in a warning.
#[test]
fn no_loss_goes_unsaid_wherever_the_damage_lies() {
    let dir = scratch("sweep");
    let (bytes, _) = recording();
    for step in 0..60 {
        let at = 8 + (bytes.len() - 16) * step / 60;
        for flip in [0x01u8, 0xFF] {
            let mut damaged = bytes.clone();
            damaged[at] ^= flip;
            let (seen, warnings) = read(&dir, "sweep.mcap", &damaged);
            if (seen.len() as u64) < MESSAGES {
                assert!(!warnings.is_empty(), "byte {at}: lost messages silently");
            }
            assert!(
                seen.len() as u64 >= MESSAGES * 3 / 4,
                "byte {at} ^ {flip:#x}: only {} of {MESSAGES} read: {warnings:?}",
                seen.len()
            );
        }
    }
}

#[test]
fn a_strict_read_refuses_the_damage_naming_it() {
    let dir = scratch("strict");
    let (bytes, chunks) = recording();
    let mut damaged = bytes.clone();
    let at = ((chunks[3] + chunks[4]) / 2) as usize;
    damaged[at] ^= 0x5A;
    let path = dir.join("strict.mcap");
    std::fs::write(&path, &damaged).unwrap();
    let err = BagReader::open(&path)
        .unwrap()
        .strict(true)
        .for_each(None, None, |_| Ok(()))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(&format!("the chunk at byte {} is damaged", chunks[3]))
            && err.contains("strict"),
        "{err}"
    );
    // The whole file reads as before.
    std::fs::write(&path, &bytes).unwrap();
    let report = BagReader::open(&path)
        .unwrap()
        .strict(true)
        .for_each(None, None, |_| Ok(()))
        .unwrap();
    assert!(report.warnings.is_empty());
}
