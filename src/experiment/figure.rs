//! The report figures: one panel per task, one line per variant, shaded 95% intervals
//! (figure.png); one panel per task and variant, one line per seed (seeds.png: success;
//! loss.png: training loss); the aggregates.

use super::report::{Report, RunData};
use anyhow::{anyhow, Context, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

const FONT_FILES: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn register_font() -> Result<()> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        let path = FONT_FILES
            .iter()
            .find(|p| Path::new(p).exists())
            .ok_or_else(|| {
                "no DejaVu Sans font found for figures: install fonts-dejavu-core (scripts/setup.sh does it)"
                    .to_string()
            })?;
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read {path}: {e}"))?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{path} is not a usable font"))
    })
    .clone()
    .map_err(|e| anyhow!(e))
}

fn draw_on<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, r: &Report) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing the figure failed: {x:?}");
    root.fill(&WHITE).map_err(e)?;
    let (title_area, body) = root.split_vertically(50);
    let seeds = r.summaries.iter().map(|s| s.seeds).max().unwrap_or(0);
    let (w, _) = title_area.dim_in_pixel();
    let centre = |text: &str, y: i32, size: u32| {
        Text::new(
            text.to_string(),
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
        .draw(&centre(&format!("{}: greedy success rate", r.name), 6, 18))
        .map_err(e)?;
    title_area
        .draw(&centre(
            &format!(
                "mean of up to {seeds} seeds, shaded 95% Student-t interval, each seed smoothed over {} evaluations",
                r.window
            ),
            30,
            12,
        ))
        .map_err(e)?;
    let cols = r.tasks.len().clamp(1, 3);
    let rows = r.tasks.len().div_ceil(cols);
    let panels = body.split_evenly((rows, cols));
    let max_episode = r.runs.iter().map(|x| x.budget).max().unwrap_or(1).max(1) as f64;
    for (panel, task) in panels.iter().zip(&r.tasks) {
        let mut chart = ChartBuilder::on(panel)
            .caption(task, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(0f64..max_episode, 0f64..1.0)
            .map_err(e)?;
        draw_mesh(&mut chart, "episodes".into(), 0, "success rate").map_err(e)?;
        // A variant keeps its colour in every panel, also where it has no curve yet.
        let series: Vec<(BandSeries, RGBColor)> = r
            .variants
            .iter()
            .enumerate()
            .filter_map(|(i, variant)| {
                let curve = r.curves.get(&(task.clone(), variant.clone()))?;
                let series = BandSeries {
                    name: variant.clone(),
                    points: curve
                        .iter()
                        .map(|p| (p.episode as f64, p.ci.mean, p.ci.lo, p.ci.hi))
                        .collect(),
                    counts: curve.iter().map(|p| (p.episode, p.ci.n)).collect(),
                };
                Some((series, PALETTE[i % PALETTE.len()]))
            })
            .collect();
        draw_band_series(&mut chart, &series).map_err(e)?;
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft).map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The grid, axis descriptions and tick labels every chart here has.
fn draw_mesh<DB: DrawingBackend>(
    chart: &mut Chart<DB>,
    x_desc: String,
    x_digits: usize,
    y_desc: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .bold_line_style(BLACK.mix(0.12))
        .x_desc(x_desc)
        .x_label_formatter(&|x| format!("{x:.*}", x_digits))
        .y_desc(y_desc)
        .label_style(("sans-serif", 12))
        .draw()
}

/// Every series' (lo, hi) interval shaded (clipped to [0, 1], points without one left out),
/// then every (x, value) line with a legend entry and the marks where its run count changes:
/// the lines go on top so that no band tints another series' line.
fn draw_band_series<DB: DrawingBackend, S: std::borrow::Borrow<BandSeries>>(
    chart: &mut Chart<DB>,
    series: &[(S, RGBColor)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let ok = |p: &&(f64, f64, f64, f64)| !p.2.is_nan() && !p.3.is_nan();
    for (s, color) in series {
        let s = s.borrow();
        let band: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(ok)
            .map(|p| (p.0, p.3.min(1.0)))
            .chain(
                s.points
                    .iter()
                    .rev()
                    .filter(ok)
                    .map(|p| (p.0, p.2.max(0.0))),
            )
            .collect();
        if band.len() >= 3 {
            chart.draw_series(std::iter::once(Polygon::new(band, color.mix(0.18))))?;
        }
    }
    for (s, color) in series {
        let (s, color) = (s.borrow(), *color);
        chart
            .draw_series(LineSeries::new(
                s.points.iter().map(|p| (p.0, p.1)),
                color.stroke_width(2),
            ))?
            .label(&s.name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
        let xy = s.points.iter().map(|p| (p.0, p.1)).collect();
        mark_count_changes(chart, xy, &s.counts, color)?;
    }
    Ok(())
}

/// `series` coloured by their position in the palette, then the legend at `position`.
fn draw_in_palette_order<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    series: &[BandSeries],
    position: SeriesLabelPosition,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let coloured: Vec<_> = series
        .iter()
        .enumerate()
        .map(|(i, s)| (s, PALETTE[i % PALETTE.len()]))
        .collect();
    draw_band_series(chart, &coloured)?;
    draw_legend(chart, position)
}

/// The legend box, at `position`.
fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK.mix(0.3))
        .label_font(("sans-serif", 12))
        .draw()
}

/// Where a curve's number of runs changes (after its first point): a dot and "n = k".
fn mark_count_changes<DB: DrawingBackend>(
    chart: &mut Chart<DB>,
    xy: Vec<(f64, f64)>,
    counts: &[(u64, usize)],
    color: RGBColor,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let changes = super::report::run_count_changes(counts);
    for (episode, n) in changes.iter().skip(1) {
        let Some(&(x, y)) = xy.iter().find(|p| p.0 == *episode as f64) else {
            continue;
        };
        if y.is_nan() {
            continue;
        }
        chart.draw_series(std::iter::once(Circle::new((x, y), 3, color.filled())))?;
        chart.draw_series(std::iter::once(Text::new(
            format!("n = {n}"),
            (x, y),
            ("sans-serif", 11).into_font().color(&color).pos(
                plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Right,
                    plotters::style::text_anchor::VPos::Bottom,
                ),
            ),
        )))?;
    }
    Ok(())
}

/// One series of a band chart: name, (x, value, lo, hi) points, and runs behind each point.
struct BandSeries {
    name: String,
    points: Vec<(f64, f64, f64, f64)>,
    counts: Vec<(u64, usize)>,
}

struct BandChart<'a> {
    title: &'a str,
    subtitle: String,
    x_desc: &'a str,
    y_desc: &'a str,
    x_max: f64,
    /// Decimals of the x-axis labels.
    x_digits: usize,
    series: Vec<BandSeries>,
}

fn draw_band_chart<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &BandChart) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing the figure failed: {x:?}");
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(c.title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0f64..c.x_max.max(1e-9), 0f64..1.0)
        .map_err(e)?;
    let x_desc = format!("{}    ({})", c.x_desc, c.subtitle);
    draw_mesh(&mut chart, x_desc, c.x_digits, c.y_desc).map_err(e)?;
    draw_in_palette_order(&mut chart, &c.series, SeriesLabelPosition::UpperRight).map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

fn write_png(png: &Path, c: &BandChart) -> Result<()> {
    let tmp = png.with_extension("png.tmp.png");
    draw_band_chart(BitMapBackend::new(&tmp, (760, 480)).into_drawing_area(), c)
        .with_context(|| format!("writing {}", png.display()))?;
    std::fs::rename(&tmp, png)?;
    Ok(())
}

/// profiles.png (performance profiles) and iqm_curves.png (IQM over training) in `dir`.
pub fn draw_aggregates(r: &Report, dir: &Path) -> Result<()> {
    register_font()?;
    let s = &r.stats;
    let profiles = BandChart {
        title: &format!("{}: performance profiles", r.name),
        subtitle: format!(
            "final success of finished runs; 95% stratified bootstrap, {} resamples",
            s.resamples
        ),
        x_desc: "success threshold tau",
        y_desc: "fraction of runs with score > tau",
        x_max: 1.0,
        x_digits: 1,
        series: s
            .variants
            .iter()
            .filter(|v| !v.profile.is_empty())
            .map(|v| BandSeries {
                name: format!("{} ({} runs)", v.variant, v.runs),
                points: s
                    .taus
                    .iter()
                    .zip(&v.profile)
                    .map(|(t, i)| (*t, i.point, i.lo, i.hi))
                    .collect(),
                counts: Vec::new(),
            })
            .collect(),
    };
    write_png(&dir.join("profiles.png"), &profiles)?;
    let max_episode = r.runs.iter().map(|x| x.budget).max().unwrap_or(1).max(1) as f64;
    let curves = BandChart {
        title: &format!("{}: IQM of the smoothed success over all tasks", r.name),
        subtitle: format!(
            "95% stratified bootstrap, {} resamples; n = runs",
            s.resamples
        ),
        x_desc: "episodes",
        y_desc: "IQM success rate",
        x_max: max_episode,
        x_digits: 0,
        series: s
            .variants
            .iter()
            .filter(|v| !v.iqm_curve.is_empty())
            .map(|v| BandSeries {
                name: v.variant.clone(),
                points: v
                    .iqm_curve
                    .iter()
                    .map(|(e, _, _, i)| (*e as f64, i.point, i.lo, i.hi))
                    .collect(),
                counts: v.iqm_curve.iter().map(|(e, n, _, _)| (*e, *n)).collect(),
            })
            .collect(),
    };
    write_png(&dir.join("iqm_curves.png"), &curves)?;
    Ok(())
}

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

fn write_seed_grid(png: &Path, r: &Report, grid: &SeedGrid) -> Result<()> {
    let cols = grid.panels.len().clamp(1, 4);
    let rows = grid.panels.len().div_ceil(cols).max(1);
    let size = (320 * cols as u32, 50 + 230 * rows as u32);
    let tmp = png.with_extension("png.tmp.png");
    draw_seed_grid_on(
        BitMapBackend::new(&tmp, size).into_drawing_area(),
        r,
        grid,
        (rows, cols),
    )
    .with_context(|| format!("writing {}", png.display()))?;
    std::fs::rename(&tmp, png)?;
    Ok(())
}

/// seeds.png in `dir`: every run's smoothed greedy success, one panel per task and variant, so
/// that a seed's rise and fall shows where the mean curve would hide it.
pub fn draw_seeds(r: &Report, dir: &Path) -> Result<()> {
    register_font()?;
    let grid = SeedGrid {
        title: format!(
            "{}: greedy success rate of every seed, smoothed over {} evaluations",
            r.name, r.window
        ),
        y_range: 0.0..1.0,
        y_desc: "success rate",
        panels: seed_panels(&r.runs, &r.tasks, &r.variants, r.window),
    };
    write_seed_grid(&dir.join("seeds.png"), r, &grid)
}

/// Episodes per point of loss.png: about 20 points over the longest budget.
pub fn loss_block(r: &Report) -> u64 {
    (r.runs.iter().map(|x| x.budget).max().unwrap_or(1) / 20).max(1)
}

/// loss.png in `dir`: every run's training loss (log10 of block means), one panel per task and
/// variant, beside seeds.png (in the sensitivity study a collapse comes with a growing loss).
/// Not written when no run has a loss. Returns whether it was written.
pub fn draw_losses(r: &Report, dir: &Path) -> Result<bool> {
    register_font()?;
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
    write_seed_grid(&dir.join("loss.png"), r, &grid)?;
    Ok(true)
}

fn draw_seed_grid_on<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    r: &Report,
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
            (12, 14),
            ("sans-serif", 16).into_font().color(&BLACK),
        ))
        .map_err(e)?;
    let max_episode = r.runs.iter().map(|x| x.budget).max().unwrap_or(1).max(1) as f64;
    for (area, (title, series)) in body.split_evenly((rows, cols)).iter().zip(&grid.panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 14))
            .margin(6)
            .x_label_area_size(30)
            .y_label_area_size(40)
            .build_cartesian_2d(0f64..max_episode, grid.y_range.clone())
            .map_err(e)?;
        draw_mesh(&mut chart, "episodes".into(), 0, grid.y_desc).map_err(e)?;
        draw_in_palette_order(&mut chart, series, SeriesLabelPosition::UpperLeft).map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// Draws the figure as PNG and SVG.
pub fn draw(r: &Report, png: &Path, svg: &Path) -> Result<()> {
    register_font()?;
    let cols = r.tasks.len().clamp(1, 3) as u32;
    let rows = r.tasks.len().div_ceil(cols as usize).max(1) as u32;
    let size = ((420 * cols).max(640), 50 + 320 * rows);
    let tmp_png = png.with_extension("png.tmp.png");
    draw_on(BitMapBackend::new(&tmp_png, size).into_drawing_area(), r)
        .with_context(|| format!("writing {}", png.display()))?;
    std::fs::rename(&tmp_png, png)?;
    let tmp_svg = svg.with_extension("svg.tmp.svg");
    draw_on(SVGBackend::new(&tmp_svg, size).into_drawing_area(), r)
        .with_context(|| format!("writing {}", svg.display()))?;
    std::fs::rename(&tmp_svg, svg)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Renders a band chart into memory: (width, RGB bytes).
    fn render(c: &BandChart) -> (u32, Vec<u8>) {
        register_font().unwrap();
        let (w, h) = (400u32, 300u32);
        let mut buf = vec![0u8; (w * h * 3) as usize];
        draw_band_chart(
            BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(),
            c,
        )
        .unwrap();
        (w, buf)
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

    #[test]
    fn a_later_series_band_does_not_tint_an_earlier_series_line() {
        // Series 0: a flat line at 0.5 without a band; series 1: a band over the whole chart.
        let line = |value: f64, lo: f64, hi: f64| BandSeries {
            name: format!("at {value}"),
            points: (0..=10).map(|x| (x as f64, value, lo, hi)).collect(),
            counts: Vec::new(),
        };
        let chart = BandChart {
            title: "t",
            subtitle: String::new(),
            x_desc: "x",
            y_desc: "y",
            x_max: 10.0,
            x_digits: 0,
            series: vec![line(0.5, f64::NAN, f64::NAN), line(0.9, 0.0, 1.0)],
        };
        let (w, buf) = render(&chart);
        // The column a third of the way across crosses series 0's line, inside series 1's band
        // and clear of the legend (upper right).
        let x = (w / 3) as usize;
        let rows = buf.len() / (w as usize * 3);
        let pixel = |y: usize| {
            let i = (y * w as usize + x) * 3;
            RGBColor(buf[i], buf[i + 1], buf[i + 2])
        };
        let pure = (0..rows).filter(|&y| pixel(y) == PALETTE[0]).count();
        assert!(pure >= 1, "series 0's line is not drawn in its own colour");
        // And the band is there: series 1's red, faded over white, fills part of the column.
        assert!(
            (0..rows).any(|y| {
                let RGBColor(r, g, b) = pixel(y);
                r > 240 && g < 235 && g == b
            }),
            "series 1's band is missing"
        );
    }
}
