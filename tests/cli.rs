//! The command line: `plan`, `fly`, `openapi`, and clean failures on bad input.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn quadflight(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_quadflight"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("binary runs");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(stdin.as_bytes())
        .expect("write stdin");
    child.wait_with_output().expect("exits")
}

#[test]
fn plan_reads_plain_rows_from_stdin() {
    let out = quadflight(
        &["plan", "-"],
        "# a path\n0 0 0\n1 0 0\n2 0 0\n2 1 0 1.57\n",
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(
        plan["kept_indices"],
        serde_json::json!([0, 2, 3]),
        "the middle sample is redundant"
    );
    assert_eq!(plan["removed"][0]["reason"], "redundant");
    assert_eq!(plan["waypoints"][2][3], 1.57);
    assert!(
        plan["coefficient_convention"]
            .as_str()
            .expect("text")
            .contains("tau^j")
    );
}

#[test]
fn fly_prints_a_report_and_writes_telemetry() {
    let dir = tempfile::tempdir().expect("temp dir");
    let csv = dir.path().join("run.csv");
    let json = dir.path().join("run.json");
    let doc = r#"{"waypoints": [[0,0,1],[1,0,1],[1,1,1.5]], "sim": {"settle_time_s": 1}}"#;
    let out = quadflight(
        &["fly", "-", "--telemetry", csv.to_str().expect("utf-8")],
        doc,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(report["outcome"], "completed");
    let text = std::fs::read_to_string(&csv).expect("csv written");
    assert_eq!(
        text.lines().count() as u64,
        report["frames"].as_u64().expect("frames") + 1
    );
    let out = quadflight(
        &["fly", "-", "--telemetry", json.to_str().expect("utf-8")],
        doc,
    );
    assert!(out.status.success());
    let frames: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json written"))
            .expect("frames");
    assert_eq!(
        frames.len() as u64,
        report["frames"].as_u64().expect("frames")
    );
    let mcap_path = dir.path().join("run.mcap");
    let out = quadflight(
        &[
            "fly",
            "-",
            "--telemetry",
            mcap_path.to_str().expect("utf-8"),
        ],
        doc,
    );
    assert!(out.status.success());
    let bytes = std::fs::read(&mcap_path).expect("mcap written");
    let mut poses = 0;
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a message");
        if m.channel.topic == "/flights/local/pose" {
            poses += 1;
        }
    }
    assert_eq!(poses as u64, report["frames"].as_u64().expect("frames"));
    let again = dir.path().join("again.mcap");
    let out = quadflight(
        &["fly", "-", "--telemetry", again.to_str().expect("utf-8")],
        doc,
    );
    assert!(out.status.success());
    assert_eq!(
        std::fs::read(&again).expect("mcap written"),
        bytes,
        "the same flight gives the same file"
    );
    let out = quadflight(&["fly", "-", "--format", "table"], doc);
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.contains("distance flown [m]") && table.contains("completed"),
        "{table}"
    );
}

#[test]
fn bad_input_exits_2_naming_the_field() {
    let cases = [
        ("0 0 0\n", "waypoints"),
        ("0 0 0\n0 0 0\n", "waypoints"),
        ("0 0 0\nnan 1 1\n", "waypoints[1][0]"),
        ("0 0 0\n1 x 0\n", "waypoints[1]"),
        (
            r#"{"waypoints": [[0,0,0],[1,0,0]], "planner": {"degree": 4}}"#,
            "planner.degree",
        ),
        (
            r#"{"waypoints": [[0,0,0],[1,0,0]], "planner": {"k_t": -1}}"#,
            "planner.k_t",
        ),
        (r#"{"waypoints": [[0,0,0],[1,0,0]], "speed": 3}"#, "speed"),
        (r#"{"waypoints": [[0,0,0],[1,0,0]"#, ""),
    ];
    for (input, field) in cases {
        for cmd in ["plan", "fly"] {
            let out = quadflight(&[cmd, "-"], input);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{cmd} {input:?}: {err}");
            assert!(err.starts_with("error: "), "{err}");
            assert!(err.contains(field), "{input:?} should name {field}: {err}");
            assert!(!err.contains("panicked"), "{err}");
            assert!(out.stdout.is_empty());
        }
    }
    let out = quadflight(&["fly", "/nonexistent/path.json"], "");
    assert_eq!(out.status.code(), Some(1));
    let out = quadflight(&["fly", "-", "--telemetry", "x.txt"], "0 0 0\n1 0 0\n");
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn openapi_subcommand_prints_the_committed_spec() {
    let out = quadflight(&["openapi"], "");
    assert!(out.status.success());
    let committed =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.json"))
            .expect("committed spec");
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim_end(),
        committed.trim_end()
    );
}

/// A reader that closes the pipe early (`quadflight openapi | head -c 10`) ends the
/// command quietly: no panic, no backtrace, success.
#[test]
fn a_closed_pipe_ends_the_command_quietly() {
    for args in [&["openapi"][..], &["plan", "-"][..]] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_quadflight"))
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("binary runs");
        let mut stdin = child.stdin.take().expect("stdin");
        stdin
            .write_all(b"0 0 0\n1 0 0\n1 1 0\n1 1 1\n")
            .expect("write stdin");
        drop(stdin);
        // read ten bytes, then close the reading end, as `head -c 10` does
        let mut stdout = child.stdout.take().expect("stdout");
        let mut first = [0u8; 10];
        std::io::Read::read_exact(&mut stdout, &mut first).expect("ten bytes");
        drop(stdout);
        let out = child.wait_with_output().expect("exits");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert_eq!(out.status.code(), Some(0), "{args:?}: {stderr}");
    }
}

/// A key given twice is rejected naming it, as the HTTP API does.
#[test]
fn a_key_given_twice_is_rejected_naming_it() {
    let out = quadflight(
        &["plan", "-"],
        r#"{"waypoints": [[0,0,0],[1,0,0]], "planner": {"degree": 5, "degree": 7}}"#,
    );
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("planner.degree"), "{stderr}");
    assert!(stderr.contains("more than once"), "{stderr}");
}

/// A vehicle that stops flying the trajectory is not `completed`: the issue's aggressive
/// path (k_t = 5) turns the vehicle over and the flight ends `lost_control` at that
/// instant, and the crazyflie-x preset on the report's gains falls behind; a gentle
/// flight is `completed` and `tracked`.
#[test]
fn a_vehicle_that_lost_control_is_not_completed() {
    let report = |doc: &str| -> serde_json::Value {
        let out = quadflight(&["fly", "-"], doc);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("report JSON")
    };
    let wild = report(
        r#"{"waypoints":[[0,0,1],[2,0,1],[2,2,1],[2,2,3],[0,2,3],[0,0,3]],"planner":{"k_t":5}}"#,
    );
    assert_eq!(wild["outcome"], "lost_control", "{wild}");
    assert!(
        matches!(wild["reason"].as_str(), Some("flipped" | "tracking")),
        "{wild}"
    );
    assert_eq!(wild["tracked"], false);
    // it ended where control was lost, not after a 15-m fall
    assert!(
        wild["position_max_error_m"].as_f64().expect("error") < 3.0,
        "{wild}"
    );
    let x = report(
        r#"{"waypoints":[[0,0,1],[2,0,1],[2,2,1],[2,2,3],[0,2,3],[0,0,3]],"vehicle":{"preset":"crazyflie-x"}}"#,
    );
    assert_ne!(x["outcome"], "completed", "{x}");
    assert_eq!(x["tracked"], false);
    let calm = report(r#"{"waypoints":[[0,0,1],[1,0,1],[1,1,1]]}"#);
    assert_eq!(calm["outcome"], "completed", "{calm}");
    assert_eq!(calm["tracked"], true, "{calm}");
    assert!(calm.get("reason").is_none());
    // a tolerance tighter than the flight's miss makes it completed but not tracked
    let strict =
        report(r#"{"waypoints":[[0,0,1],[1,0,1],[1,1,1]],"sim":{"waypoint_tolerance_m":1e-6}}"#);
    assert_eq!(strict["outcome"], "completed");
    assert_eq!(strict["tracked"], false);
}

/// A replica that flies nothing only makes sense beside others on a shared queue: on
/// SQLite, `serve` refuses it at start, naming the setting.
#[test]
fn serve_refuses_zero_workers_without_a_shared_queue() {
    let out = Command::new(env!("CARGO_BIN_EXE_quadflight"))
        .args([
            "serve",
            "--workers",
            "0",
            "--database-url",
            "sqlite::memory:",
            "--addr",
            "127.0.0.1:0",
        ])
        .env_remove("QUADFLIGHT_DATABASE_URL")
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("QUADFLIGHT_WORKERS=0"), "{text}");
    assert!(text.contains("postgres://"), "{text}");
}
