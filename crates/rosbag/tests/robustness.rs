//! Bad input never panics: every decoder on damaged copies of real messages, absurd
//! length fields, random bytes as bag files, and the fuzz targets' checks on damaged
//! copies of whole bags for a bounded time.

use crate::common;
#[path = "../../../fuzz/mutate.rs"]
mod mutate;

use common::{decode_json, fixtures, hex};
use proptest::prelude::*;
use trav_rosbag::cdr::CdrReader;
use trav_rosbag::mcap_bag::BagReader;
use trav_rosbag::msg::{PointCloud2, TfMessage};
use trav_rosbag::RosMessage;

fn samples() -> Vec<(String, Vec<u8>)> {
    fixtures()
        .into_iter()
        .flat_map(|d| {
            let ty = d["type"].as_str().unwrap().to_owned();
            [
                (ty.clone(), hex(d["le"].as_str().unwrap())),
                (ty, hex(d["be"].as_str().unwrap())),
            ]
        })
        .collect()
}

#[test]
fn absurd_lengths_are_refused_without_allocating() {
    // A TFMessage claiming 2³² − 1 transforms in 8 bytes.
    let bytes = [0, 1, 0, 0, 0xFF, 0xFF, 0xFF, 0xFF];
    let err = TfMessage::decode(&bytes).unwrap_err().to_string();
    assert!(err.contains("does not fit"), "{err}");
    // A PointCloud2 whose data length field is huge.
    let mut cloud = PointCloud2 {
        data: vec![1, 2, 3, 4],
        ..Default::default()
    }
    .encode();
    let at = cloud.len() - 1 - 4 - 4; // is_dense (1) + data (4) before it: the length field
    cloud[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(PointCloud2::decode(&cloud).is_err());
    assert!(CdrReader::new(&[1, 2]).is_err(), "bad encapsulation");
    assert!(
        CdrReader::new(&[0, 9, 0, 0]).is_err(),
        "unknown encapsulation"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn damaged_messages_decode_or_fail_cleanly(pick in any::<prop::sample::Index>(), flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6), cut in any::<prop::sample::Index>(), extra in prop::collection::vec(any::<u8>(), 0..8)) {
        let all = samples();
        let (ty, bytes) = pick.get(&all);
        let mut damaged = bytes.clone();
        for (at, v) in &flips {
            let i = at.index(damaged.len());
            damaged[i] ^= v;
        }
        damaged.truncate(cut.index(damaged.len() + 1));
        damaged.extend_from_slice(&extra);
        let _ = decode_json(ty, &damaged);
    }

    #[test]
    fn random_files_are_errors_or_warnings(junk in prop::collection::vec(any::<u8>(), 0..400), with_magic in any::<bool>()) {
        let dir = std::env::temp_dir().join(format!("trav-rosbag-junk-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("junk.mcap");
        let mut bytes = if with_magic { mcap::MAGIC.to_vec() } else { Vec::new() };
        bytes.extend_from_slice(&junk);
        std::fs::write(&path, &bytes).unwrap();
        let _ = BagReader::open(&path).and_then(|r| r.topics());
        let db = dir.join("junk.db3");
        std::fs::write(&db, &bytes).unwrap();
        let _ = BagReader::open(&db).and_then(|r| r.topics());
    }
}

/// Found by `fuzz/bag_reader`: a record length of 2⁶⁴ − 1 made mcap 0.26 panic.
#[test]
fn fuzz_regression_huge_record_length() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/damaged/huge_record_length.mcap");
    let (topics, report) = BagReader::open(&path).unwrap().topics().unwrap();
    assert!(topics.is_empty());
    assert_eq!(report.warnings.len(), 1, "{:?}", report.warnings);
    assert!(
        report.warnings[0].contains("damaged or cut off at byte 8"),
        "{:?}",
        report.warnings
    );
}

/// Found by `fuzz/bag_reader`: a schema name claiming 4 GiB made mcap 0.26 allocate it.
#[test]
fn fuzz_regression_huge_string_length() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/damaged/huge_string_length.mcap");
    let (topics, report) = BagReader::open(&path).unwrap().topics().unwrap();
    assert!(topics.is_empty());
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("damaged or cut off at byte 8")),
        "{:?}",
        report.warnings
    );
}

/// Found by `fuzz/bag_reader`: an uncompressed chunk whose records overrun it.
#[test]
fn fuzz_regression_bad_uncompressed_chunk() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/damaged/bad_uncompressed_chunk.mcap");
    let (_, report) = BagReader::open(&path).unwrap().topics().unwrap();
    assert!(!report.warnings.is_empty());
}

#[test]
fn a_decode_error_names_the_topic_and_says_its_cause_once() {
    use std::error::Error;
    let m = trav_rosbag::mcap_bag::BagMessage {
        topic: "/teleop".into(),
        type_name: <trav_rosbag::msg::Bool as trav_rosbag::RosMessage>::type_name(),
        log_time_ns: 7,
        data: vec![0, 1, 0],
    };
    let e = m.decode::<trav_rosbag::msg::Bool>().unwrap_err();
    let text = e.to_string();
    assert!(
        text.starts_with("topic /teleop: message at 7 ns: "),
        "{text}"
    );
    assert_eq!(text.matches("CDR").count(), 1, "{text}");
    // Not chained as a source as well, or `{:#}` would print the cause twice.
    assert!(e.source().is_none());
}

/// Small bags of every message type the fixtures hold: zstd chunks, uncompressed
/// chunks (damage then reaches the records inside), and no chunks at all.
fn seed_bags() -> Vec<Vec<u8>> {
    let samples = samples();
    [Some(mcap::Compression::Zstd), None]
        .into_iter()
        .flat_map(|compression| [(compression, Some(1024u64)), (compression, None)])
        .map(|(compression, chunk_size)| {
            let mut out = std::io::Cursor::new(Vec::new());
            let mut w = mcap::WriteOptions::new()
                .profile("ros2")
                .compression(compression)
                .chunk_size(chunk_size)
                .use_chunks(chunk_size.is_some())
                .create(&mut out)
                .unwrap();
            for (i, (ty, bytes)) in samples.iter().enumerate().step_by(2) {
                let schema = w.add_schema(ty, "ros2msg", b"").unwrap();
                let channel = w
                    .add_channel(schema, &format!("/t{i}"), "cdr", &Default::default())
                    .unwrap();
                let header = mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: 0,
                    log_time: i as u64,
                    publish_time: i as u64,
                };
                w.write_to_known_channel(&header, bytes).unwrap();
            }
            w.finish().unwrap();
            drop(w);
            out.into_inner()
        })
        .collect()
}

/// The `bag_reader` fuzz target's property on damaged copies of whole bags: the reader
/// returns (messages, warnings or an error) and every message decodes or fails cleanly.
#[test]
fn the_bag_reader_survives_damaged_bags() {
    let dir = std::env::temp_dir().join(format!("trav-rosbag-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("input.mcap");
    let cases = mutate::fuzz("bag_reader", &seed_bags(), |input| {
        std::fs::write(&path, input).unwrap();
        if let Ok(reader) = BagReader::open(&path) {
            let _ = reader.topics();
            let _ = reader.for_each(None, None, |m| {
                let _ = decode_json(&m.type_name, &m.data);
                Ok(())
            });
        }
    });
    assert!(cases > 100, "{cases} cases");
}

/// The `cdr_decode` fuzz target's property on damaged copies of every fixture message.
#[test]
fn every_decoder_survives_damaged_messages() {
    let all = samples();
    let seeds: Vec<Vec<u8>> = all.iter().map(|(_, b)| b.clone()).collect();
    let mut k = 0;
    let cases = mutate::fuzz("cdr_decode", &seeds, |input| {
        // Every type on every damaged message, not only its own.
        let _ = decode_json(&all[k % all.len()].0, input);
        k += 1;
    });
    assert!(cases > 1000, "{cases} cases");
}
