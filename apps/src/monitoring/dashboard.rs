//! The live view of `monitor attach` / `monitor run` on a terminal: a ratatui panel drawn inline
//! (below the shell's last line, no alternate screen, so what it leaves is readable afterwards),
//! refreshed a few times a second. Off a terminal the monitor prints plain lines instead.

use monitor::signals::SignalRow;
use monitor::timing::Timing;
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Paragraph, Row, Table};
use ratatui::{DefaultTerminal, TerminalOptions, Viewport};

pub struct Dashboard {
    term: DefaultTerminal,
    title: String,
}

impl Dashboard {
    /// Starts the inline view (None if the terminal cannot be set up).
    pub fn new(title: &str) -> Option<Self> {
        let term = ratatui::try_init_with_options(TerminalOptions {
            viewport: Viewport::Inline(14),
        })
        .ok()?;
        Some(Self {
            term,
            title: title.to_string(),
        })
    }

    pub fn draw(&mut self, t: &Timing, row: Option<&SignalRow>, elapsed_s: f64) {
        let title = self.title.clone();
        let _ = self.term.draw(|f| {
            let area = f.area();
            let [head, table, foot] = Layout::vertical([Constraint::Length(2), Constraint::Length(8), Constraint::Length(3)]).areas(area);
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
            let track = match row {
                Some(r) => format!(
                    " e = [{:+.5}, {:+.5}] rad   M̄11 {:.3} (true {:.3})   M̄12 {:.3} ({:.3})   M̄22 {:.3} ({:.3})   cond {:.1e}",
                    r.e()[0],
                    r.e()[1],
                    r.m_bar[0],
                    r.m[0],
                    r.m_bar[1],
                    r.m[1],
                    r.m_bar[2],
                    r.m[2],
                    r.cond
                ),
                None => " waiting for the loop …".into(),
            };
            f.render_widget(Paragraph::new(track).block(Block::default().borders(Borders::TOP)), foot);
        });
    }
}

impl Drop for Dashboard {
    fn drop(&mut self) {
        ratatui::restore();
        println!();
    }
}
