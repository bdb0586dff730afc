//! rewsac's whole SAC loop against Stable-Baselines3's, in f64: the trainer's phases
//! (`train::trace`, which ends where `rewsac train` ends) run 300 Hopper-v5 env steps and 201
//! updates, and must end with the parameters and losses that SB3's own `SAC.learn()` reached on
//! the same draws (reset states, random actions, exploration noise, minibatch indices, update
//! noise). The fixture was written by `deploy/peers/sb3_sac_lockstep.py --fixture` from this
//! test's trace; a change of rewsac's random streams needs a new one (the script's docstring
//! says how).

use rewsac_common::config::{Overrides, Preset, resolve};
use rewsac_common::train::trace::trace_sac;
use serde::Deserialize;

const FIXTURE: &str = include_str!("reference/sb3_sac_lockstep.json");

#[derive(Deserialize)]
struct Fixture {
    q: Vec<f64>,
    q_target: Vec<f64>,
    policy: Vec<f64>,
    log_alpha: f64,
    /// Per update: critic loss, actor loss, α.
    losses: Vec<[f64; 3]>,
}

fn read_f64(path: &std::path::Path) -> Vec<f64> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    bytes.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect()
}

fn assert_close(what: &str, rewsac: &[f64], sb3: &[f64]) {
    assert_eq!(rewsac.len(), sb3.len(), "{what}: lengths");
    let scale = sb3.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let (i, gap) = rewsac
        .iter()
        .zip(sb3)
        .map(|(a, b)| (a - b).abs())
        .enumerate()
        .fold((0, 0.0f64), |best, (i, d)| if d > best.1 { (i, d) } else { best });
    assert!(
        gap <= 1e-10 * scale,
        "{what}: index {i} differs by {gap:e} (rewsac {}, SB3 {}; largest |value| {scale:e})",
        rewsac[i],
        sb3[i]
    );
}

#[test]
fn the_sac_loop_ends_where_stable_baselines3_ends_on_the_same_draws() {
    let sets = [
        "sac.random_steps=100",
        "sac.hidden=[16, 16]",
        "sac.batch_size=32",
        "sac.threads=1",
        "replay.capacity=1000",
    ];
    let overrides = Overrides {
        sets: sets.map(String::from).to_vec(),
        algo: Some(rewsac_common::config::Algo::Sac),
        task: Some("Hopper-v5".into()),
        seed: Some(1),
        steps: Some(300),
        ..Overrides::default()
    };
    let config = resolve(Preset::Fast, &overrides).unwrap_or_else(|e| panic!("{e}"));
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("sac-lockstep-{}", std::process::id()));
    let state = trace_sac::<f64>(&config, 1000, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    let sb3: Fixture = serde_json::from_str(FIXTURE).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(state.updates as usize, sb3.losses.len(), "one update per env step from step 100");
    assert_close("critics", &state.q, &sb3.q);
    assert_close("target critics", &state.q_target, &sb3.q_target);
    assert_close("policy", &state.policy, &sb3.policy);
    assert_close("log α", &[state.log_alpha], &[sb3.log_alpha]);
    let stats = read_f64(&dir.join("stats.f64"));
    for (k, (row, sb3_row)) in stats.chunks_exact(5).zip(&sb3.losses).enumerate() {
        assert_close(&format!("update {k}: critic loss, actor loss, α"), &row[..3], sb3_row);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
