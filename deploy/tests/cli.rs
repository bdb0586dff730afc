//! The `rewsac` binary as a user runs it.

use std::process::{Command, Output};

fn rewsac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rewsac")).args(args).output().unwrap()
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The `return R, length L` parts of rollout's episode lines.
fn returns(out: &Output) -> Vec<(String, String)> {
    stdout(out)
        .lines()
        .filter_map(|l| {
            let rest = l.split_once("return ")?.1;
            let (ret, rest) = rest.split_once(", length ")?;
            let (len, _) = rest.split_once(',')?;
            Some((ret.to_string(), len.to_string()))
        })
        .collect()
}

#[test]
fn tasks_lists_every_task_with_its_dimensions() {
    let out = rewsac(&["tasks"]);
    assert!(out.status.success());
    let text = stdout(&out);
    assert_eq!(text.lines().count(), 14, "header + 13 tasks:\n{text}");
    let hopper: Vec<&str> =
        text.lines().find(|l| l.starts_with("Hopper ")).unwrap().split_whitespace().collect();
    assert_eq!(&hopper[..5], ["Hopper", "paper", "11", "3", "4"]);
    let humanoid: Vec<&str> =
        text.lines().find(|l| l.starts_with("Humanoid-v5")).unwrap().split_whitespace().collect();
    assert_eq!(&humanoid[..4], ["Humanoid-v5", "gymnasium", "348", "17"]);
}

#[test]
fn rollout_is_reproducible_by_seed() {
    let a = rewsac(&["rollout", "--task", "Hopper-v5", "--seed", "3", "--episodes", "3"]);
    let b = rewsac(&["rollout", "--task", "Hopper-v5", "--seed", "3", "--episodes", "3"]);
    let c = rewsac(&["rollout", "--task", "Hopper-v5", "--seed", "4", "--episodes", "3"]);
    assert!(a.status.success() && b.status.success() && c.status.success());
    assert_eq!(returns(&a).len(), 3, "{}", stdout(&a));
    assert_eq!(returns(&a), returns(&b), "same seed, same episodes");
    assert_ne!(returns(&a), returns(&c), "another seed, other episodes");
    // A random Hopper-v5 policy falls long before the horizon.
    assert!(returns(&a).iter().all(|(_, len)| len.parse::<usize>().unwrap() < 1000));
}

#[test]
fn rollout_of_an_unknown_task_fails_with_the_valid_names() {
    let out = rewsac(&["rollout", "--task", "Nope"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("unknown task 'Nope'; valid tasks: HalfCheetah,"), "{stderr}");
}

#[test]
fn rollout_rejects_zero_episodes() {
    let out = rewsac(&["rollout", "--episodes", "0"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--episodes"));
}
