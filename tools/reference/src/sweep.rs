//! Stability sweeps as data. A sweep test (the integration tests under
//! `tests/`) records each measured curve, e.g. acne against light
//! elevation per bias mode, with the threshold it asserts, and writes it
//! as `<name>.json`; `penumbra bench --sweeps DIR` draws every recorded
//! sweep as a figure in its report. The thresholds live in the tests; a
//! sweep only carries them so the figure can show them.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One curve of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Series {
    /// Legend text, e.g. `auto`.
    pub label: String,
    /// (x, y) points in the order measured.
    pub points: Vec<[f64; 2]>,
}

/// A measured sweep: one or more curves over the same axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    /// File stem, e.g. `bias-acne`.
    pub name: String,
    /// Figure title.
    pub title: String,
    /// What x is, with its unit.
    pub x_label: String,
    /// What y is, with its unit.
    pub y_label: String,
    /// Draw x on a logarithmic axis (e.g. near/far ratios).
    pub log_x: bool,
    /// The limit the test asserts on y, if one applies to every curve.
    pub threshold: Option<f64>,
    /// The curves.
    pub series: Vec<Series>,
}

/// Why sweeps could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// Reading or writing a file or directory failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A sweep file is not valid sweep JSON.
    #[error("{path}: not a sweep: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: serde_json::Error,
    },
}

impl Sweep {
    /// An empty sweep.
    pub fn new(name: &str, title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            name: name.into(),
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            log_x: false,
            threshold: None,
            series: Vec::new(),
        }
    }

    /// The same sweep with a logarithmic x axis.
    pub fn with_log_x(mut self) -> Self {
        self.log_x = true;
        self
    }

    /// The same sweep with the test's limit on y.
    pub fn with_threshold(mut self, threshold: f64) -> Self {
        self.threshold = Some(threshold);
        self
    }

    /// Adds the point (x, y) to the curve `series` (created on first use).
    pub fn push(&mut self, series: &str, x: f64, y: f64) {
        match self.series.iter_mut().find(|s| s.label == series) {
            Some(s) => s.points.push([x, y]),
            None => self.series.push(Series {
                label: series.into(),
                points: vec![[x, y]],
            }),
        }
    }

    /// Writes `<dir>/<name>.json` (creating `dir`); returns the path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf, SweepError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| SweepError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join(format!("{}.json", self.name));
        let text = serde_json::to_string_pretty(self).map_err(|source| SweepError::Parse {
            path: path.clone(),
            source,
        })?;
        std::fs::write(&path, text).map_err(io(&path))?;
        Ok(path)
    }

    /// Every `*.json` sweep in `dir`, sorted by name.
    pub fn read_dir(dir: &Path) -> Result<Vec<Sweep>, SweepError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| SweepError::Io { path, source }
        };
        let mut sweeps = Vec::new();
        for entry in std::fs::read_dir(dir).map_err(io(dir))? {
            let path = entry.map_err(io(dir))?.path();
            if path.extension().is_some_and(|e| e == "json") {
                let text = std::fs::read_to_string(&path).map_err(io(&path))?;
                let sweep = serde_json::from_str(&text)
                    .map_err(|source| SweepError::Parse { path, source })?;
                sweeps.push(sweep);
            }
        }
        sweeps.sort_by(|a: &Sweep, b| a.name.cmp(&b.name));
        Ok(sweeps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweeps_round_trip_and_bad_files_are_named() {
        let dir = std::env::temp_dir().join(format!("penumbra-sweeps-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut s = Sweep::new("acne", "Acne", "elevation (°)", "acne (%)").with_threshold(0.5);
        s.push("auto", 2.0, 0.0);
        s.push("constant", 2.0, 43.7);
        s.push("auto", 88.0, 0.1);
        assert_eq!(s.series.len(), 2);
        assert_eq!(s.series[0].points, vec![[2.0, 0.0], [88.0, 0.1]]);
        s.write(&dir).unwrap();
        assert_eq!(Sweep::read_dir(&dir).unwrap(), vec![s]);
        std::fs::write(dir.join("broken.json"), "{").unwrap();
        let e = Sweep::read_dir(&dir).unwrap_err().to_string();
        assert!(
            e.contains("broken.json") && e.contains("not a sweep"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
        assert!(Sweep::read_dir(&dir).is_err());
    }
}
