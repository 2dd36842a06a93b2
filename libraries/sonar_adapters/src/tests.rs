//! Unit tests of the adapters (through the public API).

use crate::*;
use shared_types::{SonarFrame, MAX_BEAMS, MAX_BINS};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// The checks of the detector's `validate_frame` (scan.rs), plus the
/// adapters' promise of ascending azimuths.
fn assert_detector_accepts(f: &SonarFrame) {
    let nb = f.n_beams as usize;
    let nr = f.n_bins as usize;
    assert!((2..=MAX_BEAMS).contains(&nb), "n_beams {nb}");
    assert!((1..=MAX_BINS).contains(&nr), "n_bins {nr}");
    assert!(f.range_start_m.is_finite() && f.range_start_m >= 0.0);
    assert!(f.range_step_m.is_finite() && f.range_step_m > 0.0);
    let az = &f.beam_azimuth_rad[..nb];
    assert!(az
        .iter()
        .all(|a| a.is_finite() && a.abs() < std::f32::consts::FRAC_PI_2));
    assert!(az.windows(2).all(|w| w[1] > w[0]), "ascending azimuths");
    assert!(f.beam_azimuth_rad[nb..].iter().all(|&a| a == 0.0));
}

/// The single non-zero cell of a frame: (bin, beam, value).
fn only_cell(f: &SonarFrame) -> (usize, usize, u8) {
    let nb = f.n_beams as usize;
    let n = nb * f.n_bins as usize;
    let hits: Vec<(usize, u8)> = f.data[..n]
        .iter()
        .enumerate()
        .filter(|(_, &v)| v != 0)
        .map(|(i, &v)| (i, v))
        .collect();
    assert_eq!(hits.len(), 1, "exactly one non-zero cell: {hits:?}");
    let (i, v) = hits[0];
    (i / nb, i % nb, v)
}

fn meta() -> FrameMeta {
    FrameMeta {
        seq: 7,
        stamp_ns: 123_456_789,
        sound_speed_mps: 1500.0,
        frequency_hz: 1.8e6,
        vertical_fov_rad: 14.0 * DEG,
        pose_ned: None,
    }
}

// ---- ARIS

/// A 128-beam ARIS 3000 style table: centres from −14.705° (beam 0, the
/// right-most beam) to +14.705°, slightly non-uniform like the real one.
fn aris_table(nb: usize) -> Vec<f64> {
    (0..nb)
        .map(|b| {
            let u = -1.0 + 2.0 * b as f64 / (nb - 1) as f64;
            14.705 * (0.9 * u + 0.1 * u * u * u)
        })
        .collect()
}

struct ArisFixture {
    table: Vec<f64>,
    samples: Vec<u8>,
    spb: usize,
}

impl ArisFixture {
    fn new(nb: usize, spb: usize) -> Self {
        Self {
            table: aris_table(nb),
            samples: vec![0; nb * spb],
            spb,
        }
    }
    fn ping(&self) -> ArisPing<'_> {
        ArisPing {
            beam_count: self.table.len(),
            samples_per_beam: self.spb,
            beam_centres_deg: &self.table,
            window_start_m: 1.0,
            window_length_m: 10.0,
            reordered: true,
            samples: &self.samples,
        }
    }
}

#[test]
fn aris_point_target_lands_reversed_with_sdk_ranges() {
    let (nb, spb) = (128, 500);
    let mut fx = ArisFixture::new(nb, spb);
    // Target: ARIS beam 20 (right of centre), sample 300.
    let (beam, sample) = (20usize, 300usize);
    fx.samples[sample * nb + beam] = 200;
    let mut f = SonarFrame::new_boxed();
    aris_to_frame(&fx.ping(), &meta(), &ConvertOptions::default(), &mut f).unwrap();
    assert_detector_accepts(&f);
    assert_eq!(f.producer_name(), ARIS_PRODUCER);
    assert_eq!((f.header.seq, f.header.stamp_ns), (7, 123_456_789));
    assert_eq!(f.pose_valid, 0);
    assert_eq!((f.n_beams, f.n_bins), (128, 500));
    let (bin, ob, v) = only_cell(&f);
    assert_eq!((bin, ob, v), (sample, nb - 1 - beam, 200));
    // ARIS beam 20 has a negative ARIS angle (right of centre) → starboard.
    let az = f64::from(f.beam_azimuth_rad[ob]);
    assert!(az > 0.0);
    assert!((az - (-fx.table[beam] * DEG)).abs() < 1e-6);
    // Range of sample i = WindowStart + i · WindowLength / SamplesPerBeam.
    let r = f.range_start_m + bin as f64 * f.range_step_m;
    assert!((r - (1.0 + 300.0 * 10.0 / 500.0)).abs() < 1e-12);
    // Frame beam 0 is the ARIS left-most beam (the port edge).
    assert!((f64::from(f.beam_azimuth_rad[0]) + fx.table[nb - 1] * DEG).abs() < 1e-6);
}

#[test]
fn aris_ordering_reversal_is_a_mirror_of_the_columns() {
    let (nb, spb) = (48, 40);
    let mut fx = ArisFixture::new(nb, spb);
    for (i, v) in fx.samples.iter_mut().enumerate() {
        *v = (i * 37 % 251) as u8;
    }
    let mut f = SonarFrame::new_boxed();
    aris_to_frame(&fx.ping(), &meta(), &ConvertOptions::default(), &mut f).unwrap();
    for s in 0..spb {
        for b in 0..nb {
            assert_eq!(f.data[s * nb + (nb - 1 - b)], fx.samples[s * nb + b]);
        }
    }
}

#[test]
fn aris_crop_and_decimation_fit_long_windows() {
    let (nb, spb) = (96, 2000);
    let mut fx = ArisFixture::new(nb, spb);
    let mut f = SonarFrame::new_boxed();
    let err = aris_to_frame(&fx.ping(), &meta(), &ConvertOptions::default(), &mut f);
    assert!(matches!(
        err,
        Err(AdapterError::TooManyBins {
            bins: 2000,
            max: 598,
            ..
        })
    ));
    // Decimation by 4 (max-pooling): 500 bins; target at sample 1001 → bin 250.
    fx.samples[1001 * nb + 10] = 90;
    fx.samples[1002 * nb + 10] = 150;
    let opts = ConvertOptions {
        max_range_m: None,
        bin_decimation: 4,
    };
    aris_to_frame(&fx.ping(), &meta(), &opts, &mut f).unwrap();
    assert_detector_accepts(&f);
    assert_eq!(f.n_bins, 500);
    let (bin, ob, v) = only_cell(&f);
    assert_eq!((bin, ob, v), (250, nb - 1 - 10, 150));
    let dr = 10.0 / 2000.0;
    assert!((f.range_step_m - 4.0 * dr).abs() < 1e-12);
    // Bin 250 covers samples 1000..=1003, centred at 1001.5.
    let r = f.range_start_m + 250.0 * f.range_step_m;
    assert!((r - (1.0 + 1001.5 * dr)).abs() < 1e-12);
    // Crop at 3.5 m: samples with 1 + i·0.005 <= 3.5 → i <= 500 → 501 kept.
    let opts = ConvertOptions {
        max_range_m: Some(3.5),
        bin_decimation: 1,
    };
    aris_to_frame(&fx.ping(), &meta(), &opts, &mut f).unwrap();
    assert_eq!(f.n_bins, 501);
    let opts = ConvertOptions {
        max_range_m: Some(0.5),
        bin_decimation: 1,
    };
    assert!(matches!(
        aris_to_frame(&fx.ping(), &meta(), &opts, &mut f),
        Err(AdapterError::NoBinsLeft { samples: 0, .. })
    ));
}

#[test]
fn aris_bad_inputs_are_named_errors() {
    let fx = ArisFixture::new(128, 100);
    let mut f = SonarFrame::new_boxed();
    let o = ConvertOptions::default();
    let m = meta();
    let big = vec![0.0; 600];
    let odd = aris_table(130);
    let with = |b: usize, v: f64| {
        let mut t = fx.table.clone();
        t[b] = v;
        t
    };
    let nan = with(5, f64::NAN);
    let dup = with(9, fx.table[8]);
    let wide = with(0, -95.0);
    let p0 = fx.ping();
    // Each case: the ping, and what its error must match.
    type Want = fn(&AdapterError) -> bool;
    let cases: [(ArisPing<'_>, Want); 10] = [
        (
            ArisPing {
                reordered: false,
                ..p0
            },
            |e| *e == AdapterError::ArisNotReordered,
        ),
        (
            ArisPing {
                beam_count: 600,
                beam_centres_deg: &big,
                ..p0
            },
            |e| {
                *e == AdapterError::TooManyBeams {
                    beams: 600,
                    max: 512,
                } && e.to_string() == "beam table has 600 beams, at most 512 allowed"
            },
        ),
        (
            ArisPing {
                beam_count: 130,
                beam_centres_deg: &odd,
                ..p0
            },
            |e| matches!(e, AdapterError::UnsupportedBeamCount { beams: 130, .. }),
        ),
        (
            ArisPing {
                beam_centres_deg: &fx.table[..127],
                ..p0
            },
            |e| {
                matches!(
                    e,
                    AdapterError::BeamTableLength {
                        found: 127,
                        expected: 128,
                        ..
                    }
                )
            },
        ),
        (
            ArisPing {
                samples: &fx.samples[..12_799],
                ..p0
            },
            |e| {
                matches!(
                    e,
                    AdapterError::DataLength {
                        found: 12_799,
                        expected: 12_800,
                        ..
                    }
                ) && e.to_string().contains("intensity buffer has 12799 bytes")
            },
        ),
        (
            ArisPing {
                beam_centres_deg: &nan,
                ..p0
            },
            |e| matches!(e, AdapterError::NonFiniteAngle { beam: 5, .. }),
        ),
        (
            ArisPing {
                beam_centres_deg: &dup,
                ..p0
            },
            |e| {
                matches!(
                    e,
                    AdapterError::NonMonotonicAngles {
                        beam: 9,
                        prev_beam: 8,
                        ..
                    }
                )
            },
        ),
        (
            ArisPing {
                window_length_m: 0.0,
                ..p0
            },
            |e| {
                matches!(
                    e,
                    AdapterError::BadRangeResolution {
                        name: "window_length_m",
                        ..
                    }
                )
            },
        ),
        (
            ArisPing {
                window_start_m: -0.1,
                ..p0
            },
            |e| matches!(e, AdapterError::BadRangeStart { .. }),
        ),
        (
            ArisPing {
                beam_centres_deg: &wide,
                ..p0
            },
            |e| matches!(e, AdapterError::AzimuthOutOfRange { beam: 0, .. }),
        ),
    ];
    for (i, (p, want)) in cases.iter().enumerate() {
        let e = aris_to_frame(p, &m, &o, &mut f).unwrap_err();
        assert!(want(&e), "case {i}: {e:?} ({e})");
    }

    // Errors leave the frame untouched.
    assert_eq!(f.n_beams, 0);
    assert_eq!(f.producer_name(), "");
}

// ---- Oculus

/// An M750d-style 256-beam table over ±65°, ascending (port → starboard).
fn oculus_bearings(nb: usize) -> Vec<i16> {
    (0..nb)
        .map(|b| (-6500.0 + 13000.0 * b as f64 / (nb - 1) as f64).round() as i16)
        .collect()
}

/// Builds an Oculus image with one target; gain bytes (if any) are 0xFF.
fn oculus_image(
    nb: usize,
    nr: usize,
    size: OculusSampleSize,
    has_gain: bool,
    target: (usize, usize, u16),
) -> Vec<u8> {
    let bytes = size.bytes();
    let gain = if has_gain { 4 } else { 0 };
    let stride = gain + nb * bytes;
    let mut img = vec![0u8; nr * stride];
    for row in 0..nr {
        img[row * stride..row * stride + gain].fill(0xFF);
    }
    let (row, beam, v) = target;
    let off = row * stride + gain + beam * bytes;
    match size {
        OculusSampleSize::U8 => img[off] = v as u8,
        OculusSampleSize::U16 => img[off..off + 2].copy_from_slice(&v.to_le_bytes()),
    }
    img
}

fn oculus_ping<'a>(
    bearings: &'a [i16],
    nr: usize,
    size: OculusSampleSize,
    has_gain: bool,
    image: &'a [u8],
) -> OculusPing<'a> {
    OculusPing {
        n_beams: bearings.len(),
        n_ranges: nr,
        bearings_centideg: bearings,
        range_resolution_m: 0.02,
        sample_size: size,
        has_gain,
        image,
    }
}

#[test]
fn oculus_point_target_with_half_bin_range_offset() {
    let (nb, nr) = (256, 500);
    let bearings = oculus_bearings(nb);
    let (row, beam) = (100usize, 200usize);
    let img = oculus_image(nb, nr, OculusSampleSize::U8, false, (row, beam, 222));
    let ping = oculus_ping(&bearings, nr, OculusSampleSize::U8, false, &img);
    let mut f = SonarFrame::new_boxed();
    let mut m = meta();
    m.pose_ned = Some([1.0, 2.0, 3.0, 0.0, 0.0, 0.5]);
    oculus_to_frame(&ping, &m, &ConvertOptions::default(), &mut f).unwrap();
    assert_detector_accepts(&f);
    assert_eq!(f.producer_name(), OCULUS_PRODUCER);
    assert_eq!(f.pose_valid, 1);
    assert_eq!(f.pose_ned, [1.0, 2.0, 3.0, 0.0, 0.0, 0.5]);
    assert_eq!(only_cell(&f), (row, beam, 222));
    // (i + 0.5) · resolution.
    assert!((f.range_start_m - 0.01).abs() < 1e-15);
    assert!((f.range_step_m - 0.02).abs() < 1e-15);
    let r = f.range_start_m + row as f64 * f.range_step_m;
    assert!((r - 100.5 * 0.02).abs() < 1e-12);
    let az = f64::from(f.beam_azimuth_rad[beam]);
    assert!((az - f64::from(bearings[beam]) / 100.0 * DEG).abs() < 1e-6);
    assert!(az > 0.0, "beam 200 of 256 is to starboard");
}

#[test]
fn oculus_gain_bytes_are_skipped_8_and_16_bit() {
    let (nb, nr) = (256, 64);
    let bearings = oculus_bearings(nb);
    for (size, v, expect) in [
        (OculusSampleSize::U8, 0x7Bu16, 0x7Bu8),
        (OculusSampleSize::U16, 0xABCD, 0xAB),
    ] {
        for has_gain in [false, true] {
            let img = oculus_image(nb, nr, size, has_gain, (40, 3, v));
            let ping = oculus_ping(&bearings, nr, size, has_gain, &img);
            let mut f = SonarFrame::new_boxed();
            oculus_to_frame(&ping, &meta(), &ConvertOptions::default(), &mut f).unwrap();
            // With the gains not skipped, 0xFF bytes would show up.
            assert_eq!(only_cell(&f), (40, 3, expect), "{size:?} gain {has_gain}");
        }
    }
    // A gain-carrying image read as gain-free is a length error.
    let img = oculus_image(nb, nr, OculusSampleSize::U8, true, (0, 0, 1));
    let ping = oculus_ping(&bearings, nr, OculusSampleSize::U8, false, &img);
    let mut f = SonarFrame::new_boxed();
    let e = oculus_to_frame(&ping, &meta(), &ConvertOptions::default(), &mut f).unwrap_err();
    assert_eq!(
        e,
        AdapterError::DataLength {
            found: 64 * 260,
            expected: 64 * 256,
            layout: "n_ranges 64 × n_beams 256 × 1 bytes".into(),
        }
    );
}

#[test]
fn oculus_descending_table_is_sorted_and_bad_inputs_fail() {
    let (nb, nr) = (130, 10);
    let mut bearings = oculus_bearings(nb);
    bearings.reverse();
    let img = oculus_image(nb, nr, OculusSampleSize::U8, false, (5, 0, 9));
    let ping = oculus_ping(&bearings, nr, OculusSampleSize::U8, false, &img);
    let mut f = SonarFrame::new_boxed();
    let o = ConvertOptions::default();
    oculus_to_frame(&ping, &meta(), &o, &mut f).unwrap();
    assert_detector_accepts(&f);
    // Native beam 0 is now the starboard edge → last frame beam.
    assert_eq!(only_cell(&f), (5, nb - 1, 9));

    let mut p = ping;
    p.range_resolution_m = 0.0;
    let e = oculus_to_frame(&p, &meta(), &o, &mut f).unwrap_err();
    assert!(matches!(
        e,
        AdapterError::BadRangeResolution {
            name: "range_resolution_m",
            ..
        }
    ));
    let mut p = ping;
    p.n_beams = 129;
    assert!(matches!(
        oculus_to_frame(&p, &meta(), &o, &mut f),
        Err(AdapterError::BeamTableLength { found: 130, .. })
    ));
    let mut p = ping;
    p.n_ranges = 0;
    assert!(matches!(
        oculus_to_frame(&p, &meta(), &o, &mut f),
        Err(AdapterError::TooFewBins { found: 0, .. })
    ));
    let one = [0i16];
    let mut p = ping;
    p.bearings_centideg = &one;
    p.n_beams = 1;
    assert!(matches!(
        oculus_to_frame(&p, &meta(), &o, &mut f),
        Err(AdapterError::TooFewBeams { beams: 1 })
    ));
    let mut zig = bearings.clone();
    zig.swap(60, 61);
    let mut p = ping;
    p.bearings_centideg = &zig;
    assert!(matches!(
        oculus_to_frame(&p, &meta(), &o, &mut f),
        Err(AdapterError::NonMonotonicAngles { beam: 61, .. })
    ));
    let mut m = meta();
    m.pose_ned = Some([0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]);
    assert!(matches!(
        oculus_to_frame(&ping, &m, &o, &mut f),
        Err(AdapterError::BadMeta {
            name: "pose_ned",
            ..
        })
    ));
    let bad = ConvertOptions {
        max_range_m: None,
        bin_decimation: 0,
    };
    assert!(matches!(
        oculus_to_frame(&ping, &meta(), &bad, &mut f),
        Err(AdapterError::BadOption {
            name: "bin_decimation",
            ..
        })
    ));
}

// ---- ProjectedSonarImage

/// The UW-APL oculus_sonar_driver encoding of a bearing b: (0, −sin b, cos b).
fn apl_directions(bearings_rad: &[f64]) -> Vec<[f64; 3]> {
    bearings_rad
        .iter()
        .map(|b| [0.0, -b.sin(), b.cos()])
        .collect()
}

fn encode(dtype: u32, big: bool, v: f64) -> Vec<u8> {
    match (dtype, big) {
        (sonar_image_dtype::UINT8, _) => vec![v as u8],
        (sonar_image_dtype::UINT16, false) => (v as u16).to_le_bytes().to_vec(),
        (sonar_image_dtype::UINT16, true) => (v as u16).to_be_bytes().to_vec(),
        (sonar_image_dtype::UINT32, false) => (v as u32).to_le_bytes().to_vec(),
        (sonar_image_dtype::UINT32, true) => (v as u32).to_be_bytes().to_vec(),
        (sonar_image_dtype::FLOAT32, false) => (v as f32).to_le_bytes().to_vec(),
        (sonar_image_dtype::FLOAT32, true) => (v as f32).to_be_bytes().to_vec(),
        _ => unreachable!(),
    }
}

/// Sample-major image with one target value at (range, beam).
fn psi_data(nb: usize, nr: usize, dtype: u32, big: bool, target: (usize, usize, f64)) -> Vec<u8> {
    let zero = encode(dtype, big, 0.0);
    let elem = zero.len();
    let mut d = zero.repeat(nb * nr);
    let (r, b, v) = target;
    let off = (r * nb + b) * elem;
    d[off..off + elem].copy_from_slice(&encode(dtype, big, v));
    d
}

/// An APL-convention message over `dirs`, `ranges` and `data`.
fn psi_msg<'a>(
    dirs: &'a [[f64; 3]],
    ranges: &'a [f32],
    data: &'a [u8],
    dtype: u32,
    big: bool,
) -> ProjectedSonarImage<'a> {
    ProjectedSonarImage {
        beam_directions: dirs,
        ranges,
        is_bigendian: big,
        dtype,
        beam_count: dirs.len() as u32,
        data,
        convention: BeamDirectionConvention::AplDrivers,
    }
}

fn uniform(nb: usize, half_deg: f64) -> Vec<f64> {
    (0..nb)
        .map(|b| (-half_deg + 2.0 * half_deg * b as f64 / (nb - 1) as f64) * DEG)
        .collect()
}

#[test]
fn projected_point_target_both_conventions() {
    let (nb, nr) = (64, 300);
    let bearings = uniform(nb, 45.0);
    let dirs = apl_directions(&bearings);
    let ranges: Vec<f32> = (0..nr).map(|i| 0.3 + 0.05 * i as f32).collect();
    let data = psi_data(nb, nr, sonar_image_dtype::UINT8, false, (123, 50, 77.0));
    let mut msg = psi_msg(&dirs, &ranges, &data, sonar_image_dtype::UINT8, false);
    let mut f = SonarFrame::new_boxed();
    let o = ConvertOptions::default();
    projected_sonar_image_to_frame(&msg, &meta(), &o, &mut f).unwrap();
    assert_detector_accepts(&f);
    assert_eq!(f.producer_name(), PROJECTED_SONAR_IMAGE_PRODUCER);
    assert_eq!(only_cell(&f), (123, 50, 77));
    assert!((f64::from(f.beam_azimuth_rad[50]) - bearings[50]).abs() < 1e-6);
    assert!((f.range_start_m - 0.3).abs() < 1e-6);
    assert!((f.range_step_m - 0.05).abs() < 1e-6);
    let r = f.range_start_m + 123.0 * f.range_step_m;
    assert!((r - f64::from(ranges[123])).abs() < 1e-5);

    // Right-handed reading of the same message: mirrored fan.
    msg.convention = BeamDirectionConvention::RightHandedAxes;
    projected_sonar_image_to_frame(&msg, &meta(), &o, &mut f).unwrap();
    assert_detector_accepts(&f);
    assert_eq!(only_cell(&f), (123, nb - 1 - 50, 77));
    assert!((f64::from(f.beam_azimuth_rad[nb - 1 - 50]) + bearings[50]).abs() < 1e-6);
}

#[test]
fn projected_dtypes_scale_to_8_bit() {
    let (nb, nr) = (16, 20);
    let dirs = apl_directions(&uniform(nb, 20.0));
    let ranges: Vec<f32> = (0..nr).map(|i| 0.1 * (i as f32 + 0.5)).collect();
    let cases = [
        (sonar_image_dtype::UINT16, false, 0xABCD as f64, 0xABu8),
        (sonar_image_dtype::UINT16, true, 0xABCD as f64, 0xAB),
        (sonar_image_dtype::UINT32, false, 0x12345678 as f64, 0x12),
        (sonar_image_dtype::UINT32, true, 0x12345678 as f64, 0x12),
        (sonar_image_dtype::FLOAT32, false, 0.5, 128),
        (sonar_image_dtype::FLOAT32, true, 2.0, 255),
    ];
    for (dtype, big, v, expect) in cases {
        let data = psi_data(nb, nr, dtype, big, (7, 3, v));
        let msg = psi_msg(&dirs, &ranges, &data, dtype, big);
        let mut f = SonarFrame::new_boxed();
        projected_sonar_image_to_frame(&msg, &meta(), &ConvertOptions::default(), &mut f).unwrap();
        assert_eq!(only_cell(&f), (7, 3, expect), "dtype {dtype} big {big}");
    }
    // NaN and negative float samples are 0.
    let mut data = psi_data(nb, nr, sonar_image_dtype::FLOAT32, false, (1, 1, -3.0));
    data[..4].copy_from_slice(&f32::NAN.to_le_bytes());
    let msg = psi_msg(&dirs, &ranges, &data, sonar_image_dtype::FLOAT32, false);
    let mut f = SonarFrame::new_boxed();
    f.data.fill(1);
    projected_sonar_image_to_frame(&msg, &meta(), &ConvertOptions::default(), &mut f).unwrap();
    assert!(f.data[..nb * nr].iter().all(|&v| v == 0));
}

#[test]
fn projected_bad_inputs_are_named_errors() {
    let (nb, nr) = (32, 50);
    let dirs = apl_directions(&uniform(nb, 30.0));
    let ranges: Vec<f32> = (0..nr).map(|i| 0.5 + 0.1 * i as f32).collect();
    let data = psi_data(nb, nr, sonar_image_dtype::UINT8, false, (0, 0, 1.0));
    let msg = psi_msg(&dirs, &ranges, &data, sonar_image_dtype::UINT8, false);
    let mut f = SonarFrame::new_boxed();
    let o = ConvertOptions::default();
    let run = |m: &ProjectedSonarImage<'_>, f: &mut SonarFrame| {
        projected_sonar_image_to_frame(m, &meta(), &o, f)
    };

    // f32 rounding of a long uniform table is not non-uniformity.
    let far: Vec<f32> = (0..nr).map(|i| 99.0 + 0.01 * i as f32).collect();
    let m = ProjectedSonarImage {
        ranges: &far,
        ..msg
    };
    run(&m, &mut f).unwrap();

    let with_range = |i: usize, v: f32| {
        let mut t = ranges.clone();
        t[i] = v;
        t
    };
    let with_dir = |b: usize, d: [f64; 3]| {
        let mut t = dirs.clone();
        t[b] = d;
        t
    };
    let bent = with_range(20, ranges[20] + 0.01);
    let inf = with_range(3, f32::INFINITY);
    let neg: Vec<f32> = ranges.iter().map(|r| r - 1.0).collect();
    let zero = with_dir(4, [1.0, 0.0, 0.0]);
    let back = with_dir(0, [0.0, 0.1, -1.0]);
    // Each case: the message, and what its error must match.
    type Want = fn(&AdapterError) -> bool;
    let cases: [(ProjectedSonarImage<'_>, Want); 9] = [
        (
            ProjectedSonarImage {
                ranges: &bent,
                ..msg
            },
            |e| {
                matches!(
                    e,
                    AdapterError::NonUniformRanges {
                        index: 20,
                        prev: 19,
                        ..
                    }
                )
            },
        ),
        (
            ProjectedSonarImage {
                dtype: sonar_image_dtype::INT16,
                ..msg
            },
            |e| {
                *e == AdapterError::UnsupportedDtype {
                    dtype: 3,
                    name: "int16",
                }
            },
        ),
        (
            ProjectedSonarImage {
                beam_count: 31,
                ..msg
            },
            |e| {
                *e == AdapterError::BeamCountMismatch {
                    beam_count: 31,
                    directions: 32,
                }
            },
        ),
        (
            ProjectedSonarImage {
                data: &data[1..],
                ..msg
            },
            |e| {
                matches!(
                    e,
                    AdapterError::DataLength {
                        found: 1599,
                        expected: 1600,
                        ..
                    }
                )
            },
        ),
        (
            ProjectedSonarImage {
                beam_directions: &zero,
                ..msg
            },
            |e| matches!(e, AdapterError::BadBeamDirection { beam: 4, .. }),
        ),
        (
            ProjectedSonarImage {
                beam_directions: &back,
                ..msg
            },
            |e| matches!(e, AdapterError::AzimuthOutOfRange { beam: 0, .. }),
        ),
        (
            ProjectedSonarImage {
                ranges: &neg,
                ..msg
            },
            |e| matches!(e, AdapterError::BadRangeStart { .. }),
        ),
        (
            ProjectedSonarImage {
                ranges: &ranges[..1],
                data: &data[..nb],
                ..msg
            },
            |e| *e == AdapterError::TooFewBins { found: 1, min: 2 },
        ),
        (
            ProjectedSonarImage {
                ranges: &inf,
                ..msg
            },
            |e| matches!(e, AdapterError::NonFiniteRange { index: 3, .. }),
        ),
    ];
    for (i, (m, want)) in cases.iter().enumerate() {
        let e = run(m, &mut f).unwrap_err();
        assert!(want(&e), "case {i}: {e:?} ({e})");
    }
}

#[test]
fn oculus_via_apl_projected_sonar_image_matches_direct_conversion() {
    // What oculus_sonar_driver publishes for a ping must convert to the
    // same frame as the ping itself.
    let (nb, nr) = (256, 200);
    let bearings = oculus_bearings(nb);
    let mut img = vec![0u8; nr * nb];
    for (i, v) in img.iter_mut().enumerate() {
        *v = (i * 131 % 256) as u8;
    }
    let ping = oculus_ping(&bearings, nr, OculusSampleSize::U8, false, &img);
    let mut direct = SonarFrame::new_boxed();
    let o = ConvertOptions::default();
    oculus_to_frame(&ping, &meta(), &o, &mut direct).unwrap();

    let b_rad: Vec<f64> = bearings
        .iter()
        .map(|&c| (f64::from(c) / 100.0).to_radians())
        .collect();
    let dirs: Vec<[f64; 3]> = apl_directions(&b_rad)
        .iter()
        .map(|d| d.map(|c| f64::from(c as f32))) // geometry_msgs via f32 math
        .collect();
    let ranges: Vec<f32> = (0..nr).map(|i| (i as f32 + 0.5) * 0.02).collect();
    let msg = psi_msg(&dirs, &ranges, &img, sonar_image_dtype::UINT8, false);
    let mut via = SonarFrame::new_boxed();
    projected_sonar_image_to_frame(&msg, &meta(), &o, &mut via).unwrap();
    assert_eq!((via.n_beams, via.n_bins), (direct.n_beams, direct.n_bins));
    assert_eq!(via.data[..nb * nr], direct.data[..nb * nr]);
    let pairs = via.beam_azimuth_rad.iter().zip(&direct.beam_azimuth_rad);
    for (b, (v, d)) in pairs.enumerate().take(nb) {
        assert!((v - d).abs() < 1e-6, "beam {b}: {v} vs {d}");
    }
    assert!((via.range_start_m - direct.range_start_m).abs() < 1e-6);
    assert!((via.range_step_m - direct.range_step_m).abs() < 1e-7);
}

// ---- images of any size (polar and fan) ----

fn polar_image(width: usize, height: usize, grey: &[u8]) -> PolarImage<'_> {
    PolarImage {
        width,
        height,
        grey,
        fov_rad: 60.0 * DEG,
        range_start_m: 0.0,
        range_end_m: 15.0,
        far_row_first: false,
        starboard_column_first: false,
    }
}

#[test]
fn a_polar_image_keeps_each_echo_at_its_range_and_bearing() {
    let (w, h) = (96, 400);
    let mut grey = vec![0u8; w * h];
    grey[100 * w + 70] = 200; // row 100, column 70
    let img = polar_image(w, h, &grey);
    let mut f = SonarFrame::new_boxed();
    polar_image_to_frame(&img, &meta(), &ConvertOptions::default(), &mut f).unwrap();
    assert_detector_accepts(&f);
    assert_eq!((f.n_beams, f.n_bins), (96, 400));
    assert_eq!(f.producer_name(), POLAR_IMAGE_PRODUCER);
    assert_eq!(only_cell(&f), (100, 70, 200));
    let r = f.range_start_m + 100.0 * f.range_step_m;
    assert!((r - 100.0 * 15.0 / 400.0).abs() < 1e-9, "{r}");
    let az = f64::from(f.beam_azimuth_rad[70]) / DEG;
    assert!((az - (-30.0 + 60.0 * 70.0 / 95.0)).abs() < 1e-4, "{az}");
    assert!((f64::from(f.beam_azimuth_rad[0]) / DEG + 30.0).abs() < 1e-4);
    // Flipped rows and mirrored columns put the echo at the mirror cell.
    let flipped = PolarImage {
        far_row_first: true,
        starboard_column_first: true,
        ..img
    };
    polar_image_to_frame(&flipped, &meta(), &ConvertOptions::default(), &mut f).unwrap();
    assert_eq!(only_cell(&f), (h - 1 - 100, w - 1 - 70, 200));
}

#[test]
fn a_polar_image_larger_than_a_frame_is_reduced_by_its_maximum() {
    let (w, h) = (1024, 1500);
    let mut grey = vec![0u8; w * h];
    grey[1001 * w + 513] = 180; // a thin echo: one pixel
    let img = polar_image(w, h, &grey);
    let mut f = SonarFrame::new_boxed();
    polar_image_to_frame(&img, &meta(), &ConvertOptions::default(), &mut f).unwrap();
    assert_detector_accepts(&f);
    // 1024 columns two at a time, 1500 rows three at a time.
    assert_eq!((f.n_beams, f.n_bins), (512, 500));
    assert_eq!(only_cell(&f), (333, 256, 180));
    // The bin's range is the centre of its rows; its beam the mean azimuth
    // of its columns.
    let r = f.range_start_m + 333.0 * f.range_step_m;
    assert!((r - 1000.0 * 0.01).abs() < 1e-9, "{r}");
    let az = f64::from(f.beam_azimuth_rad[256]) / DEG;
    let expect = -30.0 + 60.0 * 512.5 / 1023.0;
    assert!((az - expect).abs() < 1e-4, "{az} vs {expect}");
}

/// A `w` × `h` fan display with the sonar at `apex` and `m_per_px`
/// (across, down), 90° to 9 m, black but for an echo at range `r` and
/// bearing `az` (a spot of ±`spot` pixels): its frame, in which the echo is
/// found within 0.06 m of its range and 0.6° of its bearing.
fn fan_echo(
    (w, h): (usize, usize),
    apex: [f64; 2],
    m_per_px: [f64; 2],
    (r, az): (f64, f64),
    spot: [i64; 2],
    check: impl Fn(&FanImage<'_>, &mut SonarFrame),
) -> Box<SonarFrame> {
    let (x, y) = (
        apex[0] + r * az.sin() / m_per_px[0],
        apex[1] - r * az.cos() / m_per_px[1],
    );
    let mut grey = vec![0u8; w * h];
    for dy in -spot[1]..=spot[1] {
        for dx in -spot[0]..=spot[0] {
            let (xi, yi) = (
                (x.round() as i64 + dx) as usize,
                (y.round() as i64 + dy) as usize,
            );
            grey[yi * w + xi] = 250;
        }
    }
    let img = FanImage {
        width: w,
        height: h,
        grey: &grey,
        apex_px: apex,
        m_per_px,
        fov_rad: 90.0 * DEG,
        range_max_m: 9.0,
        range_down: false,
        starboard_left: false,
    };
    let mut f = SonarFrame::new_boxed();
    fan_image_to_frame(&img, &meta(), &ConvertOptions::default(), &mut f).unwrap();
    let nb = f.n_beams as usize;
    let (bin, beam) = (0..f.n_bins as usize * nb)
        .max_by_key(|&i| f.data[i])
        .map(|i| (i / nb, i % nb))
        .unwrap();
    let r_found = f.range_start_m + bin as f64 * f.range_step_m;
    let az_found = f64::from(f.beam_azimuth_rad[beam]);
    assert!((r_found - r).abs() <= 0.06, "range {r_found}");
    assert!(
        (az_found - az).abs() <= 0.6 * DEG,
        "azimuth {}",
        az_found / DEG
    );
    check(&img, &mut f);
    f
}

#[test]
fn a_fan_image_keeps_each_echo_at_its_range_and_bearing() {
    // A 300 × 200 display, apex at (150, 190), 0.05 m per pixel, 90° fan to
    // 9 m: an echo at 6 m, 20° to starboard.
    let (r, az) = (6.0, 20.0 * DEG);
    let f = fan_echo(
        (300, 200),
        [150.0, 190.0],
        [0.05, 0.05],
        (r, az),
        [1, 1],
        |img, f| {
            // Mirrored (starboard to the left): the echo comes back to port.
            let mirrored = FanImage {
                starboard_left: true,
                ..*img
            };
            fan_image_to_frame(&mirrored, &meta(), &ConvertOptions::default(), f).unwrap();
            let nb = f.n_beams as usize;
            let beam = (0..f.n_bins as usize * nb)
                .max_by_key(|&i| f.data[i])
                .map(|i| i % nb)
                .unwrap();
            assert!((f64::from(f.beam_azimuth_rad[beam]) + az).abs() <= 0.6 * DEG);
        },
    );
    assert_detector_accepts(&f);
    assert_eq!(f.producer_name(), FAN_IMAGE_PRODUCER);
    assert_eq!(f.n_bins, 180);
}

/// A display whose pixels are not square: 0.05 m across, 0.03 m down; the
/// echo comes back at its range and bearing.
#[test]
fn a_fan_image_with_non_square_pixels_keeps_its_echo_in_place() {
    let (r, az) = (6.0, -25.0 * DEG);
    let f = fan_echo(
        (300, 320),
        [150.0, 310.0],
        [0.05, 0.03],
        (r, az),
        [1, 2],
        |_, _| {},
    );
    // One sample per pixel of the finer axis.
    assert_eq!(f.n_bins, 300);
}

#[test]
fn image_geometry_errors_name_what_was_wrong() {
    let grey = vec![0u8; 64 * 64];
    let mut f = SonarFrame::new_boxed();
    f.n_beams = 7;
    let opts = ConvertOptions::default();
    let bad_fov = PolarImage {
        fov_rad: 190.0 * DEG,
        ..polar_image(64, 64, &grey)
    };
    let e = polar_image_to_frame(&bad_fov, &meta(), &opts, &mut f).unwrap_err();
    assert!(e.to_string().contains("fov"), "{e}");
    let bad_range = PolarImage {
        range_end_m: 0.0,
        ..polar_image(64, 64, &grey)
    };
    let e = polar_image_to_frame(&bad_range, &meta(), &opts, &mut f).unwrap_err();
    assert!(e.to_string().contains("range"), "{e}");
    let short = polar_image(64, 65, &grey);
    let e = polar_image_to_frame(&short, &meta(), &opts, &mut f).unwrap_err();
    assert!(matches!(e, AdapterError::DataLength { .. }), "{e}");
    let one_beam = polar_image(1, 64, &grey[..64]);
    let e = polar_image_to_frame(&one_beam, &meta(), &opts, &mut f).unwrap_err();
    assert!(matches!(e, AdapterError::TooFewBeams { .. }), "{e}");
    let fan = FanImage {
        width: 64,
        height: 64,
        grey: &grey,
        apex_px: [32.0, 63.0],
        m_per_px: [0.05, 0.0],
        fov_rad: 60.0 * DEG,
        range_max_m: 3.0,
        range_down: false,
        starboard_left: false,
    };
    let e = fan_image_to_frame(&fan, &meta(), &opts, &mut f).unwrap_err();
    assert!(e.to_string().contains("m_per_px"), "{e}");
    // Untouched on error.
    assert_eq!(f.n_beams, 7);
}
