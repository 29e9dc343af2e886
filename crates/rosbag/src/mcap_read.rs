//! The messages of one MCAP file, read past damage: a chunk whose CRC or compression
//! fails is skipped with a warning and reading goes on with the next one; where the
//! records themselves are broken (a length field hit, a file cut short) the reader
//! looks for the next whole chunk and resumes there, as a field engineer with a
//! half-copied bag needs. What was skipped is said in the read's warnings, with the
//! byte offsets and the log times the lost chunk covered.
//!
//! The schemas and channels of the summary section (when the file has one) are known
//! from the start, so the messages after a damaged chunk that defined their channel are
//! still read.

use std::borrow::Cow;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use mcap::read::ChannelAccumulator;
use mcap::records::Record;
use mcap::Channel;

use crate::error::BagError;
use crate::mcap_bag::ReadReport;

/// Largest decompressed chunk accepted: a damaged size field must not make the reader
/// allocate what it says (writers use 1–100 MiB; ours 4 MiB).
const MAX_CHUNK_BYTES: u64 = 1 << 30;

const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_DATA_END: u8 = 0x0F;

/// What receives each message: its channel, log time and data.
pub(crate) type Visitor<'v> = dyn FnMut(&Channel<'_>, u64, &[u8]) -> Result<(), BagError> + 'v;

/// How the messages of a chunk are handed over.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ChunkOrder {
    /// As stored.
    File,
    /// By log time, ties in stored order: with chunks whose [`time_spans`] follow each
    /// other, that is the whole file in log-time order, streamed.
    LogTime,
}

/// Visits every readable message of the MCAP file `bytes` (magic included) in file
/// order, each chunk's messages in `order`: its channel, log time and data. Damage
/// becomes warnings in `report`; only the visitor's errors end the read.
pub(crate) fn for_each_message(
    path: &Path,
    bytes: &[u8],
    order: ChunkOrder,
    report: &mut ReadReport,
    visit: &mut Visitor<'_>,
) -> Result<(), BagError> {
    let mut channels = summary_channels(bytes);
    let mut unknown: BTreeSet<u16> = BTreeSet::new();
    let mut strange: BTreeMap<u8, usize> = BTreeMap::new();
    let mut pos = mcap::MAGIC.len();
    let end = bytes.len();
    while pos < end {
        let Some((opcode, body)) = record_at(bytes, pos) else {
            if bytes[pos..].starts_with(mcap::MAGIC) && pos + mcap::MAGIC.len() == end {
                break; // the closing magic without a footer before it
            }
            match next_chunk(bytes, pos + 1) {
                Some(next) => {
                    report.damage(format!(
                        "{}: damaged at byte {pos} of {end}: bytes {pos}–{next} skipped, reading on from the next chunk",
                        path.display()
                    ))?;
                    pos = next;
                    continue;
                }
                None => {
                    report.damage(format!(
                        "{}: damaged or cut off at byte {pos} of {end}; the records before it were read",
                        path.display()
                    ))?;
                    break;
                }
            }
        };
        let next = pos + 9 + body.len();
        match opcode {
            OP_DATA_END => {
                if !has_footer(bytes) {
                    report.damage(format!(
                        "{}: the summary after byte {next} is cut off or damaged (no footer at the end): every message was read",
                        path.display()
                    ))?;
                }
                break;
            }
            OP_FOOTER => break,
            OP_CHUNK => match chunk_contents(body) {
                Ok(plain) => {
                    let mut held = Vec::new();
                    for (opcode, record) in records(&plain) {
                        match parse(opcode, record) {
                            Ok(Record::Message { header, data }) if order == ChunkOrder::LogTime => {
                                match channels.get(header.channel_id) {
                                    Some(channel) => held.push((header.log_time, channel, data)),
                                    None => {
                                        unknown.insert(header.channel_id);
                                    }
                                }
                            }
                            Ok(record) => deliver(record, &mut channels, &mut unknown, visit)?,
                            Err(reason) => report.damage(format!(
                                "{}: a record in the chunk at byte {pos} is damaged ({reason}): skipped",
                                path.display()
                            ))?,
                        }
                    }
                    if !held.is_empty() {
                        deliver_by_log_time(path, pos, body, held, report, visit)?;
                    }
                }
                Err(reason) => report.damage(format!(
                    "{}: the chunk at byte {pos} is damaged ({reason}): its messages{} skipped",
                    path.display(),
                    chunk_times(body)
                ))?,
            },
            OP_SCHEMA | OP_CHANNEL | OP_MESSAGE => match parse(opcode, body) {
                Ok(record) => deliver(record, &mut channels, &mut unknown, visit)?,
                Err(reason) => report.damage(format!(
                    "{}: the record at byte {pos} is damaged ({reason}): skipped",
                    path.display()
                ))?,
            },
            0x01 | 0x07..=0x0E => {}
            other => *strange.entry(other).or_default() += 1,
        }
        pos = next;
    }
    for (opcode, n) in strange {
        report.damage(format!(
            "{}: {n} record(s) with opcode {opcode:#04x}, which MCAP does not define (damage, or a writer's private records): skipped",
            path.display()
        ))?;
    }
    if !unknown.is_empty() {
        report.damage(format!(
            "{}: messages on channels {unknown:?}, which no readable record defines: skipped",
            path.display()
        ))?;
    }
    Ok(())
}

/// Whether the file ends with a footer record and the closing magic.
fn has_footer(bytes: &[u8]) -> bool {
    // Footer: opcode, length 20, summary start, summary offset start, summary crc.
    const FOOTER: usize = 9 + 20;
    let Some(at) = bytes.len().checked_sub(FOOTER + mcap::MAGIC.len()) else {
        return false;
    };
    bytes.ends_with(mcap::MAGIC)
        && bytes[at] == OP_FOOTER
        && bytes[at + 1..at + 9] == 20u64.to_le_bytes()
}

/// The channels the summary section defines, or none when the file has no readable
/// summary (cut short, or written without one).
fn summary_channels(bytes: &[u8]) -> ChannelAccumulator<'static> {
    let whole = whole_records(bytes) + mcap::MAGIC.len() >= bytes.len();
    if !whole {
        return ChannelAccumulator::default();
    }
    match std::panic::catch_unwind(|| mcap::Summary::read(bytes)) {
        Ok(Ok(Some(summary))) => ChannelAccumulator::from_summary(&summary),
        _ => ChannelAccumulator::default(),
    }
}

/// Adds a schema or channel to `channels`, or hands a message to `visit`.
fn deliver(
    record: Record<'_>,
    channels: &mut ChannelAccumulator<'static>,
    unknown: &mut BTreeSet<u16>,
    visit: &mut Visitor<'_>,
) -> Result<(), BagError> {
    match record {
        // A redefinition that conflicts with the summary is damage the summary wins.
        Record::Schema { header, data } => {
            let _ = channels.add_schema(header, Cow::Owned(data.into_owned()));
        }
        Record::Channel(channel) => {
            let _ = channels.add_channel(channel);
        }
        Record::Message { header, data } => match channels.get(header.channel_id) {
            Some(channel) => visit(&channel, header.log_time, &data)?,
            None => {
                unknown.insert(header.channel_id);
            }
        },
        _ => {}
    }
    Ok(())
}

/// A chunk's messages in log-time order (stable: ties keep their stored order). A
/// message outside the log times the chunk's header states is damage to say: the read
/// streamed on the headers' word that no later chunk holds an earlier message.
fn deliver_by_log_time(
    path: &Path,
    pos: usize,
    body: &[u8],
    mut held: Vec<(u64, std::sync::Arc<Channel<'static>>, Cow<'_, [u8]>)>,
    report: &mut ReadReport,
    visit: &mut Visitor<'_>,
) -> Result<(), BagError> {
    if !held.is_sorted_by_key(|m| m.0) {
        held.sort_by_key(|m| m.0);
    }
    let (first, last) = (held[0].0, held[held.len() - 1].0);
    if span(body).is_some_and(|(start, end)| first < start || last > end) {
        report.damage(format!(
            "{}: the chunk at byte {pos} holds messages of log times {:.3}–{:.3} s, outside those its header states{}: they may come out of log-time order",
            path.display(),
            first as f64 * 1e-9,
            last as f64 * 1e-9,
            chunk_times(body)
        ))?;
    }
    for (log_time, channel, data) in held {
        visit(&channel, log_time, &data)?;
    }
    Ok(())
}

/// The log-time span of each record that holds messages (a chunk, by its header; a
/// message outside chunks, by its own time), in file order, read without decompressing
/// anything; `None` where a record cannot be framed or a chunk's span is inverted
/// (damage: only a full read can tell the order then).
pub(crate) fn time_spans(bytes: &[u8]) -> Option<Vec<(u64, u64)>> {
    let mut spans = Vec::new();
    let mut pos = mcap::MAGIC.len();
    while pos < bytes.len() {
        if bytes[pos..].starts_with(mcap::MAGIC) && pos + mcap::MAGIC.len() == bytes.len() {
            break;
        }
        let (opcode, body) = record_at(bytes, pos)?;
        match opcode {
            OP_DATA_END | OP_FOOTER => break,
            OP_CHUNK => spans.push(span(body).filter(|(a, b)| a <= b)?),
            OP_MESSAGE => {
                // Channel id (2), sequence (4), log time (8).
                let t = u64::from_le_bytes(body.get(6..14)?.try_into().ok()?);
                spans.push((t, t));
            }
            _ => {}
        }
        pos += 9 + body.len();
    }
    Some(spans)
}

/// A chunk header's first and last log time.
fn span(body: &[u8]) -> Option<(u64, u64)> {
    let time = |at: usize| Some(u64::from_le_bytes(body.get(at..at + 8)?.try_into().ok()?));
    Some((time(0)?, time(8)?))
}

/// A top-level record parsed by mcap, its panics (on damaged fields) caught.
fn parse(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    match std::panic::catch_unwind(|| mcap::parse_record(opcode, body)) {
        Ok(Ok(record)) => Ok(record),
        Ok(Err(e)) => Err(e.to_string()),
        Err(_) => Err("the MCAP decoder failed on it".into()),
    }
}

/// A chunk's records, decompressed and checked against its CRC before any is used: a
/// damaged chunk yields nothing rather than garbage. Decompressed here, into a buffer
/// of the size the header states (capped), and its records framed by the same
/// plausibility rules as the file's: a damaged length inside must not make anything
/// allocate what it says.
fn chunk_contents(body: &[u8]) -> Result<Vec<u8>, String> {
    let Record::Chunk { header, data } = parse(OP_CHUNK, body)? else {
        return Err("not a chunk".into());
    };
    if header.uncompressed_size > MAX_CHUNK_BYTES {
        return Err(format!(
            "it claims {} bytes uncompressed",
            header.uncompressed_size
        ));
    }
    let size = header.uncompressed_size as usize;
    let plain = match header.compression.as_str() {
        "" => data.into_owned(),
        "zstd" => zstd::bulk::decompress(&data, size).map_err(|e| format!("zstd: {e}"))?,
        "lz4" => {
            use std::io::Read;
            let mut out = Vec::with_capacity(size);
            lz4::Decoder::new(&data[..])
                .and_then(|d| d.take(size as u64 + 1).read_to_end(&mut out))
                .map_err(|e| format!("lz4: {e}"))?;
            out
        }
        other => return Err(format!("unknown compression `{other}`")),
    };
    if plain.len() != size {
        return Err(format!(
            "{} bytes decompressed, its header says {size}",
            plain.len()
        ));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(&plain) != header.uncompressed_crc {
        return Err("CRC mismatch".into());
    }
    if plausible_records(&plain, true) != plain.len() {
        return Err("its records do not fit in it".into());
    }
    Ok(plain)
}

/// The (opcode, body) of each record of `bytes`, which [`plausible_records`] found
/// whole.
fn records(bytes: &[u8]) -> impl Iterator<Item = (u8, &[u8])> {
    let mut pos = 0;
    std::iter::from_fn(move || {
        let header = bytes.get(pos..pos + 9)?;
        let len = usize::try_from(u64::from_le_bytes(header[1..9].try_into().ok()?)).ok()?;
        let body = bytes.get(pos + 9..(pos + 9).checked_add(len)?)?;
        pos += 9 + len;
        Some((header[0], body))
    })
}

/// " (log times a–b s)" of a chunk whose header is readable, else "".
fn chunk_times(body: &[u8]) -> String {
    match span(body) {
        Some((a, b)) if a <= b => {
            format!(
                " (log times {:.3}–{:.3} s)",
                a as f64 * 1e-9,
                b as f64 * 1e-9
            )
        }
        _ => String::new(),
    }
}

/// The opcode and body of the whole, plausible record at `pos`, if there is one.
fn record_at(bytes: &[u8], pos: usize) -> Option<(u8, &[u8])> {
    let header = bytes.get(pos..pos.checked_add(9)?)?;
    let len = usize::try_from(u64::from_le_bytes(header[1..9].try_into().ok()?)).ok()?;
    let body = bytes.get(pos + 9..(pos + 9).checked_add(len)?)?;
    plausible_record(header[0], body).then_some((header[0], body))
}

/// The offset of the next whole, plausible chunk (or data-end record) at or after
/// `from`.
fn next_chunk(bytes: &[u8], from: usize) -> Option<usize> {
    (from..bytes.len().saturating_sub(9)).find(|&p| {
        matches!(bytes[p], OP_CHUNK | OP_DATA_END)
            && record_at(bytes, p).is_some_and(|(op, body)| op != OP_DATA_END || body.len() == 4)
    })
}

/// Length of the longest prefix of an MCAP file that is the magic followed by whole,
/// plausible records (opcode byte, u64 length, body): lengths inside the records that
/// mcap parses at the top level (header, schema, channel, attachment, metadata) must fit
/// in their record, since mcap 0.26 would otherwise allocate whatever a corrupt length
/// field says (found by our fuzz target) or panic on a record length near 2⁶⁴.
pub(crate) fn whole_records(bytes: &[u8]) -> usize {
    mcap::MAGIC.len() + plausible_records(&bytes[mcap::MAGIC.len().min(bytes.len())..], false)
}

/// Length of the longest prefix of `bytes` made of whole, plausible records. Inside a
/// chunk (`in_chunk`) a chunk record is not plausible: MCAP does not nest them.
fn plausible_records(bytes: &[u8], in_chunk: bool) -> usize {
    let mut pos = 0;
    while let Some(header) = bytes.get(pos..pos + 9) {
        let len = u64::from_le_bytes(header[1..9].try_into().unwrap_or([0xFF; 8]));
        let left = (bytes.len() - pos - 9) as u64;
        if len > left || (in_chunk && header[0] == OP_CHUNK) {
            break;
        }
        let body = &bytes[pos + 9..pos + 9 + len as usize];
        if !plausible_record(header[0], body) {
            break;
        }
        pos += 9 + len as usize;
    }
    pos
}

/// A chunk's fields fit its body; an uncompressed chunk's records are whole and
/// plausible too (compressed ones are checked by their CRC while decoding).
fn plausible_chunk(body: &[u8]) -> bool {
    // start, end, uncompressed size (u64 each), uncompressed crc (u32), compression.
    let Some(b) = body.get(28..32) else {
        return false;
    };
    let name_len = u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize;
    let Some(compression) = body.get(32..32usize.saturating_add(name_len)) else {
        return false;
    };
    let at = 32 + name_len;
    let Some(len) = body
        .get(at..at + 8)
        .and_then(|b| b.try_into().ok())
        .map(u64::from_le_bytes)
    else {
        return false;
    };
    let Some(records) = usize::try_from(len)
        .ok()
        .and_then(|n| body.get(at + 8..(at + 8).checked_add(n)?))
    else {
        return false;
    };
    if !compression.is_empty() {
        return true;
    }
    plausible_records(records, true) == records.len()
}

/// A map of strings (u32-prefixed keys and values, in pairs) that its strings fit in.
fn plausible_string_map(map: &[u8]) -> bool {
    let mut at = 0usize;
    let mut strings = 0usize;
    while at < map.len() {
        let Some(b) = map.get(at..at + 4) else {
            return false;
        };
        at = at.saturating_add(4 + u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
        strings += 1;
        if at > map.len() {
            return false;
        }
    }
    strings.is_multiple_of(2)
}

/// Whether the length-prefixed fields of a top-level record fit inside its body.
fn plausible_record(opcode: u8, body: &[u8]) -> bool {
    // Field kinds: 2/4/8 = fixed bytes, S = u32-prefixed string, map or array,
    // B = u32-prefixed bytes, L = u64-prefixed bytes, M = u32-prefixed map of strings,
    // I = u32-prefixed map of (u16, u64), R = u32-prefixed array of (u64, u64).
    let layout: &[u8] = match opcode {
        0x01 => b"SS",    // Header: profile, library
        0x03 => b"2SSB",  // Schema: id, name, encoding, data
        0x04 => b"22SSM", // Channel: id, schema id, topic, encoding, metadata map
        0x06 => return plausible_chunk(body),
        0x07 => b"2R",        // Message index: channel id, (time, offset) records
        0x08 => b"8888I8S88", // Chunk index
        0x09 => b"88SSL4",    // Attachment: times, name, media type, data, crc
        0x0A => b"88888SS",   // Attachment index
        0x0B => b"82444488I", // Statistics (…, channel message counts)
        0x0C => b"SM",        // Metadata: name, map
        0x0D => b"88S",       // Metadata index
        _ => return true,
    };
    let mut at = 0usize;
    for &kind in layout {
        let size = match kind {
            b'2' => 2,
            b'4' => 4,
            b'8' => 8,
            b'S' | b'B' | b'M' | b'I' | b'R' => match body.get(at..at + 4) {
                Some(b) => {
                    let n = u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize;
                    if kind == b'M'
                        && !plausible_string_map(
                            body.get(at + 4..(at + 4).saturating_add(n)).unwrap_or(&[]),
                        )
                    {
                        return false;
                    }
                    if (kind == b'I' && !n.is_multiple_of(10))
                        || (kind == b'R' && !n.is_multiple_of(16))
                    {
                        return false;
                    }
                    4 + n
                }
                None => return false,
            },
            _ => match body.get(at..at + 8).and_then(|b| b.try_into().ok()) {
                Some(b) => match usize::try_from(u64::from_le_bytes(b)) {
                    Ok(n) => n.saturating_add(8),
                    Err(_) => return false,
                },
                None => return false,
            },
        };
        at = at.saturating_add(size);
        if at > body.len() {
            return false;
        }
    }
    true
}
