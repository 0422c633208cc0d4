//! An agent whose controller is the firmware (processor in the loop): the agent process boots
//! one QEMU and speaks the `pil` protocol to it over a Unix socket wired to the emulated board's
//! UART, or speaks it to a real board over a serial port, and hands the host what the firmware
//! answers, as any agent process does.
//!
//! The firmware says in its hello which float it computes in (`f32`, or `f64` on a Cortex-M7's
//! or M55's double-precision FPU); the host builds the agent's controller in that
//! float, exactly as it builds its own controllers of that type, and rounds the inputs to it.
//!
//! QEMU runs with `-icount shift=0` (1 ns of virtual time per instruction, so a Cortex-M's
//! SysTick estimate counts instructions; a RISC-V hart counts them in `minstret`) and idles in
//! real time, so the firmware's 1 kHz timer
//! runs at 1 kHz of wall time; a step waits for the firmware's next tick.

pub mod ports;

use controller::nalgebra;
use controller::Masses;
use pil::{
    Decoder, Float, FrameError, FromTarget, Refusal, Reply, Setup, Step, ToTarget, MAX_FRAME,
};
use scenario::{AgentSpec, Parameterization, Scenario};
use settings::Board;
use shared::{
    AgentId, Faults, FirmwareStatus, Measurement, NeighbourSample, StepOutput, MAX_NEIGHBOURS,
};
use sim::{ControllerKind, FloatType};
use std::io::{Read, Write};
use std::os::fd::{AsFd, BorrowedFd};
use std::os::unix::fs::OpenOptionsExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How long QEMU may take to start and the firmware to answer its hello.
pub const BOOT: Duration = Duration::from_secs(10);
/// How long a reply may take in all: many firmware ticks, plus this VM's pauses of 100–200 ms.
pub const REPLY: Duration = Duration::from_secs(2);
/// How long before a step is sent again: its frame (3 ms on the line) or its reply was lost.
/// Well inside the firmware's 100 ms before it goes safe.
pub const RETRY: Duration = Duration::from_millis(25);

/// How QEMU emulates a board.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Emulator {
    /// QEMU's system emulator.
    pub binary: &'static str,
    /// Its machine.
    pub machine: &'static str,
    /// Its CPU and the CPU's options.
    pub cpu: &'static str,
    /// What the machine needs besides: semihosting on the Cortex-M boards (the self-test ends
    /// through it), no firmware of QEMU's own before the image on RISC-V's `virt`.
    pub extra: &'static [&'static str],
    /// The ELF machine of the images it boots (`e_machine`: 40 ARM, 243 RISC-V).
    pub elf_machine: u16,
}

/// QEMU's emulation of `board` (its first row in [`ROWS`]).
pub fn emulator(board: Board) -> Emulator {
    ROWS.iter()
        .find(|r| r.port.board == board)
        .map(|r| r.emulator)
        .expect("every board has a row (tested)")
}

/// QEMU's `board` booting `image`, its UART0 wired as `uart` says (QEMU's `-serial`/`-chardev`
/// arguments), no other devices' back ends, what the machine needs besides
/// ([`Emulator::extra`]), and the instruction-counting clock: 1 ns of virtual time per executed
/// instruction, real time while the CPU sleeps.
pub fn qemu(board: Board, image: &Path, uart: &[&str]) -> Command {
    let e = emulator(board);
    let mut cmd = Command::new(e.binary);
    cmd.args(["-cpu", e.cpu, "-machine", e.machine, "-nodefaults"])
        .args(["-display", "none", "-monitor", "none"])
        .args(uart)
        .args(e.extra)
        .args(["-icount", "shift=0", "-kernel"])
        .arg(image);
    cmd
}

/// How the firmware is built for a board (docs/PORTING.md): `cargo build --release` in
/// `firmware/` with these arguments.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FirmwareBuild {
    /// Cargo's target.
    pub target: &'static str,
    /// The board's feature (with `--no-default-features`).
    pub feature: &'static str,
    /// With the `f64` feature: the controller in double precision.
    pub f64: bool,
    /// `--config` values on top of `firmware/.cargo/config.toml` (arrays there are appended to).
    pub config: &'static [&'static str],
    /// The folder of its own below the firmware's target folder, where a build would otherwise
    /// overwrite another board's of the same target.
    pub folder: Option<&'static str>,
}

impl FirmwareBuild {
    /// `cargo build --release` arguments for this build, its images below `target_dir`.
    pub fn cargo_args(&self, target_dir: &Path) -> Vec<std::ffi::OsString> {
        let mut a: Vec<std::ffi::OsString> = ["--target", self.target, "--no-default-features"]
            .into_iter()
            .map(Into::into)
            .collect();
        let features = if self.f64 {
            format!("{},f64", self.feature)
        } else {
            self.feature.to_owned()
        };
        a.extend(["--features".into(), features.into()]);
        for c in self.config {
            a.extend(["--config".into(), (*c).into()]);
        }
        a.extend(["--target-dir".into(), self.target_dir(target_dir).into()]);
        a
    }

    /// Its target folder, given the firmware's.
    pub fn target_dir(&self, firmware_target: &Path) -> PathBuf {
        self.folder.map_or_else(
            || firmware_target.to_path_buf(),
            |f| firmware_target.join(f),
        )
    }

    /// Where its image `name` (`pil`, `rehearsal`) lands, given the firmware's target folder.
    pub fn image(&self, firmware_target: &Path, name: &str) -> PathBuf {
        self.target_dir(firmware_target)
            .join(self.target)
            .join("release")
            .join(name)
    }
}

/// One row of docs/PORTING.md's matrix: a board and the float its firmware computes in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Port {
    /// The board.
    pub board: Board,
    /// The controller's float on it (the firmware's `f64` feature, or not).
    pub float: FloatType,
}

/// One port, everything about it in one place: docs/PORTING.md's matrix has a row for each.
/// Adding a board is its firmware file, its memory map and a row here (and a name in
/// `settings::Board`).
#[derive(Clone, Copy, Debug)]
pub struct Row {
    /// The board and the float.
    pub port: Port,
    /// How QEMU emulates the board.
    pub emulator: Emulator,
    /// Cargo's target.
    pub target: &'static str,
    /// The board's cargo feature.
    pub feature: &'static str,
    /// `--config` values on top of `firmware/.cargo/config.toml`.
    pub config: &'static [&'static str],
    /// Its own target folder below the firmware's, where a build would otherwise overwrite
    /// another port's of the same target.
    pub folder: Option<&'static str>,
}

const SEMIHOSTING: &[&str] = &["-semihosting-config", "enable=on,target=native"];

/// A Cortex-M board under `qemu-system-arm`.
const fn arm(machine: &'static str, cpu: &'static str) -> Emulator {
    Emulator {
        binary: "qemu-system-arm",
        machine,
        cpu,
        extra: SEMIHOSTING,
        elf_machine: 40,
    }
}

/// RISC-V's `virt` with one hart of `cpu` under `qemu-system-riscv32`. The `rv32` CPU has every
/// standard extension; the ones the target lacks are switched off, so an instruction the build
/// should not use traps.
const fn riscv(cpu: &'static str) -> Emulator {
    Emulator {
        binary: "qemu-system-riscv32",
        machine: "virt",
        cpu,
        extra: &["-bios", "none"],
        elf_machine: 243,
    }
}

/// A row without `--config` values or a folder of its own.
const fn row(
    board: Board,
    float: FloatType,
    emulator: Emulator,
    target: &'static str,
    feature: &'static str,
) -> Row {
    Row {
        port: Port { board, float },
        emulator,
        target,
        feature,
        config: &[],
        folder: None,
    }
}

const M7: &[&str] = &[
    "target.thumbv7em-none-eabihf.rustflags=[\"-C\", \"target-cpu=cortex-m7\"]",
    "target.thumbv7em-none-eabihf.runner=\"qemu-system-arm -cpu cortex-m7 -machine mps2-an500 -nographic -semihosting-config enable=on,target=native -icount shift=0 -kernel\"",
];
const M55: &[&str] = &[
    "target.thumbv8m.main-none-eabihf.rustflags=[\"-C\", \"target-cpu=cortex-m55\"]",
    "target.thumbv8m.main-none-eabihf.runner=\"qemu-system-arm -cpu cortex-m55 -machine mps3-an547 -nographic -semihosting-config enable=on,target=native -icount shift=0 -kernel\"",
];

/// Every port, in the matrix's order: each board in the float its FPU has (software float where
/// it has none), the Cortex-M55 in both of its FPU's.
pub const ROWS: [Row; 9] = [
    row(
        Board::Microbit,
        FloatType::F32,
        arm("microbit", "cortex-m0"),
        "thumbv6m-none-eabi",
        "microbit",
    ),
    row(
        Board::Mps2An385,
        FloatType::F32,
        arm("mps2-an385", "cortex-m3"),
        "thumbv7m-none-eabi",
        "mps2-an385",
    ),
    row(
        Board::Mps2An386,
        FloatType::F32,
        arm("mps2-an386", "cortex-m4"),
        "thumbv7em-none-eabihf",
        "mps2-an386",
    ),
    // The AN386's target with the Cortex-M7's double-precision FPU; `cargo run` boots the AN500.
    Row {
        config: M7,
        folder: Some("mps2-an500"),
        ..row(
            Board::Mps2An500,
            FloatType::F64,
            arm("mps2-an500", "cortex-m7"),
            "thumbv7em-none-eabihf",
            "mps2-an500",
        )
    },
    row(
        Board::Mps2An505,
        FloatType::F32,
        arm("mps2-an505", "cortex-m33"),
        "thumbv8m.main-none-eabihf",
        "mps2-an505",
    ),
    // The AN505's target tuned for the Cortex-M55 (its scheduling model, its double-precision
    // FPU and Helium).
    Row {
        config: M55,
        folder: Some("mps3-an547"),
        ..row(
            Board::Mps3An547,
            FloatType::F32,
            arm("mps3-an547", "cortex-m55"),
            "thumbv8m.main-none-eabihf",
            "mps3-an547",
        )
    },
    Row {
        config: M55,
        folder: Some("mps3-an547-f64"),
        ..row(
            Board::Mps3An547,
            FloatType::F64,
            arm("mps3-an547", "cortex-m55"),
            "thumbv8m.main-none-eabihf",
            "mps3-an547",
        )
    },
    row(
        Board::VirtRv32imac,
        FloatType::F32,
        riscv("rv32,f=false,d=false"),
        "riscv32imac-unknown-none-elf",
        "virt",
    ),
    row(
        Board::VirtRv32imafc,
        FloatType::F32,
        riscv("rv32,d=false"),
        "riscv32imafc-unknown-none-elf",
        "virt",
    ),
];

impl Port {
    /// Every port, in the matrix's order ([`ROWS`]).
    pub const MATRIX: [Self; ROWS.len()] = {
        let mut m = [ROWS[0].port; ROWS.len()];
        let mut i = 0;
        while i < ROWS.len() {
            m[i] = ROWS[i].port;
            i += 1;
        }
        m
    };

    /// `board`'s port in `float` when the matrix has it, else the board's first (its hello then
    /// names the float it computes in, and the host builds the agent in that one).
    pub fn of(board: Board, float: FloatType) -> Self {
        let mut ports = Self::MATRIX.into_iter().filter(|p| p.board == board);
        let first = ports.clone().next().expect("every board has a port");
        ports.find(|p| p.float == float).unwrap_or(first)
    }

    /// The firmware's build for this port: its row's (a port outside the matrix: its board's
    /// first row, in its own float).
    pub fn build(self) -> FirmwareBuild {
        let row = ROWS
            .iter()
            .find(|r| r.port == self)
            .or_else(|| ROWS.iter().find(|r| r.port.board == self.board))
            .expect("every board has a row (tested)");
        FirmwareBuild {
            target: row.target,
            feature: row.feature,
            f64: self.float == FloatType::F64,
            config: row.config,
            folder: row.folder,
        }
    }
}

/// Where `port`'s build puts the processor-in-the-loop image ([`Port::build`]): under
/// `$CARGO_TARGET_DIR` when it is set (now, or when this program was built), else in the
/// firmware's own `target/`.
pub fn default_image(port: Port) -> PathBuf {
    let build = port.build();
    let candidates = [
        std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from),
        option_env!("CARGO_TARGET_DIR").map(PathBuf::from),
        Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware/target")),
    ];
    let images: Vec<PathBuf> = candidates
        .into_iter()
        .flatten()
        .map(|d| build.image(&d, "pil"))
        .collect();
    images
        .iter()
        .find(|p| p.is_file())
        .unwrap_or(
            images
                .last()
                .expect("the firmware's own target is a candidate"),
        )
        .clone()
}

/// Largest firmware image read, bytes (the `pil` image is about 1 MB with its debug info).
pub const MAX_IMAGE_BYTES: u64 = 64 << 20;

/// Checks that `path` is a firmware image `board` can boot: a regular file (read through the
/// program's one gate for files), a 32-bit little-endian ELF executable for the board's
/// architecture. Anything else would boot into a lockup that looks like a silent firmware.
pub fn check_image(path: &Path, board: Board) -> Result<(), FirmwareError> {
    let machine = emulator(board).elf_machine;
    let bytes = gate::bytes(path, MAX_IMAGE_BYTES).map_err(|cause| match cause {
        gate::ReadError::Io(e) if e.kind() == std::io::ErrorKind::NotFound => {
            FirmwareError::NoImage(path.to_path_buf())
        }
        cause => FirmwareError::Unreadable {
            path: path.to_path_buf(),
            cause,
        },
    })?;
    let not = |what| {
        Err(FirmwareError::NotBootable {
            path: path.to_path_buf(),
            board,
            what,
        })
    };
    // e_ident: magic, class (1: 32-bit), data (1: little endian); e_type (2: executable);
    // e_machine (the board's).
    match bytes.get(..20) {
        None => not("shorter than an ELF header"),
        Some(h) if h[..4] != *b"\x7fELF" => not("no ELF magic"),
        Some(h) if h[4] != 1 => not("not 32-bit"),
        Some(h) if h[5] != 1 => not("not little endian"),
        Some(h) if u16::from_le_bytes([h[16], h[17]]) != 2 => not("not an executable"),
        Some(h) if u16::from_le_bytes([h[18], h[19]]) != machine => not("for another architecture"),
        Some(_) => Ok(()),
    }
}

/// Why the firmware cannot be used (the agent process then exits: the host loses the agent).
#[derive(Debug, thiserror::Error)]
pub enum FirmwareError {
    /// The image does not exist or is not a file.
    #[error("firmware image {}: not found (build it: cd firmware && cargo build --release; or pass --firmware-image)", .0.display())]
    NoImage(PathBuf),
    /// The image cannot be read (not a regular file, too large).
    #[error("firmware image {}", path.display())]
    Unreadable {
        /// The image.
        path: PathBuf,
        /// Why.
        #[source]
        cause: gate::ReadError,
    },
    /// The image is not a 32-bit little-endian ELF executable for the board's architecture
    /// (QEMU would boot it into a lockup).
    #[error("firmware image {}: not a 32-bit little-endian ELF executable for {} ({what})", path.display(), crate::ports::name(*.board))]
    NotBootable {
        /// The image.
        path: PathBuf,
        /// The board it was to boot on.
        board: Board,
        /// What it is instead.
        what: &'static str,
    },
    /// The scenario needs a controller the firmware does not have.
    #[error("agent {agent}: the firmware runs the `masses` parameterization only, the scenario asks for `standard`")]
    Parameterization {
        /// The agent.
        agent: AgentId,
    },
    /// QEMU could not be started or the socket not made.
    #[error("starting {what}")]
    Start {
        /// What was being done.
        what: String,
        /// What the OS said.
        #[source]
        cause: std::io::Error,
    },
    /// QEMU exited.
    #[error("QEMU exited ({0})")]
    Exited(std::process::ExitStatus),
    /// The link failed.
    #[error("the serial link to the firmware: {what}")]
    Link {
        /// What was being done.
        what: &'static str,
        /// What the OS said.
        #[source]
        cause: std::io::Error,
    },
    /// No answer in time.
    #[error("no {what} from the firmware within {limit:?}")]
    Silent {
        /// The awaited answer.
        what: &'static str,
        /// The time allowed.
        limit: Duration,
    },
    /// The firmware refused.
    #[error("the firmware refused: {0:?}")]
    Refused(Refusal),
    /// The firmware answered out of turn.
    #[error("the firmware answered {got} when {expected} was due")]
    Unexpected {
        /// What was due.
        expected: &'static str,
        /// What came (its kind).
        got: &'static str,
    },
    /// The firmware computes in a float the host has no controller of.
    #[error("the firmware computes in a float of {0} bytes (the host knows f32 and f64)")]
    Float(u8),
    /// A message could not be framed (a bug: every message fits).
    #[error("framing a message")]
    Frame(#[source] FrameError),
}

fn kind_of<F: Float>(m: &FromTarget<F>) -> &'static str {
    match m {
        FromTarget::Hello { .. } => "a hello",
        FromTarget::Ready => "ready",
        FromTarget::Refused(_) => "a refusal",
        FromTarget::Reply(_) => "a reply",
        FromTarget::Safe { .. } => "a safe-state notice",
    }
}

/// The silent ticks of a safe-state notice; `None` for any other message.
fn safe_ticks<F: Float>(m: &FromTarget<F>) -> Option<u32> {
    match m {
        FromTarget::Safe { silent_ticks, .. } => Some(*silent_ticks),
        _ => None,
    }
}

/// The line to the firmware: QEMU's UART socket, or a board's serial port.
enum Line {
    Socket(UnixStream),
    Serial(std::fs::File),
}

impl Line {
    fn fd(&self) -> BorrowedFd<'_> {
        match self {
            Self::Socket(s) => s.as_fd(),
            Self::Serial(f) => f.as_fd(),
        }
    }

    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            Self::Socket(s) => s.read(buf),
            Self::Serial(f) => f.read(buf),
        }
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        match self {
            Self::Socket(s) => s.write_all(buf),
            Self::Serial(f) => f.write_all(buf),
        }
    }
}

/// The firmware of one agent (under QEMU or on a board), and the line to it.
pub struct Firmware {
    /// The emulator, when the firmware runs under QEMU.
    qemu: Option<Child>,
    link: Line,
    /// QEMU's UART socket, removed on drop.
    socket: Option<PathBuf>,
    decoder: Decoder,
    /// Bytes read from the link and not yet decoded: `buf[at..len]`.
    buf: [u8; 256],
    at: usize,
    len: usize,
    seq: u32,
    /// The float the firmware computes in (its hello says).
    float: FloatType,
    status: FirmwareStatus,
    /// A fault to inject into the next step's link traffic (tests only).
    #[cfg(feature = "fault-injection")]
    fault: Option<LinkFault>,
}

/// A fault on the serial link, injected for the tests.
#[cfg(feature = "fault-injection")]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkFault {
    /// QEMU is killed before the step is sent.
    Kill,
    /// One byte of the step's frame is flipped on the way.
    Corrupt,
    /// The step's frame is sent twice.
    Duplicate,
    /// Nothing more is sent: the link goes silent.
    Silent,
}

impl Firmware {
    /// Boots `image` and exchanges hellos; `socket` is the Unix socket path the board's UART is
    /// wired to (created here, removed on drop). `cpu`: the CPU QEMU's threads share. Each byte
    /// the host sends wakes QEMU's I/O thread and then its CPU thread (the board's UART holds one
    /// byte); on one CPU those wake-ups cost a third of what they cost across CPUs on this VM
    /// (measured: 3.2 vs 10.5 ms per tick).
    pub fn boot(
        board: Board,
        image: &Path,
        socket: PathBuf,
        cpu: Option<usize>,
    ) -> Result<Self, FirmwareError> {
        check_image(image, board)?;
        let _ = std::fs::remove_file(&socket);
        let start = |what: &str| {
            let what = what.to_owned();
            move |cause| FirmwareError::Start { what, cause }
        };
        let listener = UnixListener::bind(&socket).map_err(start("the link socket"))?;
        listener
            .set_nonblocking(true)
            .map_err(start("the link socket"))?;
        let chardev = format!("socket,id=link,path={}", socket.display());
        let mut cmd = qemu(
            board,
            image,
            &["-chardev", &chardev, "-serial", "chardev:link"],
        );
        cmd.stdin(Stdio::null()).stdout(Stdio::null());
        let cpu = cpu.map(|c| {
            let mut set = nix::sched::CpuSet::new();
            // A CPU number beyond the set's size is refused by the kernel: fall back to none.
            set.set(c).ok().map(|()| set)
        });
        // SAFETY: prctl and sched_setaffinity are async-signal-safe system calls. The first has
        // the kernel kill QEMU when this process dies, however it dies, so no emulator outlives
        // its agent; the second keeps QEMU's threads on one CPU (see `boot`).
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if let Some(Some(set)) = &cpu {
                    // Best effort: a CPU the process may not use leaves QEMU unpinned.
                    let _ = nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), set);
                }
                Ok(())
            });
        }
        let qemu = cmd.spawn().map_err(start(emulator(board).binary))?;
        // Replaced as soon as QEMU connects; a pair keeps the type simple until then.
        let pending = UnixStream::pair().map_err(start("the link socket"))?.0;
        let mut fw = Self::on(Line::Socket(pending), Some(qemu), Some(socket));
        fw.link = Line::Socket(fw.accept(&listener)?);
        fw.hello()?;
        Ok(fw)
    }

    /// The firmware on a board behind the serial port `port` (8N1 at [`pil::BAUD`], raw, no flow
    /// control); exchanges hellos, which start a new session on the board.
    pub fn open_serial(port: &Path) -> Result<Self, FirmwareError> {
        let what = format!("the serial port {}", port.display());
        let fail = |cause| FirmwareError::Start {
            what: what.clone(),
            cause,
        };
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY)
            .open(port)
            .map_err(fail)?;
        configure_serial(&file).map_err(|e| fail(std::io::Error::from(e)))?;
        let mut fw = Self::on(Line::Serial(file), None, None);
        fw.hello()?;
        Ok(fw)
    }

    fn on(link: Line, qemu: Option<Child>, socket: Option<PathBuf>) -> Self {
        Self {
            qemu,
            link,
            socket,
            decoder: Decoder::default(),
            buf: [0; 256],
            at: 0,
            len: 0,
            seq: 0,
            float: FloatType::F32,
            #[cfg(feature = "fault-injection")]
            fault: None,
            status: FirmwareStatus {
                present: 1,
                ..FirmwareStatus::default()
            },
        }
    }

    /// Exchanges hellos and learns the firmware's float. A hello carries no float, so it is read
    /// as an f32 message whatever the firmware's.
    fn hello(&mut self) -> Result<(), FirmwareError> {
        self.send(&ToTarget::<f32>::Hello {
            version: pil::VERSION,
        })?;
        match self.receive::<f32>("a hello", BOOT)? {
            FromTarget::Hello {
                version,
                capacity,
                float_bytes,
            } if version == pil::VERSION && usize::from(capacity) >= MAX_NEIGHBOURS => {
                self.float = match usize::from(float_bytes) {
                    4 => FloatType::F32,
                    8 => FloatType::F64,
                    _ => return Err(FirmwareError::Float(float_bytes)),
                };
                Ok(())
            }
            FromTarget::Refused(r) => Err(FirmwareError::Refused(r)),
            other => Err(FirmwareError::Unexpected {
                expected: "a hello of this version",
                got: kind_of(&other),
            }),
        }
    }

    fn accept(&mut self, listener: &UnixListener) -> Result<UnixStream, FirmwareError> {
        let until = Instant::now() + BOOT;
        loop {
            match listener.accept() {
                Ok((s, _)) => {
                    s.set_nonblocking(false)
                        .map_err(|cause| FirmwareError::Link {
                            what: "configuring the socket",
                            cause,
                        })?;
                    return Ok(s);
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(cause) => {
                    return Err(FirmwareError::Link {
                        what: "accepting QEMU's connection",
                        cause,
                    })
                }
            }
            self.check_alive()?;
            if Instant::now() > until {
                return Err(FirmwareError::Silent {
                    what: "connection",
                    limit: BOOT,
                });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    fn check_alive(&mut self) -> Result<(), FirmwareError> {
        match self.qemu.as_mut().map(Child::try_wait) {
            Some(Ok(Some(status))) => Err(FirmwareError::Exited(status)),
            _ => Ok(()),
        }
    }

    /// Frames and writes `msg`; returns the bytes written.
    fn send<F: Float>(&mut self, msg: &ToTarget<F>) -> Result<usize, FirmwareError> {
        let mut frame = [0u8; MAX_FRAME];
        let n = pil::encode(msg, &mut frame).map_err(FirmwareError::Frame)?;
        self.write(&frame[..n])?;
        Ok(n)
    }

    fn write(&mut self, frame: &[u8]) -> Result<(), FirmwareError> {
        self.link
            .write_all(frame)
            .map_err(|cause| FirmwareError::Link {
                what: "writing a frame",
                cause,
            })
    }

    /// Writes a step's frame, through the injected fault if there is one.
    fn send_step(&mut self, frame: &[u8]) -> Result<(), FirmwareError> {
        #[cfg(feature = "fault-injection")]
        match self.fault.take() {
            Some(LinkFault::Kill) => {
                if let Some(q) = self.qemu.as_mut() {
                    let _ = q.kill();
                    let _ = q.wait();
                }
            }
            Some(LinkFault::Corrupt) => {
                let mut bad = frame.to_vec();
                bad[frame.len() / 2] ^= 0x40;
                return self.write(&bad);
            }
            Some(LinkFault::Duplicate) => self.write(frame)?,
            Some(LinkFault::Silent) => {
                self.fault = Some(LinkFault::Silent);
                return Ok(());
            }
            None => {}
        }
        self.write(frame)
    }

    /// Makes the next step's traffic suffer `fault` (tests only).
    #[cfg(feature = "fault-injection")]
    pub fn inject(&mut self, fault: LinkFault) {
        self.fault = Some(fault);
    }

    /// The next good message (of any kind) before `until`, `None` if none came; corrupt frames
    /// are counted and skipped.
    fn next_message<F: Float>(
        &mut self,
        until: Instant,
    ) -> Result<Option<FromTarget<F>>, FirmwareError> {
        loop {
            while self.at < self.len {
                let b = self.buf[self.at];
                self.at += 1;
                self.status.bytes += 1;
                match self.decoder.push::<FromTarget<F>>(b) {
                    Some(Ok(msg)) => return Ok(Some(msg)),
                    Some(Err(_)) => self.status.counters.host_frame_errors += 1,
                    None => {}
                }
            }
            self.fill()?;
            if self.at == self.len {
                self.check_alive()?;
                if Instant::now() > until {
                    return Ok(None);
                }
            }
        }
    }

    /// The next good message within `limit`, safe-state notices aside (the target's counters
    /// say how often it went safe).
    fn receive<F: Float>(
        &mut self,
        what: &'static str,
        limit: Duration,
    ) -> Result<FromTarget<F>, FirmwareError> {
        let until = Instant::now() + limit;
        loop {
            match self.next_message(until)? {
                Some(FromTarget::Safe { .. }) => {}
                Some(msg) => return Ok(msg),
                None => return Err(FirmwareError::Silent { what, limit }),
            }
        }
    }

    /// Reads what the link has, waiting up to 20 ms for it.
    fn fill(&mut self) -> Result<(), FirmwareError> {
        let mut fds = [nix::poll::PollFd::new(
            self.link.fd(),
            nix::poll::PollFlags::POLLIN,
        )];
        match nix::poll::poll(&mut fds, 20u8) {
            Ok(0) => return Ok(()),
            Ok(_) => {}
            Err(nix::errno::Errno::EINTR) => return Ok(()),
            Err(e) => {
                return Err(FirmwareError::Link {
                    what: "waiting for bytes",
                    cause: e.into(),
                })
            }
        }
        match self.link.read(&mut self.buf) {
            Ok(0) => {
                // The other end closed the line: QEMU is exiting or gone, or the port hung up.
                std::thread::sleep(Duration::from_millis(50));
                self.check_alive()?;
                Err(FirmwareError::Link {
                    what: "reading (QEMU closed the link)",
                    cause: std::io::ErrorKind::UnexpectedEof.into(),
                })
            }
            Ok(n) => {
                (self.at, self.len) = (0, n);
                Ok(())
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                Ok(())
            }
            Err(cause) => Err(FirmwareError::Link {
                what: "reading",
                cause,
            }),
        }
    }

    /// The float the firmware computes in.
    pub fn float(&self) -> FloatType {
        self.float
    }

    /// Sets the firmware up as agent `spec` of `scenario`, with x̂(0) = `xh0`: its controller
    /// built in the firmware's float exactly as the host builds its own of that float (so both
    /// compute the same bits); `Ok(Err(_))` when the agent cannot be built (nothing sent).
    pub fn set_up(
        &mut self,
        scenario: &Scenario,
        spec: &AgentSpec,
        xh0: [f64; 2],
        kind: ControllerKind,
    ) -> Result<Result<(), controller::ConfigError>, FirmwareError> {
        match self.float {
            FloatType::F32 => self.set_up_in::<f32>(scenario, spec, xh0, kind),
            FloatType::F64 => self.set_up_in::<f64>(scenario, spec, xh0, kind),
        }
    }

    fn set_up_in<F: Float>(
        &mut self,
        scenario: &Scenario,
        spec: &AgentSpec,
        xh0: [f64; 2],
        kind: ControllerKind,
    ) -> Result<Result<(), controller::ConfigError>, FirmwareError> {
        if scenario.parameterization != Parameterization::Masses {
            return Err(FirmwareError::Parameterization { agent: spec.id });
        }
        let core = sim::agents::core::<F, Masses<F>, 2, MAX_NEIGHBOURS>(
            Masses::new,
            scenario,
            spec,
            xh0,
            kind,
        );
        let setup = match core {
            Ok(core) => Setup::of(&core),
            Err(e) => return Ok(Err(e)),
        };
        self.send(&ToTarget::Setup(setup))?;
        match self.receive::<F>("ready", REPLY)? {
            FromTarget::Ready => Ok(Ok(())),
            FromTarget::Refused(r) => Err(FirmwareError::Refused(r)),
            other => Err(FirmwareError::Unexpected {
                expected: "ready",
                got: kind_of(&other),
            }),
        }
    }

    /// One tick on the firmware: the f64 inputs rounded to its float (as the host's own cores of
    /// that float round them), the reply widened back; `Err(faults)` for a tick the firmware
    /// refused.
    pub fn step(
        &mut self,
        m: &Measurement<f64>,
        delivered: &[NeighbourSample<f64>],
    ) -> Result<Result<StepOutput<f64>, Faults>, FirmwareError> {
        match self.float {
            FloatType::F32 => self.step_in::<f32>(m, delivered),
            FloatType::F64 => self.step_in::<f64>(m, delivered),
        }
    }

    fn step_in<F: Float>(
        &mut self,
        m: &Measurement<f64>,
        delivered: &[NeighbourSample<f64>],
    ) -> Result<Result<StepOutput<f64>, Faults>, FirmwareError> {
        self.seq += 1;
        let step = Step::<F> {
            seq: self.seq,
            measurement: m.map(nalgebra::convert::<f64, F>),
            // At most MAX_NEIGHBOURS: the host's input carries no more.
            samples: delivered
                .iter()
                .map(|s| s.map(nalgebra::convert::<f64, F>))
                .take(MAX_NEIGHBOURS)
                .collect(),
        };
        let mut frame = [0u8; MAX_FRAME];
        let n = pil::encode(&ToTarget::Step(step), &mut frame).map_err(FirmwareError::Frame)?;
        let started = Instant::now();
        self.status.bytes = n as u32;
        self.send_step(&frame[..n])?;
        loop {
            let msg = match self.receive::<F>("reply", RETRY) {
                Err(FirmwareError::Silent { .. }) if started.elapsed() < REPLY => {
                    // The frame or its reply was lost: the same step again (the firmware never
                    // applies a step twice, and answers a repeated one with its reply).
                    self.status.counters.retransmissions += 1;
                    self.status.bytes += n as u32;
                    self.send_step(&frame[..n])?;
                    continue;
                }
                Err(FirmwareError::Silent { what, .. }) => {
                    return Err(FirmwareError::Silent { what, limit: REPLY })
                }
                other => other?,
            };
            let FromTarget::Reply(Reply {
                seq,
                result,
                status,
            }) = msg
            else {
                return Err(FirmwareError::Unexpected {
                    expected: "a reply",
                    got: kind_of(&msg),
                });
            };
            if seq != self.seq {
                // A reply to an earlier step (sent again for a repeated frame): never applied.
                self.status.counters.stale_replies += 1;
                continue;
            }
            self.status.link_ns = started.elapsed().as_nanos() as u64;
            self.status.step_instructions = status.step_instructions;
            let c = &mut self.status.counters;
            c.overruns = status.overruns;
            c.target_frame_errors = status.frame_errors;
            c.duplicates = status.duplicates;
            c.gaps = status.gaps;
            c.safe_entries = status.safe_entries;
            return Ok(result.map(|o| o.map(nalgebra::convert_unchecked::<F, f64>)));
        }
    }

    /// The link's figures of the last tick and the totals.
    pub fn status(&self) -> FirmwareStatus {
        self.status
    }

    /// Stops stepping and waits up to `limit` for the firmware to report its safe state (what it
    /// does when its link goes silent); returns the silent ticks it counted, if it did.
    pub fn await_safe(&mut self, limit: Duration) -> Option<u32> {
        let until = Instant::now() + limit;
        loop {
            let notice = match self.float {
                FloatType::F32 => self
                    .next_message::<f32>(until)
                    .ok()?
                    .map(|m| safe_ticks(&m)),
                FloatType::F64 => self
                    .next_message::<f64>(until)
                    .ok()?
                    .map(|m| safe_ticks(&m)),
            };
            if let Some(ticks) = notice? {
                return Some(ticks);
            }
        }
    }
}

impl Drop for Firmware {
    fn drop(&mut self) {
        if let Some(q) = self.qemu.as_mut() {
            let _ = q.kill();
            let _ = q.wait();
        }
        if let Some(s) = &self.socket {
            let _ = std::fs::remove_file(s);
        }
    }
}

/// Raw 8N1 at [`pil::BAUD`], no flow control, nothing buffered from before.
fn configure_serial(port: &std::fs::File) -> nix::Result<()> {
    use nix::sys::termios::{self, BaudRate, FlushArg, SetArg};
    const _: () = assert!(
        pil::BAUD == 921_600,
        "the serial port's rate below is pil::BAUD"
    );
    let mut t = termios::tcgetattr(port)?;
    termios::cfmakeraw(&mut t);
    termios::cfsetspeed(&mut t, BaudRate::B921600)?;
    termios::tcsetattr(port, SetArg::TCSANOW, &t)?;
    termios::tcflush(port, FlushArg::TCIOFLUSH)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_board_has_a_port_and_no_two_ports_share_an_image() {
        for board in Board::ALL {
            assert_eq!(Port::of(board, FloatType::F64).board, board);
        }
        let target = Path::new("t");
        for (i, a) in Port::MATRIX.iter().enumerate() {
            assert_eq!(Port::of(a.board, a.float), *a);
            for b in &Port::MATRIX[i + 1..] {
                assert_ne!(
                    a.build().image(target, "pil"),
                    b.build().image(target, "pil"),
                    "{a:?} and {b:?} would overwrite each other's image"
                );
            }
        }
        // A float the board has no port in falls back to its own (its hello names it).
        assert_eq!(
            Port::of(Board::Mps2An386, FloatType::F64).float,
            FloatType::F32
        );
    }
}
