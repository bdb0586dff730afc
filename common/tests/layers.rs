//! The library's dependencies run one way: the pipeline (with the process helpers) over the
//! single-process training, over the algorithms, over the networks; the transport (`ipc`) is
//! used by the pipeline alone. A module that reaches above its layer (`train` taking the
//! pipeline's codec, an algorithm taking the transport's word reader) fails here, naming the
//! file and the line.

use std::collections::BTreeMap;
use std::path::Path;

/// Each top-level module of `common/src` and the modules it may name as `crate::…`.
const ALLOWED: [(&str, &[&str]); 14] = [
    ("checksum", &[]),
    ("par", &[]),
    ("rng", &[]),
    ("stats", &[]),
    ("nn", &["checksum", "par"]),
    ("env", &[]),
    ("config", &["env"]),
    ("replay", &["rng"]),
    ("algo", &["checksum", "config", "env", "nn", "par", "replay", "rng", "stats"]),
    ("train", &["algo", "checksum", "config", "env", "nn", "par", "replay", "rng", "stats"]),
    ("ipc", &["checksum"]),
    ("pipeline", &["algo", "config", "env", "ipc", "nn", "process", "replay", "rng", "train"]),
    ("process", &["ipc", "pipeline"]),
    ("lib", &[]),
];

/// `(file, line, module named)` of every `crate::<module>` in the code (not the comments) of
/// the files under `dir`, by the top-level module each file belongs to.
fn references(dir: &Path, root: &Path, out: &mut BTreeMap<String, Vec<(String, usize, String)>>) {
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        if path.is_dir() {
            references(&path, root, out);
            continue;
        }
        if path.extension().is_none_or(|e| e != "rs") {
            continue;
        }
        let relative = path.strip_prefix(root).unwrap().to_string_lossy().into_owned();
        let module = relative.split('/').next().unwrap().trim_end_matches(".rs").to_string();
        let text = std::fs::read_to_string(&path).unwrap();
        for (number, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or_default();
            for (at, _) in code.match_indices("crate::") {
                let named: String = code[at + 7..]
                    .chars()
                    .take_while(|c| c.is_ascii_lowercase() || *c == '_')
                    .collect();
                if !named.is_empty() && named != module {
                    let found = (relative.clone(), number + 1, named);
                    out.entry(module.clone()).or_default().push(found);
                }
            }
        }
    }
}

#[test]
fn every_module_uses_only_the_layers_below_it() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut found = BTreeMap::new();
    references(&root, &root, &mut found);
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.into_iter().collect();
    let mut wrong = Vec::new();
    for (module, uses) in &found {
        let Some(may) = allowed.get(module.as_str()) else {
            wrong.push(format!("{module}: a module this test does not place in a layer"));
            continue;
        };
        for (file, line, named) in uses {
            if !may.contains(&named.as_str()) {
                wrong.push(format!("{file}:{line}: {module} uses crate::{named}"));
            }
        }
    }
    assert!(wrong.is_empty(), "dependencies against the layers:\n{}", wrong.join("\n"));
}

/// The check sees what it checks: the pipeline does name the transport and the training.
#[test]
fn the_check_finds_the_references_there_are() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut found = BTreeMap::new();
    references(&root, &root, &mut found);
    let named: Vec<&str> = found["pipeline"].iter().map(|(_, _, m)| m.as_str()).collect();
    assert!(named.contains(&"ipc") && named.contains(&"train"), "{named:?}");
}
