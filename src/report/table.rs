//! `srs-track table`: the paper's velocity table (Table I) from many trials'
//! `summary.json`, as Markdown, LaTeX (`booktabs`) or CSV.
//!
//! One row per group of trials (`--by gait` by default, like Table I; or `trial`, or
//! `gait,pressure,freq`): `Vx`, `Vy` and the speed as the mean ± standard deviation
//! (n − 1) over the group's trials, n, the gait frequency, and the observed and
//! predicted contact modes (the most frequent over the group; ties to the smaller).
//! The speed of a trial is |(Vx, Vy)| of that trial; a group's speed is the mean of
//! its trials' speeds.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::model::predict;

/// What a table is grouped by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GroupBy {
    /// One row per gait (Table I).
    Gait,
    /// One row per trial.
    Trial,
    /// One row per gait, pressure and frequency (a sweep).
    GaitPressureFreq,
}

impl GroupBy {
    /// Parses `gait`, `trial` or `gait,pressure,freq`.
    pub fn parse(s: &str) -> Option<GroupBy> {
        match s.replace(' ', "").as_str() {
            "gait" => Some(GroupBy::Gait),
            "trial" => Some(GroupBy::Trial),
            "gait,pressure,freq" => Some(GroupBy::GaitPressureFreq),
            _ => None,
        }
    }
}

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Markdown (a code forge renders it).
    Markdown,
    /// LaTeX `tabular` with `booktabs` rules, for `\input`.
    Latex,
    /// CSV, one value per cell.
    Csv,
}

impl Format {
    /// Parses `md`, `tex` or `csv`.
    pub fn parse(s: &str) -> Option<Format> {
        match s {
            "md" | "markdown" => Some(Format::Markdown),
            "tex" | "latex" => Some(Format::Latex),
            "csv" => Some(Format::Csv),
            _ => None,
        }
    }
}

/// The parts of a `summary.json` a table reads.
#[derive(Debug, Clone, Deserialize)]
pub struct TrialSummary {
    /// Floor units.
    pub units: String,
    /// Gait.
    pub gait: GaitPart,
    /// Velocity over whole cycles.
    pub velocity: Option<VelocityPart>,
    /// Contacts.
    pub contacts: ContactsPart,
    /// The trial's manifest data, if it came from a batch (or `--label`).
    #[serde(default)]
    pub trial: Option<TrialPart>,
    /// The video.
    pub video: VideoPart,
}

/// `summary.json → gait`.
#[derive(Debug, Clone, Deserialize)]
pub struct GaitPart {
    /// Name.
    pub name: Option<String>,
    /// Frequency (Hz).
    pub frequency_hz: Option<f64>,
}

/// `summary.json → velocity`.
#[derive(Debug, Clone, Deserialize)]
pub struct VelocityPart {
    /// Mean over cycles.
    pub vx: f64,
    /// Mean over cycles.
    pub vy: f64,
}

/// `summary.json → contacts`.
#[derive(Debug, Clone, Deserialize)]
pub struct ContactsPart {
    /// Observed mode.
    pub observed_mode: Option<usize>,
    /// Whether the observed mode is a near tie (absent in reports made before it).
    #[serde(default)]
    pub observed_mode_near_tie: bool,
    /// Predicted mode.
    pub predicted_mode: Option<usize>,
    /// Share of frames whose observed count equals the prediction at their phase.
    #[serde(default)]
    pub agreement: Option<f64>,
}

/// `summary.json → trial`.
#[derive(Debug, Clone, Default, Deserialize)]
pub struct TrialPart {
    /// Label.
    pub label: Option<String>,
    /// Pressure (bar).
    pub pressure_bar: Option<f64>,
}

/// `summary.json → video`.
#[derive(Debug, Clone, Deserialize)]
pub struct VideoPart {
    /// Path as given.
    pub path: String,
}

/// Reads one summary.
pub fn read_summary(path: &Path) -> Result<TrialSummary> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| Error::InputTable {
        path: path.to_path_buf(),
        line: e.line(),
        message: format!("not a srs-track summary.json: {e}"),
    })
}

/// Mean and sample standard deviation (`None` for n < 2).
pub fn mean_std(values: &[f64]) -> (f64, Option<f64>) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n.max(1.0);
    let std = (values.len() > 1)
        .then(|| (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (mean, std)
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The group's key columns, e.g. `["sidewinding"]`.
    pub key: Vec<String>,
    /// Trials in the group with a cycle velocity.
    pub n: usize,
    /// Mean and standard deviation.
    pub vx: (f64, Option<f64>),
    /// Mean and standard deviation.
    pub vy: (f64, Option<f64>),
    /// Mean and standard deviation of the trials' speeds.
    pub speed: (f64, Option<f64>),
    /// Mean gait frequency (Hz).
    pub freq_hz: Option<f64>,
    /// Mode of the observed modes.
    pub observed_mode: Option<usize>,
    /// How many of the row's trials have an observed mode that is a near tie.
    pub near_ties: usize,
    /// Mode of the predicted modes.
    pub predicted_mode: Option<usize>,
}

/// The table.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Names of the key columns.
    pub key_names: Vec<&'static str>,
    /// Floor units of the velocities.
    pub units: String,
    /// Rows, sorted by key.
    pub rows: Vec<Row>,
}

fn number_key(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v}"))
}

/// Groups `summaries` (with the file each came from) into a table.
pub fn build(summaries: &[(PathBuf, TrialSummary)], by: GroupBy) -> Result<Table> {
    let units = summaries
        .first()
        .map(|(_, s)| s.units.clone())
        .unwrap_or_else(|| "cm".into());
    if let Some((path, s)) = summaries.iter().find(|(_, s)| s.units != units) {
        return Err(Error::InputTable {
            path: path.clone(),
            line: 0,
            message: format!(
                "its units are {}, the first summary's {units}: tabulate trials of one unit",
                s.units
            ),
        });
    }
    let key_names: Vec<&'static str> = match by {
        GroupBy::Gait => vec!["gait"],
        GroupBy::Trial => vec!["trial"],
        GroupBy::GaitPressureFreq => vec!["gait", "pressure (bar)", "f (Hz)"],
    };
    let mut groups: BTreeMap<Vec<String>, Vec<&TrialSummary>> = BTreeMap::new();
    for (path, s) in summaries {
        let gait = s.gait.name.clone().unwrap_or_else(|| "–".into());
        let key = match by {
            GroupBy::Gait => vec![gait],
            GroupBy::Trial => vec![s
                .trial
                .as_ref()
                .and_then(|t| t.label.clone())
                .unwrap_or_else(|| path.display().to_string())],
            GroupBy::GaitPressureFreq => vec![
                gait,
                number_key(s.trial.as_ref().and_then(|t| t.pressure_bar)),
                number_key(s.gait.frequency_hz),
            ],
        };
        groups.entry(key).or_default().push(s);
    }
    let rows = groups
        .into_iter()
        .map(|(key, trials)| {
            let with: Vec<&VelocityPart> =
                trials.iter().filter_map(|t| t.velocity.as_ref()).collect();
            let vx: Vec<f64> = with.iter().map(|v| v.vx).collect();
            let vy: Vec<f64> = with.iter().map(|v| v.vy).collect();
            let speed: Vec<f64> = with.iter().map(|v| v.vx.hypot(v.vy)).collect();
            let freqs: Vec<f64> = trials.iter().filter_map(|t| t.gait.frequency_hz).collect();
            let observed: Vec<usize> = trials
                .iter()
                .filter_map(|t| t.contacts.observed_mode)
                .collect();
            let predicted: Vec<usize> = trials
                .iter()
                .filter_map(|t| t.contacts.predicted_mode)
                .collect();
            Row {
                key,
                n: with.len(),
                vx: mean_std(&vx),
                vy: mean_std(&vy),
                speed: mean_std(&speed),
                freq_hz: (!freqs.is_empty()).then(|| mean_std(&freqs).0),
                observed_mode: predict::mode(&observed),
                near_ties: trials
                    .iter()
                    .filter(|t| t.contacts.observed_mode_near_tie)
                    .count(),
                predicted_mode: predict::mode(&predicted),
            }
        })
        .collect();
    Ok(Table {
        key_names,
        units,
        rows,
    })
}

fn pm(v: (f64, Option<f64>), n: usize, plus_minus: &str) -> String {
    if n == 0 {
        return "–".into();
    }
    match v.1 {
        Some(s) => format!("{:.2}{plus_minus}{:.2}", v.0, s),
        None => format!("{:.2}", v.0),
    }
}

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or("–".into(), |v| v.to_string())
}

fn latex_escape(s: &str) -> String {
    s.chars()
        .map(|c| match c {
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => format!("\\{c}"),
            '~' => "\\textasciitilde{}".into(),
            '^' => "\\textasciicircum{}".into(),
            '\\' => "\\textbackslash{}".into(),
            '–' => "--".into(),
            _ => c.to_string(),
        })
        .collect()
}

/// The table as text in `format`.
pub fn render(table: &Table, format: Format) -> String {
    let u = &table.units;
    let mut out = String::new();
    match format {
        Format::Markdown => {
            let mut header: Vec<String> = table.key_names.iter().map(|s| s.to_string()).collect();
            let freq_column = !table.key_names.contains(&"f (Hz)");
            header.extend([
                format!("Vx ({u}/s)"),
                format!("Vy ({u}/s)"),
                format!("speed ({u}/s)"),
                "n".into(),
            ]);
            if freq_column {
                header.push("f (Hz)".into());
            }
            header.push("contacts observed / predicted".into());
            out.push_str(&format!("| {} |\n", header.join(" | ")));
            out.push_str(&format!("|{}\n", "---|".repeat(header.len())));
            for r in &table.rows {
                let mut cells = r.key.clone();
                cells.extend([
                    pm(r.vx, r.n, " ± "),
                    pm(r.vy, r.n, " ± "),
                    pm(r.speed, r.n, " ± "),
                    r.n.to_string(),
                ]);
                if freq_column {
                    cells.push(r.freq_hz.map_or("–".into(), |f| format!("{f:.2}")));
                }
                cells.push(format!(
                    "{}{} / {}",
                    opt(r.observed_mode),
                    if r.near_ties > 0 { "†" } else { "" },
                    opt(r.predicted_mode)
                ));
                out.push_str(&format!("| {} |\n", cells.join(" | ")));
            }
            out.push_str("\nMean ± standard deviation over the trials of each row (n trials); a trial's velocity is its centroid's mean over whole gait cycles.\n");
            let ties: usize = table.rows.iter().map(|r| r.near_ties).sum();
            if ties > 0 {
                out.push_str(&format!(
                    "\n† The row's observed contact mode comes from trials of which some ({ties} in all) have an observed mode that is a near tie (their summary.md says so).\n"
                ));
            }
        }
        Format::Latex => {
            let keys = table.key_names.len();
            out.push_str(
                "% srs-track table: \\usepackage{booktabs} in the preamble; \\input this file.\n",
            );
            out.push_str(&format!(
                "\\begin{{tabular}}{{{}rrrrrc}}\n",
                "l".repeat(keys)
            ));
            out.push_str("\\toprule\n");
            let mut header: Vec<String> = table
                .key_names
                .iter()
                .map(|s| latex_escape(&capitalise(s)))
                .collect();
            header.extend([
                format!("$V_x$ ({}/s)", latex_escape(u)),
                format!("$V_y$ ({}/s)", latex_escape(u)),
                format!("Speed ({}/s)", latex_escape(u)),
                "$n$".into(),
                "$f$ (Hz)".into(),
                "Contacts obs./pred.".into(),
            ]);
            out.push_str(&format!("{} \\\\\n\\midrule\n", header.join(" & ")));
            for r in &table.rows {
                let mut cells: Vec<String> = r.key.iter().map(|k| latex_escape(k)).collect();
                cells.extend([
                    pm(r.vx, r.n, " $\\pm$ "),
                    pm(r.vy, r.n, " $\\pm$ "),
                    pm(r.speed, r.n, " $\\pm$ "),
                    r.n.to_string(),
                    r.freq_hz.map_or("--".into(), |f| format!("{f:.2}")),
                    format!("{} / {}", opt(r.observed_mode), opt(r.predicted_mode))
                        .replace('–', "--"),
                ]);
                let cells: Vec<String> = cells.iter().map(|c| c.replace('–', "--")).collect();
                out.push_str(&format!("{} \\\\\n", cells.join(" & ")));
            }
            out.push_str("\\bottomrule\n\\end{tabular}\n");
        }
        Format::Csv => {
            let mut header: Vec<String> = table
                .key_names
                .iter()
                .map(|s| match *s {
                    "pressure (bar)" => "pressure_bar".to_string(),
                    "f (Hz)" => "group_freq_hz".to_string(),
                    other => other.to_string(),
                })
                .collect();
            header.extend([
                format!("vx_{u}_s"),
                format!("vx_std_{u}_s"),
                format!("vy_{u}_s"),
                format!("vy_std_{u}_s"),
                format!("speed_{u}_s"),
                format!("speed_std_{u}_s"),
                "n".into(),
                "freq_hz".into(),
                "observed_mode".into(),
                "predicted_mode".into(),
                "near_tie_trials".into(),
            ]);
            let mut w = csv::Writer::from_writer(Vec::new());
            let _ = w.write_record(&header);
            for r in &table.rows {
                let num = |v: f64| {
                    if r.n == 0 {
                        String::new()
                    } else {
                        format!("{v:.6}")
                    }
                };
                let sd = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
                let mut cells: Vec<String> = r.key.iter().map(|k| k.replace('–', "")).collect();
                cells.extend([
                    num(r.vx.0),
                    sd(r.vx.1),
                    num(r.vy.0),
                    sd(r.vy.1),
                    num(r.speed.0),
                    sd(r.speed.1),
                    r.n.to_string(),
                    r.freq_hz.map_or(String::new(), |f| format!("{f:.6}")),
                    r.observed_mode.map_or(String::new(), |m| m.to_string()),
                    r.predicted_mode.map_or(String::new(), |m| m.to_string()),
                    r.near_ties.to_string(),
                ]);
                let _ = w.write_record(&cells);
            }
            out = String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default();
        }
    }
    out
}

/// One trial in a sweep plot: frequency and (speed, vx, vy).
type SweepPoint = (f64, [f64; 3]);

/// Sweep plots: speed, `Vx` and `Vy` against the gait frequency (one line per gait
/// and pressure), and the contact agreement of every trial.
pub struct SweepChart<'a> {
    /// Trials: label and summary.
    pub trials: &'a [(String, TrialSummary)],
}

impl crate::report::plots::Chart for SweepChart<'_> {
    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> crate::report::plots::DrawResult<DB> {
        use plotters::prelude::*;
        let units = self
            .trials
            .first()
            .map_or("cm".to_string(), |t| t.1.units.clone());
        let panels = root.split_evenly((2, 2));
        // Lines: (gait, pressure) → points (freq, [speed, vx, vy]) sorted by freq.
        let mut lines: BTreeMap<(String, String), Vec<SweepPoint>> = BTreeMap::new();
        for (_, t) in self.trials {
            if let (Some(f), Some(v)) = (t.gait.frequency_hz, &t.velocity) {
                let key = (
                    t.gait.name.clone().unwrap_or_else(|| "–".into()),
                    number_key(t.trial.as_ref().and_then(|x| x.pressure_bar)),
                );
                lines
                    .entry(key)
                    .or_default()
                    .push((f, [v.vx.hypot(v.vy), v.vx, v.vy]));
            }
        }
        for points in lines.values_mut() {
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        let all: Vec<&SweepPoint> = lines.values().flatten().collect();
        let (f0, f1) = all
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.0), b.max(p.0))
            });
        let (f0, f1) = if f0.is_finite() {
            (f0 - 0.05, f1 + 0.05)
        } else {
            (0.0, 1.0)
        };
        let palette = [
            RGBColor(31, 119, 180),
            RGBColor(214, 39, 40),
            RGBColor(44, 160, 44),
            RGBColor(255, 127, 14),
            RGBColor(148, 103, 189),
            RGBColor(140, 86, 75),
        ];
        for (k, name) in ["speed", "Vx", "Vy"].iter().enumerate() {
            let (lo, hi) = all
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.1[k]), b.max(p.1[k]))
                });
            let (lo, hi) = if lo.is_finite() {
                let pad = ((hi - lo) * 0.1).max(0.5);
                (lo.min(0.0) - pad, hi + pad)
            } else {
                (0.0, 1.0)
            };
            let mut chart = ChartBuilder::on(&panels[k])
                .caption(format!("{name} against gait frequency"), ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(36)
                .y_label_area_size(56)
                .build_cartesian_2d(f0..f1, lo..hi)?;
            chart
                .configure_mesh()
                .x_desc("gait frequency (Hz)")
                .y_desc(format!("{name} ({units}/s)"))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()?;
            for (j, ((gait, pressure), points)) in lines.iter().enumerate() {
                let c = palette[j % palette.len()];
                chart
                    .draw_series(LineSeries::new(
                        points.iter().map(|p| (p.0, p.1[k])),
                        c.stroke_width(2),
                    ))?
                    .label(format!("{gait}, {pressure} bar"))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                    });
                chart.draw_series(
                    points
                        .iter()
                        .map(|p| Circle::new((p.0, p.1[k]), 3, c.filled())),
                )?;
            }
            if k == 0 {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .draw()?;
            }
        }
        let n = self.trials.len().max(1);
        let mut chart = ChartBuilder::on(&panels[3])
            .caption("Contact agreement per trial", ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0..n, 0.0..1.0)?;
        chart
            .configure_mesh()
            .x_desc("trial")
            .y_desc("frames observed = predicted")
            .x_label_formatter(&|i| self.trials.get(*i).map_or(String::new(), |t| t.0.clone()))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        chart.draw_series(self.trials.iter().enumerate().filter_map(|(i, (_, t))| {
            let a = t.contacts.agreement?;
            Some(Rectangle::new(
                [(i, 0.0), (i + 1, a)],
                palette[0].mix(0.7).filled(),
            ))
        }))?;
        Ok(())
    }
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(
        gait: &str,
        vx: f64,
        vy: f64,
        freq: f64,
        pressure: f64,
        mode: usize,
    ) -> TrialSummary {
        TrialSummary {
            units: "cm".into(),
            gait: GaitPart {
                name: Some(gait.into()),
                frequency_hz: Some(freq),
            },
            velocity: Some(VelocityPart { vx, vy }),
            contacts: ContactsPart {
                observed_mode: Some(mode),
                observed_mode_near_tie: gait == "sidewinding" && vx > 12.0,
                predicted_mode: Some(2),
                agreement: Some(0.5),
            },
            trial: Some(TrialPart {
                label: Some(format!("{gait}-{freq}")),
                pressure_bar: Some(pressure),
            }),
            video: VideoPart {
                path: "v.mp4".into(),
            },
        }
    }

    #[test]
    fn groups_average_their_trials() -> Result<()> {
        let s = vec![
            (
                PathBuf::from("a"),
                summary("sidewinding", 10.0, 12.0, 1.0, 3.0, 2),
            ),
            (
                PathBuf::from("b"),
                summary("sidewinding", 14.0, 16.0, 1.0, 3.0, 2),
            ),
            (
                PathBuf::from("c"),
                summary("helical-rolling", 5.0, 6.0, 0.5, 3.5, 1),
            ),
        ];
        let t = build(&s, GroupBy::Gait)?;
        assert_eq!(t.rows.len(), 2);
        let side = &t.rows[1];
        assert_eq!(side.key, vec!["sidewinding".to_string()]);
        assert_eq!(side.n, 2);
        assert!((side.vx.0 - 12.0).abs() < 1e-12);
        assert!((side.vx.1.unwrap_or(0.0) - 8f64.sqrt()).abs() < 1e-12);
        let speeds = [10f64.hypot(12.0), 14f64.hypot(16.0)];
        assert!((side.speed.0 - (speeds[0] + speeds[1]) / 2.0).abs() < 1e-12);
        assert_eq!(t.rows[0].vx.1, None, "one trial: no spread");
        let md = render(&t, Format::Markdown);
        assert!(md.contains("| sidewinding | 12.00 ± 2.83 |"), "{md}");
        // Trial b's mode is a near tie: its row's mode is marked, and said why.
        assert_eq!((side.near_ties, t.rows[0].near_ties), (1, 0));
        assert!(md.contains("| 2† / 2 |") && md.contains("1 in all"), "{md}");
        let tex = render(&t, Format::Latex);
        assert!(
            tex.contains("\\toprule") && tex.contains("\\bottomrule"),
            "{tex}"
        );
        assert!(tex.contains("12.00 $\\pm$ 2.83"), "{tex}");
        let csv = render(&t, Format::Csv);
        assert!(!csv.contains('±'));
        assert!(csv.starts_with("gait,vx_cm_s,vx_std_cm_s,"), "{csv}");
        assert!(csv
            .lines()
            .next()
            .is_some_and(|h| h.ends_with(",near_tie_trials")));
        let sweep = build(&s, GroupBy::GaitPressureFreq)?;
        assert_eq!(sweep.rows.len(), 2);
        assert_eq!(sweep.rows[1].key, vec!["sidewinding", "3", "1"]);
        Ok(())
    }

    #[test]
    fn latex_specials_are_escaped() {
        assert_eq!(latex_escape("a_b & 50%"), "a\\_b \\& 50\\%");
    }
}
