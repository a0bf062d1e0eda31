//! The README's curl examples, run as written against a live server on port 0.

mod common;

use common::*;

fn curl_block() -> String {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md"))
        .expect("README.md");
    let start = readme
        .find("<!-- curl-examples:begin -->")
        .expect("begin marker");
    let end = readme
        .find("<!-- curl-examples:end -->")
        .expect("end marker");
    let block = &readme[start..end];
    let open = block.find("```sh\n").expect("sh fence") + 6;
    let close = block[open..].find("```").expect("closing fence") + open;
    block[open..close].to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readme_curl_examples_work() {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("runs.db"))).await;
    let script = curl_block().replace("http://127.0.0.1:8080", &s.base);
    assert!(script.contains("curl"), "the block has curl commands");
    let out = tokio::process::Command::new("bash")
        .args(["-euo", "pipefail", "-c", &script])
        .output()
        .await
        .expect("bash runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "README examples failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("\"segment_times\""), "plan printed");
    assert!(
        stdout.contains("\"outcome\":\"completed\""),
        "report printed"
    );
    assert!(stdout.contains("t,x,y,z,"), "CSV header printed");
    assert!(stdout.contains("\"status\":\"ready\""), "readiness printed");
    s.server.shutdown().await;
}

/// Every error code the service answers with is listed in docs/ERRORS.md, and every code
/// listed there is one the code can answer with.
#[test]
fn the_error_codes_listed_are_the_ones_answered() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let doc = std::fs::read_to_string(root.join("docs/ERRORS.md")).expect("docs/ERRORS.md");
    // the table's code column: `| status | `code`, `code` | when |`
    let mut listed = std::collections::BTreeSet::new();
    for line in doc.lines().filter(|l| l.starts_with("| ")) {
        let cells: Vec<&str> = line.split('|').collect();
        if cells.len() > 3 {
            for part in cells[2].split(',') {
                let code = part.trim().trim_matches('`');
                if !code.is_empty() && code.chars().all(|c| c.is_ascii_lowercase() || c == '_') {
                    listed.insert(code.to_string());
                }
            }
        }
    }
    assert!(listed.len() > 15, "{listed:?}");
    let mut sources = String::new();
    let mut dirs = vec![root.join("src")];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).expect("src dir").flatten() {
            let p = e.path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                sources.push_str(&std::fs::read_to_string(&p).expect("source"));
            }
        }
    }
    for code in &listed {
        assert!(
            sources.contains(&format!("\"{code}\"")),
            "docs/ERRORS.md lists {code}, which no code answers"
        );
    }
    // the codes given to the error constructors, the first string after the status
    let mut answered = std::collections::BTreeSet::new();
    for ctor in [
        "ApiError::new(",
        "ApiError::bad_request(",
        "ApiError::unavailable(",
    ] {
        for (i, _) in sources.match_indices(ctor) {
            let mut rest = &sources[i + ctor.len()..];
            if ctor == "ApiError::new(" {
                let Some(comma) = rest.find(',') else {
                    continue;
                };
                rest = &rest[comma + 1..];
            }
            let rest = rest.trim_start();
            if let Some(lit) = rest.strip_prefix('"') {
                let code: String = lit.chars().take_while(|c| *c != '"').collect();
                answered.insert(code);
            }
        }
    }
    assert!(answered.len() > 8, "{answered:?}");
    for code in &answered {
        assert!(
            listed.contains(code),
            "{code} is answered but not listed in docs/ERRORS.md"
        );
    }
}
