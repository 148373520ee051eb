//! Report files: `report.txt`, `summary.json`, per metric `NAME.hgrm` (HdrHistogram's
//! percentile-distribution text, values in µs) and `NAME.hlog` (interval log, one-second
//! intervals, as the hdrhistogram crate writes it: V2 + DEFLATE, base64, max value in µs).

use crate::metrics::TrackingSummary;
use crate::timing::{Metric, Timing, METRICS};
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Duration;

/// Percentile figures of one metric, µs.
#[derive(Debug, Clone, Serialize)]
pub struct MetricSummary {
    pub name: String,
    pub count: u64,
    pub min_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub p9999_us: f64,
    pub max_us: f64,
    pub mean_us: f64,
    /// Samples above the 1 ms budget.
    pub over_budget: u64,
}

impl MetricSummary {
    pub fn of(m: &Metric) -> Self {
        let h = &m.hist;
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1e3;
        Self {
            name: m.name.to_string(),
            count: h.len(),
            min_us: if h.is_empty() {
                0.0
            } else {
                h.min() as f64 / 1e3
            },
            p50_us: us(0.5),
            p90_us: us(0.9),
            p99_us: us(0.99),
            p999_us: us(0.999),
            p9999_us: us(0.9999),
            max_us: h.max() as f64 / 1e3,
            mean_us: h.mean() / 1e3,
            over_budget: h.count_between(1_000_001, h.high()),
        }
    }
}

/// Everything `summary.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub setup: Vec<(String, String)>,
    pub duration_s: f64,
    pub cycles: u64,
    pub budget_us: f64,
    pub metrics: Vec<MetricSummary>,
    pub deadline_misses: crate::timing::Misses,
    pub never_answered: u64,
    pub worst_sensor_to_actuator: Option<(u64, f64, f64)>,
    pub sequence: Vec<(String, crate::timing::SeqCheck)>,
    pub parameter_changes: Vec<(u64, f64, String)>,
    /// (k from which they hold, t, the settings in force then) of each controller switch.
    pub controller_changes: Vec<(u64, f64, String)>,
    pub tracking: Option<TrackingSummary>,
    /// Safe-torque periods, controller silences, restarts and deaths, at their k.
    pub events: Option<crate::events::EventLog>,
    /// Why the run failed (a peer died, a child failed), if it did.
    pub failure: Option<String>,
    /// The timeline as the driver applied or sent it: (heading, one line per entry).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub timeline: Option<(String, Vec<String>)>,
}

/// The percentile-distribution text of HdrHistogram (`outputPercentileDistribution`), µs.
pub fn hgrm(h: &Histogram<u64>) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    if !h.is_empty() {
        let mut total: u64 = 0;
        for v in h.iter_quantiles(5) {
            total += v.count_since_last_iteration();
            let q = v.quantile_iterated_to();
            let val = v.value_iterated_to() as f64 / 1e3;
            if q < 1.0 {
                let _ = writeln!(
                    s,
                    "{:>12.3} {:>2.12} {:>10} {:>14.2}",
                    val,
                    q,
                    total,
                    1.0 / (1.0 - q)
                );
            } else {
                let _ = writeln!(s, "{:>12.3} {:>2.12} {:>10}", val, q, total);
            }
        }
    }
    let _ = writeln!(
        s,
        "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]",
        h.mean() / 1e3,
        h.stdev() / 1e3
    );
    let _ = writeln!(
        s,
        "#[Max     = {:>12.3}, Total count    = {:>12}]",
        h.max() as f64 / 1e3,
        h.len()
    );
    let _ = writeln!(
        s,
        "#[Buckets = {:>12}, SubBuckets     = {:>12}]",
        h.buckets(),
        h.distinct_values()
    );
    s
}

/// Why an interval log could not be written.
#[derive(Debug, thiserror::Error)]
pub enum HlogError {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("{metric}: second {sec} does not decode")]
    Decode { metric: &'static str, sec: u64 },
    #[error("{metric}: second {sec}: {source}")]
    Write {
        metric: &'static str,
        sec: u64,
        #[source]
        source: hdrhistogram::serialization::interval_log::IntervalLogWriterError<
            hdrhistogram::serialization::V2DeflateSerializeError,
        >,
    },
}

/// The interval log of one metric: base time = run start, one histogram per second.
pub fn hlog(m: &Metric, start: std::time::SystemTime) -> Result<Vec<u8>, HlogError> {
    let mut out = Vec::new();
    let mut ser = V2DeflateSerializer::new();
    {
        let mut b = IntervalLogWriterBuilder::new();
        b.add_comment(&format!(
            "ramp monitor: {} (values in ns; MaxValueDivisor 1000 gives µs)",
            m.name
        ));
        b.with_start_time(start)
            .with_base_time(start)
            .with_max_value_divisor(1000.0);
        let mut w = b.begin_log_with(&mut out, &mut ser)?;
        let tag = Tag::new(m.name);
        for i in m.intervals() {
            let (metric, sec) = (m.name, i.sec);
            let h = i.histogram().ok_or(HlogError::Decode { metric, sec })?;
            w.write_histogram(&h, Duration::from_secs(sec), Duration::from_secs(1), tag)
                .map_err(|source| HlogError::Write {
                    metric,
                    sec,
                    source,
                })?;
        }
    }
    Ok(out)
}

/// Writes `.hgrm` and `.hlog` of every metric with samples.
pub fn write_histograms(
    dir: &Path,
    t: &Timing,
    start: std::time::SystemTime,
) -> std::io::Result<()> {
    for m in &t.metrics {
        if m.hist.is_empty() {
            continue;
        }
        std::fs::write(dir.join(format!("{}.hgrm", m.name)), hgrm(&m.hist))?;
        let log = hlog(m, start).map_err(std::io::Error::other)?;
        std::fs::write(dir.join(format!("{}.hlog", m.name)), log)?;
    }
    Ok(())
}

/// The human report.
pub fn report_txt(s: &Summary) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "ramp run report: {}\n", s.scenario);
    setup_txt(&mut o, s);
    timing_txt(&mut o, s);
    misses_txt(&mut o, s);
    sequence_txt(&mut o, s);
    changes_txt(&mut o, s);
    if let Some(ev) = &s.events {
        commissioning_txt(&mut o, ev);
        events_txt(&mut o, ev);
    }
    if let Some(f) = &s.failure {
        let _ = writeln!(o, "\nRUN FAILED: {f}");
    }
    if let Some(tr) = &s.tracking {
        let _ = writeln!(o, "\n{}", tracking_txt(tr));
    }
    if let Some((heading, lines)) = &s.timeline {
        o.push_str(&timeline_txt(heading, lines));
    }
    o
}

/// The setup block: what ran where, and for how long.
fn setup_txt(o: &mut String, s: &Summary) {
    let _ = writeln!(o, "setup");
    for (k, v) in &s.setup {
        let _ = writeln!(o, "  {k:<22} {v}");
    }
    let _ = writeln!(
        o,
        "  {:<22} {:.3} s, {} cycles\n",
        "duration", s.duration_s, s.cycles
    );
}

/// The timing table, each metric against the command budget.
fn timing_txt(o: &mut String, s: &Summary) {
    let _ = writeln!(
        o,
        "timing (µs; budget {} µs per cycle; every latency from the scheduled tick t_k)",
        s.budget_us
    );
    let _ = writeln!(
        o,
        "  {:<20} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8}  verdict",
        "metric", "count", "min", "p50", "p90", "p99", "p99.9", "p99.99", "max", ">budget"
    );
    for m in &s.metrics {
        let budget_metric = matches!(
            m.name.as_str(),
            "sensor_to_actuator" | "estimate_solve" | "controller_cycle"
        );
        let verdict = if !budget_metric || m.count == 0 {
            "-".to_string()
        } else if m.p999_us < s.budget_us {
            "pass (p99.9 < budget)".to_string()
        } else {
            "FAIL (p99.9 >= budget)".to_string()
        };
        let _ = writeln!(
            o,
            "  {:<20} {:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>8}  {}",
            m.name,
            m.count,
            m.min_us,
            m.p50_us,
            m.p90_us,
            m.p99_us,
            m.p999_us,
            m.p9999_us,
            m.max_us,
            if m.name == "sample_interarrival" {
                "-".to_string()
            } else {
                m.over_budget.to_string()
            },
            verdict
        );
    }
    let _ = writeln!(
        o,
        "  measured where: every metric but timer_floor is computed from the loop host's own \
         timestamps carried in the messages (valid wherever this monitor runs, clocks are never \
         compared across hosts); timer_floor is this monitor's own timer thread, on its host"
    );
}

/// Deadline misses against the timer floor of the same run, the worst latency, and the cycles
/// left unanswered.
fn misses_txt(o: &mut String, s: &Summary) {
    let floor_over = s
        .metrics
        .iter()
        .find(|m| m.name == "timer_floor")
        .map(|m| m.over_budget)
        .unwrap_or(0);
    let dm = &s.deadline_misses;
    let _ = writeln!(
        o,
        "\ndeadline misses: {} of {} cycles ({} with safe torque); longest run {} from k = {}; the timer floor overran 1 ms {} times in the same run",
        dm.count, s.cycles, dm.safe_torque_cycles, dm.longest_run, dm.longest_run_start_k, floor_over
    );
    if let Some((k, t, us)) = s.worst_sensor_to_actuator {
        let _ = writeln!(
            o,
            "worst sensor-to-actuator: {us:.1} µs at k = {k} (t = {t:.3} s)"
        );
    }
    if s.never_answered > 0 {
        let _ = writeln!(
            o,
            "cycles whose command the monitor never saw: {}",
            s.never_answered
        );
    }
}

/// Each stream's sequence numbers as received.
fn sequence_txt(o: &mut String, s: &Summary) {
    let _ = writeln!(o, "\nsequence numbers as received by the monitor");
    for (name, c) in &s.sequence {
        let _ = writeln!(
            o,
            "  {name:<10} received {:>8}  lost {:>6}  duplicated {:>4}  reordered {:>4}",
            c.received, c.lost, c.duplicated, c.reordered
        );
    }
}

/// The plant's parameter changes and the controller's settings changes, at their k.
fn changes_txt(o: &mut String, s: &Summary) {
    if !s.parameter_changes.is_empty() {
        let _ = writeln!(o, "\nparameter changes (k as acknowledged by the plant)");
        for (k, t, what) in &s.parameter_changes {
            let _ = writeln!(o, "  k = {k:<8} t = {t:>7.3} s  {what}");
        }
    }
    if !s.controller_changes.is_empty() {
        let _ = writeln!(
            o,
            "\ncontroller changes (k of the first command under them)"
        );
        for (k, t, what) in &s.controller_changes {
            let _ = writeln!(o, "  k = {k:<8} t = {t:>7.3} s  {what}");
        }
    }
}

/// Each commissioning phase and the M̄ it closed the loop with.
fn commissioning_txt(o: &mut String, ev: &crate::events::EventLog) {
    for c in &ev.commissioning {
        // four decimals, or three figures where that would print a light joint as 0.0000
        let scale: Vec<String> = c
            .scale
            .iter()
            .map(|v| {
                if *v == 0.0 || v.abs() >= 1e-3 || !v.is_finite() {
                    format!("{v:.4}")
                } else {
                    format!("{v:.2e}")
                }
            })
            .collect();
        let _ = write!(
            o,
            "\ncommissioning (the controller finds each joint's inertia scale before it closes the loop)\n  \
             k = {} .. {} ({} cycles of coded torque probes and a gravity hold); closed the loop with diag M̄ = {}",
            c.start_k,
            c.end_k,
            c.cycles,
            if scale.is_empty() {
                "(not closed)".to_string()
            } else {
                scale.join(" / ")
            }
        );
        if c.unmeasured {
            o.push_str(
                "\n  NOT MEASURED: some joint never answered a probe within the bound on its \
                 response (sensor noise swamps it), so its scale is only the probe's lower bound \
                 and the arm may not follow; give the scale with `initial_m`",
            );
        }
        o.push('\n');
    }
}

/// Safe torque, silences, restarts, deaths, saturation and range, at the plant's k.
fn events_txt(o: &mut String, ev: &crate::events::EventLog) {
    let _ = writeln!(o, "\nevents (k of the plant's cycles)");
    for p in &ev.safe_torque {
        let _ = writeln!(
            o,
            "  safe torque        k = {} .. {} ({} cycles)",
            p.start_k, p.end_k, p.cycles
        );
    }
    for p in &ev.controller_silent {
        let _ = writeln!(
            o,
            "  no controller      k = {} .. {} ({} cycles without command or telemetry)",
            p.start_k, p.end_k, p.cycles
        );
    }
    for k in &ev.restarts {
        let _ = writeln!(o, "  plant restarted    at its k = {k}");
    }
    for d in &ev.deaths {
        let _ = writeln!(o, "  {} gone     after k = {}: {}", d.who, d.k, d.how);
    }
    if ev.saturated.cycles > 0 {
        let _ = writeln!(
            o,
            "  torque saturated   {} (applied torque clipped to the effort limit)",
            ev.saturated.describe()
        );
    }
    if ev.out_of_range.cycles > 0 {
        let _ = writeln!(
            o,
            "  out of range       {} (a joint outside its position range)",
            ev.out_of_range.describe()
        );
    }
    if ev.safe_torque.is_empty()
        && ev.controller_silent.is_empty()
        && ev.deaths.is_empty()
        && ev.restarts.is_empty()
        && ev.saturated.cycles == 0
        && ev.out_of_range.cycles == 0
    {
        let _ = writeln!(o, "  none");
    }
}

/// A report's timeline section: the heading, then one line per entry.
fn timeline_txt(heading: &str, lines: &[String]) -> String {
    let mut o = format!("\n{heading}\n");
    for l in lines {
        let _ = writeln!(o, "  {l}");
    }
    o
}

/// A tracking error in rad with `d` decimals, or in exponent form from 1e4 on (a diverged
/// run's 1e147 would otherwise print as 150 digits).
pub fn error_figure(x: f64, d: usize) -> String {
    if x.is_finite() && x.abs() >= 1e4 {
        format!("{x:.2e}")
    } else {
        format!("{x:.d$}")
    }
}

/// The tracking block of a report.
pub fn tracking_txt(tr: &TrackingSummary) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "tracking (e = true q − q_ref, after t = {} s){}",
        tr.judge_after_s,
        if tr.diverged { "  DIVERGED" } else { "" }
    );
    let per = |v: &[f64], d: usize| {
        v.iter()
            .map(|x| error_figure(*x, d))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let joints = (1..=tr.overall.max.len().max(1))
        .map(|j| j.to_string())
        .collect::<Vec<_>>()
        .join(" / ");
    let _ = writeln!(
        o,
        "  overall  max |e| {} rad   RMS {} rad   (joint {joints})",
        per(&tr.overall.max, 5),
        per(&tr.overall.rms, 6)
    );
    for p in &tr.phases {
        let _ = writeln!(
            o,
            "  phase {:>6.3}–{:<6.3} s  max {}  RMS {}",
            p.from_s,
            p.to_s,
            per(&p.error.max, 5),
            per(&p.error.rms, 6)
        );
    }
    for c in &tr.changes {
        let f = |v: Option<f64>| {
            v.map(|x| format!("{x:.3} s"))
                .unwrap_or_else(|| "never".into())
        };
        let _ = writeln!(
            o,
            "  change at {:.3} s: M11 jump {:+.3}; M̄11 50 % in {}, 90 % in {}; settled below {} rad after {}; max |e| in the next 1 s {:.5}",
            c.t_s,
            c.m11_jump,
            f(c.m11_t50_s),
            f(c.m11_t90_s),
            tr.settle_tol_rad,
            f(c.settle_s),
            c.max_e_after
        );
    }
    let _ = writeln!(
        o,
        "  M̄ vs M(q): relative error RMS {:.3}, max {:.3};  N̄ vs N: RMS error {} Nm",
        tr.m_rel_err_rms,
        tr.m_rel_err_max,
        per(&tr.n_err_rms, 3)
    );
    let ranks = &tr.m_rank_cycles;
    let total: u64 = ranks.iter().sum();
    if ranks.iter().skip(1).any(|c| *c > 0) {
        let n = ranks.len() - 1;
        let lowest = ranks.iter().position(|c| *c > 0).unwrap_or(0);
        let _ = writeln!(
            o,
            "  M̄ identified in full (rank {n} of {n}) on {} of {total} judged cycles ({:.2} %); lowest rank {lowest}",
            ranks[n],
            100.0 * ranks[n] as f64 / total as f64
        );
    }
    o
}

/// The summary of a timing run.
pub fn summarize(
    scenario: &str,
    setup: Vec<(String, String)>,
    t: &Timing,
    changes: Vec<(u64, f64, String)>,
    tracking: Option<TrackingSummary>,
) -> Summary {
    Summary {
        scenario: scenario.to_string(),
        setup,
        duration_s: t.cycles as f64 * 1e-3,
        cycles: t.cycles,
        budget_us: 1000.0,
        metrics: t.metrics.iter().map(MetricSummary::of).collect(),
        deadline_misses: t.misses,
        never_answered: t.never_answered,
        worst_sensor_to_actuator: t.worst_s2a.map(|(k, s, ns)| (k, s, ns as f64 / 1e3)),
        sequence: protocol::streams::CYCLE
            .iter()
            .zip(t.seq.iter())
            .map(|(s, c)| (s.name.to_string(), *c))
            .collect(),
        parameter_changes: changes,
        controller_changes: Vec::new(),
        tracking,
        events: None,
        failure: None,
        timeline: None,
    }
}

/// Metric names, for tests and docs.
pub fn metric_names() -> &'static [&'static str] {
    &METRICS
}

#[cfg(test)]
mod tests {
    use super::*;
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};

    #[test]
    fn commissioning_says_when_a_scale_was_not_measured_and_prints_light_joints_in_figures() {
        let mut ev = crate::events::EventLog::default();
        ev.commissioning.push(crate::events::Commissioning {
            start_k: 0,
            end_k: 23,
            cycles: 24,
            scale: vec![3.5559, 0.00042],
            unmeasured: false,
        });
        let mut o = String::new();
        commissioning_txt(&mut o, &ev);
        assert!(o.contains("k = 0 .. 23 (24 cycles"), "{o}");
        assert!(o.ends_with("diag M̄ = 3.5559 / 4.20e-4\n"), "{o}");
        assert!(!o.contains("NOT MEASURED"), "{o}");
        ev.commissioning[0].unmeasured = true;
        let mut o = String::new();
        commissioning_txt(&mut o, &ev);
        assert!(o.contains("\n  NOT MEASURED: "), "{o}");
        assert!(o.contains("`initial_m`"), "{o}");
    }

    #[test]
    fn the_tracking_text_counts_the_cycles_m_bar_was_identified_in_full() {
        use crate::signals::SignalRow;
        let row = |k: u64, rank: u32, telemetry: bool| {
            let mut r = SignalRow {
                k,
                t: k as f64 * 1e-3,
                m_rank: rank,
                ..SignalRow::default()
            };
            r.m = [1.0; crate::signals::TRI];
            r.m_bar = r.m;
            if !telemetry {
                r.flags |= protocol::flags::NO_TELEMETRY;
            }
            r
        };
        // 7 at full rank, 2 at rank 1, one without telemetry (not counted)
        let mut rows: Vec<SignalRow> = (0..7).map(|k| row(k, 2, true)).collect();
        rows.extend([row(7, 1, true), row(8, 1, true), row(9, 0, false)]);
        let tr = crate::metrics::tracking(&rows, 0.0, &[], 0.004);
        assert_eq!(tr.m_rank_cycles, vec![0, 2, 7]);
        let text = tracking_txt(&tr);
        assert!(
            text.contains("M̄ identified in full (rank 2 of 2) on 7 of 9 judged cycles (77.78 %); lowest rank 1"),
            "{text}"
        );
        // a scheme that estimates no M̄ (rank 0 throughout) gets no such line
        let pid: Vec<SignalRow> = (0..5).map(|k| row(k, 0, true)).collect();
        let text = tracking_txt(&crate::metrics::tracking(&pid, 0.0, &[], 0.004));
        assert!(!text.contains("identified"), "{text}");
    }

    #[test]
    fn a_diverged_error_prints_in_exponent_form_and_a_small_one_in_decimals() {
        assert_eq!(error_figure(9.1153e147, 5), "9.12e147");
        assert_eq!(error_figure(12345.6, 5), "1.23e4");
        assert_eq!(error_figure(9999.0, 5), "9999.00000");
        assert_eq!(error_figure(0.00519, 5), "0.00519");
        assert_eq!(error_figure(f64::INFINITY, 5), "inf");
        assert_eq!(error_figure(f64::NAN, 6), "NaN");
    }

    #[test]
    fn hgrm_has_the_standard_footer_and_hlog_parses_back() {
        let mut t = Timing::default();
        for i in 0..3000u64 {
            t.metrics[0].record(i as f64 * 1e-3, 10_000 + (i % 100) * 1000);
        }
        let text = hgrm(&t.metrics[0].hist);
        assert!(
            text.contains("#[Max     =") && text.contains("Total count    =         3000"),
            "{text}"
        );
        let log = hlog(&t.metrics[0], std::time::SystemTime::now()).unwrap();
        let hists: Vec<_> = IntervalLogIterator::new(&log)
            .filter_map(|e| match e {
                Ok(LogEntry::Interval(h)) => Some(h.duration()),
                _ => None,
            })
            .collect();
        assert_eq!(hists.len(), 3, "three one-second intervals");
    }
}
