//! rosbag2 MCAP bags against independent readers and writers: `rosbags` writes a bag
//! that we read, and the bag we write is read back by `rosbags` and by Foxglove's
//! `mcap` + `mcap-ros2-support` (scripts/peers/ros_bag_peer.py).

use crate::common;

use std::process::Command;

use common::{decode_json, fixtures, hex, peers_dir, same};
use serde_json::Value;
use trav_rosbag::mcap_bag::{BagReader, BagWriter};
use trav_rosbag::msg::*;
use trav_rosbag::RosMessage;

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("trav-rosbag-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn peer(args: &[&str]) -> String {
    let out = Command::new(common::python())
        .arg(peers_dir().join("ros_bag_peer.py"))
        .args(args)
        .output()
        .expect("python3 runs (scripts/test.sh installs the peers)");
    assert!(
        out.status.success(),
        "peer {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn topic_of(type_name: &str) -> String {
    format!("/{}", type_name.replace("/msg/", "/"))
}

#[test]
fn we_read_what_rosbags_writes_in_mcap() {
    read_rosbags_bag("mcap");
}

#[test]
fn we_read_what_rosbags_writes_in_sqlite3() {
    read_rosbags_bag("sqlite3");
}

fn read_rosbags_bag(storage: &str) {
    let bag = temp(&format!("from-rosbags-{storage}"));
    let fixtures_dir = common::fixtures_dir();
    peer(&[
        "write",
        bag.to_str().unwrap(),
        fixtures_dir.to_str().unwrap(),
        storage,
    ]);
    let reader = BagReader::open(&bag).unwrap();
    let docs = fixtures();
    let mut seen = 0;
    let report = reader
        .for_each(None, None, |m| {
            let doc = docs
                .iter()
                .find(|d| topic_of(d["type"].as_str().unwrap()) == m.topic)
                .expect("known topic");
            assert_eq!(m.type_name, doc["type"].as_str().unwrap());
            let value = decode_json(&m.type_name, &m.data).unwrap();
            same(&doc["value"], &value, &m.topic).unwrap();
            seen += 1;
            Ok(())
        })
        .unwrap();
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
    assert_eq!(seen, docs.len());
    let (topics, _) = reader.topics().unwrap();
    assert_eq!(topics.len(), docs.len());
    assert!(topics.iter().all(|t| t.message_count == 1));
    // Filters by topic and time.
    let mut only = 0;
    reader
        .for_each(Some(&["/std_msgs/Bool"]), None, |_| {
            only += 1;
            Ok(())
        })
        .unwrap();
    assert_eq!(only, 1);
    let mut early = 0;
    reader
        .for_each(None, Some((0, 3_000_000_000)), |_| {
            early += 1;
            Ok(())
        })
        .unwrap();
    assert_eq!(early, 3);
    std::fs::remove_dir_all(&bag).ok();
}

/// Re-encodes a fixture with our codec (after decoding it) so the bag holds our bytes.
fn reencode<M: RosMessage>(w: &mut BagWriter, topic: &str, t: u64, bytes: &[u8]) {
    let m = M::decode(bytes).unwrap();
    w.write(topic, t, &m).unwrap();
}

#[test]
fn rosbags_and_mcap_ros2_read_what_we_write() {
    let bag = temp("ours");
    let docs = fixtures();
    let mut w = BagWriter::create(&bag).unwrap();
    for (i, doc) in docs.iter().enumerate() {
        let ty = doc["type"].as_str().unwrap();
        let topic = topic_of(ty);
        let t = (i as u64 + 1) * 1_000_000_000;
        let b = hex(doc["le"].as_str().unwrap());
        match ty {
            "std_msgs/msg/Bool" => reencode::<Bool>(&mut w, &topic, t, &b),
            "std_msgs/msg/String" => reencode::<StringMsg>(&mut w, &topic, t, &b),
            "std_msgs/msg/Header" => reencode::<Header>(&mut w, &topic, t, &b),
            "sensor_msgs/msg/PointCloud2" => reencode::<PointCloud2>(&mut w, &topic, t, &b),
            "sensor_msgs/msg/Image" => reencode::<Image>(&mut w, &topic, t, &b),
            "sensor_msgs/msg/CompressedImage" => reencode::<CompressedImage>(&mut w, &topic, t, &b),
            "sensor_msgs/msg/CameraInfo" => reencode::<CameraInfo>(&mut w, &topic, t, &b),
            "sensor_msgs/msg/Joy" => reencode::<Joy>(&mut w, &topic, t, &b),
            "tf2_msgs/msg/TFMessage" => reencode::<TfMessage>(&mut w, &topic, t, &b),
            "nav_msgs/msg/Odometry" => reencode::<Odometry>(&mut w, &topic, t, &b),
            "nav_msgs/msg/Path" => reencode::<Path>(&mut w, &topic, t, &b),
            "geometry_msgs/msg/PoseStamped" => reencode::<PoseStamped>(&mut w, &topic, t, &b),
            "geometry_msgs/msg/PoseWithCovarianceStamped" => {
                reencode::<PoseWithCovarianceStamped>(&mut w, &topic, t, &b)
            }
            "nav_msgs/msg/OccupancyGrid" => reencode::<OccupancyGrid>(&mut w, &topic, t, &b),
            "grid_map_msgs/msg/GridMap" => reencode::<GridMapMsg>(&mut w, &topic, t, &b),
            "visualization_msgs/msg/MarkerArray" => reencode::<MarkerArray>(&mut w, &topic, t, &b),
            "diagnostic_msgs/msg/DiagnosticArray" => {
                reencode::<DiagnosticArray>(&mut w, &topic, t, &b)
            }
            "trav_msgs/msg/Experience" => reencode::<Experience>(&mut w, &topic, t, &b),
            other => panic!("unknown {other}"),
        }
    }
    w.finish().unwrap();
    let read: Value = serde_json::from_str(&peer(&["read", bag.to_str().unwrap()])).unwrap();
    for reader in ["rosbags", "mcap_ros2"] {
        let msgs = read[reader].as_array().unwrap();
        assert_eq!(
            msgs.len(),
            docs.len(),
            "{reader} read another number of messages"
        );
        for (i, doc) in docs.iter().enumerate() {
            let ty = doc["type"].as_str().unwrap();
            let m = msgs
                .iter()
                .find(|m| m["topic"] == topic_of(ty))
                .unwrap_or_else(|| panic!("{reader}: no {ty}"));
            assert_eq!(m["type"], ty, "{reader}");
            assert_eq!(
                m["log_time"].as_u64(),
                Some((i as u64 + 1) * 1_000_000_000),
                "{reader}: {ty}"
            );
            same(&doc["value"], &m["value"], &format!("{reader} {ty}")).unwrap();
        }
    }
    std::fs::remove_dir_all(&bag).ok();
}

#[test]
fn damaged_bags_give_what_they_hold_or_a_clear_error() {
    let bag = temp("damaged");
    let mut w = BagWriter::create(&bag).unwrap();
    for i in 0..2000u64 {
        let msg = PointCloud2 {
            data: vec![(i % 251) as u8; 3000],
            width: 1000,
            height: 1,
            point_step: 3,
            row_step: 3000,
            ..Default::default()
        };
        w.write("/points", i * 1_000_000, &msg).unwrap();
    }
    let dir = w.finish().unwrap();
    let file = dir.join(format!(
        "{}_0.mcap",
        dir.file_name().unwrap().to_string_lossy()
    ));
    let bytes = std::fs::read(&file).unwrap();
    let full = BagReader::open(&file).unwrap();
    let (topics, report) = full.topics().unwrap();
    assert_eq!(topics[0].message_count, 2000);
    assert!(report.warnings.is_empty());

    // Cut in the middle of the data: the complete chunks are read, with a warning.
    let cut = dir.join("cut.mcap.part");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let (topics, report) = BagReader::open(&cut).unwrap().topics().unwrap();
    assert!(topics.first().map_or(0, |t| t.message_count) < 2000);
    assert_eq!(report.warnings.len(), 1, "{:?}", report.warnings);
    assert!(report.warnings[0].contains("cut.mcap.part"));

    // Not an MCAP file at all.
    let junk = dir.join("junk.mcap.part");
    std::fs::write(&junk, b"definitely not an mcap file").unwrap();
    let err = BagReader::open(&junk)
        .unwrap()
        .topics()
        .unwrap_err()
        .to_string();
    assert!(err.contains("junk.mcap.part"), "{err}");
    // Not a sqlite3 database either.
    let junk_db = dir.join("junk.db3");
    std::fs::write(&junk_db, b"definitely not sqlite").unwrap();
    let err = BagReader::open(&junk_db)
        .unwrap()
        .topics()
        .unwrap_err()
        .to_string();
    assert!(err.contains("junk.db3") && err.contains("sqlite3"), "{err}");
    std::fs::remove_file(&junk_db).unwrap();
    // A missing path and a folder without bags.
    assert!(BagReader::open(dir.join("missing")).is_err());
    let empty = temp("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert!(BagReader::open(&empty)
        .unwrap_err()
        .to_string()
        .contains("no .mcap"));
    // A message of the wrong type is refused by name.
    let reader = BagReader::open(&dir).unwrap();
    reader
        .for_each(None, Some((0, 0)), |m| {
            let err = m.decode::<Image>().unwrap_err().to_string();
            assert!(
                err.contains("/points") && err.contains("PointCloud2"),
                "{err}"
            );
            Ok(())
        })
        .unwrap();
    // Writing into an existing folder is refused.
    assert!(BagWriter::create(&dir).is_err());
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_dir_all(&empty).ok();
}

#[test]
fn messages_come_in_log_time_order_across_topics() {
    let bag = temp("order");
    let mut w = BagWriter::create(&bag).unwrap();
    // Written out of order, on two topics.
    for (topic, t) in [
        ("/a", 30u64),
        ("/b", 10),
        ("/a", 20),
        ("/b", 40),
        ("/a", 20),
    ] {
        w.write(
            topic,
            t,
            &Bool {
                data: topic == "/a",
            },
        )
        .unwrap();
    }
    w.finish().unwrap();
    let mut order = Vec::new();
    BagReader::open(&bag)
        .unwrap()
        .for_each(None, None, |m| {
            order.push((m.log_time_ns, m.topic));
            Ok(())
        })
        .unwrap();
    assert_eq!(
        order,
        vec![
            (10, "/b".into()),
            (20, "/a".into()),
            (20, "/a".into()),
            (30, "/a".into()),
            (40, "/b".into())
        ]
    );
    let mut stored = Vec::new();
    BagReader::open(&bag)
        .unwrap()
        .order(trav_rosbag::mcap_bag::ReadOrder::File)
        .for_each(None, None, |m| {
            stored.push(m.log_time_ns);
            Ok(())
        })
        .unwrap();
    assert_eq!(stored, vec![30, 10, 20, 40, 20]);
    std::fs::remove_dir_all(&bag).ok();
}

/// An MCAP file with one chunk per group of log times (in the order given), written by
/// the mcap crate; each message says where it was stored.
fn chunked_mcap(path: &std::path::Path, chunks: &[&[u64]]) {
    let mut w = mcap::WriteOptions::new()
        .chunk_size(None)
        .create(std::io::BufWriter::new(
            std::fs::File::create(path).unwrap(),
        ))
        .unwrap();
    let schema = w
        .add_schema(
            &StringMsg::type_name(),
            "ros2msg",
            StringMsg::definition().as_bytes(),
        )
        .unwrap();
    let channel = w
        .add_channel(schema, "/stored", "cdr", &Default::default())
        .unwrap();
    let mut sequence = 0;
    for (c, times) in chunks.iter().enumerate() {
        for (i, &t) in times.iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence,
                log_time: t,
                publish_time: t,
            };
            let text = StringMsg {
                data: format!("{c}.{i}"),
            };
            w.write_to_known_channel(&header, &text.encode()).unwrap();
            sequence += 1;
        }
        w.flush().unwrap();
    }
    w.finish().unwrap();
}

/// (log time, where stored) of every message, in the log-time read's order.
fn read_in_log_order(path: &std::path::Path) -> (Vec<(u64, String)>, Vec<String>) {
    let mut got = Vec::new();
    let report = BagReader::open(path)
        .unwrap()
        .for_each(None, None, |m| {
            got.push((m.log_time_ns, m.decode::<StringMsg>()?.data));
            Ok(())
        })
        .unwrap();
    (got, report.warnings)
}

/// A log-time read equals a stable sort of the stored order, whether the chunks follow
/// each other in time (streamed, each chunk sorted) or overlap (held and sorted).
#[test]
fn log_time_reads_sort_within_and_across_chunks() {
    let dir = temp("chunk-order");
    std::fs::create_dir_all(&dir).unwrap();
    let cases: [&[&[u64]]; 3] = [
        &[&[1, 2, 2], &[2, 5, 7], &[7, 9]],
        &[&[3, 1, 2], &[6, 4, 4, 5], &[9, 8]],
        &[&[1, 6, 2], &[3, 5], &[4, 9, 0]],
    ];
    for (k, chunks) in cases.iter().enumerate() {
        let path = dir.join(format!("case{k}.mcap"));
        chunked_mcap(&path, chunks);
        let mut want: Vec<(u64, String)> = chunks
            .iter()
            .enumerate()
            .flat_map(|(c, times)| {
                times
                    .iter()
                    .enumerate()
                    .map(move |(i, &t)| (t, format!("{c}.{i}")))
            })
            .collect();
        want.sort_by_key(|m| m.0);
        let (got, warnings) = read_in_log_order(&path);
        assert_eq!(got, want, "case {k}");
        assert!(warnings.is_empty(), "case {k}: {warnings:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A chunk header whose log times do not cover its messages (damage the chunk's CRC
/// does not see) is said in the read's warnings.
#[test]
fn a_chunk_header_that_misstates_its_log_times_is_warned() {
    let dir = temp("chunk-lies");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("lies.mcap");
    chunked_mcap(&path, &[&[10, 11], &[20, 21]]);
    let mut bytes = std::fs::read(&path).unwrap();
    // The first chunk record follows the magic (8 bytes), the header record and the
    // schema and channel records: find it by its opcode and start time.
    let at = (8..bytes.len() - 17)
        .find(|&p| bytes[p] == 0x06 && bytes[p + 9..p + 17] == 10u64.to_le_bytes())
        .unwrap();
    bytes[at + 9..at + 17].copy_from_slice(&11u64.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let (got, warnings) = read_in_log_order(&path);
    assert_eq!(got.len(), 4);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("outside those its header states"),
        "{}",
        warnings[0]
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// MCAP files as other writers make them: lz4 chunks, no chunks at all, no summary or
/// index, no message indexes.
#[test]
fn reads_lz4_unchunked_and_summaryless_mcap() {
    let dir = temp("variants");
    std::fs::create_dir_all(&dir).unwrap();
    let variants = [
        (
            "lz4",
            mcap::WriteOptions::new().compression(Some(mcap::Compression::Lz4)),
        ),
        ("unchunked", mcap::WriteOptions::new().use_chunks(false)),
        (
            "no-summary",
            mcap::WriteOptions::new()
                .emit_summary_records(false)
                .emit_summary_offsets(false)
                .emit_message_indexes(false)
                .emit_chunk_indexes(false),
        ),
    ];
    for (name, options) in variants {
        let path = dir.join(format!("{name}.mcap"));
        let mut w = options
            .create(std::io::BufWriter::new(
                std::fs::File::create(&path).unwrap(),
            ))
            .unwrap();
        let schema = w
            .add_schema(&Bool::type_name(), "ros2msg", Bool::definition().as_bytes())
            .unwrap();
        let channel = w
            .add_channel(schema, "/flag", "cdr", &Default::default())
            .unwrap();
        for i in 0..50u32 {
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: i,
                log_time: u64::from(i),
                publish_time: u64::from(i),
            };
            w.write_to_known_channel(&header, &Bool { data: i % 3 == 0 }.encode())
                .unwrap();
        }
        w.finish().unwrap();
        drop(w);
        let mut trues = 0;
        let report = BagReader::open(&path)
            .unwrap()
            .for_each(None, None, |m| {
                trues += usize::from(m.decode::<Bool>()?.data);
                Ok(())
            })
            .unwrap();
        assert!(report.warnings.is_empty(), "{name}: {:?}", report.warnings);
        assert_eq!(trues, 17, "{name}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn topics_that_are_not_cdr_are_skipped_with_one_warning() {
    let dir = temp("json-topic");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("mixed.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    let json = w
        .add_channel(0, "/diagnostics_json", "json", &Default::default())
        .unwrap();
    let schema = w
        .add_schema(&Bool::type_name(), "ros2msg", Bool::definition().as_bytes())
        .unwrap();
    let cdr = w
        .add_channel(schema, "/flag", "cdr", &Default::default())
        .unwrap();
    for i in 0..5u32 {
        let h = |channel_id| mcap::records::MessageHeader {
            channel_id,
            sequence: i,
            log_time: u64::from(i),
            publish_time: u64::from(i),
        };
        w.write_to_known_channel(&h(json), br#"{"ok": true}"#)
            .unwrap();
        w.write_to_known_channel(&h(cdr), &Bool { data: true }.encode())
            .unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let mut n = 0;
    let report = BagReader::open(&path)
        .unwrap()
        .for_each(None, None, |_| {
            n += 1;
            Ok(())
        })
        .unwrap();
    assert_eq!(n, 5);
    assert_eq!(report.warnings.len(), 1, "{:?}", report.warnings);
    assert!(
        report.warnings[0].contains("/diagnostics_json") && report.warnings[0].contains("json")
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The topic list comes from the summary section of a whole file: it must say what
/// reading every message says (a declared topic without messages is not listed).
#[test]
fn topics_from_the_summary_equal_counting_the_messages() {
    let bag = temp("summary");
    let mut w = BagWriter::create(&bag).unwrap();
    w.add_topic::<Bool>("/never", trav_rosbag::mcap_bag::Durability::Volatile)
        .unwrap();
    for i in 0..300u64 {
        w.write("/flag", i * 1_000_000, &Bool { data: i % 3 == 0 })
            .unwrap();
        if i % 7 == 0 {
            let text = StringMsg {
                data: format!("note {i}"),
            };
            w.write("/notes", i * 1_000_000 + 1, &text).unwrap();
        }
    }
    let dir = w.finish().unwrap();
    let reader = BagReader::open(&dir).unwrap();
    let mut counted: Vec<(String, String, u64)> = Vec::new();
    reader
        .for_each(None, None, |m| {
            match counted.iter_mut().find(|c| c.0 == m.topic) {
                Some(c) => c.2 += 1,
                None => counted.push((m.topic, m.type_name, 1)),
            }
            Ok(())
        })
        .unwrap();
    counted.sort();
    let (topics, report) = reader.topics().unwrap();
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
    let listed: Vec<(String, String, u64)> = topics
        .into_iter()
        .map(|t| (t.name, t.type_name, t.message_count))
        .collect();
    assert_eq!(listed, counted);
    assert_eq!(listed.len(), 2);
    std::fs::remove_dir_all(&bag).ok();
}

/// A folder is read as its metadata.yaml lists it: a storage file beside the listed one
/// is left out and named in the read's warnings; a listed file that is missing is an
/// error naming it; without a metadata.yaml every storage file is read.
#[test]
fn a_bag_folder_is_read_as_its_metadata_lists_it() {
    let bag = temp("listed");
    let mut w = BagWriter::create(&bag).unwrap();
    for i in 0..10u64 {
        w.write("/points", i * 1_000_000, &PointCloud2::default())
            .unwrap();
    }
    let dir = w.finish().unwrap();
    let name = dir.file_name().unwrap().to_string_lossy().to_string();
    let listed = dir.join(format!("{name}_0.mcap"));
    let stray = dir.join("stray.mcap");
    std::fs::copy(&listed, &stray).unwrap();
    let count = |reader: &BagReader| {
        let mut n = 0;
        let report = reader
            .for_each(None, None, |_| {
                n += 1;
                Ok(())
            })
            .unwrap();
        (n, report.warnings)
    };
    let reader = BagReader::open(&dir).unwrap();
    assert_eq!(reader.files(), std::slice::from_ref(&listed));
    let (n, warnings) = count(&reader);
    assert_eq!(n, 10, "the stray copy is not read");
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("stray.mcap") && warnings[0].contains("metadata.yaml"));
    let (topics, report) = reader.topics().unwrap();
    assert_eq!((topics[0].message_count, report.warnings.len()), (10, 1));

    std::fs::rename(&listed, dir.join("renamed.mcap")).unwrap();
    let err = BagReader::open(&dir).unwrap_err().to_string();
    assert!(
        err.contains(&format!("{name}_0.mcap")) && err.contains("metadata.yaml"),
        "{err}"
    );

    std::fs::remove_file(dir.join("metadata.yaml")).unwrap();
    let (n, warnings) = count(&BagReader::open(&dir).unwrap());
    assert_eq!(
        (n, warnings.len()),
        (20, 0),
        "without metadata.yaml: every storage file"
    );
    std::fs::remove_dir_all(&bag).ok();
}
