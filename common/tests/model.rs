//! The dynamics model on a synthetic linear-Gaussian system with known noise: accurate means,
//! calibrated variances, more disagreement off the data; bootstraps, early stopping, elites.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rewsac_common::algo::model::{DynamicsModel, ModelData, bootstrap};
use rewsac_common::config::ModelConfig;
use rewsac_common::nn::PredictScratch;

const OBS: usize = 3;
const ACT: usize = 1;
/// Noise standard deviation of each state dimension.
const NOISE: [f64; OBS] = [0.05, 0.1, 0.2];

fn config() -> ModelConfig {
    ModelConfig {
        members: 4,
        elites: 2,
        hidden: vec![32, 32],
        lr: 3e-3,
        weight_decay: vec![1e-5, 1e-5, 1e-5],
        batch_size: 64,
        holdout_ratio: 0.2,
        max_holdout: 5000,
        patience: 5,
        improvement: 0.01,
        max_epochs: 150,
        bound_penalty: 0.01,
        train_every: 1,
        threads: 1,
    }
}

/// `Δs = A s + b a` (the true mean) for one row.
fn true_mean(s: &[f32], a: f32) -> [f64; OBS] {
    let (s0, s1, s2, a) = (s[0] as f64, s[1] as f64, s[2] as f64, a as f64);
    [0.1 * s1 - 0.2 * s0, -0.3 * s0 + 0.2 * a, 0.5 * s2 + 0.4 * a - 0.1 * s1]
}

/// `n` transitions with `s, a` uniform in `[−scale, scale]` and Gaussian noise on `Δs`.
fn data(n: usize, scale: f32, rng: &mut StdRng) -> ModelData {
    let mut d = ModelData::default();
    for _ in 0..n {
        let s: Vec<f32> = (0..OBS).map(|_| rng.random_range(-scale..scale)).collect();
        let a: f32 = rng.random_range(-scale..scale);
        let m = true_mean(&s, a);
        d.inputs.extend_from_slice(&s);
        d.inputs.push(a);
        for (i, m) in m.iter().enumerate() {
            let z: f64 = StandardNormal.sample(rng);
            d.targets.push((m + NOISE[i] * z) as f32);
        }
    }
    d
}

/// Every member's mean and log-variance on `x` (`n` rows).
fn predict_all(model: &DynamicsModel, x: &[f32], n: usize) -> Vec<(Vec<f32>, Vec<f32>)> {
    let (mut xs, mut scratch, mut raw) = (Vec::new(), PredictScratch::default(), Vec::new());
    (0..model.ensemble.members())
        .map(|b| {
            let (mut mean, mut logvar) = (vec![0.0; OBS * n], vec![0.0; OBS * n]);
            model.predict_member(b, x, n, &mut xs, &mut mean, &mut logvar, &mut scratch, &mut raw);
            (mean, logvar)
        })
        .collect()
}

fn fitted(seed: u64) -> DynamicsModel {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut model = DynamicsModel::new(OBS, ACT, &config(), &mut rng);
    model.fit(&data(3000, 1.0, &mut rng), &config(), &mut rng);
    model
}

#[test]
fn the_fitted_ensemble_is_accurate_calibrated_and_uncertain_off_the_data() {
    let model = fitted(1);
    let mut rng = StdRng::seed_from_u64(2);
    let test = data(2000, 1.0, &mut rng);
    let n = test.len(OBS);
    let preds = predict_all(&model, &test.inputs, n);
    let (mut mean_err, mut z_sum, mut z_sq, mut count) = ([0.0f64; OBS], 0.0, 0.0, 0.0);
    for (mean, logvar) in &preds {
        for r in 0..n {
            let row = &test.inputs[r * (OBS + ACT)..(r + 1) * (OBS + ACT)];
            let truth = true_mean(&row[..OBS], row[OBS]);
            for i in 0..OBS {
                let (m, lv) = (mean[r * OBS + i] as f64, logvar[r * OBS + i] as f64);
                mean_err[i] += (m - truth[i]).powi(2);
                let z = (test.targets[r * OBS + i] as f64 - m) / (0.5 * lv).exp();
                z_sum += z;
                z_sq += z * z;
                count += 1.0;
            }
        }
    }
    let members = preds.len() as f64;
    for i in 0..OBS {
        let rmse = (mean_err[i] / (members * n as f64)).sqrt();
        assert!(rmse < 0.35 * NOISE[i], "dimension {i}: mean error {rmse} vs noise {}", NOISE[i]);
    }
    let (z_mean, z_var) = (z_sum / count, z_sq / count - (z_sum / count).powi(2));
    assert!(
        z_mean.abs() < 0.1 && (0.8..1.25).contains(&z_var),
        "residuals: mean {z_mean}, var {z_var}"
    );

    // Disagreement of the members' means: in the data vs four times outside it.
    let spread = |scale: f32| {
        let far = data(500, scale, &mut StdRng::seed_from_u64(3));
        let preds = predict_all(&model, &far.inputs, 500);
        let mut total = 0.0;
        for j in 0..OBS * 500 {
            let m: Vec<f64> = preds.iter().map(|(mean, _)| mean[j] as f64).collect();
            let avg = m.iter().sum::<f64>() / members;
            total += m.iter().map(|v| (v - avg).powi(2)).sum::<f64>() / members;
        }
        total / (OBS * 500) as f64
    };
    let (inside, outside) = (spread(1.0), spread(4.0));
    assert!(outside > 5.0 * inside, "disagreement in the data {inside:e}, outside {outside:e}");
}

#[test]
fn bootstraps_differ_across_members_and_repeat_by_seed() {
    let rows: Vec<usize> = (100..600).collect();
    let a = bootstrap(&rows, 4, &mut StdRng::seed_from_u64(5));
    let b = bootstrap(&rows, 4, &mut StdRng::seed_from_u64(5));
    assert_eq!(a, b, "same seed, same resamples");
    assert_ne!(a, bootstrap(&rows, 4, &mut StdRng::seed_from_u64(6)));
    for (m, boot) in a.iter().enumerate() {
        assert_eq!(boot.len(), rows.len(), "N draws");
        assert!(boot.iter().all(|r| rows.contains(r)), "draws come from the rows");
        let mut distinct = boot.clone();
        distinct.sort_unstable();
        distinct.dedup();
        // With replacement, about 1 − 1/e ≈ 63 % of the rows appear.
        let share = distinct.len() as f64 / rows.len() as f64;
        assert!((0.55..0.72).contains(&share), "member {m}: {share} of the rows drawn");
        for other in &a[m + 1..] {
            assert_ne!(boot, other, "members get their own resample");
        }
    }
}

#[test]
fn the_same_seed_fits_the_same_model() {
    let (a, b) = (fitted(7), fitted(7));
    assert_eq!(a.params, b.params);
    assert_eq!(a.elites, b.elites);
}

#[test]
fn early_stopping_stops_and_elites_are_the_best_holdout_members() {
    let mut rng = StdRng::seed_from_u64(8);
    let d = data(1000, 1.0, &mut rng);
    // An improvement no epoch can make: the first epoch sets the best, then `patience` more.
    let cfg = ModelConfig { improvement: 100.0, patience: 3, ..config() };
    let mut model = DynamicsModel::new(OBS, ACT, &cfg, &mut rng);
    let report = model.fit(&d, &cfg, &mut rng);
    assert_eq!(report.epochs, 1 + 3, "{report:?}");
    assert_eq!((report.holdout_size, report.train_size), (200, 800));

    let cfg = config();
    let report = model.fit(&d, &cfg, &mut rng);
    assert!(report.epochs < cfg.max_epochs, "a normal fit stops by itself: {report:?}");
    let mut ranked: Vec<usize> = (0..cfg.members).collect();
    ranked.sort_by(|&a, &b| report.holdout_mse[a].total_cmp(&report.holdout_mse[b]));
    assert_eq!(report.elites, ranked[..cfg.elites], "{report:?}");
    assert_eq!(model.elites, report.elites);
    assert!(report.holdout_nll.iter().all(|v| v.is_finite()));
}

#[test]
fn two_threads_fit_exactly_what_one_does() {
    // An even count splits whole members; an odd one also runs one member with split products.
    for members in [4, 7] {
        let fit = |threads: usize| {
            let cfg = ModelConfig { threads, members, max_epochs: 5, ..config() };
            let mut rng = StdRng::seed_from_u64(9);
            let mut model = DynamicsModel::new(OBS, ACT, &cfg, &mut rng);
            let report = model.fit(&data(600, 1.0, &mut rng), &cfg, &mut rng);
            (model.params, report.holdout_mse, report.elites)
        };
        assert_eq!(fit(1), fit(2), "{members} members");
    }
}

#[test]
fn fitting_no_data_leaves_the_model_as_it_is() {
    let mut rng = StdRng::seed_from_u64(10);
    let mut model = DynamicsModel::new(OBS, ACT, &config(), &mut rng);
    let before = model.params.clone();
    let report = model.fit(&ModelData::default(), &config(), &mut rng);
    assert_eq!((report.epochs, report.train_size), (0, 0));
    assert_eq!(model.params, before);
}

/// The model's depth is a config switch (the paper's robustness experiment, 4 against 2 hidden
/// layers): `deploy/configs/model-2-layers.toml` over the paper preset gives members with two
/// hidden layers of 200, the paper preset itself four.
#[test]
fn the_model_depth_follows_the_config() {
    use rewsac_common::config::{Overrides, Preset, resolve};
    let file = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/configs/model-2-layers.toml");
    let shallow = Overrides { file: Some(file), ..Overrides::default() };
    for (overrides, hidden_layers) in [(Overrides::default(), 4), (shallow, 2)] {
        let config = resolve(Preset::Paper, &overrides).map_err(|e| e.to_string());
        let config = config.unwrap_or_else(|e| panic!("{e}"));
        let model = DynamicsModel::new(11, 3, &config.model, &mut StdRng::seed_from_u64(1));
        let layers = model.ensemble.member().mlp().layers();
        assert_eq!(layers.len(), hidden_layers + 1, "hidden layers and the output layer");
        assert!(layers[..hidden_layers].iter().all(|l| l.out_dim == 200));
    }
}
