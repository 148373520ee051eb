//! The live view of `monitor attach` / `monitor run` on a terminal: a ratatui panel drawn inline
//! (below the shell's last line, no alternate screen, so what it leaves is readable afterwards),
//! refreshed a few times a second. Off a terminal the monitor prints plain lines instead.
//!
//! Every joint has a line: its e, M̄_jj against the true M_jj, and a sparkline of |e| over the
//! last refreshes; below, a sparkline of the sensor-to-actuator latency (the largest of each
//! second so far). What it shows is `monitor::live::panel`; this file only draws it.

use monitor::live::panel::PanelState;
use monitor::signals::SignalRow;
use monitor::timing::Timing;
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Paragraph, Row, Sparkline, Table};
use ratatui::{DefaultTerminal, TerminalOptions, Viewport};

pub struct Dashboard {
    term: DefaultTerminal,
    title: String,
    joints: usize,
    state: PanelState,
}

/// Rows of everything but the joints: title and rate (2), the latency table (8), the joint
/// block's border and header (2), the latency sparkline (2).
const FIXED_ROWS: u16 = 14;

impl Dashboard {
    /// Starts the inline view for an arm of `joints` joints (None if the terminal cannot be
    /// set up).
    pub fn new(title: &str, joints: usize) -> Option<Self> {
        let joints = joints.clamp(1, protocol::MAX_JOINTS);
        let term = ratatui::try_init_with_options(TerminalOptions {
            viewport: Viewport::Inline(FIXED_ROWS + joints as u16),
        })
        .ok()?;
        Some(Self {
            term,
            title: title.to_string(),
            joints,
            state: PanelState::default(),
        })
    }

    pub fn draw(&mut self, t: &Timing, row: Option<&SignalRow>, elapsed_s: f64) {
        let latency = t
            .metrics
            .iter()
            .find(|m| m.name == "sensor_to_actuator")
            .and_then(|m| m.recent_max_ns())
            .map(|ns| ns as f64 / 1e3);
        self.state.sample(row, latency);
        let title = self.title.clone();
        let state = &self.state;
        let n = self.joints as u16;
        let _ = self.term.draw(|f| {
            let area = f.area();
            let [head, table, joints, lat] = Layout::vertical([
                Constraint::Length(2),
                Constraint::Length(8),
                Constraint::Length(n + 2),
                Constraint::Length(2),
            ])
            .areas(area);
            let rate = if elapsed_s > 0.0 { t.cycles as f64 / elapsed_s } else { 0.0 };
            f.render_widget(
                Paragraph::new(vec![
                    Line::styled(format!(" {title}"), Style::default().add_modifier(Modifier::BOLD)),
                    Line::from(format!(
                        " t = {:7.2} s   cycles {}   {:.0} Hz   deadline misses {}   longest run {}",
                        t.cycles as f64 * protocol::PERIOD_S,
                        t.cycles,
                        rate,
                        t.misses.count,
                        t.misses.longest_run
                    )),
                ]),
                head,
            );
            let rows: Vec<Row> = t
                .metrics
                .iter()
                .map(|m| {
                    let h = &m.hist;
                    let cell = |q: f64| if h.is_empty() { "-".to_string() } else { format!("{:.1}", h.value_at_quantile(q) as f64 / 1e3) };
                    let max = if h.is_empty() { "-".into() } else { format!("{:.1}", h.max() as f64 / 1e3) };
                    let style = if !h.is_empty() && h.max() > protocol::PERIOD_NS && m.name != "sample_interarrival" { Style::default().fg(Color::Red) } else { Style::default() };
                    Row::new(vec![m.name.to_string(), h.len().to_string(), cell(0.5), cell(0.99), cell(0.999), max]).style(style)
                })
                .collect();
            let widths = [Constraint::Length(22), Constraint::Length(9), Constraint::Length(9), Constraint::Length(9), Constraint::Length(9), Constraint::Length(10)];
            f.render_widget(
                Table::new(rows, widths)
                    .header(Row::new(vec!["metric (µs from t_k)", "count", "p50", "p99", "p99.9", "max"]).style(Style::default().add_modifier(Modifier::BOLD)))
                    .block(Block::default().borders(Borders::TOP)),
                table,
            );
            let block = Block::default().borders(Borders::TOP);
            let inner = block.inner(joints);
            f.render_widget(block, joints);
            let lines = state.joints();
            let mut constraints = vec![Constraint::Length(1); lines.len() + 1];
            constraints.push(Constraint::Min(0));
            let slots = Layout::vertical(constraints).split(inner);
            let cond = state.cond().map_or("-".into(), |c| format!("{c:.1e}"));
            f.render_widget(
                Paragraph::new(format!(" joint          e (rad)     M̄jj    M(q)jj   |e| recent        cond {cond}"))
                    .style(Style::default().add_modifier(Modifier::BOLD)),
                slots[0],
            );
            if lines.is_empty() {
                f.render_widget(Paragraph::new(" waiting for the loop …"), slots[1]);
            }
            for (i, l) in lines.iter().enumerate() {
                let [text, spark] = Layout::horizontal([Constraint::Length(48), Constraint::Min(0)]).areas(slots[i + 1]);
                f.render_widget(
                    Paragraph::new(format!(
                        " {:>5}   {:>+12.6}  {:>8.4}  {:>8.4}",
                        l.joint, l.e, l.m_bar, l.m_true
                    )),
                    text,
                );
                f.render_widget(Sparkline::default().data(&l.history_urad).style(Style::default().fg(Color::Cyan)), spark);
            }
            let lat_data = state.latency_us();
            let [label, spark] = Layout::horizontal([Constraint::Length(48), Constraint::Min(0)])
                .areas(Block::default().borders(Borders::TOP).inner(lat));
            f.render_widget(Block::default().borders(Borders::TOP), lat);
            f.render_widget(
                Paragraph::new(format!(
                    " sensor→actuator, worst of each second: {} µs",
                    lat_data.last().map_or("-".into(), |v| v.to_string())
                )),
                label,
            );
            f.render_widget(Sparkline::default().data(&lat_data).style(Style::default().fg(Color::Yellow)), spark);
        });
    }
}

impl Drop for Dashboard {
    fn drop(&mut self) {
        ratatui::restore();
        println!();
    }
}
