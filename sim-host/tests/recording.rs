//! `--mcap` and `--foxglove`, checked from outside: the MCAP file read back by Python's `mcap`
//! package and the live server by a WebSocket client written apart from it
//! (`tests/clients/*.py`, in the virtual environment `bash scripts/setup.sh --tests` makes).
//! Without that environment each test says so and passes, except under `CI=true`.

mod common;

use common::{exe, output_within, run, run_ok, summary, temp_dir};
use serde_json::Value;
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// The tests' Python, from `.venv` (`bash scripts/setup.sh --tests`); `None`, said, when absent.
fn python() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    if p.exists() {
        return Some(p);
    }
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "CI=true but {} is missing: run `bash scripts/setup.sh --tests`",
        p.display()
    );
    eprintln!(
        "skipped: {} is missing (bash scripts/setup.sh --tests)",
        p.display()
    );
    None
}

fn client(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/clients")
        .join(name)
}

/// Runs `python script args`, its JSON output.
fn python_json(python: &Path, script: &str, args: &[&str]) -> Value {
    let o = Command::new(python)
        .arg(client(script))
        .args(args)
        .output()
        .expect("python runs");
    assert!(
        o.status.success(),
        "{script} {args:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("the client prints JSON")
}

/// The CSV's rows, by column name, the cells as text.
fn csv(dir: &Path) -> (HashMap<String, usize>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .enumerate()
        .map(|(i, h)| (h.to_string(), i))
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

/// A value the reader printed (a float as its shortest decimal) as an f64.
fn float(v: &Value) -> f64 {
    match v {
        Value::String(s) => s.parse().unwrap_or_else(|_| panic!("not a float: {s}")),
        Value::Number(n) => n.as_f64().unwrap(),
        other => panic!("not a float: {other}"),
    }
}

/// The agent's message `m` holds, bit for bit, what the CSV's `row` records of agent `i`.
fn assert_agent_equals_row(m: &Value, i: usize, header: &HashMap<String, usize>, row: &[String]) {
    let cell = |name: String| -> f64 {
        row[*header
            .get(&name)
            .unwrap_or_else(|| panic!("no column {name}"))]
        .parse()
        .unwrap()
    };
    for (field, column) in [
        ("x", "x"),
        ("dx", "dx"),
        ("obs", "obs"),
        ("theta_k", "thk"),
        ("tau", "tau"),
    ] {
        for c in 0..2 {
            let got = float(&m[field][c]);
            let want = cell(format!("{column}{i}_{}", c + 1));
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "agent {i} {field}[{c}] at t = {}: MCAP {got}, CSV {want}",
                m["t"]
            );
        }
    }
    let thd = m["theta_d"].as_array().unwrap();
    assert!(!thd.is_empty());
    for (p, v) in thd.iter().enumerate() {
        assert_eq!(
            float(v).to_bits(),
            cell(format!("thd{i}_{}", p + 1)).to_bits(),
            "agent {i} θ̂d"
        );
    }
    assert_eq!(
        m["faults"].as_u64().unwrap(),
        cell(format!("fault{i}")) as u64
    );
}

/// The CSV's rows by their time cell (the text: both sides print the shortest decimal).
fn rows_by_time(rows: &[Vec<String>]) -> HashMap<u64, &Vec<String>> {
    rows.iter()
        .map(|r| (r[0].parse::<f64>().unwrap().to_bits(), r))
        .collect()
}

/// Every message of `/agent/I` and `/run` equals the CSV's row of its time, and every row has
/// its messages.
fn assert_file_equals_csv(read: &Value, out: &Path, agents: usize) {
    let (header, rows) = csv(out);
    let by_time = rows_by_time(&rows);
    for i in 1..=agents {
        let ms = read["messages"][format!("/agent/{i}")].as_array().unwrap();
        assert_eq!(ms.len(), rows.len(), "agent {i}: a message per CSV row");
        for m in ms {
            let row = by_time[&float(&m["t"]).to_bits()];
            assert_agent_equals_row(m, i, &header, row);
        }
    }
    let run = read["messages"]["/run"].as_array().unwrap();
    assert_eq!(run.len(), rows.len());
    for m in run {
        let row = by_time[&float(&m["t"]).to_bits()];
        for c in 0..2 {
            let want: f64 = row[header[&format!("xd{}", c + 1)]].parse().unwrap();
            assert_eq!(
                float(&m["xd"][c]).to_bits(),
                want.to_bits(),
                "x_d at {}",
                m["t"]
            );
        }
        assert_eq!(
            m["log_time"].as_u64().unwrap(),
            (float(&m["t"]) * 1e9).round() as u64,
            "log time is simulated time"
        );
    }
}

fn channel<'a>(read: &'a Value, topic: &str) -> &'a Value {
    read["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == topic)
        .unwrap_or_else(|| panic!("no channel {topic}: {}", read["channels"]))
}

/// A run in `mode` of `duration` s with `--mcap`, asserting success; its folder, its file and
/// what the independent reader read of the file.
fn recorded(py: &Path, mode: &str, duration: &str) -> (PathBuf, PathBuf, Value) {
    let d = temp_dir(&format!("mcap-{mode}"));
    let (out, file) = (d.join("out"), d.join("run.mcap"));
    run_ok(&[
        "run",
        "--mode",
        mode,
        "--duration",
        duration,
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
        "--mcap",
        file.to_str().unwrap(),
    ]);
    let read = python_json(py, "mcap_read.py", &[file.to_str().unwrap()]);
    (out, file, read)
}

#[test]
fn the_mcap_file_holds_every_csv_row_as_an_independent_reader_sees_it() {
    let Some(py) = python() else { return };
    let (out, file, read) = recorded(&py, "in-process", "2");
    assert_eq!(read["compression"], serde_json::json!(["zstd"]));
    // The paper's six agents and fourteen edges, each with a channel; Foxglove's schemas for
    // the scene and the log.
    let topics: Vec<&str> = read["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["topic"].as_str().unwrap())
        .collect();
    assert_eq!(
        topics.iter().filter(|t| t.starts_with("/agent/")).count(),
        6
    );
    assert_eq!(
        topics.iter().filter(|t| t.starts_with("/edge/")).count(),
        14
    );
    assert!(
        !topics.contains(&"/hil"),
        "no HIL channel in process: {topics:?}"
    );
    for (topic, schema) in [
        ("/arms/transforms", "foxglove.FrameTransforms"),
        ("/arms/scene", "foxglove.SceneUpdate"),
        ("/log", "foxglove.Log"),
        ("/agent/3", "sim.Agent"),
        ("/edge/2_to_1", "sim.Edge"),
    ] {
        let c = channel(&read, topic);
        assert_eq!(c["schema"], schema, "{topic}");
        assert_eq!(c["schema_encoding"], "jsonschema");
        assert_eq!(c["message_encoding"], "json");
    }
    let (_, rows) = csv(&out);
    assert_eq!(rows.len(), 201, "2 s at one row per 10 ms, and t = 0");
    assert_eq!(channel(&read, "/edge/6_to_5")["count"], rows.len());
    // The scene at 50 Hz of simulated time: every other 10 ms row.
    assert_eq!(channel(&read, "/arms/scene")["count"], 101);
    assert_eq!(channel(&read, "/arms/transforms")["count"], 101);
    // Each edge's channel carries that edge: its topic names sender and receiver.
    for topic in topics.iter().filter(|t| t.starts_with("/edge/")) {
        let m = &read["firsts"][*topic];
        let (from, to) = topic["/edge/".len()..].split_once("_to_").unwrap();
        assert_eq!(
            (m["from"].to_string(), m["to"].to_string()),
            (from.into(), to.into()),
            "{topic}"
        );
        assert_eq!(
            m["sent"].as_u64(),
            Some(1),
            "{topic}: the first row's sample: {m}"
        );
    }
    let scene = &read["firsts"]["/arms/scene"]["entities"];
    assert_eq!(
        scene.as_array().unwrap().len(),
        7,
        "six arms and the desired path"
    );
    let tf = read["firsts"]["/arms/transforms"]["transforms"]
        .as_array()
        .unwrap();
    assert_eq!(tf.len(), 24, "four frames per arm");
    assert_file_equals_csv(&read, &out, 6);
    // One file describes the run: its settings and the scenario it ran.
    assert_eq!(read["metadata"]["run"]["scenario"], "paper");
    assert_eq!(read["metadata"]["run"]["mode"], "in-process");
    assert_eq!(read["attachments"]["scenario.toml"], "application/toml");
    assert_eq!(read["attachments"]["summary.json"], "application/json");
    let s = summary(&out);
    let r = &s["recording"];
    assert_eq!(r["dropped"], 0, "{r}");
    assert_eq!(r["tap_allocations"], 0, "{r}");
    assert_eq!(r["mcap_bytes"], std::fs::metadata(&file).unwrap().len());
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains(file.to_str().unwrap()),
        "report.md names the file"
    );
}

#[test]
fn a_lockstep_run_records_its_hil_figures_and_its_loops_allocate_nothing() {
    let Some(py) = python() else { return };
    let (out, _, read) = recorded(&py, "lockstep", "1");
    assert_file_equals_csv(&read, &out, 6);
    let hil = read["messages"]["/hil"].as_array().unwrap();
    let (_, rows) = csv(&out);
    assert_eq!(hil.len(), rows.len());
    // Lockstep waits for every answer: each row's tick has its round trip.
    assert!(
        hil.iter().skip(1).all(|m| float(&m["round_trip_us"]) > 0.0),
        "{}",
        hil[1]
    );
    let s = summary(&out);
    assert_eq!(s["hil"]["host_allocations"], 0, "{}", s["hil"]);
    assert_eq!(s["recording"]["tap_allocations"], 0);
    assert_eq!(s["recording"]["dropped"], 0);
}

/// A realtime run with `--foxglove 127.0.0.1:0` of `duration` s into `out`, started; the server's
/// address, read from what it prints.
fn serving(out: &Path, duration: &str, extra: &[&str]) -> (std::process::Child, String) {
    let mut child = Command::new(exe())
        .args([
            "run",
            "--mode",
            "realtime",
            "--duration",
            duration,
            "--no-figures",
            "--out",
            out.to_str().unwrap(),
            "--foxglove",
            "127.0.0.1:0",
        ])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sim-host runs");
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    // Keeps reading (and forwarding) the run's stderr, so it never blocks on a full pipe.
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            eprintln!("sim-host: {line}");
            if let Some(at) = line.find("ws://") {
                let addr: String = line[at..].split_whitespace().next().unwrap().into();
                let _ = tx.send(addr);
            }
        }
    });
    let addr = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the run says where it serves");
    (child, addr)
}

#[test]
fn a_viewer_subscribed_to_two_channels_receives_the_runs_values() {
    let Some(py) = python() else { return };
    let d = temp_dir("foxglove-live");
    let out = d.join("out");
    let (child, url) = serving(&out, "4", &[]);
    let got = python_json(&py, "foxglove_client.py", &[&url, "2", "/agent/2", "/run"]);
    let o = output_within(child, "the realtime run", Duration::from_secs(120));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(got["info"]["op"], "serverInfo");
    let advertised = got["channels"].as_array().unwrap();
    assert!(
        advertised.iter().any(|c| c["topic"] == "/hil"),
        "HIL channel advertised"
    );
    assert!(advertised
        .iter()
        .all(|c| c["encoding"] == "json" && c["schemaEncoding"] == "jsonschema"));
    let (header, rows) = csv(&out);
    let by_time = rows_by_time(&rows);
    let agent = got["messages"]["/agent/2"].as_array().unwrap();
    let run = got["messages"]["/run"].as_array().unwrap();
    // 2 s of viewing at 50 messages a second per channel, less the connection's start.
    assert!(
        agent.len() >= 20 && run.len() >= 20,
        "{} {}",
        agent.len(),
        run.len()
    );
    for m in agent {
        let m = &m["data"];
        let row = by_time
            .get(&float(&m["t"]).to_bits())
            .unwrap_or_else(|| panic!("a viewer's message at t = {} is a CSV row", m["t"]));
        for (field, column) in [("x", "x"), ("obs", "obs"), ("tau", "tau")] {
            for c in 0..2 {
                let want: f64 = row[header[&format!("{column}2_{}", c + 1)]]
                    .parse()
                    .unwrap();
                let got = float(&m[field][c]);
                assert_eq!(
                    got.to_bits(),
                    want.to_bits(),
                    "agent 2 {field} at t = {}",
                    m["t"]
                );
            }
        }
    }
    // The live view is throttled: at least 20 ms of simulated time between a channel's messages.
    let times: Vec<f64> = run.iter().map(|m| float(&m["data"]["t"])).collect();
    assert!(times.windows(2).all(|w| w[1] - w[0] >= 0.0199), "{times:?}");
    let s = summary(&out);
    assert_eq!(s["hil"]["host_allocations"], 0, "{}", s["hil"]);
    assert_eq!(s["recording"]["tap_allocations"], 0);
    assert!(s["recording"]["viewers"].as_u64().unwrap() >= 1);
}

#[test]
fn a_viewer_that_never_reads_cannot_stall_the_run() {
    let Some(py) = python() else { return };
    let d = temp_dir("foxglove-stalled");
    let (out, file) = (d.join("out"), d.join("run.mcap"));
    let (child, url) = serving(&out, "4", &["--mcap", file.to_str().unwrap()]);
    // A connection that never says a word (no handshake), held open past the run.
    let silent = std::net::TcpStream::connect(url.trim_start_matches("ws://")).unwrap();
    // Subscribes to every channel, then reads nothing until it is killed after the run: an
    // encoder or a loop that waited for it would never end.
    let stalled = Command::new(&py)
        .arg(client("foxglove_client.py"))
        .args(["--stall", &url, "300"])
        .stdout(Stdio::null())
        .spawn()
        .expect("python runs");
    let o = output_within(
        child,
        "the realtime run with a stalled viewer",
        Duration::from_secs(120),
    );
    drop(silent);
    let mut stalled = stalled;
    let _ = stalled.kill();
    let _ = stalled.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    let s = summary(&out);
    assert_eq!(s["complete"], true);
    assert_eq!(s["ticks"], 4001, "every tick ran");
    assert!(
        s["hil"]["lost"].as_array().unwrap().is_empty(),
        "{}",
        s["hil"]["lost"]
    );
    let r = &s["recording"];
    assert!(r["viewers"].as_u64().unwrap() >= 1, "{r}");
    assert!(
        r["viewer_dropped"].as_u64().unwrap() > 0,
        "the stalled viewer's messages were dropped: {r}"
    );
    // The file was not held up by the viewer: nothing the loop queued was dropped, and it holds
    // every row (read below).
    assert_eq!(r["dropped"], 0, "{r}");
    assert_eq!(s["hil"]["host_allocations"], 0);
    let (_, rows) = csv(&out);
    let read = python_json(&py, "mcap_read.py", &[file.to_str().unwrap()]);
    assert_eq!(
        read["messages"]["/agent/1"].as_array().unwrap().len(),
        rows.len()
    );
}

/// A short run into `out` with the flags `extra`, which must be refused as bad input (exit 2)
/// before anything runs; its message.
fn refused(out: &Path, mode: &str, extra: &[&str]) -> String {
    let mut args = vec![
        "run",
        "--mode",
        mode,
        "--duration",
        "0.1",
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = run(&args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
    assert!(
        !out.join("timeseries.csv").exists(),
        "{extra:?}: nothing ran"
    );
    err
}

#[test]
fn an_unwritable_file_or_a_port_in_use_is_refused_before_the_run() {
    let d = temp_dir("recording-refused");
    let out = d.join("out");
    let missing = d.join("no-such-folder/run.mcap");
    let err = refused(&out, "in-process", &["--mcap", missing.to_str().unwrap()]);
    // The folder that is missing is named.
    assert!(
        err.contains("--mcap") && err.contains(d.join("no-such-folder").to_str().unwrap()),
        "{err}"
    );
    // A file already there is another recording: replaced only with --force.
    let earlier = d.join("earlier.mcap");
    std::fs::write(&earlier, b"an earlier recording").unwrap();
    let err = refused(&out, "in-process", &["--mcap", earlier.to_str().unwrap()]);
    assert!(err.contains("--mcap") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(&earlier).unwrap(), b"an earlier recording");
    // A folder is not a file.
    let err = refused(&out, "in-process", &["--mcap", d.to_str().unwrap()]);
    assert!(err.contains("--mcap") && err.contains("folder"), "{err}");

    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let err = refused(&out, "lockstep", &["--foxglove", &addr]);
    assert!(err.contains("--foxglove") && err.contains(&addr), "{err}");
    assert!(
        err.to_lowercase().contains("in use"),
        "the cause is shown: {err}"
    );
    // In process the run outpaces any viewer: the live view is for the HIL modes.
    let err = refused(&out, "in-process", &["--foxglove"]);
    assert!(
        err.contains("--foxglove") && err.contains("lockstep or realtime"),
        "{err}"
    );
}

/// A recording that runs out of room mid-run (a 256 KiB tmpfs in a mount namespace of its own;
/// root only, skipped without, saying so, except under `CI=true`): the run goes on to its end,
/// every other output is written, and it exits 1 naming the file.
#[test]
fn a_recording_that_runs_out_of_room_loses_nothing_else() {
    if !common::root_or_skip() {
        return;
    }
    let d = temp_dir("mcap-full");
    let (out, small) = (d.join("out"), d.join("small"));
    std::fs::create_dir_all(&small).unwrap();
    let file = small.join("run.mcap");
    let script = format!(
        "mount -t tmpfs -o size=256k tmpfs {} && exec {} run --mode in-process --duration 5 \
         --no-figures --out {} --mcap {}",
        small.display(),
        exe(),
        out.display(),
        file.display()
    );
    let o = common::unshared(&script);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the recording") && err.contains(file.to_str().unwrap()),
        "{err}"
    );
    let s = summary(&out);
    assert_eq!(s["complete"], true, "the run itself went to its end");
    let (_, rows) = csv(&out);
    assert_eq!(rows.len(), 501, "every row of the CSV");
    assert!(
        s["recording"].is_null() || s["recording"]["mcap_bytes"].is_null(),
        "{}",
        s["recording"]
    );
}
