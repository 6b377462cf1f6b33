//! PNG figures of a run: loss curves and validation metrics (plotters: axes, ticks, legend),
//! sample grids (`image`).
//!
//! Text needs a TrueType font: `SLR_FONT` names one, else the first of the usual system fonts
//! (DejaVu Sans, Liberation Sans, ...) found; without any, the charts are drawn without text.

use std::path::Path;
use std::sync::OnceLock;

use image::RgbImage;
use plotters::coord::combinators::IntoLogRange;
use plotters::prelude::*;

use crate::{Error, Result};

mod grid;

pub use grid::{MIN_TILE, flow_grid, sample_grid};

/// Pixel size of one chart panel.
const PANEL: (u32, u32) = (720, 400);

/// The series' colours (matplotlib's tab10).
const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Font files tried in order after `SLR_FONT`.
const SYSTEM_FONTS: [&str; 6] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/Library/Fonts/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

/// Whether a font is registered for the charts' text (looked for once per process).
pub fn text_available() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        let candidates = std::env::var_os("SLR_FONT")
            .map(std::path::PathBuf::from)
            .into_iter()
            .chain(SYSTEM_FONTS.iter().map(std::path::PathBuf::from));
        for path in candidates {
            if let Ok(bytes) = std::fs::read(&path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        tracing::warn!("no TrueType font found (set SLR_FONT): plots are drawn without text");
        false
    })
}

/// One panel of a figure: a title, the y axis' name and scale, and named (x, y) series.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Shown above the chart.
    pub title: String,
    /// The y axis' label (the x axis is the iteration).
    pub y_label: String,
    /// A logarithmic y axis (losses), when every value is positive and they span a decade
    /// (else linear, so that a negative term, e.g. a hinge GAN's, is shown as it is).
    pub log_y: bool,
    /// Draw each series raw (faint) with a moving average over it, when it has many points.
    pub smooth: bool,
    /// `(name, points)`, drawn in order with [`COLOURS`].
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

/// Draws `panels` stacked vertically into one PNG; panels without a drawable point are left
/// out and nothing is written when none has one.
pub fn chart(path: &Path, panels: &[Panel]) -> Result<()> {
    chart_with(path, panels, text_available())
}

/// [`chart`], with or without text.
pub fn chart_with(path: &Path, panels: &[Panel], text: bool) -> Result<()> {
    let keep = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
    let panels: Vec<Panel> = panels
        .iter()
        .map(|p| {
            let series: Vec<(String, Vec<(f64, f64)>)> = p
                .series
                .iter()
                .map(|(n, s)| (n.clone(), s.iter().copied().filter(keep).collect()))
                .collect();
            let positive = series.iter().all(|(_, s)| s.iter().all(|q| q.1 > 0.0));
            let (lo, hi) = series
                .iter()
                .flat_map(|(_, s)| s.iter())
                .fold((f64::MAX, f64::MIN), |(a, b), q| (a.min(q.1), b.max(q.1)));
            // Within one decade a log axis has no labelled tick: linear reads better there.
            let spans_a_decade = hi >= 10.0 * lo;
            Panel {
                series,
                log_y: p.log_y && positive && spans_a_decade,
                ..p.clone()
            }
        })
        .filter(|p| p.series.iter().any(|(_, s)| !s.is_empty()))
        .collect();
    if panels.is_empty() {
        return Ok(());
    }
    let (w, h) = (PANEL.0, PANEL.1 * panels.len() as u32);
    let mut buffer = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
        for (area, panel) in root.split_evenly((panels.len(), 1)).iter().zip(&panels) {
            draw_panel(area, panel, text).map_err(|e| plot_error(path, e))?;
        }
        root.present().map_err(|e| plot_error(path, e))?;
    }
    let img = RgbImage::from_raw(w, h, buffer).expect("buffer of w * h RGB pixels");
    save(&img, path)
}

fn plot_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::file(
        path,
        std::io::Error::other(format!("drawing the plot: {e}")),
    )
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

fn draw_panel(
    area: &Area<'_>,
    panel: &Panel,
    text: bool,
) -> std::result::Result<(), Box<dyn std::error::Error + 'static>> {
    let points = || panel.series.iter().flat_map(|(_, s)| s.iter().copied());
    let (x0, x1) = points().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = points().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
    // Whole iterations only, at most 10 labels: one or two points give no repeated label.
    let x_labels = ((x1 - x0).round() as usize + 1).clamp(2, 10);
    let mut builder = ChartBuilder::on(area);
    builder.margin(12).margin_right(28);
    if text {
        builder
            .caption(&panel.title, ("sans-serif", 20))
            .x_label_area_size(36)
            .y_label_area_size(64);
    }
    // Each series as a line, with its legend entry when there is text.
    macro_rules! draw {
        ($chart:ident, $y_tick:ident) => {{
            let y_format = |y: &f64| $y_tick(*y);
            let mut mesh = $chart.configure_mesh();
            if text {
                mesh.x_desc("iteration")
                    .y_desc(panel.y_label.as_str())
                    .x_labels(x_labels)
                    .y_labels(6)
                    .x_label_formatter(&|x| {
                        if (x - x.round()).abs() < 1e-6 {
                            format!("{x:.0}")
                        } else {
                            String::new()
                        }
                    })
                    .y_label_formatter(&y_format);
            } else {
                mesh.disable_x_axis().disable_y_axis();
            }
            mesh.light_line_style(RGBColor(235, 235, 235)).draw()?;
            for (i, (name, s)) in panel.series.iter().enumerate() {
                let colour = COLOURS[i % COLOURS.len()];
                let window = smoothing_window(s.len());
                let line = if panel.smooth && window > 1 {
                    $chart.draw_series(LineSeries::new(
                        s.iter().copied(),
                        colour.mix(0.25).stroke_width(1),
                    ))?;
                    $chart.draw_series(LineSeries::new(
                        moving_average(s, window),
                        colour.stroke_width(2),
                    ))?
                } else {
                    $chart
                        .draw_series(LineSeries::new(s.iter().copied(), colour.stroke_width(2)))?
                };
                if text {
                    line.label(name.as_str()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                    });
                }
            }
            if text && panel.series.len() > 1 {
                $chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK.mix(0.3))
                    .position(SeriesLabelPosition::UpperRight)
                    .draw()?;
            }
        }};
    }
    if panel.log_y {
        let (lo, hi) = if y1 > y0 {
            (y0, y1)
        } else {
            (y0 * 0.9, y0 * 1.1)
        };
        let y_tick = |y: f64| tick(y);
        let mut chart = builder.build_cartesian_2d(x0..x1, (lo..hi).log_scale())?;
        draw!(chart, y_tick);
    } else {
        // A flat series (one validation point) gets a range around its value, not 1e-9 wide.
        let pad = if y1 > y0 {
            (y1 - y0) * 0.05
        } else {
            (y0.abs() * 0.1).max(1e-3)
        };
        let (lo, hi) = (y0 - pad, y1 + pad);
        let y_tick = |y: f64| tick_in(y, hi - lo);
        let mut chart = builder.build_cartesian_2d(x0..x1, lo..hi)?;
        draw!(chart, y_tick);
    }
    Ok(())
}

/// The moving-average window of a series of `n` points (1: none): about a twentieth of it.
fn smoothing_window(n: usize) -> usize {
    if n < 20 { 1 } else { (n / 20).clamp(2, 200) }
}

/// The centred moving average of `s` over `window` points (shorter at the ends).
fn moving_average(s: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    let half = window / 2;
    let mut prefix = vec![0.0];
    for p in s {
        prefix.push(prefix.last().copied().unwrap_or(0.0) + p.1);
    }
    (0..s.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(s.len()));
            (s[i].0, (prefix[b] - prefix[a]) / (b - a) as f64)
        })
        .collect()
}

/// A tick label on a linear axis spanning `span`: as many decimals as the tick spacing needs
/// (about a sixth of the span), so that neighbouring labels differ.
fn tick_in(v: f64, span: f64) -> String {
    // Negated so that a NaN span falls back too.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    if !(span > 0.0) {
        return tick(v);
    }
    let step = span / 6.0;
    if !(1e-6..1e6).contains(&step) {
        return format!("{v:.1e}");
    }
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let s = format!("{v:.decimals$}");
    if s == "-0" { "0".into() } else { s }
}

/// A tick label: three significant digits, exponent notation for very small or large values.
fn tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-2..1e4).contains(&a) {
        format!("{v:.1e}")
    } else {
        let digits = (2 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    }
}

fn save(img: &RgbImage, path: &Path) -> Result<()> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| Error::file(d, e))?;
    }
    formats::image_io::save_png(path, img).map_err(|e| Error::file(path, e.reason()))
}

fn read_jsonl(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// `RUN/loss.png` (every loss term of `log.jsonl` over iterations, log scale, one legend) and
/// `RUN/validation.png` (one panel per validation metric of `validation.jsonl`). Best effort: a
/// figure that cannot be drawn is skipped with a warning.
pub fn plot_run(run: &Path) {
    let log = read_jsonl(&run.join("log.jsonl"));
    let terms = named_series(&log, &["iteration", "seconds", "lr_g", "lr_d"]);
    let losses: Vec<Panel> = LOSS_GROUPS
        .iter()
        .map(|(group, title)| Panel {
            title: (*title).into(),
            y_label: "loss".into(),
            log_y: true,
            smooth: true,
            series: terms
                .iter()
                .filter(|(name, _)| loss_group(name) == *group)
                .cloned()
                .collect(),
        })
        .collect();
    if let Err(e) = chart(&run.join("loss.png"), &losses) {
        tracing::warn!("loss plot: {e}");
    }
    let val = read_jsonl(&run.join("validation.jsonl"));
    let panels: Vec<Panel> = named_series(&val, &["iteration"])
        .into_iter()
        .map(|(name, points)| Panel {
            title: format!("validation {name}"),
            y_label: name.clone(),
            log_y: false,
            smooth: false,
            series: vec![(name, points)],
        })
        .collect();
    if let Err(e) = chart(&run.join("validation.png"), &panels) {
        tracing::warn!("validation plot: {e}");
    }
}

/// The panels of `loss.png`: the group and its title, in order.
const LOSS_GROUPS: [(&str, &str); 4] = [
    ("total", "total loss"),
    (
        "image",
        "image terms (L1, perceptual, end-point error, background)",
    ),
    ("alpha", "alpha terms"),
    (
        "gan",
        "GAN terms (generator, feature matching, discriminator)",
    ),
];

/// The panel of `loss.png` a loss term of `log.jsonl` goes into.
fn loss_group(term: &str) -> &'static str {
    if term == "total" {
        "total"
    } else if term.starts_with("gan") || term == "discriminator" {
        "gan"
    } else if term.starts_with("alpha") || term.ends_with("_region") {
        "alpha"
    } else {
        "image"
    }
}

/// Every numeric key of the JSONL lines except `skip`, as `(key, [(iteration, value)])`,
/// sorted by key.
fn named_series(lines: &[serde_json::Value], skip: &[&str]) -> Vec<(String, Vec<(f64, f64)>)> {
    let mut names: Vec<String> = lines
        .iter()
        .filter_map(|l| l.as_object())
        .flat_map(|o| {
            o.iter()
                .filter(|(_, v)| v.is_number())
                .map(|(k, _)| k.clone())
        })
        .filter(|k| !skip.contains(&k.as_str()))
        .collect();
    names.sort();
    names.dedup();
    names
        .into_iter()
        .map(|n| {
            let points = lines
                .iter()
                .filter_map(|l| Some((l.get("iteration")?.as_f64()?, l.get(&n)?.as_f64()?)))
                .collect();
            (n, points)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn panel(log_y: bool) -> Panel {
        Panel {
            title: "losses".into(),
            y_label: "loss".into(),
            log_y,
            smooth: true,
            series: vec![
                (
                    "l1".into(),
                    (0..50)
                        .map(|i| (i as f64, 1.0 / (1.0 + i as f64)))
                        .collect(),
                ),
                // A non-positive value turns the log axis linear; a non-finite one is left out.
                (
                    "gan".into(),
                    vec![(0.0, 0.5), (10.0, 0.0), (20.0, f64::NAN), (49.0, 0.3)],
                ),
            ],
        }
    }

    /// Pixels of exactly `colour`.
    fn count(img: &RgbImage, colour: RGBColor) -> usize {
        img.pixels()
            .filter(|p| p.0 == [colour.0, colour.1, colour.2])
            .count()
    }

    #[test]
    fn charts_draw_every_series_with_and_without_text() {
        let dir = tempfile::tempdir().unwrap();
        for text in [false, true] {
            if text && !text_available() {
                continue;
            }
            for log_y in [false, true] {
                let path = dir.path().join(format!("c-{text}-{log_y}.png"));
                chart_with(&path, &[panel(log_y), panel(!log_y)], text).unwrap();
                let img = image::open(&path).unwrap().to_rgb8();
                assert_eq!(img.dimensions(), (PANEL.0, 2 * PANEL.1));
                assert!(count(&img, COLOURS[0]) > 200, "first series drawn");
                assert!(count(&img, COLOURS[1]) > 50, "second series drawn");
            }
        }
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick(0.30000000000000004), "0.3");
        assert_eq!(tick(0.123456), "0.123");
        assert_eq!(tick(22.5), "22.5");
        assert_eq!(tick(300.0), "300");
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(0.0005), "5.0e-4");
        assert_eq!(tick(-2.0), "-2");
    }

    #[test]
    fn a_figure_without_points_is_not_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("empty.png");
        let mut empty = panel(true);
        empty.series = vec![("l1".into(), vec![(0.0, f64::NAN), (f64::INFINITY, 1.0)])];
        chart_with(&path, &[empty], false).unwrap();
        assert!(!path.exists());
    }

    #[test]
    fn a_run_gets_one_validation_panel_per_metric() {
        let dir = tempfile::tempdir().unwrap();
        let lines = (0..4)
            .map(|i| {
                serde_json::json!({"iteration": i * 10, "l1": 0.3 - 0.01 * i as f64,
                    "psnr": 20.0 + i as f64, "ssim": 0.5})
                .to_string()
            })
            .collect::<Vec<_>>()
            .join("\n");
        std::fs::write(dir.path().join("validation.jsonl"), lines).unwrap();
        std::fs::write(
            dir.path().join("log.jsonl"),
            "{\"iteration\": 1, \"l1\": 0.5, \"seconds\": 1.0}\n{\"iteration\": 2, \"l1\": 0.4, \"seconds\": 1.0}\n",
        )
        .unwrap();
        plot_run(dir.path());
        let val = image::open(dir.path().join("validation.png")).unwrap();
        assert_eq!(val.height(), 3 * PANEL.1);
        let loss = image::open(dir.path().join("loss.png")).unwrap();
        assert_eq!(loss.height(), PANEL.1);
    }
    #[test]
    fn loss_terms_are_grouped_into_panels() {
        assert_eq!(loss_group("total"), "total");
        assert_eq!(loss_group("perceptual_bg"), "image");
        assert_eq!(loss_group("epe"), "image");
        assert_eq!(loss_group("alpha_tv"), "alpha");
        assert_eq!(loss_group("rock_region"), "alpha");
        assert_eq!(loss_group("gan_feat"), "gan");
        assert_eq!(loss_group("discriminator"), "gan");
        let dir = tempfile::tempdir().unwrap();
        let log: String = (1..=60)
            .map(|i| {
                format!(
                    "{{\"iteration\": {i}, \"total\": 2.0, \"l1\": 0.5, \"alpha_tv\": 0.1, \"gan\": -0.{i:02}, \"seconds\": 1.0}}\n"
                )
            })
            .collect();
        std::fs::write(dir.path().join("log.jsonl"), log).unwrap();
        plot_run(dir.path());
        let loss = image::open(dir.path().join("loss.png")).unwrap();
        assert_eq!(
            loss.height(),
            4 * PANEL.1,
            "total, image, alpha and GAN panels"
        );
    }

    #[test]
    fn smoothing_averages_neighbours() {
        assert_eq!(smoothing_window(10), 1);
        assert_eq!(smoothing_window(100), 5);
        let s: Vec<(f64, f64)> = (0..5)
            .map(|i| (i as f64, if i % 2 == 0 { 0.0 } else { 3.0 }))
            .collect();
        let m = moving_average(&s, 3);
        assert_eq!(m[2], (2.0, 2.0));
        assert_eq!(m[0], (0.0, 1.5));
    }

    #[test]
    fn flat_and_short_validation_series_get_distinct_ticks() {
        // One point at 0.385: the axis spans +-10 %, ticks about 0.013 apart.
        let span = 0.077;
        let labels: Vec<String> = (0..6)
            .map(|i| tick_in(0.35 + 0.015 * i as f64, span))
            .collect();
        let mut unique = labels.clone();
        unique.dedup();
        assert_eq!(labels, unique, "{labels:?}");
        assert_eq!(tick_in(21.5, 20.0), "22");
        let dir = tempfile::tempdir().unwrap();
        for n in [1, 2] {
            let lines: String = (0..n)
                .map(|i| format!("{{\"iteration\": {}, \"l1\": 0.385}}\n", i * 5))
                .collect();
            std::fs::write(dir.path().join("validation.jsonl"), lines).unwrap();
            plot_run(dir.path());
            assert!(dir.path().join("validation.png").is_file());
        }
    }
}
