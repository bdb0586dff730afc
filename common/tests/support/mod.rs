//! Shared helpers of the parity tests: run the Python Gymnasium reference, read its output.

use std::path::PathBuf;
use std::process::Command;

use serde::de::DeserializeOwned;

/// The venv interpreter deploy/setup.sh creates (path set by `.cargo/config.toml`).
fn python() -> PathBuf {
    let path =
        PathBuf::from(option_env!("REWSAC_PARITY_PYTHON").unwrap_or(".deps/venv/bin/python"));
    assert!(
        path.is_file(),
        "the Python reference venv is missing at {}: run deploy/setup.sh",
        path.display()
    );
    path
}

/// Runs `gym_reference.py MODE ARGS... OUT` and parses the JSON it writes.
pub fn reference<T: DeserializeOwned>(mode: &str, args: &[String], tag: &str) -> T {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/reference/gym_reference.py");
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("gym-{mode}-{tag}-{}.json", std::process::id()));
    let status = Command::new(python())
        .arg(script)
        .arg(mode)
        .args(args)
        .arg(&out)
        .status()
        .unwrap_or_else(|e| panic!("could not start the Python reference: {e}"));
    assert!(status.success(), "the Python reference failed ({status}) for {mode} {args:?}");
    let text = std::fs::read_to_string(&out)
        .unwrap_or_else(|e| panic!("no reference output at {}: {e}", out.display()));
    let _ = std::fs::remove_file(&out);
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("bad reference JSON: {e}"))
}

/// Decodes IEEE-754 bit patterns.
pub fn floats(bits: &[u64]) -> Vec<f64> {
    bits.iter().map(|b| f64::from_bits(*b)).collect()
}

/// Panics with the first differing index and both values unless the two agree bit for bit.
pub fn assert_bits_eq(what: &str, rust: &[f64], python: &[u64]) {
    assert_eq!(
        rust.len(),
        python.len(),
        "{what}: length {} in Rust, {} in Python",
        rust.len(),
        python.len()
    );
    if let Some(i) = (0..rust.len()).find(|&i| rust[i].to_bits() != python[i]) {
        panic!(
            "{what}: index {i} differs: Rust {:e} ({:#018x}), Python {:e} ({:#018x})",
            rust[i],
            rust[i].to_bits(),
            f64::from_bits(python[i]),
            python[i]
        );
    }
}
