//! What the supervisor says of a process that ended badly: how it ended, in words; which
//! peer it was waiting on when it gave up, if one was hung; and what a SIGBUS or SIGSEGV
//! most often means here.

use std::os::unix::process::ExitStatusExt;
use std::process::ExitStatus;
use std::time::Duration;

use rewsac_common::pipeline::shared_memory::SharedMemorySpace;
use rewsac_common::train::footprint::bytes;

use super::Child;

/// The process that `died` was most likely waiting on when it gave up (its index): another one
/// still alive whose iteration count has not grown for most of `deadline_s`, the longest-stalled
/// first; a stopped one (SIGSTOP, a debugger) is hung whatever its age.
pub(super) fn hung_peer(children: &[Child], died: usize, deadline_s: f64) -> Option<usize> {
    let stalled = Duration::from_secs_f64(deadline_s * 0.8);
    let alive: Vec<usize> =
        (0..children.len()).filter(|&i| i != died && children[i].exited.is_none()).collect();
    let stopped =
        |i: &&usize| process_state(children[**i].pid).is_some_and(|s| matches!(s.0, 'T' | 't'));
    if let Some(&i) = alive.iter().find(stopped) {
        return Some(i);
    }
    (alive.into_iter())
        .filter(|&i| children[i].advanced.elapsed() >= stalled)
        .max_by_key(|&i| children[i].advanced.elapsed())
}

/// A hung process's last iteration, how long since it advanced, and its scheduler state.
pub(super) fn hang_details(c: &Child) -> String {
    let at = c.beat.as_ref().map_or(0, |b| b.iterations);
    let state = match process_state(c.pid) {
        Some((code, name)) => format!("{name} ({code})"),
        None => "gone".to_string(),
    };
    format!(
        "its iteration count has not grown for {:.1} s (last at iteration {at}), and it is {state}",
        c.advanced.elapsed().as_secs_f64()
    )
}

/// The state letter of process `pid` in `/proc/<pid>/stat`, with its meaning.
fn process_state(pid: u32) -> Option<(char, &'static str)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name is in parentheses and may hold spaces: the state follows the last ')'.
    let code = stat.rsplit_once(')')?.1.trim_start().chars().next()?;
    let name = match code {
        'R' => "running",
        'S' => "sleeping",
        'D' => "in uninterruptible I/O",
        'T' => "stopped by a signal",
        't' => "stopped by a debugger",
        'Z' => "a zombie",
        _ => "in another state",
    };
    Some((code, name))
}

/// Why a process may have died of `status`, where the signal says more than its number: a
/// SIGBUS or SIGSEGV in this pipeline most often means its shared memory ran out.
pub(super) fn signal_hint(status: Option<ExitStatus>) -> Option<String> {
    let signal = status?.signal()?;
    let name = match signal {
        libc::SIGBUS => "SIGBUS",
        libc::SIGSEGV => "SIGSEGV",
        _ => return None,
    };
    let space = SharedMemorySpace::dev_shm()?;
    Some(format!(
        "{name} in this pipeline most often means that the shared memory behind its services ran \
         out: /dev/shm holds {} in all, {} of it free now; give it more (docker run \
         --shm-size=1g, or mount -o remount,size=1G /dev/shm) and resume.\n",
        bytes(space.size),
        bytes(space.free)
    ))
}

/// How a process ended, in words.
pub(super) fn describe(status: Option<ExitStatus>) -> String {
    match status {
        Some(s) => match (s.code(), s.signal()) {
            (Some(code), _) => format!("exited with status {code}"),
            (None, Some(signal)) => format!("was killed by signal {signal}"),
            _ => "ended".to_string(),
        },
        None => "is still running".to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sigbus_or_sigsegv_points_at_shared_memory_and_other_deaths_do_not() {
        // A raw wait status of a signal number alone: killed by that signal.
        for signal in [libc::SIGBUS, libc::SIGSEGV] {
            let hint = signal_hint(Some(ExitStatus::from_raw(signal))).unwrap_or_default();
            assert!(hint.contains("shared memory behind its services ran out"), "{hint}");
            assert!(hint.contains("/dev/shm holds") && hint.contains("--shm-size"), "{hint}");
        }
        assert_eq!(signal_hint(Some(ExitStatus::from_raw(libc::SIGKILL))), None);
        assert_eq!(signal_hint(Some(ExitStatus::from_raw(1 << 8))), None, "exit status 1");
    }
}
