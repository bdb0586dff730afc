//! Embeds the run-time search path of libmujoco (see `.cargo/config.toml`), so test and bench
//! binaries of this package find it with nothing exported, and the build's provenance
//! (`REWSAC_BUILD`: version, commit, whether its tracked sources differed from it) that every run
//! records in its `summary.json`, and the compiler's version (`REWSAC_RUSTC`) for `rewsac
//! report`'s Results section.
use std::path::Path;
use std::process::Command;

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
    println!("cargo::rustc-env=REWSAC_BUILD={}", provenance());
    println!("cargo::rustc-env=REWSAC_RUSTC={}", rustc_version());
}

/// `rustc --version` of the compiler building this package, for a report's provenance.
fn rustc_version() -> String {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    Command::new(rustc).arg("--version").output().ok().filter(|o| o.status.success()).map_or_else(
        || "rustc (unknown)".into(),
        |o| String::from_utf8_lossy(&o.stdout).trim().into(),
    )
}

/// `"<version> <commit>"`, with ` (modified)` when tracked source files differ from the
/// commit, or `"<version> (no git checkout)"`.
fn provenance() -> String {
    let version = std::env::var("CARGO_PKG_VERSION").unwrap_or_default();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    // A new commit moves .git/logs/HEAD; an edit anywhere in the workspace's sources makes the
    // `modified` flag stale unless the script reruns, so it watches them too (directories are
    // scanned recursively; `target/` is not among them).
    for watched in [".git/HEAD", ".git/logs/HEAD", ".git/index"] {
        println!("cargo::rerun-if-changed=../{watched}");
    }
    // What the build is made of: a change elsewhere (run data in deploy/results, the README)
    // leaves it the commit's.
    let mut sources: Vec<String> =
        ["Cargo.toml", "Cargo.lock", ".cargo/config.toml"].map(String::from).into();
    for member in ["common", "deploy", "actor", "learner", "model-trainer", "weight-meta", "tests"]
    {
        for part in ["src", "Cargo.toml", "build.rs", "benches", "tests", "examples"] {
            if root.join(member).join(part).exists() {
                sources.push(format!("{member}/{part}"));
            }
        }
    }
    for source in &sources {
        println!("cargo::rerun-if-changed=../{source}");
    }
    let git = |args: &[&str]| {
        Command::new("git")
            .arg("-C")
            .arg(&root)
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(commit) => {
            let status = ["status", "--porcelain", "--untracked-files=no", "--"];
            let args: Vec<&str> =
                status.into_iter().chain(sources.iter().map(String::as_str)).collect();
            let modified = git(&args).is_some_and(|s| !s.is_empty());
            format!("{version} {commit}{}", if modified { " (modified)" } else { "" })
        }
        None => format!("{version} (no git checkout)"),
    }
}
