//! With one CPU to run on, `par::join` runs both closures on the calling thread: no helper
//! thread spins against its caller for the one CPU. The test runs itself again pinned to one
//! CPU with `taskset` (util-linux), since the affinity of a process is decided before its
//! first `join`.

use std::process::Command;
use std::thread;

use rewsac_common::par::join;

/// Set in the pinned child: run the assertions instead of spawning.
const CHILD: &str = "REWSAC_PAR_ONE_CPU_CHILD";

/// The first CPU this process may run on (`Cpus_allowed_list: 0-1,4` gives 0).
fn first_allowed_cpu() -> String {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let list = status.lines().find_map(|l| l.strip_prefix("Cpus_allowed_list:")).unwrap_or("0");
    list.trim().split([',', '-']).next().unwrap_or("0").to_string()
}

#[test]
fn join_runs_inline_on_one_cpu() {
    if std::env::var_os(CHILD).is_some() {
        let cpus = thread::available_parallelism().map_or(1, |n| n.get());
        assert_eq!(cpus, 1, "the parent pinned this process to one CPU");
        let caller = thread::current().id();
        for i in 0..1000u64 {
            let (on, sum) = join(|| thread::current().id(), || i + 1);
            assert_eq!((on, sum), (caller, i + 1), "join used a helper thread on one CPU");
        }
        return;
    }
    let exe = std::env::current_exe().expect("the test executable's path");
    let output = Command::new("taskset")
        .args(["-c", &first_allowed_cpu()])
        .arg(exe)
        .args(["--exact", "join_runs_inline_on_one_cpu", "--nocapture", "--test-threads", "1"])
        .env(CHILD, "1")
        .output()
        .expect("taskset (util-linux) runs this test pinned to one CPU");
    let log = String::from_utf8_lossy(&output.stdout).into_owned()
        + &String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "the pinned run failed:\n{log}");
    assert!(log.contains("1 passed"), "the pinned run did not run the test:\n{log}");
}
