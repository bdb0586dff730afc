//! The end of a log file, for error messages about a process that wrote it.

use std::path::Path;

/// The last `n` lines of the file at `path`, each indented by two spaces and ended by a newline
/// (nothing if the file is missing or empty).
pub fn last_lines(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].iter().map(|l| format!("  {l}\n")).collect()
}
