//! `--mcap` and `--foxglove`: the run's one door to the `telemetry` crate, which the `recording`
//! feature builds (about a minute of compiling on 2 cores: the MCAP writer, zstd, the WebSocket
//! server). Without the feature the flags are refused by name, and the types below have no
//! values, so no run can reach them.
//!
//! One way per stage: [`open`] before the run (the file through the gate for output files, the
//! port bound), [`Opened::start`] when the controllers run, [`Running::tick`] in the loop,
//! [`Running::finish`] after it, [`Stopped::close`] once the summary is known.

use crate::cli::RunArgs;
use crate::input::InputError;
use report::RecordingSummary;
use scenario::Scenario;
use std::collections::BTreeMap;

/// Why a started recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The encoder or the file.
    #[cfg(feature = "recording")]
    #[error(transparent)]
    Telemetry(#[from] telemetry::RecordError),
    /// The finished file could not be renamed into place.
    #[error(transparent)]
    Output(#[from] crate::outputs::OutputError),
}

/// A file attached to the recording: name, media type, bytes.
pub type Attachment = (String, String, Vec<u8>);

#[cfg(feature = "recording")]
mod on {
    use super::*;
    use crate::outputs::StagedFile;
    use settings::HilMode;

    /// A recording opened before the run.
    pub struct Opened {
        inner: telemetry::Opened,
        staged: Option<StagedFile>,
    }

    /// A recording while the run goes.
    pub struct Running {
        tap: telemetry::Tap,
        recording: telemetry::Recording,
        staged: Option<StagedFile>,
    }

    /// A recording whose run is over, its file still open.
    pub struct Stopped {
        finished: telemetry::Finished,
        staged: Option<StagedFile>,
    }

    /// `--mcap`'s file through the gate for output files (nothing there unless `--force`, never
    /// a folder, created exclusively under a temporary name), and `--foxglove`'s port bound.
    pub fn open(args: &RunArgs) -> Result<Option<Opened>, InputError> {
        if args.mcap.is_none() && args.foxglove.is_none() {
            return Ok(None);
        }
        let (file, staged) = match &args.mcap {
            Some(path) => {
                let flag = |cause| InputError::OutputFile {
                    flag: "--mcap",
                    cause,
                };
                crate::outputs::check_file(path, args.force).map_err(flag)?;
                let (f, staged) = crate::outputs::stage_file(path).map_err(flag)?;
                (Some((path.clone(), f)), Some(staged))
            }
            None => (None, None),
        };
        Ok(Some(Opened {
            inner: telemetry::Recording::open(file, args.foxglove)?,
            staged,
        }))
    }

    impl Opened {
        /// Starts the encoder for a run of `scenario` as `args` say.
        pub fn start(
            self,
            scenario: &Scenario,
            args: &RunArgs,
            allocations: fn() -> u64,
        ) -> Result<Running, RecordingError> {
            // Real time must not wait for the encoder; elsewhere the file keeps every row.
            let overflow = match args.mode.hil() {
                Some(HilMode::Realtime) => telemetry::Overflow::Drop,
                _ => telemetry::Overflow::Wait,
            };
            let hil = args.mode.hil().is_some();
            let (tap, recording) =
                telemetry::Recording::start(self.inner, scenario, overflow, hil, allocations)?;
            if let Some(addr) = recording.live_addr() {
                report::say!("foxglove: serving the run live at ws://{addr} (Foxglove: Open connection → Foxglove WebSocket)");
            }
            Ok(Running {
                tap,
                recording,
                staged: self.staged,
            })
        }
    }

    impl Running {
        /// Hands what tick `v` left to the encoder (allocation-free).
        pub fn tick(&mut self, v: &sim::TickView<'_>) {
            self.tap.tick(v);
        }

        /// Waits for the encoder to take everything queued.
        pub fn finish(self) -> Result<Stopped, RecordingError> {
            Ok(Stopped {
                finished: self.recording.finish(self.tap)?,
                staged: self.staged,
            })
        }
    }

    impl Stopped {
        /// The figures so far (without the file's size).
        pub fn summary(&self) -> RecordingSummary {
            self.finished.summary.clone()
        }

        /// Adds `metadata` and `attachments`, closes the file and renames it into place; the
        /// figures with the file's size.
        pub fn close(
            self,
            metadata: BTreeMap<String, String>,
            attachments: &[Attachment],
        ) -> Result<RecordingSummary, RecordingError> {
            let summary = self.finished.close(metadata, attachments)?;
            self.staged.map(|s| s.commit()).transpose()?;
            Ok(summary)
        }
    }
}

#[cfg(not(feature = "recording"))]
mod off {
    use super::*;

    /// No recording without the feature: no value of this type exists.
    pub enum Opened {}
    /// As [`Opened`].
    pub enum Running {}
    /// As [`Opened`].
    pub enum Stopped {}

    /// Refuses `--mcap` and `--foxglove`, naming the feature that brings them.
    pub fn open(args: &RunArgs) -> Result<Option<Opened>, InputError> {
        let flag = match (&args.mcap, &args.foxglove) {
            (Some(_), _) => "--mcap",
            (None, Some(_)) => "--foxglove",
            (None, None) => return Ok(None),
        };
        Err(InputError::flag(
            flag,
            "this sim-host was built without the `recording` feature: build it with \
             `cargo build --release -p sim-host --features recording` (README, \"Watching a run\")",
        ))
    }

    impl Opened {
        /// Never called: there is no value.
        pub fn start(
            self,
            _: &Scenario,
            _: &RunArgs,
            _: fn() -> u64,
        ) -> Result<Running, RecordingError> {
            match self {}
        }
    }

    impl Running {
        /// Never called: there is no value.
        pub fn tick(&mut self, _: &sim::TickView<'_>) {
            match *self {}
        }

        /// Never called: there is no value.
        pub fn finish(self) -> Result<Stopped, RecordingError> {
            match self {}
        }
    }

    impl Stopped {
        /// Never called: there is no value.
        pub fn summary(&self) -> RecordingSummary {
            match *self {}
        }

        /// Never called: there is no value.
        pub fn close(
            self,
            _: BTreeMap<String, String>,
            _: &[Attachment],
        ) -> Result<RecordingSummary, RecordingError> {
            match self {}
        }
    }
}

#[cfg(not(feature = "recording"))]
pub use off::*;
#[cfg(feature = "recording")]
pub use on::*;
