//! The report figures: one panel per task, one line per variant, shaded 95% intervals
//! (figure.png); one panel per task and variant, one line per seed (seed_grid: seeds.png, success;
//! loss.png: training loss); the aggregates; km.png and km.svg (episodes to threshold as a time to
//! event).

use super::Report;
use anyhow::{anyhow, Context, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

mod km;
mod seed_grid;
pub use km::draw_km;
pub use seed_grid::{draw_losses, draw_seeds};

const FONT_FILES: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// A variant's colour by its position; 16 distinct ones (sensitivity has 13 variants).
const PALETTE: [RGBColor; 16] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
    RGBColor(99, 99, 99),
    RGBColor(0, 0, 128),
    RGBColor(128, 0, 0),
    RGBColor(0, 128, 128),
    RGBColor(0, 0, 0),
    RGBColor(204, 163, 0),
    RGBColor(110, 210, 60),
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
    let max_episode = longest_budget(r) as f64;
    let legend_width = legend_width(&r.variants);
    for (panel, task) in panels.iter().zip(&r.tasks) {
        let (w, _) = panel.dim_in_pixel();
        let (plot, legend) = panel.split_horizontally(w.saturating_sub(legend_width));
        let mut chart = ChartBuilder::on(&plot)
            .caption(task, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(0f64..max_episode, 0f64..1.0)
            .map_err(e)?;
        draw_mesh(&mut chart, "episodes".into(), (0, X_LABELS), "success rate").map_err(e)?;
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
        draw_legend_column(&legend, &series).map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// The longest episode budget of the report's runs (at least 1): the x range of the figures.
fn longest_budget(r: &Report) -> u64 {
    r.runs.iter().map(|x| x.budget).max().unwrap_or(1).max(1)
}

/// Writes `path` through a temporary name beside it ("x.png" via "x.png.tmp.png"): `draw`
/// renders into the name it is given, which then replaces `path`.
fn draw_to(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("out");
    let tmp = path.with_extension(format!("{ext}.tmp.{ext}"));
    draw(&tmp).with_context(|| format!("writing {}", path.display()))?;
    std::fs::rename(&tmp, path)?;
    Ok(())
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// plotters' default number of x tick labels, at most.
const X_LABELS: usize = 11;

/// The font of every chart's tick labels.
fn tick_font() -> FontDesc<'static> {
    ("sans-serif", 12).into_font()
}

/// The grid, axis descriptions and tick labels (at most `x_labels` on x) every chart here has.
fn draw_mesh<DB: DrawingBackend>(
    chart: &mut Chart<DB>,
    x_desc: String,
    (x_digits, x_labels): (usize, usize),
    y_desc: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .bold_line_style(BLACK.mix(0.12))
        .x_desc(x_desc)
        .x_labels(x_labels)
        .x_label_formatter(&|x| format!("{x:.*}", x_digits))
        .y_desc(y_desc)
        .label_style(tick_font())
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

/// The legend column's layout in pixels: first row's centre, row pitch, line length, gap to
/// the text, and the margin right of the longest label.
const LEGEND_TOP: i32 = 40;
const LEGEND_ROW: i32 = 16;
const LEGEND_LINE: i32 = 18;
const LEGEND_GAP: i32 = 6;
const LEGEND_MARGIN: u32 = 10;

/// Wide enough for the line, the gap and the widest of `labels` in the tick font.
fn legend_width(labels: &[String]) -> u32 {
    let text = labels
        .iter()
        .map(|l| tick_font().box_size(l).map_or(0, |(w, _)| w))
        .max()
        .unwrap_or(0);
    (LEGEND_LINE + LEGEND_GAP) as u32 + text + LEGEND_MARGIN
}

/// The height a panel needs for a legend column of `entries` rows.
fn legend_height(entries: usize) -> u32 {
    (LEGEND_TOP + LEGEND_ROW * entries as i32) as u32
}

/// One row per series beside the plot, not over it (curves fill any corner a box could take).
fn draw_legend_column<DB: DrawingBackend, S: std::borrow::Borrow<BandSeries>>(
    area: &DrawingArea<DB, Shift>,
    series: &[(S, RGBColor)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    for (row, (s, color)) in series.iter().enumerate() {
        let y = LEGEND_TOP + LEGEND_ROW * row as i32;
        area.draw(&PathElement::new(
            vec![(0, y), (LEGEND_LINE, y)],
            color.stroke_width(2),
        ))?;
        area.draw(&Text::new(
            s.borrow().name.clone(),
            (LEGEND_LINE + LEGEND_GAP, y - 7),
            tick_font(),
        ))?;
    }
    Ok(())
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
    let changes = super::run_count_changes(counts);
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
    draw_mesh(&mut chart, x_desc, (c.x_digits, X_LABELS), c.y_desc).map_err(e)?;
    draw_in_palette_order(&mut chart, &c.series, SeriesLabelPosition::UpperRight).map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

fn write_png(png: &Path, c: &BandChart) -> Result<()> {
    draw_to(png, |tmp| {
        draw_band_chart(BitMapBackend::new(tmp, (760, 480)).into_drawing_area(), c)
    })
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
    let max_episode = longest_budget(r) as f64;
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

/// Draws the figure as PNG and SVG.
pub fn draw(r: &Report, png: &Path, svg: &Path) -> Result<()> {
    register_font()?;
    let cols = r.tasks.len().clamp(1, 3) as u32;
    let rows = r.tasks.len().div_ceil(cols as usize).max(1) as u32;
    let panel = 420 + legend_width(&r.variants);
    let size = (
        (panel * cols).max(640),
        50 + 320.max(legend_height(r.variants.len())) * rows,
    );
    draw_to(png, |tmp| {
        draw_on(BitMapBackend::new(tmp, size).into_drawing_area(), r)
    })?;
    draw_to(svg, |tmp| {
        draw_on(SVGBackend::new(tmp, size).into_drawing_area(), r)
    })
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
    fn no_two_variants_share_a_colour() {
        for (i, a) in PALETTE.iter().enumerate() {
            for b in &PALETTE[i + 1..] {
                assert_ne!(a, b);
            }
        }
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
