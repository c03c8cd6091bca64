//! Reports of a bench run: `report.md` and `report.json` with a table in the form of the
//! paper's Table I (MLE beside the method of moments, intervals, percentiles), and
//! `histogram.svg`/`histogram.png`: on and off latency histograms normalised by their maximum
//! with the fitted density drawn over them, as in the paper's Fig. 5 (several runs: one figure).

use std::path::{Path, PathBuf};

use evade_rigs::plot;
use plotters::prelude::*;
use serde::Serialize;

use crate::fit::{FitError, Period};
use crate::model::GaussUniform;
use crate::samples::{Direction, Samples, SamplesError};
use crate::summary::{FitSummary, summarise};

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    /// The samples are unreadable.
    #[error(transparent)]
    Samples(#[from] SamplesError),
    /// A fit failed.
    #[error("{}: {direction}: {cause}", path.display())]
    Fit {
        /// The samples file.
        path: PathBuf,
        /// on, off or all.
        direction: String,
        /// Why.
        cause: FitError,
    },
    /// Writing failed.
    #[error("{}: {cause}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        cause: String,
    },
}

/// One run's report.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    /// A label (the sensor).
    pub sensor: String,
    /// Trials with a detection.
    pub detected: usize,
    /// Trials without one.
    pub missed: usize,
    /// The frame period used, ms.
    pub dt_ms: f64,
    /// Where it came from.
    pub dt_source: String,
    /// LED switched on.
    pub on: Option<FitSummary>,
    /// LED switched off.
    pub off: Option<FitSummary>,
    /// Both.
    pub all: FitSummary,
    #[serde(skip)]
    samples_on: Vec<f64>,
    #[serde(skip)]
    samples_off: Vec<f64>,
}

impl RunReport {
    /// Fits a samples file. `period`: given; `None` uses the file's measured frame period, or
    /// 0 (a DVS) when it has none.
    pub fn from_samples(
        path: &Path,
        sensor: &str,
        period: Option<Period>,
        replicates: usize,
        seed: u64,
    ) -> Result<Self, ReportError> {
        let samples = Samples::load(path)?;
        Self::fit(path, &samples, sensor, period, replicates, seed)
    }

    /// Fits samples already read from `path` (named in errors), as [`RunReport::from_samples`].
    pub fn fit(
        path: &Path,
        samples: &Samples,
        sensor: &str,
        period: Option<Period>,
        replicates: usize,
        seed: u64,
    ) -> Result<Self, ReportError> {
        let (period, source) = match period {
            Some(Period::Estimate) => (Period::Estimate, "estimated"),
            Some(p) => (p, "given"),
            None => match samples.frame_period_ms {
                Some(dt) => (Period::Known(dt), "measured"),
                None => (Period::Known(0.0), "given"),
            },
        };
        let fit = |y: &[f64], direction: &str| {
            summarise(y, period, source, replicates, seed).map_err(|cause| ReportError::Fit {
                path: path.into(),
                direction: direction.into(),
                cause,
            })
        };
        let (on_y, off_y) = (samples.of(Direction::On), samples.of(Direction::Off));
        let on = (!on_y.is_empty()).then(|| fit(&on_y, "on")).transpose()?;
        let off = (!off_y.is_empty())
            .then(|| fit(&off_y, "off"))
            .transpose()?;
        let all = fit(&samples.latency_ms, "all")?;
        Ok(RunReport {
            sensor: sensor.to_string(),
            detected: samples.latency_ms.len(),
            missed: samples.missed,
            dt_ms: all.dt_ms,
            dt_source: source.to_string(),
            on,
            off,
            all,
            samples_on: on_y,
            samples_off: off_y,
        })
    }
}

impl RunReport {
    /// The cells of the paper's Table I for this run: μ_on, σ_on, μ_off, σ_off (ms, `-` when a
    /// direction has no samples).
    pub fn table_cells(&self) -> [String; 4] {
        let f = |v: &Option<FitSummary>, sig: bool| {
            v.as_ref().map_or("-".into(), |x| {
                format!("{:.2}", if sig { x.sigma_ms } else { x.mu_ms })
            })
        };
        [
            f(&self.on, false),
            f(&self.on, true),
            f(&self.off, false),
            f(&self.off, true),
        ]
    }
}

/// The Markdown report: a Table I-style table and the details.
pub fn markdown(runs: &[RunReport]) -> String {
    let mut s = String::from("# Sensor round-trip latency\n\n");
    s.push_str("Model: Y = N(mu, sigma) + U(0, dt) (Mueggler et al. 2015, section IV), fitted by maximum likelihood; ");
    s.push_str("95 % intervals by studentised parametric bootstrap; MoM = the paper's method of moments.\n\n");
    s.push_str("| Sensor | mu_on | sigma_on | mu_off | sigma_off | dt | Unit |\n|---|---|---|---|---|---|---|\n");
    for r in runs {
        let [mu_on, sigma_on, mu_off, sigma_off] = r.table_cells();
        s.push_str(&format!(
            "| {} | {mu_on} | {sigma_on} | {mu_off} | {sigma_off} | {:.1} | ms |\n",
            r.sensor, r.dt_ms
        ));
    }
    s.push_str("\n## Details\n\n| Sensor | dir | n | mu [95 % CI] | sigma [95 % CI] | MoM mu | MoM sigma | p50 | p90 | p99 | max | KS p |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in runs {
        for (dir, v) in [
            ("on", &r.on),
            ("off", &r.off),
            ("all", &Some(r.all.clone())),
        ] {
            let Some(x) = v else { continue };
            s.push_str(&format!(
                "| {} | {dir} | {} | {:.3} [{:.3}, {:.3}] | {:.3} [{:.3}, {:.3}] | {:.3} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.3} |\n",
                r.sensor,
                x.n,
                x.mu_ms,
                x.mu_ci95_ms[0],
                x.mu_ci95_ms[1],
                x.sigma_ms,
                x.sigma_ci95_ms[0],
                x.sigma_ci95_ms[1],
                x.mom.mu_ms,
                x.mom.sigma_ms.map_or("n/a (negative variance)".into(), |v| format!("{v:.3}")),
                x.percentiles_ms.p50,
                x.percentiles_ms.p90,
                x.percentiles_ms.p99,
                x.percentiles_ms.max,
                x.gof.p_value
            ));
        }
        s.push_str(&format!(
            "\n{}: {} trials detected, {} missed; dt {:.3} ms ({}).\n",
            r.sensor, r.detected, r.missed, r.dt_ms, r.dt_source
        ));
    }
    s
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Fig. 5: the runs' on and off histograms.
struct Histograms<'a>(&'a [RunReport]);

impl plot::Figure for Histograms<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
        text: bool,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        draw(root, self.0, text)
    }
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    runs: &[RunReport],
    text: bool,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let areas = root.split_evenly((1, 2));
    for (area, (dir, pick)) in areas.iter().zip([("on", true), ("off", false)]) {
        let max_y = runs
            .iter()
            .flat_map(|r| {
                if pick {
                    r.samples_on.iter()
                } else {
                    r.samples_off.iter()
                }
            })
            .fold(1.0f64, |a, &b| a.max(b));
        let x_max = max_y * 1.05;
        let mut b = ChartBuilder::on(area);
        b.margin(10);
        if text {
            b.caption(format!("LED {dir}"), ("sans-serif", 20))
                .x_label_area_size(35)
                .y_label_area_size(45);
        }
        let mut chart = b
            .build_cartesian_2d(0.0..x_max, 0.0..1.1)
            .map_err(|e| e.to_string())?;
        let mut mesh = chart.configure_mesh();
        if text {
            mesh.x_desc("round-trip delay [ms]")
                .y_desc("normalised count");
        } else {
            mesh.disable_x_axis().disable_y_axis();
        }
        mesh.draw().map_err(|e| e.to_string())?;
        for (k, r) in runs.iter().enumerate() {
            let y = if pick { &r.samples_on } else { &r.samples_off };
            let fit = if pick { &r.on } else { &r.off };
            if y.is_empty() {
                continue;
            }
            let colour = COLOURS[k % COLOURS.len()];
            let bins = 60usize;
            let w = x_max / bins as f64;
            let mut counts = vec![0usize; bins];
            for &v in y {
                counts[((v / w) as usize).min(bins - 1)] += 1;
            }
            let top = *counts.iter().max().unwrap_or(&1) as f64;
            chart
                .draw_series(counts.iter().enumerate().map(|(i, &c)| {
                    Rectangle::new(
                        [(i as f64 * w, 0.0), ((i + 1) as f64 * w, c as f64 / top)],
                        colour.mix(0.35).filled(),
                    )
                }))
                .map_err(|e| e.to_string())?;
            if let Some(f) = fit {
                let m = GaussUniform {
                    mu: f.mu_ms,
                    sigma: f.sigma_ms,
                    dt: f.dt_ms,
                };
                let pts: Vec<(f64, f64)> = (0..=400)
                    .map(|i| i as f64 * x_max / 400.0)
                    .map(|x| (x, m.pdf(x)))
                    .collect();
                let peak = pts.iter().map(|p| p.1).fold(1e-300, f64::max);
                let series = chart
                    .draw_series(LineSeries::new(
                        pts.iter().map(|&(x, v)| (x, v / peak)),
                        colour.stroke_width(2),
                    ))
                    .map_err(|e| e.to_string())?;
                if text {
                    series
                        .label(r.sensor.clone())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], colour));
                }
            }
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

/// Writes `report.md`, `report.json`, `histogram.svg` and `histogram.png` into `dir`, made
/// if missing.
pub fn write(dir: &Path, runs: &[RunReport]) -> Result<Vec<PathBuf>, ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| ReportError::Write {
        path: dir.into(),
        cause: e.to_string(),
    })?;
    write_into(dir, runs)
}

/// [`write`] into a folder that must exist (a temporary output folder: never recreated after
/// a signal handler removed it).
pub fn write_into(dir: &Path, runs: &[RunReport]) -> Result<Vec<PathBuf>, ReportError> {
    let werr = |path: &Path, cause: String| ReportError::Write {
        path: path.into(),
        cause,
    };
    let md = dir.join("report.md");
    evade_rigs::recording::AtomicFile::write_all_to(&md, markdown(runs).as_bytes())
        .map_err(|e| werr(&md, e.to_string()))?;
    let json = dir.join("report.json");
    let v = serde_json::to_string_pretty(&runs).map_err(|e| werr(&json, e.to_string()))?;
    evade_rigs::recording::AtomicFile::write_all_to(&json, v.as_bytes())
        .map_err(|e| werr(&json, e.to_string()))?;
    let [svg, png] = plot::write_svg_png(dir, "histogram", (1000, 420), &Histograms(runs))
        .map_err(|e| werr(dir, e))?;
    Ok(vec![md, json, svg, png])
}
