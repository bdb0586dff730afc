//! `rewsac cost`: what a run costs at the paper's scale, measured without running it. For each
//! replay size `N` it fills a fresh run's replay buffer with `N` real transitions (uniform
//! random actions, as the random steps take them), then times an ensemble fit of a few epochs
//! on all `N` and whole learning iterations after it (interaction, imagination, meta step, the
//! `K + 1` SAC updates). Per-epoch and per-iteration costs, fitted as lines in `N`, and the
//! epochs a fit takes (read from earlier runs' `model.jsonl`, or assumed and said so) give the
//! predicted wall time of a run of `--steps` env steps on this machine. The table is printed and
//! written to `cost.md`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use rewsac_common::config::Algo;
use rewsac_common::stats;
use rewsac_common::train::Trainer;
use rewsac_common::train::resources::memory;

use crate::config_args::{ConfigArgs, numbered};
use crate::report::jsonl;
use crate::report::{machine, now_utc};

/// Arguments of `rewsac cost`.
#[derive(clap::Args)]
pub struct Args {
    /// The algorithms, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "sac,pe-sac,rew-pe-sac")]
    algos: Vec<Algo>,
    /// Replay sizes to measure at, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "20000,50000,100000,200000")]
    sizes: Vec<u64>,
    /// Learning iterations timed at each size.
    #[arg(long, default_value_t = 20)]
    iterations: u64,
    /// Epochs of the timed fit at each size.
    #[arg(long, default_value_t = 3)]
    fit_epochs: usize,
    /// Env steps of the runs whose wall time is predicted, comma-separated (the paper's
    /// 200 000; several give the elapsed time at each, to check against a run's
    /// `resources.jsonl`).
    #[arg(long = "predict-steps", value_delimiter = ',', default_value = "200000")]
    predict_steps: Vec<u64>,
    /// Run or experiment directories whose `model.jsonl` say how many epochs a fit takes
    /// (the task's runs if any, else all of them).
    #[arg(long = "epochs-from", value_delimiter = ',')]
    epochs_from: Vec<PathBuf>,
    /// Epochs of a refit, where no `--epochs-from` run tells.
    #[arg(long, default_value_t = 15.0)]
    refit_epochs: f64,
    /// Epochs of the first fit, where no `--epochs-from` run tells.
    #[arg(long, default_value_t = 150.0)]
    first_fit_epochs: f64,
    /// Where the scratch runs and cost.md go (default: runs/cost/<task>, numbered if taken).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    config: ConfigArgs,
}

/// What was measured at one replay size.
struct Measured {
    size: u64,
    /// Seconds per env step while filling (random actions).
    fill_s_per_step: f64,
    /// Seconds per epoch of the fit on all `size` transitions (model-based only).
    epoch_s: Option<f64>,
    /// Seconds per learning iteration without a fit.
    iteration_s: Vec<f64>,
    peak_rss: u64,
}

/// Epochs of a first fit and of a refit, and where they come from.
struct Epochs {
    first: f64,
    refit: f64,
    source: String,
}

/// Runs the measurement for every algorithm.
///
/// # Errors
/// A bad config or size list (before anything runs), or a run that fails.
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    if args.sizes.is_empty() || args.iterations == 0 || args.fit_epochs == 0 {
        anyhow::bail!("--sizes, --iterations and --fit-epochs must be given and positive");
    }
    if args.predict_steps.is_empty() {
        anyhow::bail!("--predict-steps must name at least one run length, e.g. 200000");
    }
    if args.config.algo.is_some() || args.config.steps.is_some() || args.config.run_dir.is_some() {
        anyhow::bail!(
            "rewsac cost sets --algo, --steps and --run-dir itself: give --algos and --out"
        );
    }
    let (base, _) = args.config.resolve(&[])?;
    let (task, random, every) =
        (base.run.task.clone(), base.sac.random_steps, base.model.train_every);
    if let Some(&small) = args.sizes.iter().find(|&&n| n <= random) {
        anyhow::bail!(
            "--sizes: {small} is not above sac.random_steps = {random}; learning starts there"
        );
    }
    let out = args.out.clone().unwrap_or_else(|| numbered(&format!("runs/cost/{task}")));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let epochs = epochs(args, &task);
    let mut md = format!(
        "{task}, {} iterations and a {}-epoch fit at each replay size; predictions for {} env \
         steps ({random} random, a fit every {every}); fit epochs: {}\n\n",
        args.iterations,
        args.fit_epochs,
        args.predict_steps.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
        epochs.source
    );
    md += "| algorithm | replay | fill env steps/s | s per epoch | ms per iteration (min / median) | peak RSS MiB (so far) |\n|---|---|---|---|---|---|\n";
    let mut predictions = String::from(
        "\n| algorithm | env steps | predicted wall time | of it fits | of it iterations |\n|---|---|---|---|---|\n",
    );
    for &algo in &args.algos {
        let mut measured = Vec::new();
        for &size in &args.sizes {
            eprintln!("rewsac cost: {} on {task} with {size} real transitions", algo.name());
            let m = measure(args, algo, size, &out.join(format!("{}-{size}", algo.name())))?;
            let _ = writeln!(
                md,
                "| {} | {size} | {:.0} | {} | {} | {:.0} |",
                algo.name(),
                1.0 / m.fill_s_per_step,
                m.epoch_s.map_or("–".into(), |s| format!("{s:.3}")),
                min_median(&m.iteration_s),
                m.peak_rss as f64 / f64::from(1 << 20)
            );
            measured.push(m);
        }
        for &steps in &args.predict_steps {
            let p = predict(&measured, &epochs, random, every, steps);
            let _ = writeln!(
                predictions,
                "| {} | {steps} | {:.2} h | {:.2} h | {:.2} h |",
                algo.name(),
                p.total() / 3600.0,
                p.fits / 3600.0,
                (p.iterations + p.random) / 3600.0
            );
        }
    }
    md += &predictions;
    let _ = writeln!(
        md,
        "\nMeasured on {}, {} GEMM kernel, {}, {}.",
        machine(),
        rewsac_common::nn::gemm_kernel(),
        env!("REWSAC_BUILD"),
        now_utc()
    );
    std::fs::write(out.join("cost.md"), &md)?;
    print!("{md}");
    Ok(ExitCode::SUCCESS)
}

/// Fills a fresh run of `algo` to `size` real transitions and times a fit and iterations.
fn measure(args: &Args, algo: Algo, size: u64, dir: &Path) -> anyhow::Result<Measured> {
    let longest = args.predict_steps.iter().copied().max().unwrap_or(0);
    let never = 100 * size.max(longest);
    let sets = [
        format!("run.algo={}", algo.name()),
        format!("run.steps={}", size + args.iterations),
        format!("sac.random_steps={size}"),
        format!("replay.capacity={}", size + args.iterations),
        format!("model.max_epochs={}", args.fit_epochs),
        format!("model.patience={}", args.fit_epochs),
        format!("eval.every={never}"),
        format!("checkpoint.every={never}"),
        format!("log.train_every={never}"),
        "pipeline.actors=1".into(),
        "pipeline.steps_per_actor=1".into(),
    ];
    let (config, _) = args.config.resolve(&sets)?;
    if dir.exists() {
        std::fs::remove_dir_all(dir).with_context(|| format!("cannot clear {}", dir.display()))?;
    }
    let mut trainer = Trainer::new(&config, dir)?;
    let started = Instant::now();
    while trainer.env_steps() + 1 < size {
        trainer.iteration()?;
    }
    let fill_s_per_step = started.elapsed().as_secs_f64() / (size - 1) as f64;
    // The iteration that reaches `size` fits the ensemble on all of it (Algorithm 1's order).
    let fit = trainer.iteration()?;
    let mut iteration_s = Vec::with_capacity(args.iterations as usize);
    for _ in 1..args.iterations {
        let t = Instant::now();
        trainer.iteration()?;
        iteration_s.push(t.elapsed().as_secs_f64());
    }
    let epoch_s = fit.map(|f| f.wall_s / f.epochs.max(1) as f64);
    std::fs::remove_dir_all(dir).with_context(|| format!("cannot remove {}", dir.display()))?;
    Ok(Measured { size, fill_s_per_step, epoch_s, iteration_s, peak_rss: memory().1 })
}

/// The predicted wall time of a run, in seconds, by part.
struct Prediction {
    random: f64,
    fits: f64,
    iterations: f64,
}

impl Prediction {
    fn total(&self) -> f64 {
        self.random + self.fits + self.iterations
    }
}

/// The sum over a run of `steps` env steps: the random ones at the fill rate, a fit of
/// `epochs.first` at `random` and of `epochs.refit` every `every` steps after it (none in a run
/// that ends within its random steps), each epoch
/// costing the fitted line at that replay size, and an iteration per learning step at the
/// fitted line of iteration costs.
fn predict(
    measured: &[Measured],
    epochs: &Epochs,
    random: u64,
    every: u64,
    steps: u64,
) -> Prediction {
    let fill = measured.iter().map(|m| m.fill_s_per_step).sum::<f64>() / measured.len() as f64;
    let points = |f: &dyn Fn(&Measured) -> Option<f64>| -> Vec<(f64, f64)> {
        measured.iter().filter_map(|m| Some((m.size as f64, f(m)?))).collect()
    };
    let epoch = line(&points(&|m| m.epoch_s));
    let iteration = line(&points(&|m| Some(median(&m.iteration_s))));
    let learning = steps.saturating_sub(random);
    let fits = if epoch == (0.0, 0.0) || learning == 0 {
        0.0
    } else {
        let at = |n: u64| (epoch.0 + epoch.1 * n as f64).max(0.0);
        let refits: f64 = (1..=learning / every.max(1)).map(|k| at(random + k * every)).sum();
        epochs.first * at(random) + epochs.refit * refits
    };
    let iterations: f64 =
        (random..steps).map(|n| (iteration.0 + iteration.1 * n as f64).max(0.0)).sum();
    Prediction { random: fill * random.min(steps) as f64, fits, iterations }
}

/// Least-squares `(a, b)` of `y = a + b x` with `a ≥ 0` and `b ≥ 0`; a constant through one
/// point; `(0, 0)` for none. A cost does not fall as the buffer grows: a negative slope is
/// timing noise around a constant (an iteration's cost), so the mean is taken, which keeps a
/// prediction past the largest size from falling to nothing. Nor does a cost fall below
/// nothing at a small replay: where the free line would cross zero (an epoch's cost grows a
/// little faster than the buffer between the sizes measured), the best line through the origin
/// is taken instead, so that the first fit, at the smallest buffer of a run, is not predicted
/// to cost nothing.
fn line(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    match points.len() {
        0 => (0.0, 0.0),
        1 => (points[0].1, 0.0),
        _ => {
            let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
            let sxx: f64 = points.iter().map(|(x, _)| (x - mx).powi(2)).sum();
            let sxy: f64 = points.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
            let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
            if b < 0.0 {
                return (my, 0.0);
            }
            if my - b * mx >= 0.0 {
                return (my - b * mx, b);
            }
            let xx: f64 = points.iter().map(|(x, _)| x * x).sum();
            let xy: f64 = points.iter().map(|(x, y)| x * y).sum();
            (0.0, if xx > 0.0 { xy / xx } else { 0.0 })
        }
    }
}

/// Mean epochs of first fits and of refits in the `model.jsonl` of the runs under
/// `--epochs-from` (of `task` where there are any), or the flags' values.
fn epochs(args: &Args, task: &str) -> Epochs {
    let mut runs: Vec<(String, PathBuf)> = Vec::new();
    for dir in &args.epochs_from {
        let candidates = std::iter::once(dir.clone())
            .chain(std::fs::read_dir(dir).into_iter().flatten().flatten().map(|e| e.path()));
        for run in candidates {
            let model = run.join("metrics/model.jsonl");
            let config = rewsac_common::config::load_resolved(&run.join("config.toml"));
            if let (true, Ok(config)) = (model.exists(), config) {
                runs.push((config.run.task.clone(), model));
            }
        }
    }
    let of_task: Vec<&PathBuf> = runs.iter().filter(|(t, _)| t == task).map(|(_, p)| p).collect();
    let whose = if of_task.is_empty() { "all tasks'".to_string() } else { format!("{task}'s") };
    let chosen: Vec<&PathBuf> =
        if of_task.is_empty() { runs.iter().map(|(_, p)| p).collect() } else { of_task };
    let (mut first, mut refit, mut fitted) = (Vec::new(), Vec::new(), 0);
    for path in &chosen {
        let rows = jsonl(path);
        fitted += usize::from(!rows.is_empty());
        for row in rows {
            let (Some(fit), Some(e)) = (row["fit"].as_u64(), row["epochs"].as_f64()) else {
                continue;
            };
            if fit == 1 { first.push(e) } else { refit.push(e) }
        }
    }
    if first.is_empty() || refit.is_empty() {
        return Epochs {
            first: args.first_fit_epochs,
            refit: args.refit_epochs,
            source: format!(
                "assumed {} for the first fit and {} a refit (no --epochs-from run has fits)",
                args.first_fit_epochs, args.refit_epochs
            ),
        };
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    Epochs {
        first: mean(&first),
        refit: mean(&refit),
        source: format!(
            "{:.0} for the first fit and {:.1} a refit, the means of {} {} runs' fits",
            mean(&first),
            mean(&refit),
            fitted,
            whose
        ),
    }
}

/// The median of `values` (a sorted copy; [`stats::median`]).
fn median(values: &[f64]) -> f64 {
    stats::median(&mut values.to_vec())
}

/// Seconds as `min / median` milliseconds.
fn min_median(values: &[f64]) -> String {
    let min = values.iter().copied().fold(f64::INFINITY, f64::min);
    format!("{:.1} / {:.1}", 1e3 * min, 1e3 * median(values))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_through_points_on_a_line() {
        let (a, b) = line(&[(1.0, 3.0), (2.0, 5.0), (4.0, 9.0)]);
        assert!((a - 1.0).abs() < 1e-12 && (b - 2.0).abs() < 1e-12, "{a} {b}");
        assert_eq!(line(&[(5.0, 7.0)]), (7.0, 0.0));
    }

    /// ReW-PE-SAC's iteration costs on HalfCheetah (s at 20k, 50k, 100k, 200k rows) fall a
    /// little with the buffer: noise, so the line kept is their mean, not a fall to zero.
    #[test]
    fn a_cost_line_never_falls() {
        let points = [(2e4, 0.0865), (5e4, 0.0854), (1e5, 0.0859), (2e5, 0.0842)];
        let (a, b) = line(&points);
        assert_eq!(b, 0.0);
        assert!((a - 0.0855).abs() < 1e-12, "{a}");
    }

    /// PE-SAC's epoch costs on HalfCheetah (s at 20k, 50k, 100k, 200k rows): the free line
    /// crosses zero near 4 000 rows, the first fit's buffer; the line kept goes through the
    /// origin, the least-squares one there.
    #[test]
    fn a_cost_line_never_starts_below_zero() {
        let points = [(2e4, 1.706), (5e4, 4.428), (1e5, 8.973), (2e5, 20.986)];
        let (a, b) = line(&points);
        assert_eq!(a, 0.0);
        let through_origin = points.iter().map(|(x, y)| x * y).sum::<f64>()
            / points.iter().map(|(x, _)| x * x).sum::<f64>();
        assert!((b - through_origin).abs() < 1e-15, "{b} {through_origin}");
        assert!(a + b * 5000.0 > 0.4, "the first fit's epoch at 5000 rows costs something");
    }

    /// Fits every `every` steps at a per-epoch cost proportional to the replay size, and a
    /// constant iteration cost, sum to what is counted by hand.
    #[test]
    fn the_prediction_sums_fits_and_iterations() {
        let m = |size: u64| Measured {
            size,
            fill_s_per_step: 1e-3,
            epoch_s: Some(size as f64 * 1e-4),
            iteration_s: vec![0.5, 0.5],
            peak_rss: 0,
        };
        let epochs = Epochs { first: 100.0, refit: 10.0, source: String::new() };
        let p = predict(&[m(2000), m(4000)], &epochs, 1000, 500, 3000);
        // Random: 1000 steps at 1 ms. Fits at 1000 (first), 1500, 2000, 2500, 3000.
        assert!((p.random - 1.0).abs() < 1e-9);
        let fits = 100.0 * 0.1 + 10.0 * (0.15 + 0.2 + 0.25 + 0.3);
        assert!((p.fits - fits).abs() < 1e-9, "{} {fits}", p.fits);
        assert!((p.iterations - 2000.0 * 0.5).abs() < 1e-9);
        // A run that ends within its random steps has neither a fit nor an iteration.
        let short = predict(&[m(2000), m(4000)], &epochs, 1000, 500, 600);
        assert!((short.random - 0.6).abs() < 1e-9, "{}", short.random);
        assert_eq!((short.fits, short.iterations), (0.0, 0.0));
    }
}
