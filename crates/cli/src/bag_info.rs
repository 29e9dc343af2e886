//! `trav bag info`: what a recording holds, as `ros2 bag info` shows it.

use std::path::Path;

use anyhow::Result;
use trav_rosbag::mcap_bag::{BagReader, ReadOrder};

pub fn run(bag: &Path, json: bool) -> Result<()> {
    let reader = BagReader::open(bag)?.order(ReadOrder::File);
    let (mut first, mut last, mut count) = (u64::MAX, 0u64, 0u64);
    let mut bytes = 0usize;
    let mut topics: Vec<(String, String, u64)> = Vec::new();
    let report = reader.for_each(None, None, |m| {
        first = first.min(m.log_time_ns);
        last = last.max(m.log_time_ns);
        count += 1;
        bytes += m.data.len();
        match topics.iter_mut().find(|t| t.0 == m.topic) {
            Some(t) => t.2 += 1,
            None => topics.push((m.topic, m.type_name, 1)),
        }
        Ok(())
    })?;
    topics.sort();
    if count == 0 {
        first = 0;
    }
    let duration_s = last.saturating_sub(first) as f64 * 1e-9;
    if json {
        let value = serde_json::json!({
            "files": reader.files(),
            "messages": count,
            "payload_bytes": bytes,
            "start_ns": first,
            "end_ns": last,
            "duration_s": duration_s,
            "topics": topics.iter().map(|(n, t, c)| serde_json::json!({"name": n, "type": t, "count": c})).collect::<Vec<_>>(),
            "warnings": report.warnings,
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    println!(
        "Files:        {}",
        reader
            .files()
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!("Duration:     {duration_s:.3}s");
    println!("Start:        {:.3} s since epoch", first as f64 * 1e-9);
    println!("End:          {:.3} s since epoch", last as f64 * 1e-9);
    println!(
        "Messages:     {count} ({:.1} MB of payload)",
        bytes as f64 / 1e6
    );
    println!("Topic information:");
    for (name, ty, c) in &topics {
        println!("  Topic: {name} | Type: {ty} | Count: {c} | Serialization Format: cdr");
    }
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}
