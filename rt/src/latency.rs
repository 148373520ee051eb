//! Latency histograms as every process keeps them: ns values from 1 ns to 60 s at 3
//! significant digits (hdrhistogram), and their closing line in µs.

use hdrhistogram::Histogram;

/// An empty latency histogram (ns).
pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("static bounds")
}

/// A latency histogram's closing line in µs: `p50 … p99 … p99.9 … max …` (the processes'
/// own summaries at exit).
pub fn quantiles_us(h: &Histogram<u64>) -> String {
    let us = |v: u64| v as f64 / 1e3;
    format!(
        "p50 {:8.2}  p99 {:8.2}  p99.9 {:8.2}  max {:8.2}",
        us(h.value_at_quantile(0.5)),
        us(h.value_at_quantile(0.99)),
        us(h.value_at_quantile(0.999)),
        us(h.max())
    )
}
