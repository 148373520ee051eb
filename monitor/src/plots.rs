//! PNG plots of a run: tracking error per joint, M̄ against M(q), N̄ against N, applied torque
//! (the paper's Fig. 3–5), latency percentile curves, and per-second maxima over time with
//! parameter changes marked.

use crate::signals::SignalRow;
use crate::timing::Timing;
use plotters::prelude::*;
use std::path::Path;

type Res = Result<(), String>;

fn e<E: std::fmt::Debug>(x: E) -> String {
    format!("{x:?}")
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// One line of a chart.
pub struct Series<'a> {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub dashed: bool,
    pub _p: std::marker::PhantomData<&'a ()>,
}

fn series(
    label: impl Into<String>,
    points: Vec<(f64, f64)>,
    color: RGBColor,
    dashed: bool,
) -> Series<'static> {
    Series {
        label: label.into(),
        points,
        color,
        dashed,
        _p: std::marker::PhantomData,
    }
}

/// Draws stacked panels sharing an x axis; each panel is (y label, series). `marks` are vertical
/// lines (parameter changes).
fn panels(
    path: &Path,
    title: &str,
    x_label: &str,
    rows: &[(String, Vec<Series>)],
    marks: &[f64],
    log_y: bool,
) -> Res {
    let height = 320 * rows.len() as u32 + 60;
    let root = BitMapBackend::new(path, (1100, height)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(title, ("sans-serif", 26)).map_err(e)?;
    let areas = root.split_evenly((rows.len(), 1));
    for (area, (ylab, ser)) in areas.iter().zip(rows) {
        let all: Vec<(f64, f64)> = ser
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        if all.is_empty() {
            continue;
        }
        let (x0, x1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
            (a.0.min(p.0), a.1.max(p.0))
        });
        let (mut y0, mut y1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
            (a.0.min(p.1), a.1.max(p.1))
        });
        if log_y {
            y0 = y0.max(1e-3);
            y1 = y1.max(y0 * 10.0);
        } else if (y1 - y0).abs() < 1e-12 {
            y0 -= 1.0;
            y1 += 1.0;
        } else {
            let pad = 0.05 * (y1 - y0);
            y0 -= pad;
            y1 += pad;
        }
        let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
        let mut b = ChartBuilder::on(area);
        b.margin(12).x_label_area_size(40).y_label_area_size(80);
        macro_rules! draw {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart
                    .configure_mesh()
                    .x_desc(x_label)
                    .y_desc(ylab.as_str())
                    .label_style(("sans-serif", 15))
                    .axis_desc_style(("sans-serif", 17))
                    .draw()
                    .map_err(e)?;
                for m in marks {
                    chart
                        .draw_series(LineSeries::new(
                            vec![(*m, y0), (*m, y1)],
                            BLACK.mix(0.35).stroke_width(1),
                        ))
                        .map_err(e)?;
                }
                for s in ser {
                    let style = s.color.stroke_width(if s.dashed { 1 } else { 2 });
                    let pts: Vec<(f64, f64)> = s
                        .points
                        .iter()
                        .copied()
                        .filter(|p| p.0.is_finite() && p.1.is_finite())
                        .map(|(x, y)| (x, if log_y { y.max(y0) } else { y }))
                        .collect();
                    let c = s.color;
                    if s.dashed {
                        chart
                            .draw_series(DashedLineSeries::new(pts, 6, 4, style))
                            .map_err(e)?
                            .label(s.label.as_str())
                            .legend(move |(x, y)| {
                                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                            });
                    } else {
                        chart
                            .draw_series(LineSeries::new(pts, style))
                            .map_err(e)?
                            .label(s.label.as_str())
                            .legend(move |(x, y)| {
                                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                            });
                    }
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 15))
                    .position(SeriesLabelPosition::UpperRight)
                    .draw()
                    .map_err(e)?;
            }};
        }
        if log_y {
            draw!(b
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .map_err(e)?);
        } else {
            draw!(b.build_cartesian_2d(x0..x1, y0..y1).map_err(e)?);
        }
    }
    root.present().map_err(e)?;
    Ok(())
}

/// Every `step`-th row, to keep the PNGs light.
/// The min/max envelope of a run's signals in at most about 4·`cap` rows, built one row at a time
/// with constant memory, so an hour-long run plots every spike. Each bucket of consecutive rows
/// becomes two synthetic rows, its elementwise minimum and maximum of every plotted quantity
/// (e, M̄, M, N̄, N, τ); e is carried in `q` with `q_ref = 0`. When the buckets fill up, pairs
/// are merged and each bucket then covers twice as many rows.
#[derive(Debug, Clone)]
pub struct Envelope {
    cap: usize,
    per: u64,
    buckets: Vec<(SignalRow, SignalRow)>,
    cur: Option<(SignalRow, SignalRow, u64)>,
}

fn as_error_row(r: &SignalRow) -> SignalRow {
    let mut x = *r;
    x.q = r.e();
    x.q_ref = [0.0; protocol::MAX_JOINTS];
    x
}

/// a, b: the elementwise minimum and maximum of themselves and x.
fn each<const L: usize>(a: &mut [f64; L], b: &mut [f64; L], x: &[f64; L]) {
    for i in 0..L {
        a[i] = a[i].min(x[i]);
        b[i] = b[i].max(x[i]);
    }
}

fn widen(lo: &mut SignalRow, hi: &mut SignalRow, r: &SignalRow) {
    widen_with(lo, hi, &r.q, r);
}

/// [`widen`] by `as_error_row(r)`, without making the 1 KB row: its q is e, its q_ref 0 in
/// every row (nothing to widen).
fn widen_by_row(lo: &mut SignalRow, hi: &mut SignalRow, r: &SignalRow) {
    widen_with(lo, hi, &r.e(), r);
}

/// [`widen`] by r with q in place of r.q.
fn widen_with(
    lo: &mut SignalRow,
    hi: &mut SignalRow,
    q: &[f64; protocol::MAX_JOINTS],
    r: &SignalRow,
) {
    each(&mut lo.q, &mut hi.q, q);
    each(&mut lo.tau, &mut hi.tau, &r.tau);
    each(&mut lo.m_bar, &mut hi.m_bar, &r.m_bar);
    each(&mut lo.m, &mut hi.m, &r.m);
    each(&mut lo.n_bar, &mut hi.n_bar, &r.n_bar);
    each(&mut lo.n, &mut hi.n, &r.n);
    hi.t = r.t;
    hi.k = r.k;
}

impl Envelope {
    pub fn new(cap: usize) -> Self {
        Self {
            cap: cap.max(2),
            per: 1,
            buckets: Vec::new(),
            cur: None,
        }
    }

    pub fn of(rows: &[SignalRow], cap: usize) -> Self {
        let mut e = Self::new(cap);
        rows.iter().for_each(|r| e.push(r));
        e
    }

    pub fn push(&mut self, r: &SignalRow) {
        // widened in place: a row is 1 KB, and copying it here was a twentieth of the lockstep
        let n = match &mut self.cur {
            Some((lo, hi, n)) => {
                widen_by_row(lo, hi, r);
                *n += 1;
                *n
            }
            None => {
                let x = as_error_row(r);
                self.cur = Some((x, x, 1));
                1
            }
        };
        if n >= self.per {
            let (lo, hi, _) = self.cur.take().expect("set above");
            self.buckets.push((lo, hi));
        }
        if self.buckets.len() >= 2 * self.cap {
            let merged = self
                .buckets
                .chunks(2)
                .map(|p| {
                    let (mut lo, mut hi) = p[0];
                    if let Some(b) = p.get(1) {
                        widen(&mut lo, &mut hi, &b.0);
                        widen(&mut lo, &mut hi, &b.1);
                    }
                    (lo, hi)
                })
                .collect();
            self.buckets = merged;
            self.per *= 2;
        }
    }

    /// The envelope as rows, in time order (minimum at a bucket's first t, maximum at its last).
    pub fn rows(&self) -> Vec<SignalRow> {
        let mut v = Vec::with_capacity(2 * self.buckets.len() + 2);
        let cur = self.cur.as_ref().map(|(l, h, _)| (*l, *h));
        for (lo, hi) in self.buckets.iter().copied().chain(cur) {
            v.push(lo);
            if hi.k != lo.k {
                v.push(hi);
            }
        }
        v
    }

    /// Heap bytes held (bounded by the cap).
    pub fn bytes(&self) -> usize {
        self.buckets.capacity() * std::mem::size_of::<(SignalRow, SignalRow)>()
    }
}

/// Fig. 3–5 of the paper from a run's signals.
///
/// `rows` are a run's rows or an [`Envelope`]'s (enveloping is idempotent): either way the plot is
/// drawn from at most about 4000 envelope rows and shows every spike.
pub fn signal_plots(dir: &Path, name: &str, rows: &[SignalRow], marks: &[f64]) -> Res {
    let env = Envelope::of(rows, 1000).rows();
    let rows = &env[..];
    let col = |f: &dyn Fn(&SignalRow) -> f64| rows.iter().map(|r| (r.t, f(r))).collect::<Vec<_>>();
    let n = rows.first().map(|r| r.joints).unwrap_or(2);
    let color = |j: usize| COLORS[j % COLORS.len()];
    let e_rows: Vec<(String, Vec<Series>)> = (0..n)
        .map(|j| {
            (
                format!("e{} (rad)", j + 1),
                vec![series(
                    format!("joint {}", j + 1),
                    col(&|r| r.e()[j]),
                    color(j),
                    false,
                )],
            )
        })
        .collect();
    panels(
        &dir.join("tracking_error.png"),
        &format!("{name}: tracking error e = q − q_ref (true q)"),
        "t (s)",
        &e_rows,
        marks,
        false,
    )?;
    // One panel per diagonal entry, plus M12 for the paper's two joints (Fig. 4).
    let mut entries: Vec<(usize, usize)> = (0..n).map(|i| (i, i)).collect();
    if n == 2 {
        entries.insert(1, (0, 1));
    }
    let m_rows: Vec<(String, Vec<Series>)> = entries
        .iter()
        .enumerate()
        .map(|(p, &(i, j))| {
            let name = format!("M{}{}", i + 1, j + 1);
            let x = crate::signals::tri(n, i, j);
            (
                format!("{name} (kg·m²)"),
                vec![
                    series(
                        format!("{name} estimated (Mbar)"),
                        col(&|r| r.m_bar[x]),
                        color(p),
                        false,
                    ),
                    series(format!("{name} true M(q)"), col(&|r| r.m[x]), BLACK, true),
                ],
            )
        })
        .collect();
    panels(
        &dir.join("m_estimate.png"),
        &format!("{name}: estimate Mbar against the true M(q)"),
        "t (s)",
        &m_rows,
        marks,
        false,
    )?;
    let n_rows: Vec<(String, Vec<Series>)> = (0..n)
        .map(|j| {
            (
                format!("N{} (Nm)", j + 1),
                vec![
                    series(
                        format!("N{} estimated (Nbar)", j + 1),
                        col(&|r| r.n_bar[j]),
                        color(j),
                        false,
                    ),
                    series(format!("N{} true", j + 1), col(&|r| r.n[j]), BLACK, true),
                ],
            )
        })
        .collect();
    panels(
        &dir.join("n_estimate.png"),
        &format!("{name}: estimate Nbar against the true N(q, qd)"),
        "t (s)",
        &n_rows,
        marks,
        false,
    )?;
    panels(
        &dir.join("torque.png"),
        &format!("{name}: applied joint torque"),
        "t (s)",
        &(0..n)
            .map(|j| {
                (
                    format!("τ{} (Nm)", j + 1),
                    vec![series(
                        format!("joint {}", j + 1),
                        col(&|r| r.tau[j]),
                        color(j),
                        false,
                    )],
                )
            })
            .collect::<Vec<_>>(),
        marks,
        false,
    )
}

/// Latency percentile curves (x: 1/(1−percentile), log) and per-second maxima over time.
pub fn timing_plots(dir: &Path, name: &str, t: &Timing, marks: &[f64]) -> Res {
    let mut ser = Vec::new();
    for (i, m) in t.metrics.iter().enumerate() {
        if m.hist.is_empty() {
            continue;
        }
        let pts: Vec<(f64, f64)> = m
            .hist
            .iter_quantiles(4)
            .map(|v| (v.quantile_iterated_to(), v.value_iterated_to() as f64 / 1e3))
            .filter(|(q, _)| *q < 1.0)
            .map(|(q, v)| ((1.0 / (1.0 - q)).log10(), v))
            .collect();
        ser.push(series(m.name, pts, COLORS[i % COLORS.len()], false));
    }
    if !ser.is_empty() {
        panels(
            &dir.join("latency_percentiles.png"),
            &format!("{name}: latency percentiles (from t_k)"),
            "percentile: log10(1/(1−p))  (1 = p90, 2 = p99, 3 = p99.9, 4 = p99.99)",
            &[("latency (µs, log)".into(), ser)],
            &[],
            true,
        )?;
    }
    let mut ser = Vec::new();
    for (i, m) in t.metrics.iter().enumerate() {
        let per_second = m.per_second_max();
        if per_second.is_empty() {
            continue;
        }
        ser.push(series(
            m.name,
            per_second
                .iter()
                .map(|(s, mx)| (*s as f64, *mx as f64 / 1e3))
                .collect(),
            COLORS[i % COLORS.len()],
            false,
        ));
    }
    if !ser.is_empty() {
        panels(
            &dir.join("per_second_max.png"),
            &format!("{name}: per-second maxima (vertical lines: parameter changes)"),
            "t (s)",
            &[("max latency in the second (µs, log)".into(), ser)],
            marks,
            true,
        )?;
    }
    Ok(())
}

/// The paper's Fig. 2 redone: magnitude (dB) of each family's second-derivative weights.
pub fn bode_plot(path: &Path, title: &str, curves: &[(String, Vec<(f64, f64)>)]) -> Res {
    let ser: Vec<Series> = curves
        .iter()
        .enumerate()
        .map(|(i, (n, p))| series(n.clone(), p.clone(), COLORS[i % COLORS.len()], false))
        .collect();
    panels(
        path,
        title,
        "frequency (Hz)",
        &[("|Σ w_i e^(−jωiTs)| (dB)".into(), ser)],
        &[150.0],
        false,
    )
}

/// Curves of y against x in one panel (the error-against-window figure of `monitor results`).
pub fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    curves: &[(String, Vec<(f64, f64)>)],
    log_y: bool,
) -> Res {
    let ser: Vec<Series> = curves
        .iter()
        .enumerate()
        .map(|(i, (n, p))| series(n.clone(), p.clone(), COLORS[i % COLORS.len()], false))
        .collect();
    panels(path, title, x_label, &[(y_label.into(), ser)], &[], log_y)
}

#[cfg(test)]
mod envelope_tests {
    use super::*;

    #[test]
    fn the_envelope_keeps_every_spike_in_bounded_rows() {
        let mut env = Envelope::new(100);
        let mut rows = Vec::new();
        for k in 0..1_000_000u64 {
            let mut r = SignalRow {
                k,
                t: k as f64 * 1e-3,
                joints: 2,
                ..SignalRow::default()
            };
            r.q[0] = if k == 654_321 {
                0.5
            } else {
                1e-4 * ((k % 7) as f64)
            };
            r.tau[1] = if k == 10 { -80.0 } else { 1.0 };
            env.push(&r);
            if k < 1000 {
                rows.push(r);
            }
        }
        let out = env.rows();
        assert!(out.len() <= 400, "{} rows", out.len());
        let emax = out.iter().map(|r| r.e()[0]).fold(f64::MIN, f64::max);
        let tmin = out.iter().map(|r| r.tau[1]).fold(f64::MAX, f64::min);
        assert_eq!((emax, tmin), (0.5, -80.0));
        // time order, and the first and last rows' times kept
        assert!(out.windows(2).all(|w| w[0].t <= w[1].t));
        assert_eq!(out.first().unwrap().t, 0.0);
        assert!((out.last().unwrap().t - 999.999).abs() < 1e-9);
        // a short run is its own envelope
        let small = Envelope::of(&rows, 1000).rows();
        assert_eq!(small.len(), 1000);
        assert!(small
            .iter()
            .zip(&rows)
            .all(|(a, b)| a.e()[0] == b.e()[0] && a.tau == b.tau));
    }
}
