//! Until the pipeline lands, the binary must say it does nothing rather than pretend to run.

use std::process::Command;

#[test]
fn says_it_is_not_implemented_and_fails() {
    let out = Command::new(env!("CARGO_BIN_EXE_rewsac-model-trainer")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("not implemented yet"), "{stderr}");
    let help =
        Command::new(env!("CARGO_BIN_EXE_rewsac-model-trainer")).arg("--help").output().unwrap();
    assert!(String::from_utf8_lossy(&help.stdout).contains("NOT IMPLEMENTED YET"));
}
