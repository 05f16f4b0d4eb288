//! SVG figures of the strategy evaluation: Fig. 6 (mean steps per strategy
//! with standard deviation) and Fig. 5 (rank of the ground truth after each
//! action, for four example arrangements).

use std::path::Path;

use plotters::prelude::*;

use crate::strategies::{ExampleCurves, Stats};

type PlotResult = Result<(), String>;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

const COLORS: [RGBColor; 5] = [RGBColor(31, 119, 180), RGBColor(255, 127, 14), RGBColor(44, 160, 44), RGBColor(214, 39, 40), RGBColor(148, 103, 189)];

/// The paper's mean steps for prior-aware specification with selection
/// (Sec. IV), drawn as a reference line on Fig. 6.
pub const PAPER_PAS_SELECT_STEPS: f64 = 1.85;

/// Fig. 6: one bar per strategy (plain solid, "+select" lighter), with
/// ±1 standard deviation whiskers, steps counted as the paper counts them
/// (from the first action: demonstrate, specify, select), and the paper's
/// 1.85 for prior-aware specification with selection as a dashed line.
pub fn steps_bar_chart(path: &Path, samples: usize, stats: &[(String, Stats)]) -> PlotResult {
    let root = SVGBackend::new(path, (960, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let top = stats.iter().map(|(_, s)| s.mean + s.sd).fold(PAPER_PAS_SELECT_STEPS, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("Mean steps to teach, counted from the first action ({samples} samples, ±1 sd); line: the paper's {PAPER_PAS_SELECT_STEPS} for PaS+select"),
            ("sans-serif", 17),
        )
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((0..stats.len()).into_segmented(), 0f64..top)
        .map_err(err)?;
    let names: Vec<String> = stats.iter().map(|(n, _)| n.clone()).collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(stats.len())
        .x_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => names.get(*i).cloned().unwrap_or_default(),
            SegmentValue::Last => String::new(),
        })
        .x_label_style(("sans-serif", 13))
        .y_desc("steps (demonstrate, specify, select)")
        .draw()
        .map_err(err)?;
    for (i, (name, s)) in stats.iter().enumerate() {
        let color = COLORS[(i / 2) % COLORS.len()];
        let fill = if name.ends_with("+select") { color.mix(0.45).filled() } else { color.filled() };
        let bar = Rectangle::new([(SegmentValue::Exact(i), 0.0), (SegmentValue::Exact(i + 1), s.mean)], fill);
        chart.draw_series(std::iter::once(bar)).map_err(err)?;
        let whisker = vec![(SegmentValue::CenterOf(i), (s.mean - s.sd).max(0.0)), (SegmentValue::CenterOf(i), s.mean + s.sd)];
        chart.draw_series(std::iter::once(PathElement::new(whisker, BLACK.stroke_width(2)))).map_err(err)?;
        let label = Text::new(format!("{:.2}", s.mean), (SegmentValue::Exact(i), s.mean + s.sd + top * 0.02), ("sans-serif", 13));
        chart.draw_series(std::iter::once(label)).map_err(err)?;
    }
    // Over the bars: the paper's figure to compare with.
    let paper = vec![(SegmentValue::Exact(0), PAPER_PAS_SELECT_STEPS), (SegmentValue::Last, PAPER_PAS_SELECT_STEPS)];
    chart.draw_series(std::iter::once(PathElement::new(paper, BLACK.stroke_width(2)))).map_err(err)?;
    root.present().map_err(err)
}

/// Fig. 5: for each example, the ground truth's rank after each action,
/// one line per strategy (lighter: "+select"), with one legend for the
/// four panels beside them.
pub fn learning_curves(path: &Path, examples: &[ExampleCurves]) -> PlotResult {
    let root = SVGBackend::new(path, (1280, 820)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled("Rank of the ground truth after each teaching action", ("sans-serif", 22)).map_err(err)?;
    let (plots, legend) = root.split_horizontally(1100);
    let strategies: Vec<&String> = examples.first().map(|(_, c)| c.iter().map(|(n, _)| n).collect()).unwrap_or_default();
    for (i, name) in strategies.iter().enumerate() {
        let color = COLORS[(i / 2) % COLORS.len()];
        let style = if name.ends_with("+select") { color.mix(0.6).stroke_width(2) } else { color.stroke_width(3) };
        let y = 60 + 22 * i as i32;
        legend.draw(&PathElement::new(vec![(12, y), (40, y)], style)).map_err(err)?;
        legend.draw(&Text::new(name.to_string(), (48, y - 7), ("sans-serif", 13))).map_err(err)?;
    }
    let panels = plots.split_evenly((2, 2));
    for (panel, (title, curves)) in panels.iter().zip(examples) {
        let max_x = curves.iter().map(|(_, r)| r.len()).max().unwrap_or(1).max(2) - 1;
        let max_rank = curves.iter().flat_map(|(_, r)| r.iter().copied()).max().unwrap_or(1).max(2);
        let mut chart = ChartBuilder::on(panel)
            .caption(title, ("sans-serif", 17))
            .margin(12)
            .x_label_area_size(32)
            .y_label_area_size(44)
            .build_cartesian_2d(0usize..max_x, (1usize..max_rank + 1).log_scale())
            .map_err(err)?;
        chart.configure_mesh().x_desc("actions").y_desc("rank (log)").draw().map_err(err)?;
        for (i, (name, ranks)) in curves.iter().enumerate() {
            let color = COLORS[(i / 2) % COLORS.len()];
            let style = if name.ends_with("+select") { color.mix(0.6).stroke_width(2) } else { color.stroke_width(3) };
            let points: Vec<(usize, usize)> = ranks.iter().copied().enumerate().collect();
            chart.draw_series(LineSeries::new(points, style)).map_err(err)?;
        }
    }
    root.present().map_err(err)
}
