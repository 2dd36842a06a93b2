//! The run folder's CSV files: `series.csv`, `measurements.csv` and
//! `ground_truth.csv`.

use crate::metrics::{MeasSample, Sample};
use anyhow::{Context, Result};
use shared_types::GroundTruth;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

pub(super) const SERIES_HEADER: &str = "t_s,x_m,y_m,z_m,yaw_rad,u_mps,v_mps,r_radps,uc_mps,vc_mps,surge_ref_mps,sway_ref_mps,yaw_d_rad,depth_ref_m,phase,laps,d_actual_m,yaw_ideal_rad,post_clearance_m,rpm0,rpm1,rpm2,rpm3";

pub(super) const MEAS_HEADER: &str =
    "t_s,valid,reason,d_m,d_corr_m,d_actual_m,center_err_m,n_points,pole";

pub(super) const GROUND_TRUTH_HEADER: &str =
    "stamp_ns,x_m,y_m,z_m,yaw_rad,u_mps,v_mps,w_mps,r_radps,tau_u,tau_v,tau_w,tau_r";

pub(super) fn csv_with_header(path: &Path, header: &str) -> Result<BufWriter<File>> {
    let mut w =
        BufWriter::new(File::create(path).with_context(|| format!("creating {}", path.display()))?);
    writeln!(w, "{header}")?;
    Ok(w)
}

pub(super) fn write_ground_truth_row(w: &mut impl Write, g: &GroundTruth) -> std::io::Result<()> {
    let p = g.position_ned_m;
    let bv = g.body_velocity_mps;
    let t = g.tau_achieved;
    writeln!(
        w,
        "{},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.6},{:.6},{:.6},{:.6}",
        g.header.stamp_ns,
        p[0],
        p[1],
        p[2],
        g.yaw_rad(),
        bv[0],
        bv[1],
        bv[2],
        g.yaw_rate_radps(),
        t[0],
        t[1],
        t[2],
        t[3]
    )
}

pub(super) fn write_series_row(w: &mut impl Write, x: &Sample) -> std::io::Result<()> {
    writeln!(
        w,
        "{:.3},{:.5},{:.5},{:.5},{:.6},{:.5},{:.5},{:.6},{:.5},{:.5},{:.5},{:.5},{:.6},{:.4},{},{},{:.5},{:.6},{:.5},{:.1},{:.1},{:.1},{:.1}",
        x.t_s, x.x_m, x.y_m, x.z_m, x.yaw_rad, x.u_mps, x.v_mps, x.r_radps, x.uc_mps, x.vc_mps,
        x.surge_ref_mps, x.sway_ref_mps, x.yaw_d_rad, x.depth_ref_m, x.phase, x.laps,
        x.d_actual_m, x.yaw_ideal_rad, x.post_clearance_m, x.rpm[0], x.rpm[1], x.rpm[2], x.rpm[3]
    )
}

pub(super) fn write_meas_row(w: &mut impl Write, x: &MeasSample) -> std::io::Result<()> {
    writeln!(
        w,
        "{:.3},{},{},{:.5},{:.5},{:.5},{:.5},{},{}",
        x.t_s,
        u8::from(x.valid),
        shared_types::invalid_reason::name(x.reason),
        x.d_m,
        x.d_corr_m,
        x.d_actual_m,
        x.center_err_m,
        x.n_points,
        u8::from(x.pole)
    )
}
