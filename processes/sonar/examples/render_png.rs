//! Renders a few thesis poses to PNG (Cartesian, bilateral, binary) for a look:
//! `cargo run -p netinspect-sonar --example render_png -- OUT_DIR`.

use netinspect_sonar::{debug_view, Simulator, SonarPose};
use shared_types::SonarFrame;

fn crc32(data: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in data {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

fn png_gray(path: &std::path::Path, w: usize, h: usize, px: &[u8]) -> std::io::Result<()> {
    let mut raw = Vec::with_capacity((w + 1) * h);
    for row in px.chunks(w) {
        raw.push(0);
        raw.extend_from_slice(row);
    }
    // zlib with stored blocks.
    let mut z = vec![0x78, 0x01];
    let chunks: Vec<&[u8]> = raw.chunks(65535).collect();
    for (i, c) in chunks.iter().enumerate() {
        z.push(u8::from(i + 1 == chunks.len()));
        let n = c.len() as u16;
        z.extend_from_slice(&n.to_le_bytes());
        z.extend_from_slice(&(!n).to_le_bytes());
        z.extend_from_slice(c);
    }
    let (mut a, mut b) = (1u32, 0u32);
    for &x in &raw {
        a = (a + u32::from(x)) % 65521;
        b = (b + a) % 65521;
    }
    z.extend_from_slice(&((b << 16) | a).to_be_bytes());
    let mut out = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    let mut chunk = |ty: &[u8], data: &[u8]| {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut cd = ty.to_vec();
        cd.extend_from_slice(data);
        out.extend_from_slice(&cd);
        out.extend_from_slice(&crc32(&cd).to_be_bytes());
    };
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&(w as u32).to_be_bytes());
    ihdr.extend_from_slice(&(h as u32).to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]);
    chunk(b"IHDR", &ihdr);
    chunk(b"IDAT", &z);
    chunk(b"IEND", &[]);
    std::fs::write(path, out)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "/tmp/sonar_png".into());
    std::fs::create_dir_all(&dir)?;
    let cfg = netinspect_config::Config::default_config()?;
    let mut sim = Simulator::new(&cfg)?;
    let mut frame = SonarFrame::new_boxed();
    let rm = cfg.scene.post_radius_m();
    let cx = cfg.scene.cage_center_ned_m[0];
    let cases = [
        ("d10_z2.5", cx - rm - 10.0 - 0.2, 2.5),
        ("d4_z2", cx - rm - 4.0 - 0.2, 2.0),
        ("d2_z2", cx - rm - 2.0 - 0.2, 2.0),
        ("d2.5_z4", cx - rm - 2.5 - 0.2, 4.0),
        ("d2.5_z5", cx - rm - 2.5 - 0.2, 5.0),
        ("d2.5_z2", cx - rm - 2.5 - 0.2, 2.0),
    ];
    let thr = cfg.detector.threshold;
    for (name, x, z) in cases {
        let pose = SonarPose {
            position_ned_m: [x, 0.0, z],
            yaw_rad: 0.0,
        };
        let st = sim.render(&pose, 7, 1, &mut frame)?;
        let cart = debug_view::to_cartesian(&frame);
        let bil = debug_view::bilateral(&cart, debug_view::W, debug_view::H, 9, 75.0, 75.0);
        let bin: Vec<u8> = bil.iter().map(|&v| if v > thr { 255 } else { 0 }).collect();
        png_gray(
            &std::path::Path::new(&dir).join(format!("{name}_a.png")),
            debug_view::W,
            debug_view::H,
            &cart,
        )?;
        png_gray(
            &std::path::Path::new(&dir).join(format!("{name}_b.png")),
            debug_view::W,
            debug_view::H,
            &bil,
        )?;
        png_gray(
            &std::path::Path::new(&dir).join(format!("{name}_c.png")),
            debug_view::W,
            debug_view::H,
            &bin,
        )?;
        println!("{name}: {st:?}");
    }
    Ok(())
}
