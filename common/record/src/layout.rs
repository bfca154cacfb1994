//! Where a recording's readable records are: one walk over its top-level records that
//! decompresses every chunk and checks its CRC, and past a damaged stretch scans forward byte
//! by byte to the next record that proves itself (a chunk whose CRC matches, `DataEnd`, our
//! metadata, or the footer). Offsets after inserted or removed bytes are all shifted, the footer's
//! `summary_start` too, so the summary's chunk index cannot be trusted to find the chunks.

use super::damage::Damage;
use super::parse::{self, Def, Item, Section, read_at};
use mcap::records::{self, Record, op};
use std::collections::BTreeMap;
use std::sync::Arc;

/// Opcode, length and the footer's three fields (summary start, summary offset start, CRC).
const FOOTER_LEN: usize = 1 + 8 + 8 + 8 + 4;

/// A readable top-level record that holds messages.
#[derive(Clone, Copy, Debug)]
struct Span {
    at: usize,
    end: usize,
    /// Least and greatest log time of its messages (ns).
    time: Option<(u64, u64)>,
}

/// The readable part of a recording, and its damage.
pub(super) struct Layout {
    /// The first `ganglion` metadata record.
    pub metadata: Option<BTreeMap<String, String>>,
    channels: BTreeMap<u16, Arc<mcap::Channel<'static>>>,
    spans: Vec<Span>,
    /// Damaged stretches in file order; their `lost` lists are empty here.
    pub damage: Vec<Damage>,
    /// Where the unreadable end of a file without its footer begins (the writer died there).
    pub tail: Option<u64>,
    /// Chunks in the file: intact and lost.
    pub chunks: usize,
}

impl Layout {
    /// Walks `bytes` (which start with the MCAP magic). An error is a contradiction in the
    /// readable part, e.g. a channel defined twice in two ways.
    pub fn walk(bytes: &[u8]) -> Result<Layout, String> {
        let footer_at = bytes
            .ends_with(mcap::MAGIC)
            .then(|| bytes.len().checked_sub(mcap::MAGIC.len() + FOOTER_LEN))
            .flatten()
            .filter(|at| *at >= mcap::MAGIC.len() && bytes[*at] == op::FOOTER);
        let mut w = Walker {
            bytes,
            footer_at,
            section: Section::Data,
            data_end: None,
            defs: Vec::new(),
            summary_defs: Vec::new(),
            summary_trusted: false,
            metadata: None,
            spans: Vec::new(),
            damage: Vec::new(),
            tail: None,
            chunks: 0,
        };
        w.walk();
        w.finish()
    }

    /// Calls `f` on every message of the intact chunks (and outside chunks) in file order.
    pub fn for_each_message(
        &self,
        bytes: &[u8],
        mut f: impl FnMut(&mcap::Message) -> Result<(), String>,
    ) -> Result<(), String> {
        for s in &self.spans {
            let (opcode, body) = (bytes[s.at], &bytes[s.at + 9..s.end]);
            let records = match opcode {
                op::CHUNK => parse::chunk_parts(body)
                    .ok_or_else(|| "a chunk read before does not parse".to_string())
                    .and_then(|(header, data)| parse::chunk_records(&header, data))
                    .map_err(|e| format!("the chunk at byte {}: {e}", s.at))?,
                _ => vec![parse::parse(opcode, body)?.into_owned()],
            };
            for r in records {
                if let Record::Message { header, data } = r {
                    let channel = self.channels.get(&header.channel_id).ok_or_else(|| {
                        format!(
                            "a message on channel {}, which no readable record defines",
                            header.channel_id
                        )
                    })?;
                    f(&mcap::Message {
                        channel: channel.clone(),
                        sequence: header.sequence,
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                        data,
                    })?;
                }
            }
        }
        Ok(())
    }
}

/// A damaged stretch as the walk finds it.
struct Found {
    damage: Damage,
    /// Readable spans before it.
    spans_before: usize,
    /// Its first record's chunk header times, if that was a chunk.
    header_time: Option<(u64, u64)>,
}

struct Walker<'a> {
    bytes: &'a [u8],
    /// Where the footer starts, if the file ends with one and the closing magic.
    footer_at: Option<usize>,
    section: Section,
    /// Where DataEnd starts and its data section CRC.
    data_end: Option<(usize, u32)>,
    /// Definitions in the data section, and in the summary.
    defs: Vec<Def>,
    summary_defs: Vec<Def>,
    /// Whether the summary was read whole and its CRC matches (or it has none).
    summary_trusted: bool,
    metadata: Option<BTreeMap<String, String>>,
    spans: Vec<Span>,
    damage: Vec<Found>,
    tail: Option<u64>,
    chunks: usize,
}

impl Walker<'_> {
    fn walk(&mut self) {
        let limit = self.footer_at.unwrap_or(self.bytes.len());
        let mut at = mcap::MAGIC.len();
        loop {
            if Some(at) == self.footer_at || closes_at(self.bytes, at) {
                self.close(at);
                return;
            }
            if at == limit {
                // A file without footer that stops at a record boundary.
                self.tail = Some(at as u64);
                return;
            }
            match read_at(self.bytes, at, limit, self.section) {
                Ok((item, end)) => {
                    self.take(item, at, end);
                    at = end;
                }
                Err(why) => match self.skip_damage(at, limit, why) {
                    Some(next) => at = next,
                    None => return,
                },
            }
        }
    }

    fn take(&mut self, item: Item, at: usize, end: usize) {
        let defs = match self.section {
            Section::Data => &mut self.defs,
            Section::Summary => &mut self.summary_defs,
        };
        match item {
            Item::Messages { time, defs: d } => {
                if self.bytes[at] == op::CHUNK {
                    self.chunks += 1;
                }
                self.spans.push(Span { at, end, time });
                defs.extend(d);
            }
            Item::Def(d) => defs.push(d),
            Item::Metadata(m) => {
                if m.name == super::METADATA_NAME && self.metadata.is_none() {
                    self.metadata = Some(m.metadata);
                }
            }
            Item::DataEnd(crc) => {
                self.data_end = Some((at, crc));
                self.section = Section::Summary;
            }
            Item::Other => {}
        }
    }

    /// Records the damaged stretch from `at` and returns where reading goes on, or `None`
    /// when nothing readable follows (the end of a file whose writer died).
    fn skip_damage(&mut self, at: usize, limit: usize, why: String) -> Option<usize> {
        let (next, shaped) = resync(self.bytes, at + 1, limit, self.section);
        let Some(next) = next.or(self.footer_at) else {
            self.tail = Some(at as u64);
            return None;
        };
        let header_time = (self.bytes[at] == op::CHUNK)
            .then(|| self.bytes.get(at + 9..limit).and_then(parse::chunk_times))
            .flatten();
        let chunks = match self.section {
            Section::Data => usize::from(self.bytes[at] == op::CHUNK) + shaped,
            Section::Summary => 0,
        };
        let d = Damage {
            at: Some(at as u64),
            bytes: (next - at) as u64,
            why,
            first_chunk: self.chunks + 1,
            chunks,
            in_summary: self.section == Section::Summary,
            window: None,
            lost: Vec::new(),
        };
        self.chunks += chunks;
        self.damage.push(Found {
            damage: d,
            spans_before: self.spans.len(),
            header_time,
        });
        Some(next)
    }

    /// At the footer: the summary's definitions count if its CRC matches; bytes after the
    /// closing magic are damage.
    fn close(&mut self, footer_at: usize) {
        self.check_summary(footer_at);
        let end = footer_at + FOOTER_LEN + mcap::MAGIC.len();
        if end < self.bytes.len() {
            let mut d = Damage::unlocated("bytes after the closing magic", true);
            (d.at, d.bytes) = (Some(end as u64), (self.bytes.len() - end) as u64);
            self.damage.push(Found {
                damage: d,
                spans_before: self.spans.len(),
                header_time: None,
            });
        }
    }

    fn check_summary(&mut self, footer_at: usize) {
        let Some((data_end, _)) = self.data_end else {
            return;
        };
        let summary_start = data_end + 1 + 8 + 4;
        let crc = u32::from_le_bytes(
            self.bytes[footer_at + 25..footer_at + 29]
                .try_into()
                .expect("4 bytes"),
        );
        if self.damage.iter().any(|f| f.damage.in_summary) {
            return;
        }
        if crc != 0 && crc32fast::hash(&self.bytes[summary_start..footer_at + 25]) != crc {
            self.damage.push(Found {
                damage: Damage::unlocated("the summary section's CRC does not match", true),
                spans_before: self.spans.len(),
                header_time: None,
            });
        } else {
            self.summary_trusted = true;
        }
    }

    fn finish(mut self) -> Result<Layout, String> {
        self.check_data_section();
        if self.summary_trusted {
            self.defs.append(&mut self.summary_defs);
        }
        let channels = resolve(self.defs)?;
        let spans = self.spans;
        let damage = self
            .damage
            .into_iter()
            .map(|f| {
                let mut d = f.damage;
                if !d.in_summary && d.at.is_some() {
                    d.window = Some(window(&spans, f.spans_before, f.header_time, d.chunks));
                }
                d
            })
            .collect();
        Ok(Layout {
            metadata: self.metadata,
            channels,
            spans,
            damage,
            tail: self.tail,
            chunks: self.chunks,
        })
    }

    /// A data section that reads cleanly but whose CRC (in DataEnd) does not match was
    /// damaged where nothing checks it: outside the chunks' contents.
    fn check_data_section(&mut self) {
        let Some((at, crc)) = self.data_end else {
            return;
        };
        let located = self.damage.iter().any(|f| !f.damage.in_summary);
        if crc != 0 && !located && crc32fast::hash(&self.bytes[..at]) != crc {
            let why = "the data section's CRC does not match, outside the chunks' contents (a \
                       chunk header, an index or the metadata)";
            self.damage.insert(
                0,
                Found {
                    damage: Damage::unlocated(why, false),
                    spans_before: 0,
                    header_time: None,
                },
            );
        }
    }
}

/// The log times a damaged stretch's messages can have: between the last message before it and
/// the first after it, or its chunk header's times when it is one chunk whose header agrees.
fn window(
    spans: &[Span],
    before: usize,
    header_time: Option<(u64, u64)>,
    chunks: usize,
) -> (u64, u64) {
    let lo = spans[..before]
        .iter()
        .rev()
        .find_map(|s| s.time)
        .map_or(0, |t| t.1);
    let hi = spans[before..]
        .iter()
        .find_map(|s| s.time)
        .map_or(u64::MAX, |t| t.0);
    match header_time {
        Some((s, e)) if chunks == 1 && lo <= s && s <= e && e <= hi => (s, e),
        _ => (lo, hi),
    }
}

/// The first position from `from` where a record that proves itself starts: the footer with
/// the closing magic, or in the data section a chunk whose lengths agree and whose CRC matches,
/// a `DataEnd`, or the `ganglion` metadata. Also returns how
/// many chunk-shaped records it passed whose contents failed, each a lost chunk.
fn resync(bytes: &[u8], from: usize, limit: usize, section: Section) -> (Option<usize>, usize) {
    let mut shaped = 0;
    for i in from..limit {
        if closes_at(bytes, i) {
            return (Some(i), shaped);
        }
        if section == Section::Summary {
            continue;
        }
        match bytes[i] {
            op::CHUNK if parse::chunk_shaped(bytes, i, limit) => {
                if read_at(bytes, i, limit, section).is_ok() {
                    return (Some(i), shaped);
                }
                shaped += 1;
            }
            op::DATA_END if i + 13 <= limit && bytes[i + 1..i + 9] == 4u64.to_le_bytes() => {
                return (Some(i), shaped);
            }
            op::METADATA if our_metadata(bytes, i) && read_at(bytes, i, limit, section).is_ok() => {
                return (Some(i), shaped);
            }
            _ => {}
        }
    }
    (None, shaped)
}

/// Whether a footer record followed by the closing magic starts at `at`.
fn closes_at(bytes: &[u8], at: usize) -> bool {
    let magic_at = at + FOOTER_LEN;
    bytes.get(at) == Some(&op::FOOTER)
        && bytes.get(at + 1..at + 9) == Some(&20u64.to_le_bytes()[..])
        && bytes.get(magic_at..magic_at + mcap::MAGIC.len()) == Some(mcap::MAGIC)
}

/// Whether a metadata record named `ganglion` starts at `at` (its name is its first field).
fn our_metadata(bytes: &[u8], at: usize) -> bool {
    let name = super::METADATA_NAME.as_bytes();
    let len = (name.len() as u32).to_le_bytes();
    bytes.get(at + 9..at + 13) == Some(&len[..])
        && bytes.get(at + 13..at + 13 + name.len()) == Some(name)
}

/// Schemas and channels by id; a redefinition must match the first.
fn resolve(defs: Vec<Def>) -> Result<BTreeMap<u16, Arc<mcap::Channel<'static>>>, String> {
    let mut schemas: BTreeMap<u16, Arc<mcap::Schema<'static>>> = BTreeMap::new();
    let mut channels: BTreeMap<u16, records::Channel> = BTreeMap::new();
    for d in defs {
        match d {
            Def::Schema(s) => match schemas.get(&s.id) {
                Some(old) if **old != *s => {
                    return Err(format!("schema {} is defined twice, differently", s.id));
                }
                Some(_) => {}
                None => {
                    schemas.insert(s.id, s);
                }
            },
            Def::Channel(c) => match channels.get(&c.id) {
                Some(old) if *old != c => {
                    return Err(format!("channel {} is defined twice, differently", c.id));
                }
                Some(_) => {}
                None => {
                    channels.insert(c.id, c);
                }
            },
        }
    }
    let mut out = BTreeMap::new();
    for (id, c) in channels {
        let schema = match c.schema_id {
            0 => None,
            sid => Some(schemas.get(&sid).cloned().ok_or_else(|| {
                format!(
                    "channel {id} ({}): its schema {sid} is in no readable record",
                    c.topic
                )
            })?),
        };
        out.insert(
            id,
            Arc::new(mcap::Channel {
                id,
                topic: c.topic,
                schema,
                message_encoding: c.message_encoding,
                metadata: c.metadata,
            }),
        );
    }
    Ok(out)
}
