//! km.png and km.svg: per task, the Kaplan-Meier estimate of the fraction of each variant's
//! finished seeds whose smoothed success has reached the threshold by each episode.

use super::{
    draw_band_series, draw_legend_column, draw_mesh, draw_to, legend_height, legend_width,
    longest_budget, register_font, tick_font, BandSeries, PALETTE, X_LABELS,
};
use crate::experiment::report::{Report, TimeToEvent};
use crate::experiment::survival::band;
use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// The fraction reached, 1 - S, as a step line from episode 0 to `end`: (episode, fraction,
/// lower, upper) with the pointwise log-log band.
fn fraction_reached(t: &TimeToEvent, end: u64) -> Vec<(f64, f64, f64, f64)> {
    let mut points = vec![(0.0, 0.0, 0.0, 0.0)];
    let mut last = (0.0, 0.0, 0.0);
    for step in &t.steps {
        let (lower, upper) = band(step);
        let x = step.episode as f64;
        points.push((x, last.0, last.1, last.2));
        last = (1.0 - step.survival, 1.0 - upper, 1.0 - lower);
        points.push((x, last.0, last.1, last.2));
    }
    let end = end.max(t.steps.last().map_or(0, |s| s.episode)) as f64;
    points.push((end, last.0, last.1, last.2));
    points
}

fn draw_on<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, r: &Report) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing km failed: {x:?}");
    root.fill(&WHITE).map_err(e)?;
    let (title_area, body) = root.split_vertically(50);
    let (w, _) = title_area.dim_in_pixel();
    let centre = |text: String, y: i32, size: u32| {
        Text::new(
            text,
            (w as i32 / 2, y),
            ("sans-serif", size).into_font().color(&BLACK).pos(
                plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Top,
                ),
            ),
        )
    };
    title_area
        .draw(&centre(
            format!(
                "{}: fraction of seeds whose smoothed success reached {}",
                r.name, r.threshold
            ),
            6,
            18,
        ))
        .map_err(e)?;
    title_area
        .draw(&centre(SUBTITLE.into(), 30, 12))
        .map_err(e)?;
    let cols = r.tasks.len().clamp(1, 3);
    let rows = r.tasks.len().div_ceil(cols);
    let max_episode = longest_budget(r);
    let legend_width = legend_width(&legend_labels(r));
    for (panel, task) in body.split_evenly((rows, cols)).iter().zip(&r.tasks) {
        let (w, _) = panel.dim_in_pixel();
        let (plot, legend) = panel.split_horizontally(w.saturating_sub(legend_width));
        let mut chart = ChartBuilder::on(&plot)
            .caption(task, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(0f64..max_episode as f64, 0f64..1.0)
            .map_err(e)?;
        draw_mesh(
            &mut chart,
            "episodes".into(),
            (0, X_LABELS),
            "fraction reached",
        )
        .map_err(e)?;
        // A variant keeps its colour in every panel, as in figure.png.
        let series: Vec<(BandSeries, RGBColor)> = r
            .variants
            .iter()
            .enumerate()
            .filter_map(|(i, variant)| {
                let s = r
                    .summaries
                    .iter()
                    .find(|s| &s.task == task && &s.variant == variant)
                    .filter(|s| s.seeds > 0)?;
                let series = BandSeries {
                    name: label(variant, s.reached, s.seeds),
                    points: fraction_reached(&s.time_to_event, max_episode),
                    counts: Vec::new(),
                };
                Some((series, PALETTE[i % PALETTE.len()]))
            })
            .collect();
        draw_band_series(&mut chart, &series).map_err(e)?;
        draw_legend_column(&legend, &series).map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

fn label(variant: &str, reached: usize, seeds: usize) -> String {
    format!("{variant} ({reached}/{seeds})")
}

/// The longest legend entry a variant can have in any panel.
fn legend_labels(r: &Report) -> Vec<String> {
    let seeds = r.summaries.iter().map(|s| s.seeds).max().unwrap_or(0);
    r.variants.iter().map(|v| label(v, seeds, seeds)).collect()
}

const SUBTITLE: &str = "Kaplan-Meier, finished runs; a seed that never reached it is censored \
                        at its last evaluation; shaded: pointwise 95% log-log interval";

/// Draws km.png and km.svg into `dir`.
pub fn draw_km(r: &Report, dir: &Path) -> Result<()> {
    register_font()?;
    let cols = r.tasks.len().clamp(1, 3) as u32;
    let rows = r.tasks.len().div_ceil(cols as usize).max(1) as u32;
    // Wide enough for the subtitle (one panel alone would cut it off).
    let subtitle = tick_font().box_size(SUBTITLE).map_or(0, |(w, _)| w + 24);
    let panel = 420 + legend_width(&legend_labels(r));
    let size = (
        (panel * cols).max(640).max(subtitle),
        50 + 320.max(legend_height(r.variants.len())) * rows,
    );
    draw_to(&dir.join("km.png"), |tmp| {
        draw_on(BitMapBackend::new(tmp, size).into_drawing_area(), r)
    })?;
    draw_to(&dir.join("km.svg"), |tmp| {
        draw_on(SVGBackend::new(tmp, size).into_drawing_area(), r)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::survival::{kaplan_meier, median, Observation};

    #[test]
    fn the_fraction_reached_steps_up_at_each_event_and_runs_to_the_end() {
        let observations: Vec<Observation> = [(20, true), (40, true), (40, false), (60, false)]
            .iter()
            .map(|&(episode, reached)| Observation { episode, reached })
            .collect();
        let steps = kaplan_meier(&observations);
        let t = TimeToEvent {
            median: median(&steps),
            steps,
            observations,
            tau: 100,
            restricted_mean: crate::experiment::rliable::Interval {
                point: 0.0,
                lo: 0.0,
                hi: 0.0,
            },
            ratio_to_baseline: None,
            log_rank: None,
        };
        let line: Vec<(f64, f64)> = fraction_reached(&t, 100)
            .iter()
            .map(|p| (p.0, p.1))
            .collect();
        // S = 3/4 after 20 (4 at risk, 1 event), 3/4 * 2/3 = 1/2 after 40 (3 at risk, 1 event).
        assert_eq!(
            line,
            [
                (0.0, 0.0),
                (20.0, 0.0),
                (20.0, 0.25),
                (40.0, 0.25),
                (40.0, 1.0 - 0.75 * (2.0 / 3.0)),
                (100.0, 1.0 - 0.75 * (2.0 / 3.0))
            ]
        );
        // The band holds the line.
        for p in fraction_reached(&t, 100) {
            assert!(p.2 <= p.1 && p.1 <= p.3, "{p:?}");
        }
    }
}
