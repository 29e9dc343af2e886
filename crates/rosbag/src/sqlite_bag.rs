//! rosbag2's sqlite3 storage (`.db3`, the default before Iron): tables `topics`
//! (id, name, type, serialization_format, …) and `messages` (topic_id, timestamp,
//! data). Messages come out in timestamp order, which sqlite sorts for us.

use std::collections::HashMap;
use std::path::Path;

use rusqlite::{Connection, OpenFlags};

use crate::error::BagError;
use crate::mcap_bag::{BagMessage, ReadReport};

fn err(path: &Path, e: impl std::fmt::Display) -> BagError {
    BagError::Format {
        path: path.to_path_buf(),
        reason: format!("sqlite3 bag: {e}"),
    }
}

pub(crate) fn for_each(
    path: &Path,
    topics: Option<&[&str]>,
    time_range_ns: Option<(u64, u64)>,
    report: &mut ReadReport,
    visit: &mut impl FnMut(BagMessage) -> Result<(), BagError>,
) -> Result<(), BagError> {
    let db = Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|e| err(path, e))?;
    let mut known: HashMap<i64, (String, String)> = HashMap::new();
    {
        let mut stmt = db
            .prepare("SELECT id, name, type, serialization_format FROM topics")
            .map_err(|e| err(path, e))?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                ))
            })
            .map_err(|e| err(path, e))?;
        for row in rows {
            let (id, name, ty, format) = row.map_err(|e| err(path, e))?;
            if !topics.is_none_or(|t| t.contains(&name.as_str())) {
                continue;
            }
            if format == "cdr" {
                known.insert(id, (name, ty));
            } else {
                report.warnings.push(format!(
                    "{}: topic {name} has serialization format `{format}`, not CDR: skipped",
                    path.display()
                ));
            }
        }
    }
    let (from, to) = time_range_ns.unwrap_or((0, u64::MAX));
    let (from, to) = (
        from.min(i64::MAX as u64) as i64,
        to.min(i64::MAX as u64) as i64,
    );
    let mut stmt = db
        .prepare("SELECT topic_id, timestamp, data FROM messages WHERE timestamp >= ?1 AND timestamp <= ?2 ORDER BY timestamp, id")
        .map_err(|e| err(path, e))?;
    let mut rows = stmt.query([from, to]).map_err(|e| err(path, e))?;
    while let Some(row) = rows.next().map_err(|e| err(path, e))? {
        let topic_id: i64 = row.get(0).map_err(|e| err(path, e))?;
        let Some((topic, type_name)) = known.get(&topic_id) else {
            continue;
        };
        let stamp: i64 = row.get(1).map_err(|e| err(path, e))?;
        let data: Vec<u8> = row.get(2).map_err(|e| err(path, e))?;
        visit(BagMessage {
            topic: topic.clone(),
            type_name: type_name.clone(),
            log_time_ns: stamp.max(0) as u64,
            data,
        })?;
    }
    Ok(())
}
