//! The run folder's CSV files (`series.csv`, `measurements.csv`) as
//! numeric columns read by header name.

use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// A numeric CSV table (non-numeric cells read as NaN).
#[derive(Debug, Clone, Default)]
pub struct Table {
    cols: BTreeMap<String, usize>,
    rows: Vec<Vec<f64>>,
}

impl Table {
    /// Parses CSV text with a header line.
    pub fn parse(text: &str) -> Self {
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let cols = lines
            .next()
            .map(|h| {
                h.split(',')
                    .enumerate()
                    .map(|(i, c)| (c.trim().to_string(), i))
                    .collect()
            })
            .unwrap_or_default();
        let rows = lines
            .map(|l| {
                l.split(',')
                    .map(|c| c.trim().parse::<f64>().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        Self { cols, rows }
    }

    /// Reads a CSV file.
    pub fn read(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Ok(Self::parse(&text))
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// True without rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// One column (NaN where missing).
    pub fn col(&self, name: &str) -> Vec<f64> {
        match self.cols.get(name) {
            Some(&i) => self
                .rows
                .iter()
                .map(|r| r.get(i).copied().unwrap_or(f64::NAN))
                .collect(),
            None => vec![f64::NAN; self.rows.len()],
        }
    }
}
