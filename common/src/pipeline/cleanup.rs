//! Removing a run's shared memory once none of its processes is left: by the supervisor at
//! the run's end, or, when the supervisor died first (SIGKILL), by each process as it leaves.
//! Every file of a run carries its own prefix ([`shm_prefix`]), so nothing of another run is
//! touched.

use std::path::Path;

use super::context::shm_prefix;

/// The environment variable through which the supervisor gives its processes its pid.
pub const SUPERVISOR_PID: &str = "REWSAC_SUPERVISOR_PID";

/// Whether this process was started by a supervisor that is gone (its parent is another
/// process now); false outside a pipeline.
pub fn supervisor_gone() -> bool {
    let Some(pid) = std::env::var(SUPERVISOR_PID).ok().and_then(|p| p.parse::<u32>().ok()) else {
        return false;
    };
    std::os::unix::process::parent_id() != pid
}

/// Where iceoryx2 keeps its files: shared memory, and its node and service records.
const ROOTS: [&str; 3] = ["/dev/shm", "/tmp/iceoryx2/nodes", "/tmp/iceoryx2/services"];

/// The run's files that exist now.
pub fn leftovers(run_id: &str) -> Vec<std::path::PathBuf> {
    files_with_prefix(&shm_prefix(run_id))
}

/// Removes every file of run `run_id`; returns how many there were.
pub fn remove(run_id: &str) -> usize {
    remove_prefix(&shm_prefix(run_id))
}

/// Every iceoryx2 file whose name starts with `prefix` (a topology's `shm_prefix`), and every
/// node directory holding such files: a node's directory is named by its id alone, and a node
/// killed before it could remove its directory leaves it behind.
pub fn files_with_prefix(prefix: &str) -> Vec<std::path::PathBuf> {
    let has_prefix =
        |entry: &std::fs::DirEntry| entry.file_name().to_string_lossy().starts_with(prefix);
    let mut found = Vec::new();
    for root in ROOTS {
        let Ok(entries) = std::fs::read_dir(root) else { continue };
        for entry in entries.flatten() {
            let of_prefix = has_prefix(&entry)
                || (entry.path().is_dir()
                    && std::fs::read_dir(entry.path())
                        .is_ok_and(|inside| inside.flatten().any(|e| has_prefix(&e))));
            if of_prefix {
                found.push(entry.path());
            }
        }
    }
    found
}

/// Removes every iceoryx2 file whose name starts with `prefix`; returns how many there were.
/// Call it only when no process of that prefix is left.
pub fn remove_prefix(prefix: &str) -> usize {
    let files = files_with_prefix(prefix);
    for path in &files {
        let removed =
            if path.is_dir() { std::fs::remove_dir_all(path) } else { std::fs::remove_file(path) };
        if let Err(e) = removed {
            tracing::warn!("cannot remove {}: {e}", Path::new(path).display());
        }
    }
    files.len()
}

/// Removes the iceoryx2 files of a prefix when dropped, however its owner ends (a test that
/// panics, a benchmark): iceoryx2 keeps a small management file per prefix that outlives
/// every node. Made before the endpoints of that prefix, so it is dropped after them.
#[derive(Debug)]
pub struct RemovedOnDrop(pub String);

impl Drop for RemovedOnDrop {
    fn drop(&mut self) {
        remove_prefix(&self.0);
    }
}
