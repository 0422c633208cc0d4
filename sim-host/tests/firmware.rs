//! The firmware under QEMU on every board of docs/PORTING.md's matrix: its self-test at a fixed
//! 1 kHz rate (the same bits as the host's computation in the board's float, the figures of
//! docs/PORTING.md), and processor-in-the-loop runs where its image controls agents of a
//! `sim-host run` over the board's UART (most on the Cortex-M4F, mps2-an386).

mod common;

use common::{build_firmware, exe, firmware_dir, run_for, summary, temp_dir};
use onboard::Rehearsal;
use pil_host::{ports, Firmware, Port};
use settings::{Board, FloatType};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// The Cortex-M4F's firmware image `name`.
fn image(name: &str) -> PathBuf {
    port_image(Port::of(Board::Mps2An386, FloatType::F32), name)
}

/// `port`'s firmware image `name`, built as `Port::build` says (the recipe docs/PORTING.md
/// gives).
fn port_image(port: Port, name: &str) -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map_or_else(|| firmware_dir().join("target"), PathBuf::from);
    let args = port.build().cargo_args(&target);
    let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
    build_firmware(&args)[name].clone()
}

/// The self-test's literal-form sequence on the host in `F`: the first step alone (the firmware
/// measures its stack on it), then the remaining 2,999 ticks.
fn host_bits<F: onboard::Num>() -> String {
    let mut r = Rehearsal::<F>::paper_agent1();
    let (m, s) = r.inputs();
    let first = r.core_mut().step(&m, &s).unwrap();
    r.apply(&first);
    let report = r.run(2999, |c, m, s| c.step(m, s));
    assert!(report.passed());
    let mut text = String::new();
    report.write_bits(&mut text).unwrap();
    text
}

/// The number after `key` in the line of `out` that starts with `line`.
fn figure(out: &str, line: &str, key: &str) -> u64 {
    out.lines()
        .filter(|l| l.starts_with(line))
        .find_map(|l| l.split_once(key))
        .and_then(|(_, rest)| rest.trim().split([' ', ',']).next()?.parse().ok())
        .unwrap_or_else(|| panic!("no `{line}` … `{key}` figure in:\n{out}"))
}

/// A lockstep run of the paper scenario for `duration` s with the agents `firmware` as firmware,
/// the injections `inject` and the flags `extra`; the output folder.
fn firmware_run(
    name: &str,
    firmware: &str,
    duration: &str,
    inject: &str,
    extra: &[&str],
) -> PathBuf {
    let pil = image("pil");
    let mut args = vec![
        "--float",
        "f32",
        "--firmware",
        firmware,
        "--firmware-image",
        pil.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    run_for(name, inject, duration, &args)
}

/// Asserts that run `out` (of `duration` s) wrote the in-process f32 run's `timeseries.csv`,
/// byte for byte; `what` names the run in the failure.
fn assert_equals_in_process_f32(out: &Path, duration: &str, what: &str) {
    let name = format!(
        "{}-ref",
        out.parent().unwrap().file_name().unwrap().to_string_lossy()
    );
    let reference = run_for(
        &name,
        "",
        duration,
        &["--float", "f32", "--mode", "in-process"],
    );
    assert!(
        csv(out) == csv(&reference),
        "{what}: timeseries.csv differs from the in-process f32 run's"
    );
}

fn csv(out: &Path) -> Vec<u8> {
    std::fs::read(out.join("timeseries.csv")).unwrap()
}

/// The summary's figures of firmware agent `i` (0-based among them).
fn firmware_summary(out: &Path, i: usize) -> serde_json::Value {
    summary(out)["hil"]["firmware"][i].clone()
}

#[test]
fn the_paper_run_with_agent_1_as_firmware_equals_the_in_process_f32_run_byte_for_byte() {
    // 2 s: the equality holds tick by tick, so 2,001 ticks show it as well as 20,001 (the
    // 20 s run is scripts/measure.sh's, for the figures).
    // Recorded as well where the build can (feature `recording`): the recording's tap is the
    // tick loop's, whoever computes the torques.
    let mcap = temp_dir("pil1-mcap").join("run.mcap");
    let record = ["--mcap", mcap.to_str().unwrap()];
    let extra: &[&str] = if cfg!(feature = "recording") {
        &record
    } else {
        &[]
    };
    let out = firmware_run("pil1", "1", "2", "", extra);
    assert_equals_in_process_f32(&out, "2", "agent 1 on firmware");
    if cfg!(feature = "recording") {
        let r = &summary(&out)["recording"];
        assert!(
            r["mcap_messages"].as_u64() > Some(201 * 6),
            "a message per agent per row: {r}"
        );
        assert_eq!(
            r["mcap_bytes"],
            std::fs::metadata(&mcap).unwrap().len(),
            "{r}"
        );
        assert_eq!(
            (&r["dropped"], &r["tap_allocations"]),
            (&0.into(), &0.into()),
            "{r}"
        );
    }
    let f = firmware_summary(&out, 0);
    assert_eq!(f["agent"], 1);
    assert_eq!(f["step_instructions"]["count"], 2_001);
    for clean in ["target_frame_errors", "host_frame_errors", "gaps"] {
        assert_eq!(f[clean], 0, "{clean}: {f}");
    }
    // The firmware's work takes a few µs of its 1 ms: an overrun for real would hit every tick.
    // The few there are come from the VM's pauses, during which QEMU's clock jumps.
    assert!(f["overruns"].as_u64() <= Some(20), "{f}");
    // A reply later than the retry time (a VM pause) makes the step go again: the firmware
    // counts it as a duplicate and does not apply it; nothing was corrupted, so every
    // retransmission arrived as one.
    assert_eq!(f["duplicates"], f["retransmissions"], "{f}");
    assert!(
        f["stale_replies"].as_u64() <= f["duplicates"].as_u64(),
        "{f}"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## Firmware in the loop"), "{report}");
}

/// The matrix's port of `board` in `float`.
fn port(board: Board, float: FloatType) -> Port {
    let port = Port::of(board, float);
    assert_eq!(port.float, float, "{board:?} has no {float:?} port");
    port
}

/// The self-test on `board` passes at its fixed rate, its literal run's bits are the host's in
/// `F` (`float`), and its figures are docs/PORTING.md's row (`bash scripts/ports.sh` writes it).
fn assert_self_test_on<F: onboard::Num>(board: Board, float: FloatType) {
    let port = port(board, float);
    let float = settings::flag_value(&float);
    let image = port_image(port, "rehearsal");
    let (out, exited_0) =
        ports::run_image(board, &image).unwrap_or_else(|e| panic!("{board:?}: {e}"));
    assert!(
        exited_0 && out.lines().any(|l| l == "PASS"),
        "{board:?}:\n{out}"
    );
    assert!(
        out.contains(&format!("agent 1 of the paper, {float},")),
        "{out}"
    );
    let bits = out.lines().find(|l| l.starts_with("bits ")).unwrap_or("");
    assert_eq!(
        bits,
        host_bits::<F>(),
        "{board:?}: target and host {float} runs differ"
    );
    // A loop that overran for real would overrun every tick; a few come from the VM's pauses,
    // during which QEMU's clock jumps (the firmware's PASS allows 1 %).
    for form in ["literal", "chain-rule"] {
        assert!(figure(&out, form, "overruns") <= 30, "{out}");
    }
    let worst = port_image(port, "worst");
    let (worst_out, worst_0) =
        ports::run_image(board, &worst).unwrap_or_else(|e| panic!("{board:?}: {e}"));
    let port = ports::Measured::of(port, (&out, exited_0), (&worst_out, worst_0), &image)
        .unwrap_or_else(|e| panic!("{e}"));
    // Every branch on costs at least what the paper's agent 1 (three links) costs at most.
    let paper_max = port.test.literal.max.max(port.test.chain_rule.max);
    let worst_at_3 = port.worst.per_links().nth(3).unwrap();
    assert!(worst_at_3 >= paper_max, "{worst_out}\n{out}");
    // No guard's refusal costs more than the step it refuses (to a count of the counter).
    assert!(
        port.worst.refused_max() <= port.worst.at_capacity() + port.test.resolution,
        "{worst_out}"
    );
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/PORTING.md"))
            .unwrap();
    if let Err(e) = port.check_documented(&doc) {
        panic!("{e}: re-measure with bash scripts/ports.sh");
    }
}

#[test]
fn the_cortex_m4f_self_test_matches_the_host_bit_for_bit_and_its_figures_are_documented() {
    assert_self_test_on::<f32>(Board::Mps2An386, FloatType::F32);
}

/// A 2 s lockstep paper run with agent 1 on `board`'s firmware in `float`, whose CSV must equal
/// the in-process run's in `float` byte for byte. `sim-host run` picks the image of the port
/// (the board in the run's float) itself; it is built here first.
fn assert_pil_on(board: Board, float: FloatType, name: &str) {
    port_image(port(board, float), "pil");
    let (board, float) = (settings::flag_value(&board), settings::flag_value(&float));
    let args = [
        "--float",
        &float,
        "--firmware",
        "1",
        "--firmware-board",
        &board,
    ];
    let out = run_for(name, "", "2", &args);
    let reference = run_for(
        &format!("{name}-ref"),
        "",
        "2",
        &["--float", &float, "--mode", "in-process"],
    );
    assert!(
        csv(&out) == csv(&reference),
        "{board}: timeseries.csv differs from the in-process {float} run's"
    );
    assert_eq!(
        firmware_summary(&out, 0)["step_instructions"]["count"],
        2_001
    );
    assert_eq!(summary(&out)["hil"]["firmware_board"], board.as_str());
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains(&format!("## Firmware in the loop (`{board}` under QEMU")),
        "{report}"
    );
}

#[test]
fn the_cortex_m7_computes_the_paper_run_in_f64_byte_for_byte() {
    // The Cortex-M7's double-precision FPU: the self-test in f64 gives the host's f64 bits, and
    // agent 1 of the paper on it gives the in-process f64 run's CSV, the project's headline run.
    assert_self_test_on::<f64>(Board::Mps2An500, FloatType::F64);
    assert_pil_on(Board::Mps2An500, FloatType::F64, "pil-m7");
}

#[test]
fn the_cortex_m3_in_software_float_gives_the_f32_run_bit_for_bit() {
    // No FPU: every float operation is a compiler-builtins call, IEEE 754 rounding to nearest as
    // the hardware's, so the bits are the Cortex-M4F's and the host's.
    assert_self_test_on::<f32>(Board::Mps2An385, FloatType::F32);
    assert_pil_on(Board::Mps2An385, FloatType::F32, "pil-m3");
}

#[test]
fn the_cortex_m0_with_16_kib_of_ram_gives_the_f32_run_bit_for_bit() {
    // The smallest core: Armv6-M, no FPU, no hardware divide, the floats in software, and the
    // controller, its receive queue and its stack in the micro:bit's 16 KiB.
    assert_self_test_on::<f32>(Board::Microbit, FloatType::F32);
    assert_pil_on(Board::Microbit, FloatType::F32, "pil-m0");
}

#[test]
fn the_risc_v_harts_give_the_f32_run_bit_for_bit() {
    // RV32IMAC (the floats in software) and RV32IMAFC (the F extension), the `virt` machine's
    // UART, CLINT timer and minstret: the same bits as the Cortex-Ms' and the host's.
    for board in [Board::VirtRv32imac, Board::VirtRv32imafc] {
        assert_self_test_on::<f32>(board, FloatType::F32);
    }
    assert_pil_on(Board::VirtRv32imac, FloatType::F32, "pil-rv32imac");
    assert_pil_on(Board::VirtRv32imafc, FloatType::F32, "pil-rv32imafc");
}

#[test]
fn the_armv8_m_cores_give_the_host_s_bits() {
    // The Cortex-M33 (Armv8-M Mainline) and the Cortex-M55 (Armv8.1-M): one target, two
    // scheduling models, the same IEEE arithmetic; the M55's FPU has double precision too, and
    // its f64 port runs the paper's agent 1 as the in-process f64 run does.
    assert_self_test_on::<f32>(Board::Mps2An505, FloatType::F32);
    assert_self_test_on::<f32>(Board::Mps3An547, FloatType::F32);
    assert_self_test_on::<f64>(Board::Mps3An547, FloatType::F64);
    assert_pil_on(Board::Mps2An505, FloatType::F32, "pil-m33");
    assert_pil_on(Board::Mps3An547, FloatType::F32, "pil-m55-f32");
    assert_pil_on(Board::Mps3An547, FloatType::F64, "pil-m55");
}

#[test]
fn the_paper_run_with_every_agent_as_firmware_equals_the_in_process_f32_run() {
    let out = firmware_run("pil6", "all", "2", "", &[]);
    assert_equals_in_process_f32(&out, "2", "six agents on firmware");
    let fw = summary(&out)["hil"]["firmware"].as_array().unwrap().clone();
    assert_eq!(fw.len(), 6);
}

#[test]
fn corrupted_and_repeated_frames_are_counted_and_never_applied() {
    let out = firmware_run("pilframes", "2", "1", "fwcorrupt:2@100,fwdup:2@300", &[]);
    // A corrupted step is sent again, a repeated one is not applied twice: the run is the same.
    assert_equals_in_process_f32(&out, "1", "a damaged frame changed the run");
    let f = firmware_summary(&out, 0);
    let n = |k: &str| f[k].as_u64().unwrap();
    assert_eq!(n("target_frame_errors"), 1, "{f}");
    // The corrupted step went again (not a duplicate: its first frame was refused); the repeated
    // one is a duplicate. A VM pause longer than the retry time adds a retransmission that
    // arrives as a duplicate too: the counts move together. A duplicate is answered again (a
    // stale reply, never applied) only if its step already ran: one that comes while the step
    // still waits for the firmware's timer (both frames in one burst, as under load) has no
    // reply yet and gets none, the step's own reply following; so at most one stale reply each.
    assert!(n("retransmissions") >= 1, "{f}");
    assert_eq!(n("duplicates"), n("retransmissions"), "{f}");
    assert!(n("stale_replies") <= n("duplicates"), "{f}");
}

/// The run's CSV rows as fields.
fn csv_rows(out: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    (
        header,
        lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect(),
    )
}

#[test]
fn a_killed_qemu_is_lost_braked_and_recorded_and_restart_boots_it_again() {
    let out = firmware_run("pilkill", "3", "0.6", "fwkill:3@200", &[]);
    let s = summary(&out);
    let lost = &s["hil"]["lost"];
    assert_eq!(lost.as_array().unwrap().len(), 1, "{lost}");
    assert_eq!(lost[0]["agent"], 3);
    assert_eq!(lost[0]["tick"], 200);
    assert_eq!(lost[0]["reason"]["kind"], "process-exited");
    // Braked from t = 0.2 s on: the LOST flag in every row from then (rows every 10 ms).
    let (header, rows) = csv_rows(&out);
    let fault = header.iter().position(|h| h == "fault3").unwrap();
    let lost_bit = shared::Faults::LOST.bits();
    for r in &rows {
        let (t, flag): (f64, u32) = (r[0].parse().unwrap(), r[fault].parse().unwrap());
        assert_eq!(flag & lost_bit != 0, t >= 0.2, "t = {t}: fault3 = {flag}");
    }

    let out = firmware_run(
        "pilrestart",
        "3",
        "1",
        "fwkill:3@200",
        &["--restart-faulted"],
    );
    let s = summary(&out);
    assert_eq!(s["hil"]["lost"][0]["restarted"], true, "{}", s["hil"]);
    let (header, rows) = csv_rows(&out);
    let fault = header.iter().position(|h| h == "fault3").unwrap();
    assert_eq!(
        rows.last().unwrap()[fault],
        "0",
        "the rebooted firmware controls again by the end"
    );
}

#[test]
fn a_silent_link_loses_the_agent() {
    let out = firmware_run("pilsilent", "4", "2", "fwsilent:4@200", &[]);
    let lost = &summary(&out)["hil"]["lost"];
    assert_eq!(lost[0]["agent"], 4, "{lost}");
    assert_eq!(lost[0]["tick"], 200, "{lost}");
}

#[test]
fn the_firmware_goes_safe_when_its_link_falls_silent() {
    // The firmware itself, driven from here: set up as agent 1 of the paper, stepped, then left.
    let scenario = scenario::Scenario::paper();
    let spec = &scenario.agents[0];
    let x0 = sim::bank::initial_tips(&scenario)[0];
    let socket = temp_dir("pilsafe").join("uart.sock");
    let mut fw =
        Firmware::boot(Board::Mps2An386, &image("pil"), socket, None).expect("the firmware boots");
    assert_eq!(
        fw.float(),
        sim::FloatType::F32,
        "the Cortex-M4F's firmware says f32"
    );
    fw.set_up(&scenario, spec, x0, sim::ControllerKind::Paper)
        .unwrap()
        .unwrap();
    let m = shared::Measurement {
        tick: 0,
        t: 0.0,
        q: spec.q0,
        q_dot: [0.0; 2],
        x: x0,
        agent: spec.id,
        reserved: Default::default(),
    };
    let samples: Vec<_> = spec
        .neighbours
        .iter()
        .map(|e| shared::NeighbourSample {
            sent_tick: 0,
            sent_t: 0.0,
            dxh: [0.0; 2],
            dxh_dot: [0.0; 2],
            from: e.from,
            reserved: Default::default(),
        })
        .collect();
    let out = fw.step(&m, &samples).unwrap().expect("a valid first tick");
    assert_ne!(out.command.tau, [0.0; 2]);
    // 100 ticks of 1 ms of the firmware's own clock; the wall clock allows for the VM.
    assert_eq!(
        fw.await_safe(Duration::from_secs(2)),
        Some(pil::SAFE_AFTER_TICKS),
        "the firmware did not report its safe state"
    );
}

#[test]
fn a_killed_host_leaves_the_firmware_to_go_safe_and_stops_its_agent() {
    let d = temp_dir("pilhostkill");
    let pil = image("pil");
    let mut host = Command::new(exe())
        .args([
            "run",
            "--float",
            "f32",
            "--firmware",
            "1",
            "--firmware-image",
        ])
        .arg(&pil)
        .args(["--duration", "600", "--no-figures", "--out"])
        .arg(d.join("out"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Let it tick for a while (QEMU boots in well under this).
    std::thread::sleep(Duration::from_secs(3));
    let mut stderr = host.stderr.take().unwrap();
    host.kill().unwrap();
    host.wait().unwrap();
    // The agents inherited the host's stderr: it closes when the last of them has exited.
    let mut text = String::new();
    stderr.read_to_string(&mut text).unwrap();
    assert!(
        text.contains(&format!(
            "agent 1: the firmware went to its safe state (zero torque) after {} silent ticks",
            pil::SAFE_AFTER_TICKS
        )),
        "{text}"
    );
}

#[test]
fn bad_firmware_flags_are_refused_naming_the_flag() {
    let out = temp_dir("pilflags").join("out");
    let out = out.to_str().unwrap();
    // A host executable, well under the image size limit (the test binaries are not).
    let host_elf = "/bin/true";
    for (args, says) in [
        (vec!["--firmware", "7"], "--firmware"),
        (vec!["--firmware", "1,1"], "listed twice"),
        (vec!["--firmware", "x"], "--firmware"),
        (vec!["--firmware", "0"], "--firmware"),
        (
            vec!["--firmware-image", "/nonexistent"],
            "only applies with --firmware",
        ),
        (
            vec!["--firmware", "1", "--mode", "in-process"],
            "--firmware",
        ),
        (vec!["--firmware", "1", "--attach"], "--attach"),
        (
            vec!["--firmware", "1", "--mode", "realtime"],
            "lockstep only",
        ),
        (
            vec!["--firmware", "1", "--firmware-image", "/nonexistent/pil"],
            "/nonexistent/pil",
        ),
        // Not an image for the board's architecture: QEMU would boot it into a lockup.
        (
            vec!["--firmware", "1", "--firmware-image", host_elf],
            "not a 32-bit little-endian ELF executable for mps2-an386",
        ),
        (
            vec!["--firmware", "1", "--firmware-image", "/dev/zero"],
            "a character device",
        ),
    ] {
        let mut all = vec!["run", "--out", out];
        all.extend(&args);
        let o = common::run(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    assert!(!Path::new(out).exists(), "nothing was written");
}

#[test]
fn the_firmware_builds_and_links_for_the_stm32f407_board() {
    // Its own target folder: the board's images share the QEMU images' names.
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map_or_else(|| firmware_dir().join("target"), PathBuf::from)
        .join("stm32f407");
    let images = build_firmware(&[
        "--no-default-features".as_ref(),
        "--features".as_ref(),
        "stm32f407".as_ref(),
        "--target-dir".as_ref(),
        target.as_os_str(),
    ]);
    for (name, elf) in images {
        let sections = Command::new("arm-none-eabi-readelf")
            .arg("-S")
            .arg(&elf)
            .output()
            .expect("arm-none-eabi-readelf is installed (bash scripts/setup.sh --tests)");
        let text = String::from_utf8_lossy(&sections.stdout);
        // Linked for the STM32F407's flash: the vector table at 0x0800_0000.
        assert!(
            text.lines()
                .any(|l| l.contains(".vector_table") && l.contains("08000000")),
            "{name}: not linked at the board's flash:\n{text}"
        );
    }
}

#[test]
fn a_board_behind_a_serial_port_runs_the_same_as_in_process() {
    // QEMU's UART on a pseudo-terminal stands in for a board's USB-serial adapter: the agent
    // process opens it as it would /dev/ttyUSB0.
    let mut qemu = pil_host::qemu(Board::Mps2An386, &image("pil"), &["-serial", "pty"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("qemu-system-arm is installed (bash scripts/setup.sh --tests)");
    let mut said = std::io::BufReader::new(qemu.stdout.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut said, &mut line).unwrap();
    let port = line
        .split_once("redirected to ")
        .and_then(|(_, rest)| rest.split_whitespace().next())
        .unwrap_or_else(|| panic!("QEMU named no pseudo-terminal: {line:?}"))
        .to_owned();
    let out = run_for(
        "pilserial",
        "",
        "1",
        &["--float", "f32", "--firmware-serial", &format!("1={port}")],
    );
    let _ = qemu.kill();
    let _ = qemu.wait();
    assert_equals_in_process_f32(&out, "1", "agent 1 behind a serial port");
    assert_eq!(firmware_summary(&out, 0)["agent"], 1);
}
