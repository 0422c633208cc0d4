//! The MCAP file: every channel of the [`Layout`](crate::channels::Layout), zstd-compressed
//! chunks, the run's settings as metadata and its scenario and summary as attachments.

use crate::channels::Layout;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Why the MCAP file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}", path.display())]
pub struct FileError {
    /// The file.
    pub path: PathBuf,
    /// What failed.
    #[source]
    pub cause: mcap::McapError,
}

/// The error of writing `path`, from the writer's error or an I/O error.
fn at<E: Into<mcap::McapError>>(path: &Path) -> impl Fn(E) -> FileError + '_ {
    move |e| FileError {
        path: path.to_path_buf(),
        cause: e.into(),
    }
}

/// An MCAP file being written.
pub struct McapFile {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    /// Per channel of the layout, the file's channel id.
    ids: Vec<u16>,
    sequence: u32,
    messages: u64,
}

impl McapFile {
    /// Starts the file at `file` (created, opened and checked writable before the run) with the
    /// channels of `layout`.
    pub(crate) fn start(path: &Path, file: File, layout: &Layout) -> Result<Self, FileError> {
        let fail = at::<mcap::McapError>(path);
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("sim-host ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::with_capacity(1 << 16, file))
            .map_err(&fail)?;
        let mut schemas: BTreeMap<&str, u16> = BTreeMap::new();
        let mut ids = Vec::with_capacity(layout.channels.len());
        for c in &layout.channels {
            let schema = match schemas.get(c.schema_name) {
                Some(&id) => id,
                None => {
                    let data = serde_json::to_vec(&c.schema).expect("a schema serializes");
                    let id = writer
                        .add_schema(c.schema_name, "jsonschema", &data)
                        .map_err(&fail)?;
                    schemas.insert(c.schema_name, id);
                    id
                }
            };
            ids.push(
                writer
                    .add_channel(schema, &c.topic, "json", &BTreeMap::new())
                    .map_err(&fail)?,
            );
        }
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            ids,
            sequence: 0,
            messages: 0,
        })
    }

    /// Writes `data` on the layout's channel `channel` at simulated time `time_ns`.
    pub(crate) fn write(
        &mut self,
        channel: usize,
        time_ns: u64,
        data: &[u8],
    ) -> Result<(), FileError> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: self.ids[channel],
            sequence: self.sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(at::<mcap::McapError>(&self.path))?;
        self.messages += 1;
        Ok(())
    }

    /// Messages written.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Adds the run's settings (`metadata`, as one `run` metadata record) and `attachments`
    /// (name, media type, bytes), then writes the summary and closes the file; its size.
    pub(crate) fn finish(
        mut self,
        metadata: BTreeMap<String, String>,
        attachments: &[(String, String, Vec<u8>)],
    ) -> Result<u64, FileError> {
        let fail = at::<mcap::McapError>(&self.path);
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: "run".into(),
                metadata,
            })
            .map_err(&fail)?;
        for (name, media_type, data) in attachments {
            self.writer
                .attach(&mcap::Attachment {
                    log_time: 0,
                    create_time: 0,
                    name: name.clone(),
                    media_type: media_type.clone(),
                    data: std::borrow::Cow::Borrowed(data),
                })
                .map_err(&fail)?;
        }
        self.writer.finish().map_err(&fail)?;
        let io = at::<std::io::Error>(&self.path);
        let file = self
            .writer
            .into_inner()
            .into_inner()
            .map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(&io)?;
        Ok(file.metadata().map_err(io)?.len())
    }
}
