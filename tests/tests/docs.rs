//! The user's documents hold together: every relative link and every repository path named in
//! README.md, docs/ and deploy/results/README.md exists, and nothing points outside the
//! repository; the results kept in git stay small.

use std::path::{Path, PathBuf};

/// The repository's root.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The documents checked, relative to the root.
fn documents() -> Vec<PathBuf> {
    let mut docs = vec![PathBuf::from("README.md"), PathBuf::from("deploy/results/README.md")];
    let mut pages: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .expect("docs/ exists")
        .flatten()
        .map(|e| PathBuf::from("docs").join(e.file_name()))
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    pages.sort();
    docs.extend(pages);
    docs
}

/// Targets of Markdown links `](target)` that are not web addresses, without their `#anchor`.
fn links(text: &str) -> Vec<String> {
    text.split("](")
        .skip(1)
        .filter_map(|rest| rest.split(')').next())
        .map(|t| t.split('#').next().unwrap_or_default().trim().to_string())
        .filter(|t| !t.is_empty() && !t.contains("://") && !t.starts_with("mailto:"))
        .collect()
}

/// Code spans that name a file or folder of the repository: `` `deploy/…` ``, `` `docs/…` ``,
/// … (a span with spaces is a command, whose paths may be outputs still to be made).
fn named_paths(text: &str) -> Vec<String> {
    const TOP: [&str; 8] = [
        "common/",
        "deploy/",
        "docs/",
        "tests/",
        "actor/",
        "learner/",
        "model-trainer/",
        "weight-meta/",
    ];
    text.split('`')
        .skip(1)
        .step_by(2)
        .filter(|span| !span.contains(char::is_whitespace))
        .filter(|span| TOP.iter().any(|t| span.starts_with(t)))
        .filter(|span| !span.contains(['<', '*', '{']))
        .map(|span| span.trim_end_matches([',', '.', ':', ';']).to_string())
        .collect()
}

#[test]
fn every_link_and_path_in_the_documents_exists() {
    let mut missing = Vec::new();
    for doc in documents() {
        let text = std::fs::read_to_string(root().join(&doc)).unwrap_or_default();
        assert!(!text.is_empty(), "{} is missing or empty", doc.display());
        let folder = root().join(&doc).parent().map(Path::to_path_buf).unwrap_or_else(root);
        for link in links(&text) {
            if !folder.join(&link).exists() {
                missing.push(format!("{}: link {link}", doc.display()));
            }
        }
        for path in named_paths(&text) {
            if !root().join(&path).exists() {
                missing.push(format!("{}: path {path}", doc.display()));
            }
        }
    }
    assert!(missing.is_empty(), "named but not in the repository:\n{}", missing.join("\n"));
}

#[test]
fn nothing_points_outside_the_repository() {
    for doc in documents() {
        let text = std::fs::read_to_string(root().join(&doc)).unwrap_or_default();
        for outside in ["../shared", "DESIGN.md", "toolchain.md"] {
            assert!(!text.contains(outside), "{} cites {outside}", doc.display());
        }
    }
}

/// The checks themselves catch what they are for.
#[test]
fn the_checks_see_links_and_paths() {
    let text = "see [the design](docs/design.md#3-the-math) and `deploy/nowhere.sh`, \
                `rewsac train --run-dir runs/x`, [web](https://example.org)";
    assert_eq!(links(text), ["docs/design.md"]);
    assert_eq!(named_paths(text), ["deploy/nowhere.sh"]);
}

/// What `deploy/results/` may hold in git: its configs, summaries, metrics (the per-env-step
/// weight streams thinned by `rewsac compact`), logs and report.
const RESULTS_LIMIT_BYTES: u64 = 10_000_000;

#[test]
fn the_kept_results_stay_under_ten_megabytes() {
    let listed = std::process::Command::new("git")
        .args(["ls-files", "-z", "deploy/results"])
        .current_dir(root())
        .output()
        .expect("git runs");
    assert!(listed.status.success(), "git ls-files: {}", String::from_utf8_lossy(&listed.stderr));
    let files: Vec<String> = String::from_utf8_lossy(&listed.stdout)
        .split('\0')
        .filter(|f| !f.is_empty())
        .map(str::to_string)
        .collect();
    assert!(files.iter().any(|f| f.ends_with("summary.json")), "no kept run is tracked: {files:?}");
    let mut sizes: Vec<(u64, &String)> = files
        .iter()
        .map(|f| (std::fs::metadata(root().join(f)).map_or(0, |m| m.len()), f))
        .collect();
    let total: u64 = sizes.iter().map(|s| s.0).sum();
    sizes.sort_unstable_by(|a, b| b.cmp(a));
    assert!(
        total < RESULTS_LIMIT_BYTES,
        "deploy/results holds {total} bytes in git; thin finished runs with \
         `rewsac compact deploy/results`; the largest: {:?}",
        &sizes[..sizes.len().min(5)]
    );
}
