//! `report/results.md`: the experiment as a README's Results section — the machine, the date,
//! the versions, the table and the figures — and, with `rewsac report --readme FILE`, that
//! section written into `FILE` between its two marker lines.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;

use super::RunResult;
use super::table::distinct;

/// The line after which `--readme` writes the section.
pub const BEGIN: &str = "<!-- rewsac report: begin -->";
/// The line before which the section ends.
pub const END: &str = "<!-- rewsac report: end -->";

/// The section's opening: where and when it was made, from which runs, on what machine and
/// with which versions. Computed once, so every copy of the section says the same.
pub(crate) fn header(dirs: &[&Path], results: &[RunResult]) -> String {
    let finished = results.iter().filter(|r| r.finished).count();
    let mut md = String::from("## Results\n\n");
    let names: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    let _ = writeln!(
        md,
        "Made by `rewsac report {}` on {} from the {} runs there with an evaluation in their \
         final window ({finished} finished).{}\n",
        names.join(" "),
        now_utc(),
        results.len(),
        dirs.iter().map(|d| missing(d, results)).collect::<String>()
    );
    let _ = writeln!(md, "- **Report made on:** {}.", machine());
    let builds = results.iter().filter_map(|r| r.build.as_ref()).map(|b| format!("rewsac {b}"));
    let kernels = results.iter().filter_map(|r| r.gemm_kernel.clone());
    let _ = writeln!(
        md,
        "- **Versions:** {}; GEMM kernel {}; MuJoCo {}; {}.\n",
        counted(builds.collect()),
        counted(kernels.collect()),
        rewsac_common::env::mujoco_version(),
        env!("REWSAC_RUSTC"),
    );
    md
}

/// The section: `header`, the table, and the figures with links relative to `link_base` (the
/// directory of the Markdown file that will hold it).
pub(crate) fn section(
    header: &str,
    results: &[RunResult],
    table: &str,
    figures: &[(String, PathBuf)],
    link_base: &Path,
) -> String {
    let mut md = header.to_string();
    md.push_str(table);
    for task in distinct(results.iter().map(|r| &r.task)) {
        let link = |f: &PathBuf| relative(f, link_base);
        let of_task = figures.iter().filter(|(t, _)| t == task).map(|(_, f)| f);
        let (curves, others): (Vec<&PathBuf>, Vec<&PathBuf>) = of_task.partition(|f| {
            f.file_name().is_some_and(|n| n.to_string_lossy().starts_with("curves-"))
        });
        let _ = writeln!(md, "\n**{task}**\n");
        for f in curves {
            let _ = writeln!(md, "![{task}: evaluation return over env steps]({})", link(f));
        }
        let others: Vec<String> = others
            .iter()
            .map(|f| {
                let stem = f.file_stem().map(|s| s.to_string_lossy().into_owned());
                format!("[{}]({})", stem.unwrap_or_default(), link(f))
            })
            .collect();
        if !others.is_empty() {
            let _ = writeln!(md, "\nAlso: {}.", others.join(", "));
        }
    }
    md
}

/// Replaces what lies between the [`BEGIN`] and [`END`] lines of `readme` with `section`.
///
/// # Errors
/// If the file cannot be read or written, or lacks either marker line (the message says what to
/// add).
pub(crate) fn write_into(readme: &Path, section: &str) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(readme)
        .with_context(|| format!("cannot read {}", readme.display()))?;
    let (Some(begin), Some(end)) = (text.find(BEGIN), text.find(END)) else {
        anyhow::bail!(
            "{} lacks the marker lines; put a line `{BEGIN}` and a line `{END}` where the Results section goes",
            readme.display()
        );
    };
    if end < begin {
        anyhow::bail!("{}: `{END}` comes before `{BEGIN}`; swap them", readme.display());
    }
    let head = &text[..begin + BEGIN.len()];
    let tail = &text[end..];
    std::fs::write(readme, format!("{head}\n{section}{tail}"))
        .with_context(|| format!("cannot write {}", readme.display()))
}

/// The runs of the experiment's grid (its `experiment.toml`) that the table lacks, as a
/// sentence (empty if it lacks none, or there is no such file).
fn missing(dir: &Path, results: &[RunResult]) -> String {
    let Ok(names) = crate::experiment::run_names(&dir.join("experiment.toml")) else {
        return String::new();
    };
    let absent: Vec<String> = names
        .iter()
        .filter(|n| !results.iter().any(|r| &r.run == *n))
        .map(|n| format!("`{n}`"))
        .collect();
    if absent.is_empty() {
        return String::new();
    }
    format!(
        " Of the {} runs of the grid in its `experiment.toml`, these are not in the table yet: {}.",
        names.len(),
        absent.join(", ")
    )
}

/// `path` relative to `base` where it lies under it, else as it is.
fn relative(path: &Path, base: &Path) -> String {
    let absolute = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (path_abs, base_abs) = (absolute(path), absolute(base));
    path_abs.strip_prefix(&base_abs).unwrap_or(&path_abs).display().to_string()
}

/// Distinct values with the number of runs of each: `rewsac 0.1.0 abc (3 runs), …`.
fn counted(values: Vec<String>) -> String {
    let parts: Vec<String> = distinct(values.iter())
        .into_iter()
        .map(|v| {
            let n = values.iter().filter(|w| *w == v).count();
            format!("{v} ({n} run{})", if n == 1 { "" } else { "s" })
        })
        .collect();
    if parts.is_empty() { "(no finished run)".into() } else { parts.join(", ") }
}

/// CPU model, logical CPUs, memory and kernel, from `/proc` (what is missing is left out).
pub(crate) fn machine() -> String {
    let read = |p: &str| std::fs::read_to_string(p).unwrap_or_default();
    let cpuinfo = read("/proc/cpuinfo");
    let field = |text: &str, key: &str| {
        text.lines()
            .find(|l| l.starts_with(key))
            .and_then(|l| l.split(':').nth(1))
            .map(|v| v.trim().to_string())
    };
    let mut parts = Vec::new();
    let cpus = std::thread::available_parallelism().map_or(0, usize::from);
    let model = field(&cpuinfo, "model name").unwrap_or_else(|| "unknown CPU".into());
    parts.push(format!("{model} ({cpus} logical CPUs)"));
    let kib = field(&read("/proc/meminfo"), "MemTotal")
        .and_then(|v| v.trim_end_matches("kB").trim().parse::<f64>().ok());
    if let Some(kib) = kib {
        parts.push(format!("{:.1} GiB", kib / 1024.0 / 1024.0));
    }
    let kernel = read("/proc/sys/kernel/osrelease");
    if !kernel.trim().is_empty() {
        parts.push(format!("Linux {}", kernel.trim()));
    }
    parts.join(", ")
}

/// The current time to the minute, UTC: `2026-12-22 06:40 UTC`.
pub(crate) fn now_utc() -> String {
    let stamp = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    // `2026-12-22T06:40:12Z`
    format!("{} {} UTC", &stamp[..10], &stamp[11..16])
}
