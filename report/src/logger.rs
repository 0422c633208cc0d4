//! Where the libraries' log records go in the project's binaries: standard error, one line per
//! record, as [`crate::say!`] writes (a closed stderr is not an error), records at `info` and
//! above (`warn` and `error` as they are: the libraries' messages are already sentences).
//! The libraries only call `log`'s macros; a binary that never installs this hears nothing.

struct Stderr;

impl log::Log for Stderr {
    fn enabled(&self, m: &log::Metadata<'_>) -> bool {
        m.level() <= log::Level::Info
    }

    fn log(&self, record: &log::Record<'_>) {
        if self.enabled(record.metadata()) {
            // Formatted straight into the stream: no allocation, whatever the record.
            crate::say!("{}", record.args());
        }
    }

    fn flush(&self) {}
}

/// Sends the log's records to standard error (once per process; a second call changes nothing).
pub fn install() {
    static LOGGER: Stderr = Stderr;
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(log::LevelFilter::Info);
    }
}
