//! The report's figures, drawn with plotters into PNG files: per task, each algorithm's
//! evaluation return over env steps, its mean over seeds as a line and its min–max as a band.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::anyhow;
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

/// One algorithm's curve on one task: per evaluation step, the mean, min and max over the
/// seeds evaluated there, and how many seeds there are.
struct Curve {
    label: String,
    seeds: usize,
    points: Vec<(f64, f64, f64, f64)>,
}

fn curve(label: &str, runs: &[&RunResult]) -> Curve {
    let mut steps: Vec<u64> = runs.iter().flat_map(|r| r.evals.iter().map(|e| e.0)).collect();
    steps.sort_unstable();
    steps.dedup();
    let points = steps
        .into_iter()
        .map(|step| {
            let at: Vec<f64> = runs
                .iter()
                .filter_map(|r| r.evals.iter().find(|e| e.0 == step).map(|e| e.1))
                .collect();
            let mean = at.iter().sum::<f64>() / at.len() as f64;
            let (lo, hi) = at.iter().fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
            (step as f64, mean, lo, hi)
        })
        .collect();
    Curve { label: label.to_string(), seeds: runs.len(), points }
}

/// Draws `curves-<task>.png` for every task in `results`; returns the files.
///
/// # Errors
/// If the font is missing or a file cannot be drawn.
pub fn learning_curves(results: &[RunResult], out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    load_font()?;
    let mut files = Vec::new();
    for task in distinct(results.iter().map(|r| &r.task)) {
        let of_task: Vec<&RunResult> = results.iter().filter(|r| &r.task == task).collect();
        let curves: Vec<Curve> = distinct(of_task.iter().map(|r| &r.label))
            .into_iter()
            .map(|label| {
                let runs: Vec<&RunResult> =
                    of_task.iter().copied().filter(|r| &r.label == label).collect();
                curve(label, &runs)
            })
            .collect();
        let path = out.join(format!("curves-{task}.png"));
        draw_curves(task, &curves, &path)
            .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
        files.push(path);
    }
    Ok(files)
}

fn draw_curves(
    task: &str,
    curves: &[Curve],
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let all = curves.iter().flat_map(|c| c.points.iter());
    let x_max = all.clone().map(|p| p.0).fold(1.0, f64::max);
    let (lo, hi) = all.fold((f64::MAX, f64::MIN), |(l, h), p| (l.min(p.2), h.max(p.3)));
    let margin = ((hi - lo) * 0.08).max(1.0);
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{task}: evaluation return"), (FONT, 26))
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(84)
        .build_cartesian_2d(0.0..x_max, (lo - margin)..(hi + margin))?;
    chart
        .configure_mesh()
        .x_desc("env steps")
        .y_desc("return (mean of the evaluation episodes)")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()?;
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
            .label(format!("{} (mean and min–max of {} seeds)", curve.label, curve.seeds))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], line));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 16))
        .draw()?;
    root.present()?;
    Ok(())
}
