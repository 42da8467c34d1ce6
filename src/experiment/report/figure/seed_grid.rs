//! seeds.png and loss.png: a grid of panels, one per task and variant, one line per seed.

use super::{
    draw_in_palette_order, draw_mesh, draw_to, longest_budget, register_font, tick_font,
    BandSeries, X_LABELS,
};
use crate::experiment::report::{Report, RunData};
use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One panel per (task, variant) whose runs have a line, in task then variant order: its title
/// and each such run's line (seed order).
fn per_seed_panels(
    runs: &[RunData],
    tasks: &[String],
    variants: &[String],
    line: impl Fn(&RunData) -> Vec<(f64, f64)>,
) -> Vec<(String, Vec<BandSeries>)> {
    let mut out = Vec::new();
    for task in tasks {
        for variant in variants {
            let mut mine: Vec<(u64, Vec<(f64, f64)>)> = runs
                .iter()
                .filter(|r| &r.task == task && &r.variant == variant)
                .map(|r| (r.seed, line(r)))
                .filter(|(_, points)| !points.is_empty())
                .collect();
            if mine.is_empty() {
                continue;
            }
            mine.sort_by_key(|m| m.0);
            let series = mine
                .into_iter()
                .map(|(seed, points)| BandSeries {
                    name: format!("seed {seed}"),
                    points: points
                        .into_iter()
                        .map(|(x, y)| (x, y, f64::NAN, f64::NAN))
                        .collect(),
                    counts: Vec::new(),
                })
                .collect();
            let title = if tasks.len() == 1 {
                variant.clone()
            } else {
                format!("{task}: {variant}")
            };
            out.push((title, series));
        }
    }
    out
}

/// The panels of seeds.png: each run's smoothed success.
fn seed_panels(
    runs: &[RunData],
    tasks: &[String],
    variants: &[String],
    window: usize,
) -> Vec<(String, Vec<BandSeries>)> {
    per_seed_panels(runs, tasks, variants, |r| {
        r.smoothed(window)
            .into_iter()
            .map(|(e, v)| (e as f64, v))
            .collect()
    })
}

/// The panels of loss.png: log10 of each run's training loss averaged over blocks of `block`
/// episodes. Runs without a loss (a random policy) or with a negative one (PPO's clipped
/// objective, not an error to put on a log scale) have no line; a block whose loss is 0 has
/// no log and no point.
fn loss_panels(
    runs: &[RunData],
    tasks: &[String],
    variants: &[String],
    block: u64,
) -> Vec<(String, Vec<BandSeries>)> {
    per_seed_panels(runs, tasks, variants, |r| {
        if r.losses.iter().any(|(_, l)| *l < 0.0) {
            return Vec::new();
        }
        r.loss_blocks(block)
            .into_iter()
            .filter(|(_, l)| *l > 0.0)
            .map(|(e, l)| (e as f64, l.log10()))
            .collect()
    })
}

/// A grid of panels, one line per seed: seeds.png and loss.png.
struct SeedGrid<'a> {
    title: String,
    y_range: std::ops::Range<f64>,
    y_desc: &'a str,
    panels: Vec<(String, Vec<BandSeries>)>,
}

const TITLE_X: i32 = 12;

fn title_font() -> FontDesc<'static> {
    ("sans-serif", 16).into_font()
}

/// Draws `grid` to `png`, x from 0 to `max_episode`.
fn write_seed_grid(png: &Path, max_episode: u64, grid: &SeedGrid) -> Result<()> {
    register_font()?;
    let cols = grid.panels.len().clamp(1, 4);
    let rows = grid.panels.len().div_ceil(cols).max(1);
    // Wide enough for the title (a one-panel grid would cut it off).
    let title_width = title_font()
        .box_size(&grid.title)
        .map_or(0, |(w, _)| w + 2 * TITLE_X as u32);
    let size = ((320 * cols as u32).max(title_width), 50 + 230 * rows as u32);
    draw_to(png, |tmp| {
        draw_seed_grid_on(
            BitMapBackend::new(tmp, size).into_drawing_area(),
            max_episode as f64,
            grid,
            (rows, cols),
        )
    })
}

/// At most as many x tick labels as fit side by side in `plot_width` pixels, each as wide as
/// the widest ("2000" for 2000 episodes) plus a gap; plotters' default where all fit.
fn x_label_count(plot_width: u32, max_episode: f64) -> usize {
    const GAP: u32 = 6;
    let widest = tick_font()
        .box_size(&format!("{max_episode:.0}"))
        .map_or(0, |(w, _)| w);
    ((plot_width / (widest + GAP)) as usize).clamp(2, X_LABELS)
}

/// seeds.png in `dir`: every run's smoothed greedy success, one panel per task and variant, so
/// that a seed's rise and fall shows where the mean curve would hide it.
pub fn draw_seeds(r: &Report, dir: &Path) -> Result<()> {
    let grid = SeedGrid {
        title: format!(
            "{}: greedy success rate of every seed, smoothed over {} evaluations",
            r.name, r.window
        ),
        y_range: 0.0..1.0,
        y_desc: "success rate",
        panels: seed_panels(&r.runs, &r.tasks, &r.variants, r.window),
    };
    write_seed_grid(&dir.join("seeds.png"), longest_budget(r), &grid)
}

/// Episodes per point of loss.png: about 20 points over the longest budget.
fn loss_block(r: &Report) -> u64 {
    (longest_budget(r) / 20).max(1)
}

/// loss.png in `dir`: every run's training loss (log10 of block means), one panel per task and
/// variant, beside seeds.png (in the sensitivity study a collapse comes with a growing loss).
/// Not written when no run has a loss. Returns whether it was written.
pub fn draw_losses(r: &Report, dir: &Path) -> Result<bool> {
    let block = loss_block(r);
    let panels = loss_panels(&r.runs, &r.tasks, &r.variants, block);
    let ys = || {
        panels
            .iter()
            .flat_map(|p| &p.1)
            .flat_map(|s| &s.points)
            .map(|p| p.1)
    };
    let (Some(lo), Some(hi)) = (ys().min_by(f64::total_cmp), ys().max_by(f64::total_cmp)) else {
        return Ok(false);
    };
    let (lo, hi) = (lo.floor(), hi.ceil());
    let grid = SeedGrid {
        title: format!(
            "{}: training loss of every seed (train.csv mean_loss, means over {block} episodes)",
            r.name
        ),
        y_range: lo..hi.max(lo + 1.0),
        y_desc: "log10 of the loss",
        panels,
    };
    write_seed_grid(&dir.join("loss.png"), longest_budget(r), &grid)?;
    Ok(true)
}

fn draw_seed_grid_on<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    max_episode: f64,
    grid: &SeedGrid,
    (rows, cols): (usize, usize),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e =
        |x: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing {} failed: {x:?}", grid.title);
    root.fill(&WHITE).map_err(e)?;
    let (title_area, body) = root.split_vertically(50);
    title_area
        .draw(&Text::new(
            grid.title.clone(),
            (TITLE_X, 14),
            title_font().color(&BLACK),
        ))
        .map_err(e)?;
    for (area, (title, series)) in body.split_evenly((rows, cols)).iter().zip(&grid.panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 14))
            .margin(6)
            .x_label_area_size(30)
            .y_label_area_size(40)
            .build_cartesian_2d(0f64..max_episode, grid.y_range.clone())
            .map_err(e)?;
        let x_labels = x_label_count(chart.plotting_area().dim_in_pixel().0, max_episode);
        draw_mesh(&mut chart, "episodes".into(), (0, x_labels), grid.y_desc).map_err(e)?;
        draw_in_palette_order(&mut chart, series, SeriesLabelPosition::UpperLeft).map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The labels plotters places over 0..max in a 320-pixel panel's plot never overlap, and a
    /// panel with room keeps the default count.
    #[test]
    fn tick_labels_fit_their_panel() {
        use plotters::coord::ranged1d::Ranged;
        use plotters::coord::types::RangedCoordf64;
        register_font().unwrap();
        let plot_width = 320 - 40 - 2 * 6;
        for max in [50.0, 100.0, 500.0, 1000.0, 2000.0, 30000.0] {
            let n = x_label_count(plot_width, max);
            let ticks = RangedCoordf64::from(0.0..max).key_points(n);
            let widest = tick_font().box_size(&format!("{max:.0}")).unwrap().0;
            assert!(ticks.len() >= 2, "{max}: {ticks:?}");
            assert!(
                ticks.len() as u32 * widest < plot_width,
                "{max}: {} labels of {widest} px in {plot_width} px",
                ticks.len()
            );
        }
        assert_eq!(x_label_count(plot_width, 50.0), X_LABELS);
        assert!(x_label_count(plot_width, 2000.0) < X_LABELS);
        assert_eq!(x_label_count(4 * plot_width, 2000.0), X_LABELS);
    }

    #[test]
    fn a_one_panel_grid_is_wide_enough_for_its_title() {
        let dir = std::env::temp_dir().join(format!("panda_rl_seed_grid_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let png_path = dir.join("grid.png");
        let grid = SeedGrid {
            title: format!("study: {}", "a long title ".repeat(8)),
            y_range: 0.0..1.0,
            y_desc: "y",
            panels: vec![("task: variant".into(), Vec::new())],
        };
        write_seed_grid(&png_path, 100, &grid).unwrap();
        let decoder = png::Decoder::new(std::fs::File::open(&png_path).unwrap());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let frame = reader.next_frame(&mut buf).unwrap();
        assert_eq!(frame.color_type, png::ColorType::Rgb);
        let (w, h) = (frame.width as usize, frame.height as usize);
        assert_eq!(h, 50 + 230);
        // The rightmost inked pixel of the title band keeps a margin to the right edge.
        let rightmost = (0..40)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| buf[3 * (y * w + x)..3 * (y * w + x) + 3] != [255, 255, 255])
            .map(|(x, _)| x)
            .max()
            .expect("the title is drawn");
        assert!(
            w > 320 && rightmost + 8 < w,
            "width {w}, title ends at {rightmost}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
    #[test]
    fn seed_panels_hold_each_runs_smoothed_curve_per_task_and_variant() {
        let run = |task: &str, variant: &str, seed: u64, xs: &[f64]| RunData {
            task: task.into(),
            variant: variant.into(),
            seed,
            budget: 30,
            evals: xs
                .iter()
                .enumerate()
                .map(|(i, x)| (10 * (i as u64 + 1), *x))
                .collect(),
            successes: xs.iter().map(|x| (4.0 * x) as u64).collect(),
            eval_episodes: 4,
            episodes_done: 30,
            env_steps: 0,
            wall_seconds: 0.0,
            losses: Vec::new(),
            notes: Vec::new(),
        };
        let runs = [
            run("t2", "a", 1, &[1.0, 0.0, 0.0]),
            run("t1", "a", 1, &[0.0, 1.0, 0.5]),
            run("t1", "a", 0, &[0.25, 0.5, 0.75]),
            run("t1", "b", 0, &[]),
        ];
        let names = |xs: &[&str]| xs.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let panels = seed_panels(&runs, &names(&["t1", "t2"]), &names(&["a", "b"]), 2);
        // b has no evaluations yet: no panel; t1's seeds in seed order.
        let titles: Vec<&str> = panels.iter().map(|p| p.0.as_str()).collect();
        assert_eq!(titles, ["t1: a", "t2: a"]);
        let lines = |i: usize| -> Vec<(String, Vec<(f64, f64)>)> {
            panels[i]
                .1
                .iter()
                .map(|s| {
                    (
                        s.name.clone(),
                        s.points.iter().map(|p| (p.0, p.1)).collect(),
                    )
                })
                .collect()
        };
        // Trailing means over 2 evaluations, by hand.
        assert_eq!(
            lines(0),
            [
                (
                    "seed 0".to_string(),
                    vec![(10.0, 0.25), (20.0, 0.375), (30.0, 0.625)]
                ),
                (
                    "seed 1".to_string(),
                    vec![(10.0, 0.0), (20.0, 0.5), (30.0, 0.75)]
                ),
            ]
        );
        assert_eq!(
            lines(1),
            [(
                "seed 1".to_string(),
                vec![(10.0, 1.0), (20.0, 0.5), (30.0, 0.0)]
            )]
        );
        // One task: the panels are named by variant alone.
        let one = seed_panels(&runs[1..3], &names(&["t1"]), &names(&["a"]), 1);
        assert_eq!(one[0].0, "a");
    }

    #[test]
    fn loss_panels_hold_log10_of_block_means_and_skip_runs_without_a_loss() {
        let run = |variant: &str, seed: u64, losses: &[(u64, f64)]| RunData {
            task: "t".into(),
            variant: variant.into(),
            seed,
            budget: 7,
            evals: vec![(7, 0.0)],
            successes: vec![0],
            eval_episodes: 1,
            episodes_done: 7,
            env_steps: 0,
            wall_seconds: 0.0,
            losses: losses.to_vec(),
            notes: Vec::new(),
        };
        // Episodes 1-3 have no loss yet (learning starts); blocks of 3 episodes: 4-6, 7.
        let a = run(
            "a",
            0,
            &[(4, 1.0), (5, 10.0), (6, 100.0 - 11.0), (7, 1000.0)],
        );
        // A loss of 0 has no log and is left out; the block 1-3 holds 0.5 and 1.5.
        let b = run("a", 1, &[(1, 0.5), (3, 1.5), (4, 0.0), (5, 0.0)]);
        let none = run("b", 0, &[]);
        // One negative loss, though its block mean (1.5) is positive.
        let negative = run("b", 1, &[(1, 2.0), (2, 3.0), (3, -0.5)]);
        assert_eq!(a.loss_blocks(3), [(6, 100.0 / 3.0), (7, 1000.0)]);
        assert_eq!(b.loss_blocks(3), [(3, 1.0), (5, 0.0)]);
        let names = |xs: &[&str]| xs.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let panels = loss_panels(
            &[b, none, negative, a],
            &names(&["t"]),
            &names(&["a", "b"]),
            3,
        );
        assert_eq!(
            panels.len(),
            1,
            "variant b has no loss or a negative one: no panel"
        );
        assert_eq!(panels[0].0, "a");
        let lines: Vec<(String, Vec<(f64, f64)>)> = panels[0]
            .1
            .iter()
            .map(|s| {
                (
                    s.name.clone(),
                    s.points.iter().map(|p| (p.0, p.1)).collect(),
                )
            })
            .collect();
        assert_eq!(
            lines,
            [
                (
                    "seed 0".to_string(),
                    vec![(6.0, (100.0f64 / 3.0).log10()), (7.0, 3.0)]
                ),
                ("seed 1".to_string(), vec![(3.0, 0.0)]),
            ]
        );
    }
}
