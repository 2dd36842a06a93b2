//! The run folder's CSV files, one row type each: `series.csv`
//! ([`Sample`]), `measurements.csv` ([`MeasSample`]) and `ground_truth.csv`
//! ([`GroundTruth`]).
//!
//! A row type's columns are one list ([`CsvRow::COLUMNS`]: the header name,
//! how the recorder prints the cell, how a reader sets it back), so the
//! header, the rows and the report's reading cannot disagree: the report
//! reads the rows back as the typed row ([`read`]), and a file without one
//! of the columns is an error naming it.

use crate::metrics::{MeasSample, Sample};
use anyhow::{bail, Context, Result};
use shared_types::{invalid_reason, GroundTruth};
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// One column of the row type `R`.
pub struct Column<R> {
    /// Its header name.
    pub name: &'static str,
    /// Prints the row's cell (the file's number format).
    write: fn(&R, &mut dyn Write) -> io::Result<()>,
    /// Sets the row's field from a cell; None when the cell does not read.
    read: fn(&mut R, &str) -> Option<()>,
}

/// A row of one of the run folder's CSV files.
pub trait CsvRow: Default + Sized + 'static {
    /// The columns, in file order.
    const COLUMNS: &'static [Column<Self>];
}

/// `name` of a column of a plain field (`expr` a place of the row `r`),
/// printed with `fmt`.
macro_rules! column {
    ($name:literal, $fmt:literal, |$r:ident| $field:expr) => {
        Column {
            name: $name,
            write: |$r, w| write!(w, $fmt, $field),
            read: |$r, cell| {
                $field = cell.parse().ok()?;
                Some(())
            },
        }
    };
    ($name:literal, $fmt:literal, |$r:ident| $get:expr, |$rs:ident, $c:ident| $set:expr) => {
        Column {
            name: $name,
            write: |$r, w| write!(w, $fmt, $get),
            read: |$rs, $c| {
                $set;
                Some(())
            },
        }
    };
}

/// A 0/1 cell.
fn flag(cell: &str) -> Option<bool> {
    match cell {
        "1" => Some(true),
        "0" => Some(false),
        _ => None,
    }
}

/// An invalid-reason name back to its code.
fn reason(cell: &str) -> Option<u32> {
    (0..=255).find(|c| invalid_reason::name(*c) == cell)
}

impl CsvRow for Sample {
    const COLUMNS: &'static [Column<Self>] = &[
        column!("t_s", "{:.3}", |x| x.t_s),
        column!("x_m", "{:.5}", |x| x.x_m),
        column!("y_m", "{:.5}", |x| x.y_m),
        column!("z_m", "{:.5}", |x| x.z_m),
        column!("yaw_rad", "{:.6}", |x| x.yaw_rad),
        column!("u_mps", "{:.5}", |x| x.u_mps),
        column!("v_mps", "{:.5}", |x| x.v_mps),
        column!("r_radps", "{:.6}", |x| x.r_radps),
        column!("uc_mps", "{:.5}", |x| x.uc_mps),
        column!("vc_mps", "{:.5}", |x| x.vc_mps),
        column!("surge_ref_mps", "{:.5}", |x| x.surge_ref_mps),
        column!("sway_ref_mps", "{:.5}", |x| x.sway_ref_mps),
        column!("yaw_d_rad", "{:.6}", |x| x.yaw_d_rad),
        column!("depth_ref_m", "{:.4}", |x| x.depth_ref_m),
        column!("phase", "{}", |x| x.phase),
        column!("laps", "{}", |x| x.laps),
        column!("d_actual_m", "{:.5}", |x| x.d_actual_m),
        column!("yaw_ideal_rad", "{:.6}", |x| x.yaw_ideal_rad),
        column!("post_clearance_m", "{:.5}", |x| x.post_clearance_m),
        column!("rpm0", "{:.1}", |x| x.rpm[0]),
        column!("rpm1", "{:.1}", |x| x.rpm[1]),
        column!("rpm2", "{:.1}", |x| x.rpm[2]),
        column!("rpm3", "{:.1}", |x| x.rpm[3]),
    ];
}

impl CsvRow for MeasSample {
    const COLUMNS: &'static [Column<Self>] = &[
        column!("t_s", "{:.3}", |x| x.t_s),
        column!("valid", "{}", |x| u8::from(x.valid), |x, c| x.valid =
            flag(c)?),
        column!(
            "reason",
            "{}",
            |x| invalid_reason::name(x.reason),
            |x, c| x.reason = reason(c)?
        ),
        column!("d_m", "{:.5}", |x| x.d_m),
        column!("d_corr_m", "{:.5}", |x| x.d_corr_m),
        column!("d_actual_m", "{:.5}", |x| x.d_actual_m),
        column!("center_err_m", "{:.5}", |x| x.center_err_m),
        column!("n_points", "{}", |x| x.n_points),
        column!("pole", "{}", |x| u8::from(x.pole), |x, c| x.pole = flag(c)?),
    ];
}

impl CsvRow for GroundTruth {
    const COLUMNS: &'static [Column<Self>] = &[
        column!("stamp_ns", "{}", |g| g.header.stamp_ns),
        column!("x_m", "{:.9}", |g| g.position_ned_m[0]),
        column!("y_m", "{:.9}", |g| g.position_ned_m[1]),
        column!("z_m", "{:.9}", |g| g.position_ned_m[2]),
        column!("yaw_rad", "{:.9}", |g| g.roll_pitch_yaw_rad[2]),
        column!("u_mps", "{:.9}", |g| g.body_velocity_mps[0]),
        column!("v_mps", "{:.9}", |g| g.body_velocity_mps[1]),
        column!("w_mps", "{:.9}", |g| g.body_velocity_mps[2]),
        column!("r_radps", "{:.9}", |g| g.body_rate_radps[2]),
        column!("tau_u", "{:.6}", |g| g.tau_achieved[0]),
        column!("tau_v", "{:.6}", |g| g.tau_achieved[1]),
        column!("tau_w", "{:.6}", |g| g.tau_achieved[2]),
        column!("tau_r", "{:.6}", |g| g.tau_achieved[3]),
    ];
}

/// The header line of `R`'s file (without the newline).
pub fn header<R: CsvRow>() -> String {
    let names: Vec<&str> = R::COLUMNS.iter().map(|c| c.name).collect();
    names.join(",")
}

/// Creates `path` with `R`'s header line.
pub fn create<R: CsvRow>(path: &Path) -> Result<BufWriter<File>> {
    let mut w =
        BufWriter::new(File::create(path).with_context(|| format!("creating {}", path.display()))?);
    writeln!(w, "{}", header::<R>())?;
    Ok(w)
}

/// Writes one row of `R`'s file.
pub fn write_row<R: CsvRow>(w: &mut impl Write, r: &R) -> io::Result<()> {
    for (i, c) in R::COLUMNS.iter().enumerate() {
        if i > 0 {
            w.write_all(b",")?;
        }
        (c.write)(r, w)?;
    }
    w.write_all(b"\n")
}

/// Parses the text of `R`'s file (`origin` names it in errors). The
/// columns are found by their header names, in any order; one missing, or
/// a cell that does not read, is an error naming the column.
pub fn parse<R: CsvRow>(text: &str, origin: &str) -> Result<Vec<R>> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, head)) = lines.next() else {
        return Ok(Vec::new());
    };
    let names: Vec<&str> = head.split(',').map(str::trim).collect();
    let mut at = Vec::with_capacity(R::COLUMNS.len());
    for c in R::COLUMNS {
        match names.iter().position(|n| *n == c.name) {
            Some(i) => at.push(i),
            None => bail!("{origin}: no column `{}`", c.name),
        }
    }
    let mut rows = Vec::new();
    for (n, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let mut r = R::default();
        for (c, i) in R::COLUMNS.iter().zip(&at) {
            let cell = cells.get(*i).copied().unwrap_or("");
            if (c.read)(&mut r, cell).is_none() {
                bail!(
                    "{origin} line {}: column `{}`: cannot read `{cell}`",
                    n + 1,
                    c.name
                );
            }
        }
        rows.push(r);
    }
    Ok(rows)
}

/// Reads `R`'s file.
pub fn read<R: CsvRow>(path: &Path) -> Result<Vec<R>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    parse(&text, &path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_are_the_files() {
        assert_eq!(
            header::<Sample>(),
            "t_s,x_m,y_m,z_m,yaw_rad,u_mps,v_mps,r_radps,uc_mps,vc_mps,surge_ref_mps,sway_ref_mps,yaw_d_rad,depth_ref_m,phase,laps,d_actual_m,yaw_ideal_rad,post_clearance_m,rpm0,rpm1,rpm2,rpm3"
        );
        assert_eq!(
            header::<MeasSample>(),
            "t_s,valid,reason,d_m,d_corr_m,d_actual_m,center_err_m,n_points,pole"
        );
        assert_eq!(
            header::<GroundTruth>(),
            "stamp_ns,x_m,y_m,z_m,yaw_rad,u_mps,v_mps,w_mps,r_radps,tau_u,tau_v,tau_w,tau_r"
        );
    }

    #[test]
    fn rows_print_as_before_and_read_back() {
        let s = Sample {
            t_s: 1.25,
            x_m: 15.123456,
            yaw_rad: -0.5,
            depth_ref_m: 2.0,
            phase: 3,
            laps: 1,
            post_clearance_m: f64::INFINITY,
            rpm: [100.04, -100.0, 50.0, -50.0],
            ..Default::default()
        };
        let mut out = Vec::new();
        write_row(&mut out, &s).unwrap();
        let line = String::from_utf8(out).unwrap();
        let old = format!(
            "{:.3},{:.5},{:.5},{:.5},{:.6},{:.5},{:.5},{:.6},{:.5},{:.5},{:.5},{:.5},{:.6},{:.4},{},{},{:.5},{:.6},{:.5},{:.1},{:.1},{:.1},{:.1}\n",
            s.t_s, s.x_m, s.y_m, s.z_m, s.yaw_rad, s.u_mps, s.v_mps, s.r_radps, s.uc_mps, s.vc_mps,
            s.surge_ref_mps, s.sway_ref_mps, s.yaw_d_rad, s.depth_ref_m, s.phase, s.laps,
            s.d_actual_m, s.yaw_ideal_rad, s.post_clearance_m, s.rpm[0], s.rpm[1], s.rpm[2], s.rpm[3]
        );
        assert_eq!(line, old);
        let back: Vec<Sample> = parse(&format!("{}\n{line}", header::<Sample>()), "t").unwrap();
        assert_eq!((back[0].phase, back[0].laps, back[0].rpm[0]), (3, 1, 100.0));
        assert_eq!(back[0].post_clearance_m, f64::INFINITY);
        let m = MeasSample {
            valid: false,
            reason: invalid_reason::TOO_FEW_POINTS,
            d_m: f64::NAN,
            n_points: 3,
            ..Default::default()
        };
        let mut out = Vec::new();
        write_row(&mut out, &m).unwrap();
        let line = String::from_utf8(out).unwrap();
        assert_eq!(
            line,
            "0.000,0,too_few_points,NaN,0.00000,0.00000,0.00000,3,0\n"
        );
        let back: Vec<MeasSample> =
            parse(&format!("{}\n{line}", header::<MeasSample>()), "t").unwrap();
        assert_eq!(back[0].reason, invalid_reason::TOO_FEW_POINTS);
        assert!(back[0].d_m.is_nan() && !back[0].valid);
    }

    #[test]
    fn a_missing_or_bad_column_is_named() {
        let e = parse::<MeasSample>("t_s,valid\n1.0,1\n", "m.csv").unwrap_err();
        assert_eq!(e.to_string(), "m.csv: no column `reason`");
        let text = format!("{}\n1.0,2,ok,1,1,1,1,3,0\n", header::<MeasSample>());
        let e = parse::<MeasSample>(&text, "m.csv").unwrap_err();
        assert_eq!(
            e.to_string(),
            "m.csv line 2: column `valid`: cannot read `2`"
        );
    }
}
