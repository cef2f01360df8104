//! rosbag2 MCAP: the node's `--record FILE` (every topic in and out: profile `ros2`, schemas
//! `ros2msg`, messages CDR — what `ros2 bag record -s mcap` writes, so that rosbag2, Foxglove,
//! `rosbags` and `mcap-ros2-support` read it).
//!
//! The file is written to `FILE.part` beside it and renamed when the recording is finished: a
//! crash leaves no half-written `FILE`.

use crate::idl;
use crate::msg::RosMessage;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Why a bag could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// A file could not be created, written or renamed.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// The MCAP layer failed.
    #[error("{path}: MCAP: {message}")]
    Mcap {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
}

/// The CDR bytes of a message as rosbag2 stores them: the encapsulation header `00 01 00 00`
/// (little endian), then the body.
///
/// # Errors
/// The message cannot be serialised (never for the message types here).
pub fn cdr_bytes<M: RosMessage>(m: &M) -> Result<Vec<u8>, String> {
    let body = cdr_encoding::to_vec::<M, byteorder::LittleEndian>(m).map_err(|e| e.to_string())?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&opg_core::recording::cdr::CDR_LE_HEADER);
    out.extend_from_slice(&body);
    Ok(out)
}

/// A message from its rosbag2 CDR bytes.
///
/// # Errors
/// Too short, big-endian or another encapsulation, or a body that does not decode as `M`.
pub fn from_cdr_bytes<M: RosMessage>(bytes: &[u8]) -> Result<M, String> {
    let Some((head, body)) = bytes.split_at_checked(4) else {
        return Err(format!(
            "{} bytes: shorter than the CDR header",
            bytes.len()
        ));
    };
    if head[..2] != [0x00, 0x01] {
        return Err(format!(
            "encapsulation {:02x} {:02x}: only little-endian plain CDR (00 01) is read",
            head[0], head[1]
        ));
    }
    cdr_encoding::from_bytes::<M, byteorder::LittleEndian>(body)
        .map(|(m, _)| m)
        .map_err(|e| e.to_string())
}

/// A rosbag2 MCAP being written (module docs).
pub struct BagWriter {
    path: PathBuf,
    part: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: BTreeMap<String, u16>,
    schemas: BTreeMap<&'static str, u16>,
    sequence: u32,
    messages: u64,
}

impl BagWriter {
    /// Starts `path` (through `path.part`).
    ///
    /// # Errors
    /// The file cannot be created.
    pub fn create(path: &Path) -> Result<BagWriter, BagError> {
        let mut name = path.file_name().unwrap_or_default().to_os_string();
        name.push(".part");
        let part = path.with_file_name(name);
        let io = |e: std::io::Error| BagError::Io {
            path: part.display().to_string(),
            message: e.to_string(),
        };
        let file = File::create(&part).map_err(io)?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library("opg-ros")
            .create(BufWriter::new(file))
            .map_err(|e| BagError::Mcap {
                path: part.display().to_string(),
                message: e.to_string(),
            })?;
        Ok(BagWriter {
            path: path.to_path_buf(),
            part,
            writer: Some(writer),
            channels: BTreeMap::new(),
            schemas: BTreeMap::new(),
            sequence: 0,
            messages: 0,
        })
    }

    /// Writes `m` on `topic` (an absolute name, `/cmd_vel`) at `log_time_ns` (the time it was
    /// received or sent) with `publish_time_ns` (its stamp, or the log time).
    ///
    /// # Errors
    /// The MCAP layer fails (disk full, …).
    pub fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        log_time_ns: i64,
        publish_time_ns: i64,
        m: &M,
    ) -> Result<(), BagError> {
        self.write_inner(topic, log_time_ns, publish_time_ns, m)
            .map_err(|message| BagError::Mcap {
                path: self.part.display().to_string(),
                message,
            })
    }

    fn write_inner<M: RosMessage>(
        &mut self,
        topic: &str,
        log_time_ns: i64,
        publish_time_ns: i64,
        m: &M,
    ) -> Result<(), String> {
        let data = cdr_bytes(m)?;
        let w = self.writer.as_mut().ok_or("the recording is finished")?;
        let channel = match self.channels.get(topic) {
            Some(&c) => c,
            None => {
                let schema = match self.schemas.get(M::TYPE_NAME) {
                    Some(&s) => s,
                    None => {
                        let text = idl::ros2msg_schema(M::TYPE_NAME).map_err(|e| e.to_string())?;
                        let s = w
                            .add_schema(M::TYPE_NAME, "ros2msg", text.as_bytes())
                            .map_err(|e| e.to_string())?;
                        self.schemas.insert(M::TYPE_NAME, s);
                        s
                    }
                };
                let meta = BTreeMap::from([("offered_qos_profiles".to_string(), String::new())]);
                let c = w
                    .add_channel(schema, topic, "cdr", &meta)
                    .map_err(|e| e.to_string())?;
                self.channels.insert(topic.to_string(), c);
                c
            }
        };
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: u64::try_from(log_time_ns).unwrap_or(0),
            publish_time: u64::try_from(publish_time_ns).unwrap_or(0),
        };
        w.write_to_known_channel(&header, &data)
            .map_err(|e| e.to_string())?;
        self.messages += 1;
        Ok(())
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Finishes the file (summary, index) and renames it into place.
    ///
    /// # Errors
    /// Writing or renaming fails; the `.part` file is left for inspection.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        let part = self.part.display().to_string();
        let mcap_err = |message: String| BagError::Mcap {
            path: part.clone(),
            message,
        };
        let mut w = self
            .writer
            .take()
            .ok_or_else(|| mcap_err("the recording is finished".into()))?;
        w.finish().map_err(|e| mcap_err(e.to_string()))?;
        let io = |e: std::io::Error| BagError::Io {
            path: part.clone(),
            message: e.to_string(),
        };
        let mut inner = w.into_inner();
        inner.flush().map_err(io)?;
        let file = inner.into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        drop(file);
        std::fs::rename(&self.part, &self.path).map_err(io)?;
        Ok(self.path.clone())
    }
}
