//! `render`, `detect` and `accuracy`: the simulator and the detector on
//! single frames, without the stack.

use super::*;

/// The scenario's config with `--clutter LEVEL` (an override that comes
/// before the `--set` ones, so that those win) and the `--set` overrides.
pub(super) fn config_with_clutter(
    scenario: &str,
    clutter: Option<String>,
    mut set: Vec<String>,
) -> Result<netinspect_config::Config> {
    if let Some(level) = clutter {
        set.insert(0, format!("clutter.level={level}"));
    }
    Ok(netinspect_config::Config::for_scenario(scenario, &set)?)
}

/// The image layout of `detect`'s flags, each checked (the flag named in
/// the error), with the config's sonar geometry for what is not given.
#[allow(clippy::too_many_arguments)]
pub(super) fn image_layout(
    layout: LayoutArg,
    fov_deg: Option<f64>,
    range_m: Option<&str>,
    apex_px: Option<&str>,
    m_per_px: Option<&str>,
    flip: bool,
    mirror: bool,
) -> Result<tools::offline::ImageLayout> {
    use tools::offline::{parse_floats, ImageLayout};
    if layout == LayoutArg::Canvas {
        let given = [
            ("--fov-deg", fov_deg.is_some()),
            ("--range-m", range_m.is_some()),
            ("--apex-px", apex_px.is_some()),
            ("--m-per-px", m_per_px.is_some()),
            ("--flip-range", flip),
            ("--mirror", mirror),
        ];
        if let Some((flag, _)) = given.iter().find(|(_, g)| *g) {
            bail!("{flag} describes a polar or fan image: add --layout polar or --layout fan");
        }
        return Ok(ImageLayout::Canvas);
    }
    // The image's geometry, never the scenario's sonar: a guess would give
    // a confident, wrong distance.
    let what = if layout == LayoutArg::Polar {
        "--layout polar needs the image's geometry: --fov-deg (the field of view \
         between the outer columns) and --range-m START,END (the nearest row's \
         range and the far edge of the last row)"
    } else {
        "--layout fan needs the image's geometry: --fov-deg (the fan's opening), \
         --range-m (the maximum range shown), --apex-px X,Y (the sonar's pixel) \
         and --m-per-px (the display's scale)"
    };
    let (Some(fov), Some(_)) = (fov_deg, range_m) else {
        bail!("{what}");
    };
    if !(fov.is_finite() && fov > 0.0 && fov < 180.0) {
        bail!("--fov-deg {fov}: the field of view must be in (0, 180) degrees");
    }
    let fov_rad = fov.to_radians();
    if layout == LayoutArg::Polar {
        if apex_px.is_some() || m_per_px.is_some() {
            bail!("--apex-px and --m-per-px describe a fan image (--layout fan)");
        }
        let range = match range_m {
            Some(s) => {
                let v = parse_floats(s, 2, "--range-m (polar: START,END)")?;
                [v[0], v[1]]
            }
            None => bail!("{what}"),
        };
        if !(range[0] >= 0.0 && range[1] > range[0]) {
            bail!(
                "--range-m {},{}: need 0 <= START < END (m)",
                range[0],
                range[1]
            );
        }
        return Ok(ImageLayout::Polar {
            fov_rad,
            range_m: range,
            flip,
            mirror,
        });
    }
    let range_max_m = match range_m {
        Some(s) => parse_floats(s, 1, "--range-m (fan: the maximum range)")?[0],
        None => bail!("{what}"),
    };
    if range_max_m <= 0.0 {
        bail!("--range-m {range_max_m}: the maximum range must be > 0 m");
    }
    let (Some(apex_s), Some(_)) = (apex_px, m_per_px) else {
        bail!("{what}");
    };
    let apex = Some(parse_floats(apex_s, 2, "--apex-px").map(|v| [v[0], v[1]])?);
    let m_per_px = m_per_px.map(m_per_px_of).transpose()?;
    Ok(ImageLayout::Fan {
        fov_rad,
        range_max_m,
        apex_px: apex,
        m_per_px,
        flip,
        mirror,
    })
}

/// `--m-per-px S` (square pixels) or `X,Y` (across, down), each > 0.
fn m_per_px_of(s: &str) -> Result<[f64; 2]> {
    let n = s.split(',').count();
    let what = "--m-per-px (S, or X,Y across and down)";
    let v = tools::offline::parse_floats(s, if n == 1 { 1 } else { 2 }, what)?;
    let xy = [v[0], *v.get(1).unwrap_or(&v[0])];
    if !xy.iter().all(|m| *m > 0.0) {
        bail!("--m-per-px {s}: each scale must be > 0 m per pixel");
    }
    Ok(xy)
}

/// `detect --layout`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(super) enum LayoutArg {
    Canvas,
    Polar,
    Fan,
}

/// `netinspect render`.
pub(super) fn render(j: bool, a: RenderArgs) -> Result<()> {
    let RenderArgs {
        pose,
        scenario,
        out,
        polar,
        raw,
        ping,
        time,
        velocity,
        clutter,
        no_structure,
        sensor_fault,
        set,
    } = a;
    let cfg = config_with_clutter(&scenario, clutter, set)?;
    let p = tools::offline::parse_floats(&pose, 4, "--pose")?;
    let mut req = tools::offline::RenderRequest::at([p[0], p[1], p[2], p[3]]);
    req.ping = ping;
    req.time_s = time;
    req.structure = !no_structure;
    req.sensor_fault = sensor_fault
        .map(|k| {
            k.parse::<netinspect_config::SensorFaultKind>()
                .map_err(|e| anyhow::anyhow!("--sensor-fault: {e}"))
        })
        .transpose()?;
    if let Some(v) = velocity {
        let v = tools::offline::parse_floats(&v, 3, "--velocity")?;
        req.velocity_body_mps = [v[0], v[1], v[2]];
    }
    let v = tools::offline::render(&cfg, &req, &out, polar, raw.as_deref())?;
    print(j, &v, |v| {
        format!(
            "wrote {} ({}x{}), render {:.2} ms",
            v["out"].as_str().unwrap_or("?"),
            v["width"],
            v["height"],
            v["render_ms"].as_f64().unwrap_or(f64::NAN)
        )
    });
    Ok(())
}

/// `netinspect convert`.
pub(super) fn convert(j: bool, a: ConvertArgs) -> Result<()> {
    let ConvertArgs {
        file,
        to: ConvertTo::Mcap,
        out,
        config,
        set,
    } = a;
    let cfg = netinspect_config::Config::for_scenario(&config, &set)?;
    let out = out.unwrap_or_else(|| file.with_extension("mcap"));
    let done = tools::convert::log_to_mcap(&cfg, &file, &out)?;
    if j {
        let mut v = serde_json::to_value(&done)?;
        v["out"] = serde_json::json!(out.display().to_string());
        super::out_line(&v)?;
    } else {
        super::out_line(format_args!(
            "{}: {} pings ({} valid, {} skipped) -> {}",
            file.display(),
            done.pings,
            done.valid,
            done.bad_pings,
            out.display()
        ))?;
    }
    if let Some(why) = &done.damaged {
        eprintln!("warning: the log ends early, every ping before it was written: {why}");
    }
    Ok(())
}

/// `netinspect detect`.
pub(super) fn detect(j: bool, a: DetectArgs) -> Result<()> {
    let DetectArgs {
        files,
        prior_center_m,
        prior_center_px,
        config,
        dump,
        set,
        layout,
        fov_deg,
        range_m,
        apex_px,
        m_per_px,
        flip_range,
        mirror,
        sequence,
    } = a;
    let mut cfg = netinspect_config::Config::for_scenario(&config, &set)?;
    let layout = image_layout(
        layout,
        fov_deg,
        range_m.as_deref(),
        apex_px.as_deref(),
        m_per_px.as_deref(),
        flip_range,
        mirror,
    )?;
    layout.apply_to(&mut cfg);
    let pm = prior_center_m
        .map(|s| tools::offline::parse_floats(&s, 2, "--prior-center-m").map(|v| [v[0], v[1]]))
        .transpose()?;
    let pp = prior_center_px
        .map(|s| tools::offline::parse_floats(&s, 2, "--prior-center-px").map(|v| [v[0], v[1]]))
        .transpose()?;
    let rows = tools::offline::detect(&cfg, &files, pm, pp, dump.as_deref(), layout, sequence)?;
    for r in rows {
        if j {
            super::out_line(&r)?;
        } else {
            super::out_line(format_args!(
                "{}: {} centre_m {} distance {:.3} m from the vehicle centre, {:.3} m from the sonar ({} points, {} blobs, pole {}, xi {}-{}, support {:.0} deg)",
                r["file"].as_str().unwrap_or("?"),
                if r["valid"].as_bool() == Some(true) {
                    "valid"
                } else {
                    r["reason"].as_str().unwrap_or("invalid")
                },
                r["center_m"],
                r["distance_from_vehicle_m"].as_f64().unwrap_or(f64::NAN),
                r["distance_from_sonar_m"].as_f64().unwrap_or(f64::NAN),
                r["n_points"],
                r["n_blobs"],
                r["pole_detected"],
                r["xi_grey"][0],
                r["xi_grey"][1],
                r["evidence"]["support_deg"].as_f64().unwrap_or(f64::NAN)
            ))?;
            if let Some(h) = r["hint"].as_str() {
                super::out_line(format_args!("  hint: {h}"))?;
            }
            let g = &r["frame"];
            if let (Some(b), Some(n), Some(r1), Some(fov)) = (
                g["n_beams"].as_u64(),
                g["n_bins"].as_u64(),
                g["range_m"][1].as_f64(),
                g["fov_deg"].as_f64(),
            ) {
                super::out_line(format_args!(
                    "  frame: {b} beams x {n} bins to {r1:.2} m over {fov:.1} deg"
                ))?;
            }
        }
    }
    Ok(())
}

/// `netinspect accuracy`.
pub(super) fn accuracy(j: bool, a: AccuracyArgs) -> Result<()> {
    let AccuracyArgs {
        distance,
        depth,
        n,
        table,
        prior_offset,
        cold,
        no_map,
        calibrate,
        write,
        dump_misses,
        display_scale,
        config,
        clutter,
        set,
    } = a;
    let cfg = config_with_clutter(&config, clutter, set)?;
    if let Some(s) = display_scale {
        if !(0.25..=4.0).contains(&s) {
            bail!("--display-scale {s}: allowed 0.25 to 4");
        }
    }
    use tools::accuracy::Prior;
    let off = match prior_offset {
        Some(s) => {
            let v = tools::offline::parse_floats(&s, 2, "--prior-offset")?;
            Prior::Map([v[0], v[1]])
        }
        None if cold => Prior::Cold,
        None if no_map => Prior::NoMap,
        None => Prior::Map([0.0; 2]),
    };
    let cases: Vec<(f64, f64)> = if table {
        tools::accuracy::TABLE_4_3
            .iter()
            .map(|r| (r.0, r.1))
            .collect()
    } else {
        vec![(distance, depth)]
    };
    if calibrate {
        let mut v = tools::accuracy::calibrate_distance(&cfg, &cases, n)?;
        if let Some(path) = write {
            let c = &v["distance_correction"];
            let per_m = v["distance_correction_per_m"].as_f64();
            tools::accuracy::write_distance_correction(&path, c, per_m)?;
            v["written_to"] = json!(path.display().to_string());
        }
        print(j, &v, |v| v.to_string());
        return Ok(());
    }
    let rows = tools::accuracy::rows(&cfg, &cases, n, off, dump_misses.as_deref(), display_scale)?;
    let v = tools::accuracy::rows_json(&rows);
    print(j, &v, tools::accuracy::rows_summary);
    Ok(())
}

/// `netinspect looks`.
pub(super) fn looks(j: bool, a: LooksArgs) -> Result<()> {
    let LooksArgs { n, only, out, set } = a;
    if n == 0 {
        bail!("--n 0: at least one frame per row");
    }
    let looks = tools::looks::select(only.as_deref());
    if looks.is_empty() {
        let names: Vec<&str> = tools::looks::LOOKS.iter().map(|l| l.name).collect();
        bail!(
            "--only {only:?} matches no look; the looks: {}",
            names.join(", ")
        );
    }
    let rows = tools::looks::sweep(&looks, n, &set)?;
    let v = tools::looks::sweep_json(&rows, n);
    if let Some(path) = out {
        let text = serde_json::to_string_pretty(&v)?;
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    print(j, &v, tools::looks::sweep_markdown);
    Ok(())
}
