//! The porting matrix (docs/PORTING.md): each [`Port`]'s firmware built as [`Port::build`]
//! says, its self-test run under QEMU, the figures it prints read back ([`SelfTest`]), the flash
//! of its step counted ([`step_flash`]), one [`Measured`] each, whose [`Measured::row`] is the
//! table's row.

use crate::{qemu, FirmwareBuild, Port};
use serde::{Deserialize, Serialize};
use settings::Board;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// How long a self-test may run (3 s of its own clock per form, plus QEMU's start and the VM).
pub const SELF_TEST_LIMIT: Duration = Duration::from_secs(120);

/// Why a board's row could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    /// cargo or QEMU could not be started.
    #[error("starting {what}")]
    Start {
        /// What.
        what: String,
        /// Why.
        #[source]
        cause: std::io::Error,
    },
    /// The build (or its lint) failed.
    #[error("{what}: cargo failed on the firmware:\n{stderr}")]
    Build {
        /// The port or board.
        what: String,
        /// cargo's words.
        stderr: String,
    },
    /// A program ran past [`SELF_TEST_LIMIT`].
    #[error("{}: {} ran past {SELF_TEST_LIMIT:?}", name(*.board), .image.display())]
    Hung {
        /// The board.
        board: Board,
        /// The image.
        image: PathBuf,
    },
    /// `nm` could not read an image's symbols.
    #[error("{}: arm-none-eabi-nm failed: {stderr}", .image.display())]
    Symbols {
        /// The image.
        image: PathBuf,
        /// nm's words.
        stderr: String,
    },
    /// The self-test computed in another float than its port's.
    #[error("{port:?}: the self-test computed in {printed}")]
    Float {
        /// The port.
        port: Port,
        /// The float it printed.
        printed: String,
    },
    /// The self-test's output lacks a figure.
    #[error("the firmware's output has no `{0}`")]
    Missing(&'static str),
    /// A documented row's cell is not what was measured.
    #[error("{board}: docs/PORTING.md's `{cell}` is {documented:?}, measured {measured:?}")]
    Stale {
        /// The board's name.
        board: String,
        /// The column.
        cell: &'static str,
        /// What the table says (`None`: no row for the board in its float).
        documented: Option<String>,
        /// What was measured.
        measured: String,
    },
}

/// The firmware's own folder (its workspace).
pub fn firmware_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware")
}

/// The firmware's target folder: `$CARGO_TARGET_DIR` when set, else the firmware's `target/`.
pub fn firmware_target() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map_or_else(|| firmware_dir().join("target"), PathBuf::from)
}

/// Builds `port`'s firmware; where its images are.
pub fn build(port: Port) -> Result<FirmwareBuild, PortError> {
    cargo(port, &["build", "--release"], &[])?;
    Ok(port.build())
}

/// Lints `port`'s firmware as it is built (`cargo clippy`, warnings denied).
pub fn lint(port: Port) -> Result<(), PortError> {
    cargo(port, &["clippy", "--release"], &["--", "-D", "warnings"])
}

/// A real board's build: no emulator boots it, CI builds and lints it (`ports --lint`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoardBuild {
    /// The board and its core.
    pub name: &'static str,
    /// Its package's folder below `firmware/` (`.`: the firmware's own).
    pub package: &'static str,
    /// cargo's arguments besides `--release`.
    pub args: &'static [&'static str],
    /// Its target folder below the firmware's, its images' names being the QEMU images'.
    pub folder: &'static str,
}

/// The real boards (docs/PORTING.md, "On a real board").
pub const BOARDS: [BoardBuild; 3] = [
    BoardBuild {
        name: "STM32F407 (Cortex-M4F)",
        package: ".",
        args: &["--no-default-features", "--features", "stm32f407"],
        folder: "stm32f407",
    },
    BoardBuild {
        name: "Raspberry Pi Pico, RP2040 (Cortex-M0+)",
        package: ".",
        args: &[
            "--target",
            "thumbv6m-none-eabi",
            "--no-default-features",
            "--features",
            "rp2040",
        ],
        folder: "rp2040",
    },
    BoardBuild {
        name: "NUCLEO-H743ZI, STM32H743 (Cortex-M7, f64), as an RTIC v2 application",
        package: "rtic-stm32h743",
        args: &[],
        folder: "rtic-stm32h743",
    },
];

/// Lints a real board's build (`cargo clippy`, warnings denied).
pub fn lint_board(board: &BoardBuild) -> Result<(), PortError> {
    let target = firmware_target().join(board.folder);
    let mut args: Vec<std::ffi::OsString> = board.args.iter().map(Into::into).collect();
    args.extend(["--target-dir".into(), target.into()]);
    run_cargo(
        board.name,
        &firmware_dir().join(board.package),
        &["clippy", "--release"],
        &args,
        &["--", "-D", "warnings"],
    )
}

/// Runs cargo's `command` in the firmware's folder with `port`'s build arguments, then `tail`.
fn cargo(port: Port, command: &[&str], tail: &[&str]) -> Result<(), PortError> {
    let name = format!("{} in {}", name(port.board), name(port.float));
    let args = port.build().cargo_args(&firmware_target());
    run_cargo(&name, &firmware_dir(), command, &args, tail)
}

/// Runs cargo's `command` in `dir` with `args`, then `tail`; `what` names the build.
fn run_cargo(
    what: &str,
    dir: &Path,
    command: &[&str],
    args: &[std::ffi::OsString],
    tail: &[&str],
) -> Result<(), PortError> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let o = Command::new(&cargo)
        .current_dir(dir)
        .args(command)
        .args(args)
        .args(tail)
        .stdin(Stdio::null())
        .output()
        .map_err(|cause| PortError::Start { what: cargo, cause })?;
    if !o.status.success() {
        return Err(PortError::Build {
            what: what.to_owned(),
            stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
        });
    }
    Ok(())
}

/// Runs `image`, a program that ends itself (`rehearsal`, the self-test; `worst`, the worst
/// case), on `board` under QEMU: its UART's lines (CR LF made LF) and whether QEMU exited 0 (the
/// firmware's PASS).
pub fn run_image(board: Board, image: &Path) -> Result<(String, bool), PortError> {
    let mut q = qemu(board, image, &["-serial", "stdio"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|cause| PortError::Start {
            what: crate::emulator(board).binary.into(),
            cause,
        })?;
    let started = Instant::now();
    while matches!(q.try_wait(), Ok(None)) {
        if started.elapsed() > SELF_TEST_LIMIT {
            let _ = q.kill();
            let _ = q.wait();
            return Err(PortError::Hung {
                board,
                image: image.to_path_buf(),
            });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = q.wait_with_output().map_err(|cause| PortError::Start {
        what: crate::emulator(board).binary.into(),
        cause,
    })?;
    let text = String::from_utf8_lossy(&out.stdout).replace('\r', "");
    Ok((text, out.status.success()))
}

/// The bytes of the step's code and its math in the self-test image (where the step is a
/// function of its own): the symbols of the core and `trig`, their error formatting aside.
pub fn step_flash(image: &Path) -> Result<u64, PortError> {
    const NM: &str = "arm-none-eabi-nm";
    let o = Command::new(NM)
        .args(["-S", "-C"])
        .arg(image)
        .stdin(Stdio::null())
        .output()
        .map_err(|cause| PortError::Start {
            what: NM.into(),
            cause,
        })?;
    if !o.status.success() {
        return Err(PortError::Symbols {
            image: image.to_path_buf(),
            stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
        });
    }
    Ok(String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| {
            let mut parts = l.splitn(4, ' ');
            let (_, size, kind, name) =
                (parts.next()?, parts.next()?, parts.next()?, parts.next()?);
            let core = name.starts_with("controller::")
                || name.starts_with("<controller::")
                || name.starts_with("trig::")
                || name.contains("as controller::")
                || name.contains("Ticked");
            (kind.eq_ignore_ascii_case("t") && core && !name.contains("fmt"))
                .then(|| u64::from_str_radix(size, 16).ok())
                .flatten()
        })
        .sum())
}

/// One port measured: its self-test, its step's worst case and its step's flash.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Measured {
    /// The board's name (the command line's).
    pub board: String,
    /// What the self-test printed; `passed` only if QEMU also exited 0, and the worst case
    /// passed too.
    pub test: SelfTest,
    /// What the worst-case program printed.
    pub worst: WorstCase,
    /// [`step_flash`] of the self-test image, bytes.
    pub flash: u64,
}

/// A program's output and whether QEMU exited 0.
pub type Ran<'a> = (&'a str, bool);

impl Measured {
    /// Builds `port`'s firmware, runs its self-test and its worst case, and counts its step's
    /// flash.
    pub fn measure(port: Port) -> Result<Self, PortError> {
        let build = build(port)?;
        let image = build.image(&firmware_target(), "rehearsal");
        let (test, test_0) = run_image(port.board, &image)?;
        let (worst, worst_0) = run_image(port.board, &build.image(&firmware_target(), "worst"))?;
        Self::of(port, (&test, test_0), (&worst, worst_0), &image)
    }

    /// The row of `port` whose self-test (from `image`) and worst case printed and ended as
    /// `test` and `worst` say.
    pub fn of(port: Port, test: Ran, worst: Ran, image: &Path) -> Result<Self, PortError> {
        let mut t = SelfTest::parse(test.0)?;
        let w = WorstCase::parse(worst.0)?;
        t.passed &= test.1 && worst.1;
        if name(port.float) != t.float {
            return Err(PortError::Float {
                port,
                printed: t.float,
            });
        }
        Ok(Self {
            board: name(port.board),
            test: t,
            worst: w,
            flash: step_flash(image)?,
        })
    }

    /// docs/PORTING.md's row.
    pub fn row(&self) -> String {
        let (t, n) = (&self.test, group);
        let (a, b) = self.worst.fit();
        format!(
            "| {} | {} | {} | {} ({}) | {} ({}) | {} ({} + {}·n) | {} MHz | {} B | {} B | {} B | {} |",
            self.board,
            t.core,
            t.float,
            n(t.literal.p50),
            n(t.literal.max),
            n(t.chain_rule.p50),
            n(t.chain_rule.max),
            n(self.worst.at_capacity()),
            n(a.round() as u64),
            n(b.round() as u64),
            self.worst.mhz_for_1_khz(),
            n(t.literal.stack),
            n(t.state),
            n(self.flash),
            if t.passed { "PASS" } else { "FAIL" }
        )
    }

    /// Checks `doc`'s row for this board and float (the table after its `<!-- ports-table -->`) against
    /// this measurement: every cell equal, the instruction counts within 3 % or one count of
    /// the board's counter, whichever is more (a median on the edge between two counts moves by
    /// one as the VM's pauses fall; more means the code changed).
    pub fn check_documented(&self, doc: &str) -> Result<(), PortError> {
        let stale = |cell, documented: Option<&str>, measured: &str| PortError::Stale {
            board: self.board.clone(),
            cell,
            documented: documented.map(str::to_owned),
            measured: measured.to_owned(),
        };
        let measured = self.row();
        let resolution = self.test.resolution;
        let cells =
            |row: &str| -> Vec<String> { row.split('|').map(|c| c.trim().to_owned()).collect() };
        let Some(documented) = doc.lines().find(|l| {
            let c = cells(l);
            c.len() > 3 && c[1] == self.board && c[3] == self.test.float
        }) else {
            return Err(stale("row", None, &measured));
        };
        if cells(documented).len() != cells(&measured).len() {
            return Err(stale("row", Some(documented), &measured));
        }
        // Numbers of a cell within 3 %, or within `slack`.
        let close = |a: &str, b: &str, slack: u64| {
            let n = |s: &str| -> Vec<u64> {
                s.replace(',', "")
                    .split(|c: char| !c.is_ascii_digit())
                    .filter_map(|x| x.parse().ok())
                    .collect()
            };
            let (a, b) = (n(a), n(b));
            a.len() == b.len()
                && a.iter()
                    .zip(&b)
                    .all(|(x, y)| x.abs_diff(*y) <= y.div_ceil(33).max(slack))
        };
        for (i, (d, m)) in cells(documented).iter().zip(cells(&measured)).enumerate() {
            let cell = COLUMNS.get(i.wrapping_sub(1)).copied().unwrap_or("row");
            // The median and the maximum of a run are counts of the counter: one count of
            // slack. The worst case's fit and the clock: 3 %.
            let slack = match cell.split(' ').next() {
                Some("instructions" | "chain") => Some(resolution),
                Some("worst" | "clock") => Some(0),
                _ => None,
            };
            if !(d == &m || slack.is_some_and(|slack| close(d, &m, slack))) {
                return Err(stale(cell, Some(d), &m));
            }
        }
        Ok(())
    }
}

// The worst-case column names the capacity.
const _: () = assert!(shared::MAX_NEIGHBOURS == 16);

/// The table's columns.
const COLUMNS: [&str; 11] = [
    "board",
    "core",
    "float",
    "instructions per step, literal p50 (max)",
    "chain rule p50 (max)",
    "worst case at 16 neighbours (fit a + b·n)",
    "clock for 1 kHz at the worst case (est., 1 instruction per cycle)",
    "stack of one step",
    "controller state",
    "step and its math, flash",
    "self-test",
];

/// The table's head, its rows follow.
pub fn table_head() -> String {
    format!(
        "| {} |\n|{}",
        COLUMNS.join(" | "),
        "---|".repeat(COLUMNS.len())
    )
}

/// One form's figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StepFigures {
    /// The median of a step's instructions.
    pub p50: u64,
    /// The most instructions of a step.
    pub max: u64,
    /// Stack of one step, bytes.
    pub stack: u64,
}

/// What a self-test printed.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SelfTest {
    /// `PASS`.
    pub passed: bool,
    /// The float it computed in (`f32`, `f64`).
    pub float: String,
    /// The core, as the firmware names it.
    pub core: String,
    /// The literal form of (15).
    pub literal: StepFigures,
    /// The chain-rule form.
    pub chain_rule: StepFigures,
    /// The controller's state, bytes.
    pub state: u64,
    /// The literal run's bits line.
    pub bits: String,
    /// Instructions per count of the counter the figures come from (rounded up): their
    /// resolution.
    pub resolution: u64,
}

/// What the worst-case program printed: the most instructions of a step with every branch on
/// (`onboard::stress`), for 0, 1, … `MAX_NEIGHBOURS` links, in each form.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WorstCase {
    /// The literal form of (15).
    pub literal: Vec<u64>,
    /// The chain-rule form (the ḋ filter on).
    pub chain_rule: Vec<u64>,
    /// At `MAX_NEIGHBOURS` links, chain-rule form: the most instructions of a step each guard
    /// refuses (`onboard::stress::Guard`'s names).
    pub refused: Vec<(String, u64)>,
}

impl WorstCase {
    /// Reads the worst-case program's lines: one figure per link count, none of them 0, and
    /// its PASS.
    pub fn parse(out: &str) -> Result<Self, PortError> {
        let form = |form: &str| -> Result<Vec<u64>, PortError> {
            let start = format!("worst case {form}, ");
            let v: Vec<u64> = out
                .lines()
                .find(|l| l.starts_with(&start))
                .and_then(|l| l.split_once(':'))
                .map(|(_, rest)| rest.split_whitespace().filter_map(|w| w.parse().ok()))
                .into_iter()
                .flatten()
                .collect();
            if v.len() == shared::MAX_NEIGHBOURS + 1 && v.iter().all(|&w| w > 0) {
                Ok(v)
            } else {
                Err(PortError::Missing("the worst case of every link count"))
            }
        };
        if !out.lines().any(|l| l == "PASS") {
            return Err(PortError::Missing("the worst case's PASS"));
        }
        let words: Vec<&str> = out
            .lines()
            .find_map(|l| l.strip_prefix("refused at "))
            .and_then(|l| l.split_once(':'))
            .map(|(_, rest)| rest.split_whitespace().collect())
            .unwrap_or_default();
        let refused: Vec<(String, u64)> = words
            .chunks(2)
            .filter_map(|p| Some((p.first()?.to_string(), p.get(1)?.parse().ok()?)))
            .collect();
        if refused.is_empty() || 2 * refused.len() != words.len() {
            return Err(PortError::Missing("the refused steps' figures"));
        }
        Ok(Self {
            literal: form("literal")?,
            chain_rule: form("chain-rule")?,
            refused,
        })
    }

    /// Per link count, the worse of the two forms.
    pub fn per_links(&self) -> impl Iterator<Item = u64> + '_ {
        self.literal
            .iter()
            .zip(&self.chain_rule)
            .map(|(a, b)| *a.max(b))
    }

    /// The most instructions of any refused step.
    pub fn refused_max(&self) -> u64 {
        self.refused.iter().map(|(_, w)| *w).max().unwrap_or(0)
    }

    /// The worst case at `MAX_NEIGHBOURS` links, as measured.
    pub fn at_capacity(&self) -> u64 {
        self.per_links().last().unwrap_or(0)
    }

    /// The clock a 1 kHz loop needs for the worst case at one instruction per cycle, MHz
    /// (rounded up): an estimate, see docs/PORTING.md for what each core's cycles per
    /// instruction make of it.
    pub fn mhz_for_1_khz(&self) -> u64 {
        self.at_capacity().div_ceil(1000)
    }

    /// `a + b·n` fitted to [`per_links`](Self::per_links) by least squares: the cost of a step
    /// with no links, and of each link.
    pub fn fit(&self) -> (f64, f64) {
        let points: Vec<(f64, f64)> = self
            .per_links()
            .enumerate()
            .map(|(n, w)| (n as f64, w as f64))
            .collect();
        let len = points.len() as f64;
        let (mx, my) = points
            .iter()
            .fold((0.0, 0.0), |(x, y), p| (x + p.0 / len, y + p.1 / len));
        let (sxy, sxx) = points.iter().fold((0.0, 0.0), |(xy, xx), p| {
            (xy + (p.0 - mx) * (p.1 - my), xx + (p.0 - mx) * (p.0 - mx))
        });
        let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
        (my - b * mx, b)
    }
}

impl SelfTest {
    /// Reads the self-test's lines.
    pub fn parse(out: &str) -> Result<Self, PortError> {
        let line = |start: &str, what| {
            out.lines()
                .find(|l| l.starts_with(start))
                .ok_or(PortError::Missing(what))
        };
        let number = |l: &str, key: &str, what| {
            l.split_once(key)
                .and_then(|(_, rest)| rest.trim().split([' ', ',', ')']).next()?.parse().ok())
                .ok_or(PortError::Missing(what))
        };
        let step = |form: &str| -> Result<StepFigures, PortError> {
            let l = line(&format!("{form}: instructions"), "instructions per step")?;
            Ok(StepFigures {
                p50: number(l, "instructions per step p50", "instructions per step")?,
                max: number(l, "(max", "the most instructions")?,
                stack: number(l, "stack of one step", "stack of one step")?,
            })
        };
        let head = line("firmware: agent 1 of the paper, ", "the heading")?;
        let float = head
            .trim_start_matches("firmware: agent 1 of the paper, ")
            .split(',')
            .next()
            .unwrap_or_default()
            .to_owned();
        let core = head
            .rsplit("per form, ")
            .next()
            .unwrap_or_default()
            .to_owned();
        Ok(Self {
            passed: out.lines().any(|l| l == "PASS"),
            float,
            core,
            literal: step("literal")?,
            chain_rule: step("chain-rule")?,
            state: number(
                line("controller state:", "controller state")?,
                "controller state:",
                "controller state",
            )?,
            bits: line("bits ", "the bits line")?.to_owned(),
            resolution: number(
                line("counter: ", "the counter")?,
                ", ",
                "the counter's instructions per 1000 counts",
            )
            .map(|per_1000: u64| per_1000.div_ceil(1000))?,
        })
    }
}

/// The run vocabulary's values a row names: unit enums, serialized as their names.
pub trait Named: Serialize {}
impl Named for Board {}
impl Named for settings::FloatType {}

/// `v`'s name as the summary and the command line spell it (a board's, a float's, which the
/// firmware prints).
pub fn name<T: Named>(v: T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        _ => unreachable!("a name of the run's vocabulary serializes as a string"),
    }
}

/// `v` with thousands separated by commas, as the docs write numbers.
fn group(v: u64) -> String {
    let s = v.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const OUT: &str = "firmware: agent 1 of the paper, f64, 3000 ticks at 1 kHz (SysTick) per form, Cortex-M7 (MPS2 AN500)
literal: tracking error 0.104302 m -> 0.032433 m, peak |tau| 8.641 N m, overruns 0
literal: instructions per step p50 1450 (max 1480), stack of one step 1280 bytes
chain-rule: tracking error 0.104302 m -> 0.032433 m, peak |tau| 8.641 N m, overruns 0
chain-rule: instructions per step p50 1506 (max 1520), stack of one step 1280 bytes
controller state: 632 bytes (Agent<f64, Masses, Ticked, P = 2, N = 3>)
counter: SysTick, 40000 instructions per 1000 counts
bits ticks=3000 digest=a4b3b59927cf7c8c 3fa09b0d5683c311
PASS
";

    const WORST: &str = "firmware: the step's worst case, f64, Cortex-M7 (MPS2 AN500)
worst case literal, 0 to 16 links: 1000 1100 1200 1300 1400 1500 1600 1700 1800 1900 2000 2100 2200 2300 2400 2500 2600
worst case chain-rule, 0 to 16 links: 1000 1120 1240 1360 1480 1600 1720 1840 1960 2080 2200 2320 2440 2560 2680 2800 2920
refused at 16 links: wrong-agent 40 diverged 2900
PASS
";

    #[test]
    fn a_self_test_s_figures_are_read_back() {
        let t = SelfTest::parse(OUT).unwrap();
        let w = WorstCase::parse(WORST).unwrap();
        assert!(t.passed);
        assert_eq!(
            (t.float.as_str(), t.core.as_str()),
            ("f64", "Cortex-M7 (MPS2 AN500)")
        );
        assert_eq!(
            t.literal,
            StepFigures {
                p50: 1450,
                max: 1480,
                stack: 1280
            }
        );
        assert_eq!(t.chain_rule.p50, 1506);
        assert_eq!(t.state, 632);
        // The chain-rule form is the worse at every link count: 1,000 + 120·n exactly.
        assert_eq!(w.literal[16], 2_600);
        assert_eq!(w.refused_max(), 2_900);
        assert_eq!(w.refused[0], ("wrong-agent".to_owned(), 40));
        assert_eq!(w.at_capacity(), 2_920);
        let (a, b) = w.fit();
        assert!(
            (a - 1000.0).abs() < 1e-9 && (b - 120.0).abs() < 1e-9,
            "{a} + {b}·n"
        );
        let port = Measured {
            board: name(Board::Mps2An500),
            test: t,
            worst: w,
            flash: 6_012,
        };
        let row = "| mps2-an500 | Cortex-M7 (MPS2 AN500) | f64 | 1,450 (1,480) | 1,506 (1,520) | 2,920 (1,000 + 120·n) | 3 MHz | 1,280 B | 632 B | 6,012 B | PASS |";
        assert_eq!(port.row(), row);
        let doc = format!("<!-- ports-table -->\n{}\n{row}\n", table_head());
        port.check_documented(&doc).unwrap();
        // An instruction count 2 % off is the clock's; 4 % off, or a byte, is a stale table.
        let near = doc.replace("1,506 (1,520)", "1,530 (1,520)");
        port.check_documented(&near).unwrap();
        // One count of the counter is slack for the median and the maximum (beyond 3 % with a
        // coarse counter), not for the worst case's fit (below).
        let one_count = doc.replace("1,450 (1,480)", "1,450 (1,540)");
        assert!(port.check_documented(&one_count).is_err());
        let mut coarse = port.clone();
        coarse.test.resolution = 100;
        coarse.check_documented(&one_count).unwrap();
        for (from, to, cell) in [
            ("1,506 (1,520)", "1,570 (1,520)", "chain rule p50 (max)"),
            (
                "+ 120·n",
                "+ 130·n",
                "worst case at 16 neighbours (fit a + b·n)",
            ),
            ("1,280 B", "1,284 B", "stack of one step"),
            ("6,012 B", "6,013 B", "step and its math, flash"),
            ("| PASS |", "| FAIL |", "self-test"),
        ] {
            let stale = doc.replace(from, to);
            assert!(
                matches!(port.check_documented(&stale), Err(PortError::Stale { cell: c, .. }) if c == cell),
                "{from} -> {to}"
            );
        }
        for other in [
            doc.replace("| mps2-an500 |", "| mps2-an385 |"),
            doc.replace("| f64 |", "| f32 |"),
            doc.replace(" PASS |", ""),
        ] {
            assert!(matches!(
                port.check_documented(&other),
                Err(PortError::Stale { cell: "row", .. })
            ));
        }
        let failed = OUT.replace("PASS", "FAIL");
        assert!(!SelfTest::parse(&failed).unwrap().passed);
        let cut = OUT.replace("controller state", "state");
        assert!(matches!(SelfTest::parse(&cut), Err(PortError::Missing(_))));
        // A link count short, a failed step (0), no PASS: refused.
        for cut in [
            WORST.replace(" 2920\n", "\n"),
            WORST.replace(": 1000 1120", ": 0 1120"),
            WORST.replace("PASS", "FAIL"),
            WORST.replace(" diverged 2900", " diverged"),
            WORST.replace("refused at", "refused:"),
        ] {
            assert!(matches!(WorstCase::parse(&cut), Err(PortError::Missing(_))));
        }
        assert_eq!(group(23_576), "23,576");
        assert_eq!(group(957), "957");
        assert_eq!(name(settings::FloatType::F64), "f64");
    }
}
