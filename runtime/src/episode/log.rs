//! MCAP episode logs: one file per episode, chunked and zstd-compressed, with the summary
//! section, statistics, chunk and message indexes and CRCs that the `mcap` crate writes;
//! simulated time as log and publish time (counted from [`SIM_EPOCH_NS`], never 0);
//! per-channel sequence numbers from 1; a metadata record `unbolt` with the episode's spec,
//! seed, models and producer.
//!
//! The file is built in memory and written with the store's atomic write, so a crash leaves
//! the previous file or none under the final name, never half of one.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::messages::Message;
use super::schemas::{ALL, Topic};
use crate::error::{Error, Result};

/// Simulated time zero of every episode: 2026-01-01 00:00:00 UTC, in nanoseconds since the
/// Unix epoch (so viewers show a date, and no message has time 0).
pub const SIM_EPOCH_NS: u64 = 1_767_225_600_000_000_000;

/// Name of the metadata record every episode log carries.
pub const METADATA_NAME: &str = "unbolt";

/// zstd level of the chunks. On the logs of `unbolt bench runtime` (JSON, 4.2–4.3× smaller
/// compressed) zstd's level 1 compresses about 1.6× faster than its default level 3 (457
/// against 280 MB/s of input, one thread) for chunks about 2 % larger; level 2 is 0.3 %
/// smaller than level 1 and about 9 % slower in the logger.
pub const ZSTD_LEVEL: u32 = 1;

/// Target uncompressed size of a chunk (the `mcap` crate's default, 1 MiB). On the same logs
/// 4 MiB chunks were 0.7 % smaller and no faster, 256 KiB chunks 3.4 % larger; 1 MiB keeps
/// a reader's seek to one message a 1 MiB decompression.
pub const CHUNK_BYTES: u64 = 1 << 20;

/// An episode log being written.
pub struct EpisodeLog {
    path: PathBuf,
    writer: mcap::Writer<Cursor<Vec<u8>>>,
    /// Topic, channel id and last sequence number per channel, in the order first written
    /// (a few channels: a scan beats a map).
    channels: Vec<(&'static str, u16, u32)>,
    /// The message being encoded (reused: one allocation per log, not per message).
    buffer: Vec<u8>,
    messages: u64,
}

/// What [`EpisodeLog::finish`] wrote.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Written {
    /// The file.
    pub path: PathBuf,
    /// Its size.
    pub bytes: u64,
    /// Messages in it.
    pub messages: u64,
    /// Its SHA-256 (hex).
    pub sha256: String,
}

fn mcap_error(path: &Path) -> impl Fn(mcap::McapError) -> Error + '_ {
    move |e| Error::Log {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

impl EpisodeLog {
    /// A new log for `path`, with the metadata record (`spec`, `seed`, model versions and the
    /// producer, as the caller gives them).
    pub fn create(path: &Path, metadata: BTreeMap<String, String>) -> Result<Self> {
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(ZSTD_LEVEL)
            // No zstd worker threads: a chunk is one zstd job, so workers only add hand-offs
            // (and threads per log, beside the line's own); single-threaded zstd also writes
            // the same bytes on every machine.
            .compression_threads(0)
            .chunk_size(Some(CHUNK_BYTES))
            .profile("")
            .library(format!("unbolt-runtime {}", env!("CARGO_PKG_VERSION")));
        let mut writer = options
            .create(Cursor::new(Vec::new()))
            .map_err(mcap_error(path))?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.to_string(),
                metadata,
            })
            .map_err(mcap_error(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            channels: Vec::with_capacity(ALL.len()),
            buffer: Vec::with_capacity(64 << 10),
            messages: 0,
        })
    }

    /// Writes `message` as JSON on `topic` at simulated time `sim_ns` (nanoseconds since the
    /// episode began). The channel and its schema are added on first use.
    pub fn write<T: Serialize + ?Sized>(
        &mut self,
        topic: Topic,
        sim_ns: u64,
        message: &T,
    ) -> Result<()> {
        self.buffer.clear();
        let encoded = serde_json::to_writer(&mut self.buffer, message);
        self.write_buffer(topic, sim_ns, encoded)
    }

    /// Writes `message` on `topic` at simulated time `sim_ns`, as [`Self::write`] does (the
    /// same bytes), through the message's own JSON writer where it has one.
    pub fn write_message(&mut self, topic: Topic, sim_ns: u64, message: &Message) -> Result<()> {
        self.buffer.clear();
        let encoded = message.write_json(&mut self.buffer);
        self.write_buffer(topic, sim_ns, encoded)
    }

    /// Writes the message encoded in `self.buffer` (when `encoded` is fine).
    fn write_buffer(
        &mut self,
        topic: Topic,
        sim_ns: u64,
        encoded: serde_json::Result<()>,
    ) -> Result<()> {
        encoded.map_err(|e| Error::Log {
            path: self.path.clone(),
            reason: format!("{}: {e}", topic.name),
        })?;
        // Topics are `&'static str` constants: the same address is the same topic, and the
        // string comparison only runs when the compiler gave a copy its own address.
        let index = self
            .channels
            .iter()
            .position(|(name, ..)| std::ptr::eq(*name, topic.name) || *name == topic.name);
        let entry = match index {
            Some(i) => &mut self.channels[i],
            None => {
                let schema = self
                    .writer
                    .add_schema(topic.schema_name, "jsonschema", topic.schema.as_bytes())
                    .map_err(mcap_error(&self.path))?;
                let id = self
                    .writer
                    .add_channel(schema, topic.name, "json", &BTreeMap::new())
                    .map_err(mcap_error(&self.path))?;
                self.channels.push((topic.name, id, 0));
                self.channels.last_mut().expect("pushed above")
            }
        };
        entry.2 += 1;
        let time = SIM_EPOCH_NS + sim_ns;
        let header = mcap::records::MessageHeader {
            channel_id: entry.1,
            sequence: entry.2,
            log_time: time,
            publish_time: time,
        };
        self.writer
            .write_to_known_channel(&header, &self.buffer)
            .map_err(mcap_error(&self.path))?;
        self.messages += 1;
        Ok(())
    }

    /// Finishes the file (summary, indexes, statistics) in memory: its bytes.
    fn finish_bytes(self) -> Result<Vec<u8>> {
        let EpisodeLog {
            path, mut writer, ..
        } = self;
        writer.finish().map_err(mcap_error(&path))?;
        Ok(writer.into_inner().into_inner())
    }

    /// Finishes the file (summary, indexes, statistics) and writes it atomically.
    pub fn finish(self) -> Result<Written> {
        let (path, messages) = (self.path.clone(), self.messages);
        let bytes = self.finish_bytes()?;
        unbolt_store::write_atomic(&path, &bytes)?;
        Ok(Written {
            path,
            bytes: bytes.len() as u64,
            messages,
            sha256: unbolt_store::sha256_hex(&bytes),
        })
    }
}

/// An episode's messages as the runtime holds them when it logs them (the typed messages of
/// [`Message`] where the channel has one, JSON values elsewhere), rebuilt from a log read
/// back: what [`encode_episode`] encodes again.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeMessages {
    /// The `unbolt` metadata record.
    pub metadata: BTreeMap<String, String>,
    /// Channel, simulated time since the episode began (ns) and message, in log order.
    pub messages: Vec<(Topic, u64, Message)>,
}

impl EpisodeMessages {
    /// The messages of `record` (read from `path`, which names it in errors).
    pub fn of_record(record: &EpisodeRecord, path: &Path) -> Result<Self> {
        let messages = record
            .messages
            .iter()
            .map(|m| {
                let topic =
                    ALL.into_iter()
                        .find(|t| t.name == m.topic)
                        .ok_or_else(|| Error::Log {
                            path: path.to_path_buf(),
                            reason: format!("no schema for topic {}", m.topic),
                        })?;
                Ok((topic, m.sim_ns, Message::of_logged(&topic, m.data.clone())))
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            metadata: record.metadata.clone(),
            messages,
        })
    }

    /// How many of the messages are typed.
    pub fn typed(&self) -> usize {
        self.messages.iter().filter(|(.., m)| m.is_typed()).count()
    }
}

/// Encodes `episode` again through the episode logger, in memory (every message serialized
/// to JSON, chunked, zstd-compressed, indexed, the summary written): the MCAP encoding that
/// `unbolt bench runtime` times; returns the file's bytes. `path` names it in errors.
pub fn encode_episode(episode: &EpisodeMessages, path: &Path) -> Result<Vec<u8>> {
    let mut log = EpisodeLog::create(path, episode.metadata.clone())?;
    for (topic, sim_ns, message) in &episode.messages {
        log.write_message(*topic, *sim_ns, message)?;
    }
    log.finish_bytes()
}

/// One message read back.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedMessage {
    /// Its topic.
    pub topic: String,
    /// Its schema's name.
    pub schema_name: String,
    /// Per-channel sequence number.
    pub sequence: u32,
    /// Simulated time since the episode began, nanoseconds.
    pub sim_ns: u64,
    /// The JSON message.
    pub data: serde_json::Value,
}

/// An episode log read back and checked.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRecord {
    /// The `unbolt` metadata record.
    pub metadata: BTreeMap<String, String>,
    /// Every message, in log-time order.
    pub messages: Vec<LoggedMessage>,
}

impl EpisodeRecord {
    /// The messages of one topic.
    pub fn topic<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a LoggedMessage> + 'a {
        self.messages.iter().filter(move |m| m.topic == name)
    }
}

/// The MCAP magic at the start and the end of every file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Longest record accepted (a chunk of episode messages is far smaller).
const MAX_RECORD_BYTES: usize = 64 << 20;

/// The magic at both ends: a truncated file is named as such before anything else is read.
fn check_framing(bytes: &[u8]) -> std::result::Result<(), String> {
    let n = bytes.len();
    if n < 2 * MAGIC.len() || &bytes[..8] != MAGIC || &bytes[n - 8..] != MAGIC {
        return Err(format!(
            "not an MCAP file or truncated ({n} bytes, the magic is missing at the start or \
             the end)"
        ));
    }
    Ok(())
}

/// Reads every record once with the `mcap` crate's own guards on: each record no longer than
/// [`MAX_RECORD_BYTES`], each chunk's CRC checked before its records are parsed, the data and
/// summary section CRCs checked. An error names the byte up to which the file was read.
fn check_records(bytes: &[u8]) -> std::result::Result<(), String> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let options = LinearReaderOptions::default()
        .with_prevalidate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true)
        .with_record_length_limit(MAX_RECORD_BYTES);
    let mut reader = LinearReader::new_with_options(options);
    let mut read = 0;
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| format!("record ending before byte {read}: {e}"))? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(bytes.len() - read);
                reader.insert(n).copy_from_slice(&bytes[read..read + n]);
                reader.notify_read(n);
                read += n;
            }
            LinearReadEvent::Record { .. } => {}
        }
    }
    Ok(())
}

/// Reads an episode log and checks it: the summary and footer present (a truncated file has
/// none), every chunk's CRC, every channel one of [`ALL`] with its schema, sequence numbers
/// from 1 without gaps, times never 0 and never before the epoch, every message valid JSON.
/// An error names the file and, for a damaged chunk, its byte offset.
pub fn read_episode(path: &Path) -> Result<EpisodeRecord> {
    let bad = |reason: String| Error::Log {
        path: path.to_path_buf(),
        reason,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
    check_framing(&bytes).map_err(bad)?;
    check_records(&bytes).map_err(bad)?;
    let summary = mcap::Summary::read(&bytes)
        .map_err(|e| bad(format!("no readable summary (truncated or not MCAP): {e}")))?
        .ok_or_else(|| bad("no summary section".to_string()))?;
    let mut metadata = BTreeMap::new();
    for index in &summary.metadata_indexes {
        let record = mcap::read::metadata(&bytes, index)
            .map_err(|e| bad(format!("metadata record at byte {}: {e}", index.offset)))?;
        if record.name == METADATA_NAME {
            metadata = record.metadata;
        }
    }
    let mut messages = Vec::new();
    let mut sequences: BTreeMap<u16, u32> = BTreeMap::new();
    for chunk in &summary.chunk_indexes {
        let stream = summary
            .stream_chunk(&bytes, chunk)
            .map_err(|e| bad(format!("chunk at byte {}: {e}", chunk.chunk_start_offset)))?;
        for message in stream {
            let message = message
                .map_err(|e| bad(format!("chunk at byte {}: {e}", chunk.chunk_start_offset)))?;
            let channel = &message.channel;
            let topic = ALL
                .iter()
                .find(|t| t.name == channel.topic)
                .ok_or_else(|| bad(format!("unknown channel {}", channel.topic)))?;
            let schema = channel
                .schema
                .as_ref()
                .ok_or_else(|| bad(format!("channel {} has no schema", channel.topic)))?;
            if schema.name != topic.schema_name || schema.encoding != "jsonschema" {
                return Err(bad(format!(
                    "channel {} has schema {} ({}), expected {} (jsonschema)",
                    channel.topic, schema.name, schema.encoding, topic.schema_name
                )));
            }
            let last = sequences.entry(channel.id).or_insert(0);
            if message.sequence != *last + 1 {
                return Err(bad(format!(
                    "channel {}: sequence {} after {}",
                    channel.topic, message.sequence, last
                )));
            }
            *last = message.sequence;
            if message.log_time < SIM_EPOCH_NS || message.publish_time != message.log_time {
                return Err(bad(format!(
                    "channel {} message {}: log time {} / publish time {} (expected equal, \
                     at or after the simulated epoch)",
                    channel.topic, message.sequence, message.log_time, message.publish_time
                )));
            }
            let data = serde_json::from_slice(&message.data).map_err(|e| {
                bad(format!(
                    "channel {} message {}: not JSON: {e}",
                    channel.topic, message.sequence
                ))
            })?;
            messages.push(LoggedMessage {
                topic: channel.topic.clone(),
                schema_name: schema.name.clone(),
                sequence: message.sequence,
                sim_ns: message.log_time - SIM_EPOCH_NS,
                data,
            });
        }
    }
    // Chunks are in file order; a stable sort keeps equal times in that order.
    messages.sort_by_key(|m| m.sim_ns);
    Ok(EpisodeRecord { metadata, messages })
}
