//! The one gate for every file the program reads (scenarios and their bases, sweep files and
//! their grid scenarios, a sweep folder's saved files, zenoh configurations, firmware images):
//! the path must name a regular file, at most `limit` bytes long, and it is read once, so the
//! bytes that were checked are the bytes that are used and kept.
//!
//! Opened without blocking (a FIFO's open would wait for a writer) and checked on the opened
//! file itself, not on the path before it (which another process could swap in between), then
//! read no further than one byte past the limit (`/dev/zero` would fill the memory).
#![forbid(unsafe_code)]

use std::io::Read;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

/// The largest text file read (a scenario of 10,000 agents is about 6 MB).
pub const MAX_TEXT: u64 = 64 << 20;

/// What a path names when it is not a regular file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A folder.
    Directory,
    /// A named pipe (FIFO), or a pipe such as `/dev/stdin` from a shell's `|`.
    Fifo,
    /// A character device (`/dev/zero`, a terminal).
    CharDevice,
    /// A block device.
    BlockDevice,
    /// A socket.
    Socket,
    /// Anything else.
    Other,
}

impl std::fmt::Display for Kind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Directory => "a folder",
            Self::Fifo => "a pipe",
            Self::CharDevice => "a character device",
            Self::BlockDevice => "a block device",
            Self::Socket => "a socket",
            Self::Other => "not a regular file",
        })
    }
}

/// Why a file was not read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// It could not be opened (missing, a dangling link, not permitted) or read.
    #[error("cannot read")]
    Io(#[source] std::io::Error),
    /// It is not a regular file.
    #[error("is {0}, not a regular file")]
    NotRegular(Kind),
    /// It is longer than the limit.
    #[error("is larger than {limit} bytes")]
    TooLarge {
        /// The limit, bytes.
        limit: u64,
    },
    /// Its text is not UTF-8.
    #[error("is not UTF-8 text (byte {at})")]
    NotText {
        /// The offset of the first byte that is not.
        at: usize,
    },
}

/// A digest of `bytes` (FNV-1a, 64 bits): enough to tell an edited file from the one kept,
/// not a defence against someone who means to forge one.
pub fn digest(bytes: &[u8]) -> u64 {
    let mut d = Digest::default();
    d.update(bytes);
    d.0
}

/// [`digest`] fed piece by piece (also as a [`std::fmt::Write`], to digest a value's printed
/// form without keeping it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Digest(pub u64);

impl Default for Digest {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Digest {
    /// Feeds `bytes`.
    pub fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

impl std::fmt::Write for Digest {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        self.update(s.as_bytes());
        Ok(())
    }
}

/// The bytes of the regular file `path`, at most `limit` of them.
pub fn bytes(path: &Path, limit: u64) -> Result<Vec<u8>, ReadError> {
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
        .map_err(ReadError::Io)?;
    let t = file.metadata().map_err(ReadError::Io)?.file_type();
    if !t.is_file() {
        let kind = if t.is_dir() {
            Kind::Directory
        } else if t.is_fifo() {
            Kind::Fifo
        } else if t.is_char_device() {
            Kind::CharDevice
        } else if t.is_block_device() {
            Kind::BlockDevice
        } else if t.is_socket() {
            Kind::Socket
        } else {
            Kind::Other
        };
        return Err(ReadError::NotRegular(kind));
    }
    let mut out = Vec::new();
    file.take(limit.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(ReadError::Io)?;
    if out.len() as u64 > limit {
        return Err(ReadError::TooLarge { limit });
    }
    Ok(out)
}

/// The UTF-8 text of the regular file `path`, at most `limit` bytes of it.
pub fn text(path: &Path, limit: u64) -> Result<String, ReadError> {
    String::from_utf8(bytes(path, limit)?).map_err(|e| ReadError::NotText {
        at: e.utf8_error().valid_up_to(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("gate-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn the_digest_is_fnv1a() {
        // The published FNV-1a test vectors.
        assert_eq!(digest(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(digest(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(digest(b"foobar"), 0x8594_4171_f739_67e8);
        let mut d = Digest::default();
        std::fmt::Write::write_fmt(&mut d, format_args!("foo{}", "bar")).unwrap();
        assert_eq!(d.0, digest(b"foobar"));
    }

    #[test]
    fn a_regular_file_is_read_whole_up_to_the_limit() {
        let d = dir("regular");
        let f = d.join("a.toml");
        std::fs::write(&f, "name = \"x\"\n").unwrap();
        assert_eq!(text(&f, 11).unwrap(), "name = \"x\"\n");
        assert!(matches!(
            text(&f, 10),
            Err(ReadError::TooLarge { limit: 10 })
        ));
        std::fs::write(&f, [b'a', 0xff, b'b']).unwrap();
        assert!(matches!(text(&f, 10), Err(ReadError::NotText { at: 1 })));
        assert_eq!(bytes(&f, 10).unwrap(), [b'a', 0xff, b'b']);
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn anything_but_a_regular_file_is_refused_at_once() {
        let d = dir("irregular");
        let fifo = d.join("fifo");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success());
        // Neither the open (no writer) nor the read may wait.
        assert!(matches!(
            text(&fifo, MAX_TEXT),
            Err(ReadError::NotRegular(Kind::Fifo))
        ));
        assert!(matches!(
            text(Path::new("/dev/zero"), MAX_TEXT),
            Err(ReadError::NotRegular(Kind::CharDevice))
        ));
        assert!(matches!(
            text(&d, MAX_TEXT),
            Err(ReadError::NotRegular(Kind::Directory))
        ));
        let dangling = d.join("dangling");
        std::os::unix::fs::symlink(d.join("nowhere"), &dangling).unwrap();
        match text(&dangling, MAX_TEXT) {
            Err(ReadError::Io(e)) => assert_eq!(e.kind(), std::io::ErrorKind::NotFound),
            other => panic!("{other:?}"),
        }
        // A link to a regular file is that file.
        let real = d.join("real");
        std::fs::write(&real, "x").unwrap();
        let link = d.join("link");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        assert_eq!(text(&link, 1).unwrap(), "x");
        std::fs::remove_dir_all(d).unwrap();
    }
}
