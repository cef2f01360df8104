//! Depth noise on rendered RGB-D frames (`docs/conditions.md`, "Rendered RGB-D frames"): the
//! realistic condition's depth images carry σ(z) = σ_f·z + k·z², measured against the
//! noise-free render of the same poses; the standard condition's stay noise-free, byte for byte
//! the quantised render; labels, colour and poses are the same in both.

use opg_sim::record::{RecordConfig, plan};
use opg_sim::record_rgbd::{DEPTH_SCALE_M, RgbdOptions, record_rgbd, scaled_intrinsics};
use opg_sim::sensors::rgbd::{BACKGROUND_LABEL, DepthNoise, RgbdConfig, RgbdFrame, RgbdScene};
use opg_sim::sensors::{SensorConfig, world_from_camera};
use std::path::Path;

const FRAMES: usize = 6;

fn record_cfg(sensors: SensorConfig) -> RecordConfig {
    RecordConfig {
        seed: 5,
        sensors,
        frame_stride: 97,
        max_frames: Some(FRAMES),
        ..RecordConfig::default()
    }
}

fn options(condition: &str) -> RgbdOptions {
    RgbdOptions {
        intrinsics: scaled_intrinsics(&SensorConfig::default().intrinsics, 160, 120),
        condition: condition.into(),
        ..RgbdOptions::default()
    }
}

/// Writes the fixture apartment's frames in `condition` to `dir`.
fn write(condition: &str, dir: &Path) {
    let scene = opg_sim::fixtures::apartment().unwrap();
    let cfg = record_cfg(SensorConfig::for_condition(condition).unwrap());
    let out = record_rgbd(&scene, &cfg, &options(condition), dir, &|_, _| {}).unwrap();
    assert_eq!(out.frames, FRAMES);
}

/// The stamps of `dir`'s frames, in order.
fn stamps(dir: &Path) -> Vec<String> {
    (std::fs::read_to_string(dir.join("depth.txt"))
        .unwrap()
        .lines())
    .filter(|l| !l.starts_with('#'))
    .map(|l| l.split(' ').next().unwrap().to_string())
    .collect()
}

/// A 16-bit grayscale PNG's samples.
fn read_png16(path: &Path) -> Vec<u16> {
    let bytes = std::fs::read(path).unwrap();
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.bit_depth, png::BitDepth::Sixteen);
    (buf[..info.buffer_size()].chunks_exact(2))
        .map(|b| u16::from_be_bytes([b[0], b[1]]))
        .collect()
}

/// The raw depth samples a noise-free render of `frame` encodes to (`record_rgbd`'s rounding).
fn quantised(frame: &RgbdFrame) -> Vec<u16> {
    (frame.depth_m.iter())
        .map(|z| (f64::from(*z) / DEPTH_SCALE_M).round().clamp(0.0, 65535.0) as u16)
        .collect()
}

#[test]
fn realistic_depth_has_the_conditions_noise_and_standard_depth_none() {
    let tmp = tempfile::tempdir().unwrap();
    let (std_dir, real_dir) = (tmp.path().join("standard"), tmp.path().join("realistic"));
    write("standard", &std_dir);
    write("realistic", &real_dir);

    // The ground truth and the colour are the same files in both conditions.
    for name in [
        "groundtruth.txt",
        "rgb.txt",
        "depth.txt",
        "label.txt",
        "labels.json",
    ] {
        let (a, b) = (std_dir.join(name), real_dir.join(name));
        assert_eq!(
            std::fs::read(a).unwrap(),
            std::fs::read(b).unwrap(),
            "{name}"
        );
    }
    let stamps = stamps(&std_dir);
    assert_eq!(stamps.len(), FRAMES);
    for s in &stamps {
        for sub in ["rgb", "label"] {
            let name = format!("{sub}/{s}.png");
            let (a, b) = (std_dir.join(&name), real_dir.join(&name));
            assert_eq!(
                std::fs::read(a).unwrap(),
                std::fs::read(b).unwrap(),
                "{name}"
            );
        }
    }

    // The metadata says which depth is noisy.
    let meta = |dir: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.join("intrinsics.json")).unwrap()).unwrap()
    };
    let (m_std, m_real) = (meta(&std_dir), meta(&real_dir));
    assert!(m_std.get("depth_noise").is_none() && m_std.get("condition").is_none());
    assert_eq!(m_real["condition"], "realistic");
    let real = SensorConfig::realistic();
    let noise = DepthNoise::of(&real.camera).unwrap();
    assert_eq!(DepthNoise::of(&SensorConfig::default().camera), None);
    assert_eq!(m_real["depth_noise"]["sigma_fraction"], 0.0);
    assert_eq!(m_real["depth_noise"]["sigma_quadratic_per_m"], 0.0025);
    let readme = std::fs::read_to_string(real_dir.join("README.md")).unwrap();
    assert!(readme.contains("noisy"), "{readme}");
    assert!(
        !std::fs::read_to_string(std_dir.join("README.md"))
            .unwrap()
            .contains("noisy")
    );

    // Against the noise-free render of the same poses: the standard depth is that render
    // exactly; the realistic depth differs, with the relative error σ_f + k·z.
    let scene = opg_sim::fixtures::apartment().unwrap();
    let opts = options("realistic");
    let renderer = RgbdScene::new(&scene, &RgbdConfig::default()).unwrap();
    let traj = plan(&scene, &record_cfg(real.clone())).unwrap();
    let bins = [1.0, 2.0, 3.0, 4.0, 5.5];
    let half_width = 0.15;
    // Per bin: n, Σ e², Σ predicted relative σ².
    let mut acc = [(0usize, 0.0f64, 0.0f64); 5];
    let (mut differ, mut lost, mut valid) = (0usize, 0usize, 0usize);
    for (i, s) in stamps.iter().enumerate() {
        let pose = world_from_camera(&traj.truth[i], &real.mount);
        let truth = renderer.render(&pose, &opts.intrinsics).unwrap();
        let exact = quantised(&truth);
        let std_depth = read_png16(&std_dir.join(format!("depth/{s}.png")));
        assert!(
            std_depth == exact,
            "frame {i}: standard depth is the noise-free render"
        );
        let noisy = read_png16(&real_dir.join(format!("depth/{s}.png")));
        assert_eq!(noisy.len(), exact.len());
        for (p, (&raw, &z)) in noisy.iter().zip(&truth.depth_m).enumerate() {
            if z <= 0.0 {
                assert_eq!(raw, 0, "frame {i} pixel {p}: nothing seen stays 0");
                continue;
            }
            valid += 1;
            if raw == 0 {
                lost += 1; // pushed beyond the depth range
                continue;
            }
            differ += usize::from(raw != exact[p]);
            let z = f64::from(z);
            let e = (f64::from(raw) * DEPTH_SCALE_M - z) / z;
            for (b, centre) in bins.iter().enumerate() {
                if (z - centre).abs() < half_width {
                    let rel = noise.sigma_m(z) / z;
                    acc[b].0 += 1;
                    acc[b].1 += e * e;
                    acc[b].2 += rel * rel;
                }
            }
        }
    }
    assert!(
        differ * 10 > valid * 9,
        "{differ} of {valid} seen pixels moved"
    );
    eprintln!("{differ} of {valid} seen pixels moved, {lost} pushed out of range");
    assert!(lost * 1000 < valid, "{lost} of {valid} pushed out of range");
    let mut checked = 0;
    for (b, centre) in bins.iter().enumerate() {
        let (n, e2, s2) = acc[b];
        if n < 300 {
            eprintln!("bin {centre} m: only {n} pixels, not checked");
            continue;
        }
        let (measured, expected) = ((e2 / n as f64).sqrt(), (s2 / n as f64).sqrt());
        let ratio = measured / expected;
        eprintln!(
            "bin {centre} m ± {half_width}: {n} px, relative σ measured {measured:.5}, \
             expected {expected:.5} (× {centre} m: {:.2} mm measured, {:.2} mm expected; \
             σ({centre} m) = {:.2} mm); ratio {ratio:.3}",
            measured * centre * 1e3,
            expected * centre * 1e3,
            noise.sigma_m(*centre) * 1e3
        );
        assert!((ratio - 1.0).abs() < 0.1, "bin {centre} m: ratio {ratio}");
        checked += 1;
    }
    assert!(checked >= 3, "{checked} depth bins had enough pixels");
}

#[test]
fn depth_noise_is_the_same_at_any_thread_count_and_respects_the_range() {
    let (w, h) = (64u32, 48u32);
    let n = (w * h) as usize;
    // Half the pixels at 9.95 m (σ ≈ 0.25 m: many pushed beyond 10 m), a quarter at 2 m, the
    // rest unseen.
    let depth_m: Vec<f32> = (0..n)
        .map(|i| match i % 4 {
            0 | 1 => 9.95,
            2 => 2.0,
            _ => 0.0,
        })
        .collect();
    let frame = RgbdFrame {
        width: w,
        height: h,
        depth_m,
        labels: vec![BACKGROUND_LABEL; n],
        rgb: vec![0; 3 * n],
    };
    let noise = DepthNoise::of(&SensorConfig::realistic().camera).unwrap();
    let at = |threads: usize, seed: u64| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut f = frame.clone();
        pool.install(|| noise.apply(&mut f, seed, DEPTH_SCALE_M, 10.0));
        f
    };
    let (one, two) = (at(1, 7), at(2, 7));
    assert!(one == two, "the same depths at one and two threads");
    assert!(at(2, 8) != one, "another seed, other noise");
    assert_eq!(one.labels, frame.labels);
    let (mut far_lost, mut far_kept) = (0, 0);
    for (i, (z, z0)) in one.depth_m.iter().zip(&frame.depth_m).enumerate() {
        assert!(*z < 10.0 && *z >= 0.0, "pixel {i}: {z}");
        match i % 4 {
            3 => assert_eq!(*z, 0.0),
            2 => assert!(*z > 0.0 && *z != *z0),
            _ if *z == 0.0 => far_lost += 1,
            _ => far_kept += 1,
        }
    }
    // P(9.95·(1 + 0.0249·N) ≥ 10) = P(N ≥ 0.2) ≈ 0.42.
    assert!(far_lost > 500 && far_kept > 500, "{far_lost} {far_kept}");
}
