//! The Dockerfile without a Docker daemon: a parse of its instructions (line continuations, known
//! instructions only), the multi-stage shape (a build stage whose binary the runtime stage copies),
//! a non-root user, the SQLite volume the database URL points into, and every path it copies from
//! the build context existing in this repository.

use std::path::Path;

const INSTRUCTIONS: [&str; 18] = [
    "FROM",
    "RUN",
    "CMD",
    "LABEL",
    "EXPOSE",
    "ENV",
    "ADD",
    "COPY",
    "ENTRYPOINT",
    "VOLUME",
    "USER",
    "WORKDIR",
    "ARG",
    "ONBUILD",
    "STOPSIGNAL",
    "HEALTHCHECK",
    "SHELL",
    "MAINTAINER",
];

fn instructions(text: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut current = String::new();
    for line in text.lines() {
        let t = line.trim();
        if current.is_empty() && (t.is_empty() || t.starts_with('#')) {
            continue;
        }
        if let Some(cont) = t.strip_suffix('\\') {
            current.push_str(cont);
            current.push(' ');
            continue;
        }
        current.push_str(t);
        let (op, args) = current
            .split_once(char::is_whitespace)
            .unwrap_or((current.as_str(), ""));
        out.push((op.to_string(), args.trim().to_string()));
        current.clear();
    }
    assert!(
        current.is_empty(),
        "the Dockerfile ends inside a line continuation"
    );
    out
}

/// The arguments of the first `op` instruction (panics naming `op` when there is none).
fn first(ins: &[(String, String)], op: &str) -> String {
    ins.iter()
        .find(|(o, _)| o == op)
        .map(|(_, a)| a.clone())
        .unwrap_or_else(|| panic!("no {op} instruction"))
}

#[test]
fn dockerfile_is_a_sound_multi_stage_non_root_build() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("Dockerfile")).expect("Dockerfile");
    let ins = instructions(&text);
    for (op, args) in &ins {
        assert!(
            INSTRUCTIONS.contains(&op.as_str()),
            "unknown instruction {op}"
        );
        assert!(!args.is_empty(), "{op} without arguments");
        if matches!(op.as_str(), "CMD" | "ENTRYPOINT" | "VOLUME") && args.starts_with('[') {
            let v: serde_json::Value = serde_json::from_str(args)
                .unwrap_or_else(|e| panic!("{op} {args}: not a JSON array: {e}"));
            assert!(
                v.as_array()
                    .is_some_and(|a| a.iter().all(|x| x.is_string())),
                "{op} {args}"
            );
        }
    }
    let froms: Vec<&String> = ins
        .iter()
        .filter(|(op, _)| op == "FROM")
        .map(|(_, a)| a)
        .collect();
    assert!(froms.len() >= 2, "not multi-stage: {froms:?}");
    assert!(
        froms[0].to_lowercase().contains(" as build"),
        "first stage is not named build: {}",
        froms[0]
    );
    let runtime_start = ins.iter().rposition(|(op, _)| op == "FROM").unwrap();
    let runtime = &ins[runtime_start..];
    // The runtime stage takes the release binary from the build stage.
    assert!(runtime.iter().any(|(op, a)| op == "COPY"
        && a.starts_with("--from=build")
        && a.contains("target/release/demcal")));
    // A non-root user, set before the entry point, and not root by name or id.
    let user = runtime
        .iter()
        .rev()
        .find(|(op, _)| op == "USER")
        .map(|(_, a)| a.clone())
        .expect("USER in the runtime stage");
    let name = user.split(':').next().unwrap();
    assert!(name != "root" && name != "0", "runs as root: {user}");
    // The database lives on the declared volume.
    let volume = first(runtime, "VOLUME");
    let volume: Vec<String> = serde_json::from_str(&volume).expect("VOLUME as JSON array");
    let env = runtime
        .iter()
        .filter(|(op, _)| op == "ENV")
        .map(|(_, a)| a.clone())
        .collect::<Vec<_>>()
        .join(" ");
    let db = env
        .split_whitespace()
        .find_map(|kv| kv.strip_prefix("DEMCAL_DB="))
        .expect("DEMCAL_DB set");
    assert!(
        volume.iter().any(|v| db.starts_with(v.as_str())),
        "DEMCAL_DB={db} is not on a volume {volume:?}"
    );
    assert!(
        env.contains("DEMCAL_BIND=0.0.0.0:"),
        "the container must listen on all interfaces"
    );
    let entry = first(runtime, "ENTRYPOINT");
    let cmd = first(runtime, "CMD");
    assert!(
        entry.contains("demcal") && cmd.contains("serve"),
        "does not start demcal serve: {entry} {cmd}"
    );
    // Every build-context path copied exists.
    for (op, args) in &ins {
        if op != "COPY" || args.starts_with("--from") {
            continue;
        }
        let parts: Vec<&str> = args
            .split_whitespace()
            .filter(|p| !p.starts_with("--"))
            .collect();
        for src in &parts[..parts.len() - 1] {
            assert!(root.join(src).exists(), "COPY {src}: not in the repository");
        }
    }
    // The flags and variables it relies on exist in the binary's CLI.
    let help = std::process::Command::new(env!("CARGO_BIN_EXE_demcal"))
        .args(["serve", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    for needle in [
        "--json-logs",
        "DEMCAL_BIND",
        "DEMCAL_DB",
        "DEMCAL_ALLOW_UNAUTHENTICATED_REMOTE",
    ] {
        assert!(
            help.contains(needle),
            "`demcal serve --help` does not mention {needle}"
        );
    }
}

/// `scripts/docker_smoke.sh` (the check that was run against a built image, docs/server.md, "Docker"; results docs/perf/docker.md) must
/// test the image this Dockerfile describes: the volume path, the uid, the port and the health
/// route it probes are the Dockerfile's.
#[test]
fn smoke_script_checks_what_the_dockerfile_declares() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("Dockerfile")).expect("Dockerfile");
    let ins = instructions(&text);
    let script =
        std::fs::read_to_string(root.join("scripts/docker_smoke.sh")).expect("docker_smoke.sh");
    let volume = first(&ins, "VOLUME");
    let volume: Vec<String> = serde_json::from_str(&volume).expect("VOLUME as JSON array");
    assert!(
        script.contains(&format!("\"$VOLUME:{}\"", volume[0])),
        "the smoke script does not mount the volume at {}",
        volume[0]
    );
    let uid = text
        .split("--uid ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .expect("useradd --uid N");
    assert!(uid.parse::<u32>().is_ok_and(|u| u != 0), "uid {uid}");
    assert!(
        script.contains(&format!("uid={uid}(demcal) gid={uid}(demcal)")),
        "the smoke script does not check uid {uid}"
    );
    let port = text
        .split("DEMCAL_BIND=0.0.0.0:")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .expect("DEMCAL_BIND port");
    assert!(
        script.contains(&format!("${{PORT}}:{port}\"")),
        "the smoke script does not publish container port {port}"
    );
    let health = first(&ins, "HEALTHCHECK");
    let url = format!("http://127.0.0.1:{port}/health");
    assert!(
        health.contains(&url),
        "HEALTHCHECK does not probe {url}: {health}"
    );
    assert!(
        script.contains(&url),
        "the smoke script does not run the HEALTHCHECK command"
    );
    let expose = first(&ins, "EXPOSE");
    assert_eq!(expose, port, "EXPOSE and DEMCAL_BIND disagree");
}
