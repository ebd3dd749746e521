//! Per-pass timings: medians as a table and JSON, and a Chrome trace
//! (`chrome://tracing` / Perfetto "JSON trace") of a frame sequence.

use serde::Serialize;
use std::fmt;

/// One pass of one frame.
#[derive(Debug, Clone, Serialize)]
pub struct PassTiming {
    /// The pass.
    pub name: String,
    /// GPU time from the pass's start to the next pass's (or, for the
    /// last, the frame's end), when timestamps are available.
    pub gpu_ms: Option<f64>,
    /// CPU time spent recording it (barriers and the record closure).
    pub cpu_record_ms: f64,
    /// GPU timestamp at the pass's start, in ms on the device's clock.
    pub gpu_start_ms: Option<f64>,
}

/// All passes of one completed frame.
#[derive(Debug, Clone, Serialize)]
pub struct FrameTimings {
    /// Frame sequence number.
    pub frame: u64,
    /// Passes in execution order.
    pub passes: Vec<PassTiming>,
    /// CPU time to compile, record and submit the frame.
    pub cpu_total_ms: f64,
    /// Where that CPU time went.
    pub cpu: CpuPhases,
    /// Values the frame's author attached to it ([`crate::Graph::counter`]),
    /// e.g. how many shadow tiles it drew.
    pub counters: Vec<(String, f64)>,
}

/// The executor's CPU time for one frame, by phase.
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct CpuPhases {
    /// Compiling the graph (or reusing last frame's plan) and finding its
    /// transient resources.
    pub compile_ms: f64,
    /// Recording: resetting the command pool, every pass's labels,
    /// timestamps, barriers and record closure, ending the command buffer.
    pub record_ms: f64,
    /// The queue submission.
    pub submit_ms: f64,
    /// Whether last frame's plan was reused ([`crate::plan_cache`]).
    pub plan_reused: bool,
}

/// Median timings of one pass over the recorded frames.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PassSummary {
    /// The pass.
    pub name: String,
    /// Frames it ran in.
    pub frames: usize,
    /// Median GPU ms (None without timestamps).
    pub gpu_ms_median: Option<f64>,
    /// Median CPU recording ms.
    pub cpu_ms_median: f64,
}

/// Timings of a sequence of frames.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Profile {
    /// The frames, oldest first.
    pub frames: Vec<FrameTimings>,
}

/// The median of `values` (NaN-free), or None when empty.
pub fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let mid = values.len() / 2;
    Some(if values.len() % 2 == 1 {
        values[mid]
    } else {
        0.5 * (values[mid - 1] + values[mid])
    })
}

impl Profile {
    /// Wraps recorded frames.
    pub fn new(frames: Vec<FrameTimings>) -> Self {
        Self { frames }
    }

    /// Per pass, in first-seen order: median GPU and CPU times.
    pub fn summary(&self) -> Vec<PassSummary> {
        let mut names: Vec<&str> = Vec::new();
        for f in &self.frames {
            for p in &f.passes {
                if !names.contains(&p.name.as_str()) {
                    names.push(&p.name);
                }
            }
        }
        names
            .into_iter()
            .map(|name| {
                let runs: Vec<&PassTiming> = self
                    .frames
                    .iter()
                    .flat_map(|f| f.passes.iter())
                    .filter(|p| p.name == name)
                    .collect();
                let mut gpu: Vec<f64> = runs.iter().filter_map(|p| p.gpu_ms).collect();
                let mut cpu: Vec<f64> = runs.iter().map(|p| p.cpu_record_ms).collect();
                PassSummary {
                    name: name.to_string(),
                    frames: runs.len(),
                    gpu_ms_median: median(&mut gpu),
                    cpu_ms_median: median(&mut cpu).unwrap_or(0.0),
                }
            })
            .collect()
    }

    /// Median of the per-frame GPU totals.
    pub fn gpu_frame_ms_median(&self) -> Option<f64> {
        let mut totals: Vec<f64> = self
            .frames
            .iter()
            .filter(|f| f.passes.iter().all(|p| p.gpu_ms.is_some()))
            .map(|f| f.passes.iter().filter_map(|p| p.gpu_ms).sum())
            .collect();
        median(&mut totals)
    }

    /// The summary as JSON.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "frames": self.frames.len(),
            "gpu_frame_ms_median": self.gpu_frame_ms_median(),
            "passes": self.summary(),
        })
    }

    /// A Chrome trace event file: one track for GPU pass times (from the
    /// timestamps), one for CPU recording times, and a counter track per
    /// frame counter, set at each frame's first pass.
    pub fn to_chrome_trace(&self) -> serde_json::Value {
        let mut events = Vec::new();
        let origin = self
            .frames
            .iter()
            .flat_map(|f| f.passes.iter())
            .filter_map(|p| p.gpu_start_ms)
            .fold(f64::INFINITY, f64::min);
        let mut cpu_clock_us = 0.0;
        for f in &self.frames {
            let frame_start = f
                .passes
                .iter()
                .find_map(|p| p.gpu_start_ms)
                .map_or(cpu_clock_us, |start| (start - origin) * 1e3);
            for (name, value) in &f.counters {
                events.push(serde_json::json!({
                    "name": name, "cat": "counter", "ph": "C", "pid": 1,
                    "ts": frame_start, "args": { name: value },
                }));
            }
            for p in &f.passes {
                if let (Some(start), Some(ms)) = (p.gpu_start_ms, p.gpu_ms) {
                    events.push(serde_json::json!({
                        "name": p.name, "cat": "gpu", "ph": "X", "pid": 1, "tid": 1,
                        "ts": (start - origin) * 1e3, "dur": ms * 1e3,
                        "args": { "frame": f.frame },
                    }));
                }
                events.push(serde_json::json!({
                    "name": p.name, "cat": "cpu", "ph": "X", "pid": 1, "tid": 2,
                    "ts": cpu_clock_us, "dur": p.cpu_record_ms * 1e3,
                    "args": { "frame": f.frame },
                }));
                cpu_clock_us += p.cpu_record_ms * 1e3;
            }
        }
        events.push(serde_json::json!({"name": "thread_name", "ph": "M", "pid": 1, "tid": 1, "args": {"name": "GPU passes"}}));
        events.push(serde_json::json!({"name": "thread_name", "ph": "M", "pid": 1, "tid": 2, "args": {"name": "CPU recording"}}));
        serde_json::json!({ "traceEvents": events, "displayTimeUnit": "ms" })
    }
}

impl fmt::Display for Profile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<32} {:>10} {:>10} {:>7}",
            "pass", "gpu ms", "cpu ms", "frames"
        )?;
        for s in self.summary() {
            let gpu = s
                .gpu_ms_median
                .map_or("-".to_string(), |v| format!("{v:.3}"));
            writeln!(
                f,
                "{:<32} {:>10} {:>10.3} {:>7}",
                s.name, gpu, s.cpu_ms_median, s.frames
            )?;
        }
        if let Some(total) = self.gpu_frame_ms_median() {
            writeln!(f, "{:<32} {:>10.3}", "frame (median)", total)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(n: u64, gpu: &[f64]) -> FrameTimings {
        FrameTimings {
            frame: n,
            passes: gpu
                .iter()
                .enumerate()
                .map(|(i, &ms)| PassTiming {
                    name: format!("p{i}"),
                    gpu_ms: Some(ms),
                    cpu_record_ms: 0.1,
                    gpu_start_ms: Some(i as f64),
                })
                .collect(),
            cpu_total_ms: 0.5,
            cpu: CpuPhases::default(),
            counters: vec![("tiles".into(), n as f64)],
        }
    }

    #[test]
    fn medians_per_pass() {
        let p = Profile::new(vec![
            frame(0, &[1.0, 5.0]),
            frame(1, &[3.0, 4.0]),
            frame(2, &[2.0, 6.0]),
        ]);
        let s = p.summary();
        assert_eq!(s[0].gpu_ms_median, Some(2.0));
        assert_eq!(s[1].gpu_ms_median, Some(5.0));
        assert_eq!(p.gpu_frame_ms_median(), Some(7.0));
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
    }

    #[test]
    fn chrome_trace_has_both_tracks() {
        let p = Profile::new(vec![frame(0, &[1.0, 2.0])]);
        let trace = p.to_chrome_trace();
        let events = trace["traceEvents"].as_array().unwrap();
        assert_eq!(events.iter().filter(|e| e["cat"] == "gpu").count(), 2);
        assert_eq!(events.iter().filter(|e| e["cat"] == "cpu").count(), 2);
        let counter = events.iter().find(|e| e["ph"] == "C").unwrap();
        assert_eq!(
            (&counter["name"], &counter["args"]["tiles"]),
            (&"tiles".into(), &0.0.into())
        );
        assert_eq!(events[0]["ts"], 0.0);
    }
}
