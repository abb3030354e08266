//! Fingerprints the sources that determine a simulation's numbers (the engine `src/dem`, the
//! virtual experiments `src/lab`, and the locked dependency versions), so that a stored
//! simulation can be told apart from one a changed engine would compute
//! (`demcal::provenance::ENGINE_SOURCE`, used by the gap analysis' simulation cache), and the
//! same with the gap analysis added (`ANALYSIS_SOURCE`, which a resumed study's records carry).

use std::path::{Path, PathBuf};

const ENGINE_INPUTS: [&str; 3] = ["src/dem", "src/lab", "Cargo.lock"];
const ANALYSIS_INPUTS: [&str; 4] = ["src/dem", "src/lab", "src/gap", "Cargo.lock"];

fn files(p: &Path, out: &mut Vec<PathBuf>) {
    if p.is_dir() {
        if let Ok(entries) = std::fs::read_dir(p) {
            for e in entries.flatten() {
                files(&e.path(), out);
            }
        }
    } else if p.is_file() {
        out.push(p.to_path_buf());
    }
}

/// FNV-1a, 64 bit: a fingerprint, not a security hash; no build dependency needed.
fn fnv1a(h: &mut u64, bytes: &[u8]) {
    for b in bytes {
        *h ^= u64::from(*b);
        *h = h.wrapping_mul(0x0100_0000_01b3);
    }
}

fn fingerprint(inputs: &[&str]) -> u64 {
    let mut paths = Vec::new();
    for input in inputs {
        println!("cargo:rerun-if-changed={input}");
        files(Path::new(input), &mut paths);
    }
    paths.sort();
    let mut h = 0xcbf2_9ce4_8422_2325_u64;
    for p in &paths {
        fnv1a(&mut h, p.to_string_lossy().replace('\\', "/").as_bytes());
        fnv1a(&mut h, &[0]);
        fnv1a(&mut h, &std::fs::read(p).unwrap_or_default());
        fnv1a(&mut h, &[0]);
    }
    h
}

fn main() {
    let engine = fingerprint(&ENGINE_INPUTS);
    let analysis = fingerprint(&ANALYSIS_INPUTS);
    println!("cargo:rustc-env=DEMCAL_ENGINE_SOURCE={engine:016x}");
    println!("cargo:rustc-env=DEMCAL_ANALYSIS_SOURCE={analysis:016x}");
}
