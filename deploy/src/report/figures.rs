//! The report's figures, drawn with plotters into PNG files, per task: evaluation return and
//! real-sample critic loss over env steps for each algorithm, and ReW-PE-SAC's weights (their
//! quartiles over env steps; the median by rollout depth and by `λ_e`). Each line is a mean
//! over seeds and its band the min–max.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::anyhow;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::RunResult;
use super::table::distinct;

const SIZE: (u32, u32) = (960, 600);
const FONT: &str = "sans-serif";

/// Matplotlib's first colours (tab10), one per algorithm in the table's order.
const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Where the font can be: `.deps/fonts/` (deploy/setup.sh puts DejaVu Sans there), then
/// Debian's own copy.
const FONT_FILES: [&str; 2] = [
    concat!(env!("CARGO_MANIFEST_DIR"), "/../.deps/fonts/DejaVuSans.ttf"),
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
];

/// Registers the figures' font once.
fn load_font() -> anyhow::Result<()> {
    static LOADED: OnceLock<Result<(), String>> = OnceLock::new();
    let loaded = LOADED.get_or_init(|| {
        let Some(path) = FONT_FILES.iter().find(|p| Path::new(p).exists()) else {
            return Err("no font for the figures: run deploy/setup.sh, which puts DejaVu Sans \
                        in .deps/fonts"
                .into());
        };
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read {path}: {e}"))?;
        // plotters keeps fonts for the whole process.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font(FONT, FontStyle::Normal, bytes)
            .map_err(|_| format!("{path} is not a font plotters can read"))
    });
    loaded.clone().map_err(|e| anyhow!(e))
}

/// One line of a figure: per bin of env steps, the mean, min and max over the runs that have
/// values there, each run's values averaged within the bin; and how many runs there are.
struct Curve {
    label: String,
    runs: usize,
    points: Vec<(f64, f64, f64, f64)>,
}

/// `series` of several runs, binned by `bin` env steps (1: every step its own, for
/// evaluations, which all runs share; wider for episodes, which end at different steps).
fn curve(label: String, series: &[&[(u64, f64)]], bin: u64) -> Curve {
    let binned: Vec<Vec<(u64, f64)>> = series.iter().map(|s| bin_means(s, bin)).collect();
    let mut steps: Vec<u64> = binned.iter().flat_map(|s| s.iter().map(|p| p.0)).collect();
    steps.sort_unstable();
    steps.dedup();
    let points = steps
        .into_iter()
        .map(|step| {
            let at: Vec<f64> =
                binned.iter().filter_map(|s| s.iter().find(|p| p.0 == step).map(|p| p.1)).collect();
            let mean = at.iter().sum::<f64>() / at.len() as f64;
            let (lo, hi) = at.iter().fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
            (step as f64, mean, lo, hi)
        })
        .collect();
    Curve { label, runs: series.len(), points }
}

/// The mean of `series` within each bin of `bin` env steps, at the bin's end.
fn bin_means(series: &[(u64, f64)], bin: u64) -> Vec<(u64, f64)> {
    let mut out: Vec<(u64, f64, usize)> = Vec::new();
    for &(step, value) in series {
        let end = step.div_ceil(bin) * bin;
        match out.last_mut() {
            Some(last) if last.0 == end => {
                last.1 += value;
                last.2 += 1;
            }
            _ => out.push((end, value, 1)),
        }
    }
    out.into_iter().map(|(end, sum, n)| (end, sum / n as f64)).collect()
}

/// What one figure shows.
struct Figure<'a> {
    title: String,
    x_desc: &'a str,
    /// The x axis's tick labels; `None`: whole env steps, from 0.
    x_ticks: Option<Box<dyn Fn(f64) -> String + 'a>>,
    y_desc: &'a str,
    log_y: bool,
    /// Where the legend covers the least: the curves start high on the left in some figures.
    legend: SeriesLabelPosition,
    curves: Vec<Curve>,
}

/// Draws every figure of `results` into `out`; returns each file with its task.
///
/// # Errors
/// If the font is missing or a file cannot be drawn.
pub fn draw_all(results: &[RunResult], out: &Path) -> anyhow::Result<Vec<(String, PathBuf)>> {
    load_font()?;
    let mut files = Vec::new();
    for task in distinct(results.iter().map(|r| &r.task)) {
        let of_task: Vec<&RunResult> = results.iter().filter(|r| &r.task == task).collect();
        let mut figures = vec![(format!("curves-{task}.png"), learning_curves(task, &of_task))];
        figures.extend(critic_loss(task, &of_task).map(|f| (format!("critic-loss-{task}.png"), f)));
        figures.extend(model_depth(task, &of_task).map(|f| (format!("model-depth-{task}.png"), f)));
        for label in distinct(of_task.iter().map(|r| &r.label)) {
            if let Some(variant) = label.strip_prefix("rew-pe-sac") {
                let runs: Vec<&RunResult> =
                    of_task.iter().copied().filter(|r| &r.label == label).collect();
                for (kind, figure) in weight_figures(task, label, &runs) {
                    figures.push((format!("{kind}-{task}{variant}.png"), figure));
                }
            }
        }
        for (name, figure) in figures {
            let path = out.join(name);
            draw(&figure, &path).map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
            files.push((task.clone(), path));
        }
    }
    Ok(files)
}

/// A curve per algorithm of `pick`'s series, binned by `bin` env steps.
fn per_label(
    runs: &[&RunResult],
    pick: impl Fn(&RunResult) -> &[(u64, f64)],
    bin: u64,
) -> Vec<Curve> {
    distinct(runs.iter().map(|r| &r.label))
        .into_iter()
        .filter_map(|label| {
            let series: Vec<&[(u64, f64)]> = runs
                .iter()
                .filter(|r| &r.label == label)
                .map(|r| pick(r))
                .filter(|s| !s.is_empty())
                .collect();
            (!series.is_empty()).then(|| curve(label.to_string(), &series, bin))
        })
        .collect()
}

fn over_env_steps<'a>(title: String, y_desc: &'a str, curves: Vec<Curve>) -> Figure<'a> {
    Figure {
        title,
        x_desc: "env steps",
        x_ticks: None,
        y_desc,
        log_y: false,
        legend: SeriesLabelPosition::UpperLeft,
        curves,
    }
}

fn learning_curves(task: &str, runs: &[&RunResult]) -> Figure<'static> {
    let curves = per_label(runs, |r| &r.evals, 1);
    let title = format!("{task}: evaluation return");
    over_env_steps(title, "return (mean of the evaluation episodes)", curves)
}

fn critic_loss(task: &str, runs: &[&RunResult]) -> Option<Figure<'static>> {
    let curves = per_label(runs, |r| &r.critic_loss, 1000);
    let title = format!("{task}: critic loss on real samples, per 1000 env steps");
    let figure = over_env_steps(title, "critic loss (log scale)", curves);
    (!figure.curves.is_empty()).then_some(Figure {
        log_y: true,
        legend: SeriesLabelPosition::UpperRight,
        ..figure
    })
}

/// The paper's robustness experiment: learning curves of the model-based runs by the number
/// of hidden layers of their ensemble, if they differ in it.
fn model_depth(task: &str, runs: &[&RunResult]) -> Option<Figure<'static>> {
    let mut depths: Vec<usize> = runs.iter().filter_map(|r| r.model_layers).collect();
    depths.sort_unstable();
    depths.dedup();
    if depths.len() < 2 {
        return None;
    }
    let mut curves = Vec::new();
    for algo in distinct(runs.iter().filter(|r| r.model_layers.is_some()).map(|r| &r.algo)) {
        for &depth in &depths {
            let series: Vec<&[(u64, f64)]> = runs
                .iter()
                .filter(|r| &r.algo == algo && r.model_layers == Some(depth))
                .map(|r| r.evals.as_slice())
                .collect();
            if !series.is_empty() {
                let layers = if depth == 1 { "layer" } else { "layers" };
                let label = format!("{algo}, model of {depth} hidden {layers}");
                curves.push(curve(label, &series, 1));
            }
        }
    }
    let title = format!("{task}: evaluation return by the depth of the model");
    Some(over_env_steps(title, "return (mean of the evaluation episodes)", curves))
}

/// ReW-PE-SAC's (`label`'s) weight figures: quartiles over env steps, the median by depth
/// and by `λ_e`; each with its file's first word.
fn weight_figures<'a>(
    task: &str,
    label: &str,
    runs: &[&'a RunResult],
) -> Vec<(&'static str, Figure<'a>)> {
    let mut figures = Vec::new();
    let quartiles: Vec<Curve> = ["25 %", "median", "75 %"]
        .iter()
        .enumerate()
        .map(|(q, name)| {
            let series: Vec<&[(u64, f64)]> =
                runs.iter().map(|r| r.weight_quartiles[q].as_slice()).collect();
            curve(format!("{name} of the weights"), &series, 250)
        })
        .filter(|c| !c.points.is_empty())
        .collect();
    if !quartiles.is_empty() {
        let title = format!("{task}: {label}'s predicted weights, per 250 env steps");
        let figure = over_env_steps(title, "weight", quartiles);
        figures.push(("weights", Figure { legend: SeriesLabelPosition::UpperRight, ..figure }));
    }
    let integer = |x: f64| match (x - x.round()).abs() < 1e-6 {
        true => format!("{x:.0}"),
        false => String::new(),
    };
    let by_depth: Vec<&[(u64, f64)]> = runs.iter().map(|r| r.weight_by_depth.as_slice()).collect();
    let depth = curve(label.to_string(), &by_depth, 1);
    if !depth.points.is_empty() {
        let title = format!("{task}: {label}'s weights by rollout depth");
        let x_desc = "depth h of the imaginary transition";
        figures.push(("weight-by-depth", profile(title, x_desc, integer, depth)));
    }
    let by_temperature: Vec<&[(u64, f64)]> =
        runs.iter().map(|r| r.weight_by_temperature.as_slice()).collect();
    let temperature = curve(label.to_string(), &by_temperature, 1);
    if let (false, Some(first)) = (temperature.points.is_empty(), runs.first()) {
        let temperatures = first.temperatures.clone();
        let tick = move |x: f64| match integer(x)
            .parse::<usize>()
            .ok()
            .and_then(|i| temperatures.get(i))
        {
            Some(t) => format!("{t}"),
            None => String::new(),
        };
        let title = format!("{task}: {label}'s weights of sets explored with temperature λ_e");
        let x_desc = "λ_e of the probe sets";
        figures.push(("weight-by-temperature", profile(title, x_desc, tick, temperature)));
    }
    figures
}

/// A figure of a median weight over the final window against a profile axis (depth, λ_e)
/// labelled by `ticks`.
fn profile<'a>(
    title: String,
    x_desc: &'a str,
    ticks: impl Fn(f64) -> String + 'a,
    curve: Curve,
) -> Figure<'a> {
    Figure {
        title,
        x_desc,
        x_ticks: Some(Box::new(ticks)),
        y_desc: "median weight, last 5000 env steps",
        log_y: false,
        legend: SeriesLabelPosition::UpperRight,
        curves: vec![curve],
    }
}

fn draw(figure: &Figure, path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let mut pixels = vec![0u8; SIZE.0 as usize * SIZE.1 as usize * 3];
    render(figure, &mut pixels)?;
    write_png(&pixels, path)
}

/// Draws `figure` into RGB `pixels` of [`SIZE`].
fn render(figure: &Figure, pixels: &mut [u8]) -> Result<(), Box<dyn std::error::Error>> {
    let curves = &figure.curves;
    let all = curves.iter().flat_map(|c| c.points.iter());
    let x_max = all.clone().map(|p| p.0).fold(1.0, f64::max);
    // Env steps from 0; a profile (depth, λ_e) with room around its first and last point.
    let x_range = match figure.x_ticks {
        None => 0.0..x_max,
        Some(_) => all.clone().map(|p| p.0).fold(f64::MAX, f64::min) - 0.3..x_max + 0.3,
    };
    let (lo, hi) = all.fold((f64::MAX, f64::MIN), |(l, h), p| (l.min(p.2), h.max(p.3)));
    let root = BitMapBackend::with_buffer(pixels, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(&figure.title, (FONT, 24))
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(84);
    if figure.log_y {
        let (lo, hi) = (lo.max(1e-6) / 1.5, hi.max(1e-6) * 1.5);
        let mut chart = builder.build_cartesian_2d(x_range, (lo..hi).log_scale())?;
        mesh(&mut chart, figure, |y| match y.abs() {
            v if v >= 10.0 => format!("{y:.0}"),
            v if v >= 1.0 => format!("{y:.1}"),
            _ => format!("{y:.3}"),
        })?;
        lines(&mut chart, curves, figure.legend.clone())?;
    } else {
        let margin = ((hi - lo) * 0.08).max(1e-3);
        let mut chart = builder.build_cartesian_2d(x_range, (lo - margin)..(hi + margin))?;
        // Enough decimals that neighbouring ticks differ.
        let digits = (1.0 - (hi - lo).max(1e-9).log10()).ceil().max(0.0) as usize;
        mesh(&mut chart, figure, move |y| format!("{y:.digits$}"))?;
        lines(&mut chart, curves, figure.legend.clone())?;
    }
    root.present()?;
    Ok(())
}

/// Writes RGB `pixels` of [`SIZE`] as a PNG at the encoder's strongest lossless compression
/// (plotters saves with the encoder's defaults, which leaves the figures kept in git larger).
fn write_png(pixels: &[u8], path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut encoder = png::Encoder::new(file, SIZE.0, SIZE.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Best);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    encoder.write_header()?.write_image_data(pixels)?;
    Ok(())
}

type Chart<'a, 'b, Y> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, Y>>;

/// A y axis: linear or logarithmic, over `f64`.
trait YAxis: Ranged<ValueType = f64> + ValueFormatter<f64> {}
impl<Y: Ranged<ValueType = f64> + ValueFormatter<f64>> YAxis for Y {}

fn mesh<'a, 'b: 'a, Y: YAxis>(
    chart: &mut Chart<'a, 'b, Y>,
    figure: &Figure,
    y_format: impl Fn(&f64) -> String,
) -> Result<(), Box<dyn std::error::Error>> {
    let x_format = |x: &f64| match &figure.x_ticks {
        Some(tick) => tick(*x),
        None => format!("{x:.0}"),
    };
    chart
        .configure_mesh()
        .x_desc(figure.x_desc)
        .y_desc(figure.y_desc)
        .x_label_formatter(&x_format)
        .y_label_formatter(&y_format)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()?;
    Ok(())
}

fn lines<'a, 'b: 'a, Y: YAxis>(
    chart: &mut Chart<'a, 'b, Y>,
    curves: &[Curve],
    legend: SeriesLabelPosition,
) -> Result<(), Box<dyn std::error::Error>> {
    // Every band before any line, so that no band veils another algorithm's line.
    for (curve, colour) in curves.iter().zip(COLOURS.iter().cycle()) {
        let band: Vec<(f64, f64)> = curve
            .points
            .iter()
            .map(|p| (p.0, p.3))
            .chain(curve.points.iter().rev().map(|p| (p.0, p.2)))
            .collect();
        chart.draw_series(std::iter::once(Polygon::new(band, colour.mix(0.18).filled())))?;
    }
    for (curve, colour) in curves.iter().zip(COLOURS.iter().cycle()) {
        let line = colour.stroke_width(3);
        let marks = curve.points.iter().map(|p| Circle::new((p.0, p.1), 3, colour.filled()));
        chart.draw_series(marks)?;
        chart
            .draw_series(LineSeries::new(curve.points.iter().map(|p| (p.0, p.1)), line))?
            .label(match curve.runs {
                1 => format!("{} (1 run)", curve.label),
                n => format!("{} (mean and min–max of {n} runs)", curve.label),
            })
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], line));
    }
    chart
        .configure_series_labels()
        .position(legend)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 16))
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_average_within_and_curves_span_the_runs() {
        let a = [(100, 1.0), (900, 3.0), (1000, 5.0), (1500, 7.0)];
        assert_eq!(bin_means(&a, 1000), [(1000, 3.0), (2000, 7.0)]);
        let b = [(400, 11.0), (1800, 1.0)];
        let c = curve("x".into(), &[&a, &b], 1000);
        assert_eq!(c.runs, 2);
        assert_eq!(c.points, [(1000.0, 7.0, 3.0, 11.0), (2000.0, 4.0, 1.0, 7.0)]);
    }
}
