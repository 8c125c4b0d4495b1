//! Reports of a batch: per-cell tables (markdown and JSON) with means and 95%
//! confidence intervals, and plots (PNG and SVG).
//!
//! Confidence intervals: `mean ± 1.96 s/√n` for continuous metrics, Wilson score
//! intervals for proportions.

mod cells;
mod draw;
mod figures;
mod markdown;
mod writer;

pub use cells::{aggregate, CellStats, Estimate};
pub use markdown::markdown;
pub use writer::{write_report, Definitions, ReportOutput};
