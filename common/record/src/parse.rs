//! One MCAP record at a time, parsed defensively: every length is checked against the bytes
//! that hold it before anything is allocated, chunks are decompressed by us (bounded by their
//! declared size) and used only when their CRC matches. The `mcap` crate parses the record
//! bodies whose lengths were checked; its own chunk reader would allocate whatever a damaged
//! record inside a chunk claims before it checks the CRC.

use mcap::records::{self, Record, op};
use std::borrow::Cow;
use std::sync::Arc;

/// A chunk body's fixed fields before the compression name: start and end time,
/// uncompressed size, uncompressed CRC, the name's length.
const CHUNK_FIXED: usize = 8 + 8 + 8 + 4 + 4;
/// A message record's header: channel id, sequence, log time, publish time.
const MESSAGE_HEADER: usize = 2 + 4 + 8 + 8;

/// A schema or channel definition, from an intact chunk or the summary.
pub(super) enum Def {
    Schema(Arc<mcap::Schema<'static>>),
    Channel(records::Channel),
}

/// One readable top-level record.
pub(super) enum Item {
    /// A chunk or a message outside chunks, with the least and greatest log time (ns) of its
    /// messages.
    Messages {
        time: Option<(u64, u64)>,
        defs: Vec<Def>,
    },
    Def(Def),
    Metadata(records::Metadata),
    /// With its data section CRC.
    DataEnd(u32),
    /// Indexes, statistics, attachments, the header: nothing a recording needs.
    Other,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Section {
    Data,
    /// After `DataEnd`.
    Summary,
}

/// Reads the record at `at`, which must end by `limit` and belong in `section`; returns it
/// with its end.
pub(super) fn read_at(
    bytes: &[u8],
    at: usize,
    limit: usize,
    section: Section,
) -> Result<(Item, usize), String> {
    if at + 9 > limit {
        return Err("a record header runs past the end of the data".into());
    }
    let opcode = bytes[at];
    let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().expect("8 bytes"));
    let end = (at as u64 + 9)
        .checked_add(len)
        .filter(|e| *e <= limit as u64)
        .ok_or_else(|| format!("opcode {opcode:#04x}: its length {len} runs past the data"))?
        as usize;
    let body = &bytes[at + 9..end];
    if !allowed(opcode, at, section, body) {
        return Err(format!("no record starts here (opcode {opcode:#04x})"));
    }
    let item = match opcode {
        op::CHUNK => {
            let (header, data) =
                chunk_parts(body).ok_or("its header does not agree with its length")?;
            read_chunk(&header, data)?
        }
        op::MESSAGE => Item::Messages {
            time: Some(
                u64_at(body, 6)
                    .map(|t| (t, t))
                    .ok_or("a message too short")?,
            ),
            defs: Vec::new(),
        },
        op::SCHEMA | op::CHANNEL | op::METADATA => match parse(opcode, body)? {
            Record::Schema { header, data } => Item::Def(schema(header, data)),
            Record::Channel(c) => Item::Def(Def::Channel(c)),
            Record::Metadata(m) => Item::Metadata(m),
            _ => Item::Other,
        },
        op::DATA_END => Item::DataEnd(u32::from_le_bytes(body.try_into().expect("4 bytes"))),
        _ => Item::Other,
    };
    Ok((item, end))
}

/// Whether a record with `opcode` may stand at `at` in `section`, with the body lengths that
/// can be checked without parsing.
fn allowed(opcode: u8, at: usize, section: Section, body: &[u8]) -> bool {
    match (section, opcode) {
        (Section::Data, op::HEADER) => at == mcap::MAGIC.len(),
        (Section::Data, op::MESSAGE_INDEX) => message_index_shaped(body),
        (Section::Data, op::DATA_END) => body.len() == 4,
        (Section::Data, op::SCHEMA | op::CHANNEL | op::MESSAGE | op::CHUNK) => true,
        (Section::Data, op::ATTACHMENT | op::METADATA) => true,
        (Section::Summary, op::SUMMARY_OFFSET) => body.len() == 1 + 8 + 8,
        (Section::Summary, op::SCHEMA | op::CHANNEL | op::CHUNK_INDEX | op::STATISTICS) => true,
        (Section::Summary, op::ATTACHMENT_INDEX | op::METADATA_INDEX) => true,
        _ => false,
    }
}

/// Decompresses a chunk whole and checks its CRC; only then are its records used.
fn read_chunk(header: &records::ChunkHeader, data: &[u8]) -> Result<Item, String> {
    let mut time: Option<(u64, u64)> = None;
    let mut defs = Vec::new();
    for r in chunk_records(header, data)? {
        match r {
            Record::Message { header, .. } => {
                let t = header.log_time;
                time = Some(time.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
            }
            Record::Schema { header, data } => defs.push(schema(header, data)),
            Record::Channel(c) => defs.push(Def::Channel(c)),
            _ => {}
        }
    }
    Ok(Item::Messages { time, defs })
}

/// The messages, schemas and channels of a chunk, once its records decompress to exactly
/// their declared size and match its CRC.
pub(super) fn chunk_records(
    header: &records::ChunkHeader,
    data: &[u8],
) -> Result<Vec<Record<'static>>, String> {
    let raw = decompress(header, data)?;
    let mut out = Vec::new();
    let mut at = 0;
    while at < raw.len() {
        let end = u64_at(&raw, at + 1)
            .and_then(|len| (at as u64 + 9).checked_add(len))
            .filter(|e| *e <= raw.len() as u64)
            .ok_or("a record inside runs past its end")? as usize;
        let (opcode, body) = (raw[at], &raw[at + 9..end]);
        if matches!(opcode, op::MESSAGE | op::SCHEMA | op::CHANNEL) {
            out.push(parse(opcode, body)?.into_owned());
        }
        at = end;
    }
    Ok(out)
}

fn decompress(header: &records::ChunkHeader, data: &[u8]) -> Result<Vec<u8>, String> {
    use std::io::Read as _;
    let size = header.uncompressed_size;
    let raw = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => {
            let mut out = Vec::new();
            zstd::stream::read::Decoder::with_buffer(data)
                .and_then(|d| d.take(size.saturating_add(1)).read_to_end(&mut out))
                .map_err(|e| format!("its records do not decompress ({e})"))?;
            out
        }
        other => return Err(format!("its compression {other:?} is not zstd")),
    };
    if raw.len() as u64 != size {
        let more = if raw.len() as u64 > size {
            " or more"
        } else {
            ""
        };
        return Err(format!(
            "its records decompress to {}{more} bytes, its header says {size}",
            raw.len()
        ));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(&raw) != header.uncompressed_crc {
        return Err("its records fail their CRC".into());
    }
    Ok(raw)
}

/// Parses a message, schema, channel or metadata body whose length prefixes all fit in it.
pub(super) fn parse(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    let fits = match opcode {
        op::MESSAGE => body.len() >= MESSAGE_HEADER,
        op::SCHEMA => prefixes_fit(body, &[Field::U16, Field::Str, Field::Str, Field::Str]),
        op::CHANNEL => prefixes_fit(
            body,
            &[Field::U16, Field::U16, Field::Str, Field::Str, Field::Map],
        ),
        op::METADATA => prefixes_fit(body, &[Field::Str, Field::Map]),
        _ => false,
    };
    if !fits {
        return Err(format!(
            "opcode {opcode:#04x}: a length inside runs past the record"
        ));
    }
    mcap::parse_record(opcode, body).map_err(|e| format!("opcode {opcode:#04x}: {e}"))
}

#[derive(Clone, Copy)]
enum Field {
    U16,
    /// A u32 length, then that many bytes.
    Str,
    /// A u32 length, then string pairs filling it.
    Map,
}

/// Whether `body` starts with `fields` and every length prefix in them fits (binrw reserves
/// what a prefix claims before it reads).
fn prefixes_fit(body: &[u8], fields: &[Field]) -> bool {
    let str_end = |at: usize, limit: usize| {
        let n = u32::from_le_bytes(body.get(at..at + 4)?.try_into().ok()?) as usize;
        Some(at + 4 + n).filter(|e| *e <= limit)
    };
    let mut at = 0;
    for f in fields {
        let next = match f {
            Field::U16 => Some(at + 2).filter(|e| *e <= body.len()),
            Field::Str => str_end(at, body.len()),
            Field::Map => str_end(at, body.len()).filter(|end| {
                let mut p = at + 4;
                while p < *end {
                    match str_end(p, *end).and_then(|k| str_end(k, *end)) {
                        Some(v) => p = v,
                        None => return false,
                    }
                }
                true
            }),
        };
        match next {
            Some(n) => at = n,
            None => return false,
        }
    }
    true
}

fn schema(header: records::SchemaHeader, data: Cow<[u8]>) -> Def {
    Def::Schema(Arc::new(mcap::Schema {
        id: header.id,
        name: header.name,
        encoding: header.encoding,
        data: Cow::Owned(data.into_owned()),
    }))
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

/// A message index body: channel id, then a byte length that exactly covers 16-byte entries.
fn message_index_shaped(body: &[u8]) -> bool {
    body.len() >= 6
        && u32::from_le_bytes(body[2..6].try_into().expect("4 bytes")) as usize == body.len() - 6
        && (body.len() - 6).is_multiple_of(16)
}

/// A chunk body's header and compressed records, if its lengths fit the body.
pub(super) fn chunk_parts(body: &[u8]) -> Option<(records::ChunkHeader, &[u8])> {
    let name_len = u32::from_le_bytes(body.get(28..32)?.try_into().ok()?) as usize;
    if name_len > 8 {
        return None;
    }
    let name = std::str::from_utf8(body.get(32..32 + name_len)?).ok()?;
    let size = u64_at(body, 32 + name_len)?;
    let data_at = CHUNK_FIXED + name_len + 8;
    let data = body.get(data_at..data_at.checked_add(usize::try_from(size).ok()?)?)?;
    let header = records::ChunkHeader {
        message_start_time: u64_at(body, 0)?,
        message_end_time: u64_at(body, 8)?,
        uncompressed_size: u64_at(body, 16)?,
        uncompressed_crc: u32::from_le_bytes(body.get(24..28)?.try_into().ok()?),
        compression: name.to_string(),
        compressed_size: size,
    };
    Some((header, data))
}

/// Whether a chunk record starts at `at` and ends by `limit`, its record length exactly its
/// header plus its compressed size, compressed with zstd or not at all.
pub(super) fn chunk_shaped(bytes: &[u8], at: usize, limit: usize) -> bool {
    let Some(len) = u64_at(bytes, at + 1).filter(|_| bytes[at] == op::CHUNK) else {
        return false;
    };
    let body_at = at + 9;
    if len > limit.saturating_sub(body_at) as u64 {
        return false;
    }
    let body = &bytes[body_at..body_at + len as usize];
    chunk_parts(body).is_some_and(|(h, data)| {
        matches!(h.compression.as_str(), "zstd" | "")
            && data.as_ptr_range().end == body.as_ptr_range().end
    })
}

/// The start and end times at the head of a chunk body, unchecked (no CRC covers them).
pub(super) fn chunk_times(body: &[u8]) -> Option<(u64, u64)> {
    Some((u64_at(body, 0)?, u64_at(body, 8)?))
}
