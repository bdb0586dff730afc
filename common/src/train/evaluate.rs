//! Deterministic evaluation: episodes of `tanh μ(s)` on a separate task instance.

use serde::{Deserialize, Serialize};

use crate::algo::sac::Sac;
use crate::env::Task;
use crate::rng::{Role, stream};

/// Returns and lengths of one evaluation (a row of `metrics/eval.jsonl`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// Env steps of training when it ran.
    pub env_step: u64,
    /// Mean episode return.
    pub return_mean: f64,
    /// Population standard deviation of the returns.
    pub return_std: f64,
    /// Mean episode length.
    pub length_mean: f64,
    /// Every episode's return.
    pub returns: Vec<f64>,
    /// Every episode's length.
    pub lengths: Vec<u64>,
}

/// Runs `episodes` episodes of the deterministic policy. Episode `e` of evaluation number
/// `eval_id` resets from the stream `(seed, Evaluation, eval_id · 2¹⁶ + e)`, so evaluations
/// never touch the training streams and repeat exactly.
pub fn evaluate(
    task: &mut dyn Task,
    sac: &mut Sac<f32>,
    episodes: usize,
    seed: u64,
    eval_id: u64,
    env_step: u64,
) -> anyhow::Result<EvalResult> {
    let spec = task.spec().clone();
    let (mut obs, mut unit) = (vec![0.0f32; spec.obs_dim], vec![0.0f32; spec.act_dim]);
    let mut action = vec![0.0f64; spec.act_dim];
    let (mut returns, mut lengths) = (Vec::with_capacity(episodes), Vec::with_capacity(episodes));
    for e in 0..episodes {
        task.reset(&mut stream(seed, Role::Evaluation, (eval_id << 16) + e as u64));
        let (mut ret, mut len) = (0.0, 0u64);
        loop {
            task.observation_f32(&mut obs);
            sac.act(&obs, 1, None, 1.0, &mut unit);
            spec.action_from_unit(&unit, &mut action);
            let step = task.step(&action)?;
            ret += step.reward;
            len += 1;
            if step.terminated || step.truncated {
                break;
            }
        }
        returns.push(ret);
        lengths.push(len);
    }
    let n = episodes.max(1) as f64;
    let mean = returns.iter().sum::<f64>() / n;
    let var = returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n;
    Ok(EvalResult {
        env_step,
        return_mean: mean,
        return_std: var.sqrt(),
        length_mean: lengths.iter().sum::<u64>() as f64 / n,
        returns,
        lengths,
    })
}
