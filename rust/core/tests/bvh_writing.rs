//! The BVH writer against the BVH reader: a written file reads back to the same joints, in
//! every unit and up axis, with bone lengths that vary from frame to frame (as captured and
//! predicted ones do), and for a pair of files of one capture.

mod common;

use std::path::PathBuf;

use ndarray::Array3;
use topoformer_core::datasets::bvh::{self, BvhOptions};
use topoformer_core::datasets::bvh_writer::{self, BvhWriteOptions};
use topoformer_core::datasets::{self, synthetic};
use topoformer_core::rig;
use topoformer_core::skeleton::Axis;
use topoformer_core::LayoutId;

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!(
            "topoformer-core-bvh-writing-{}-{name}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The synthetic handshake with every joint moved by a few centimetres, differently in
/// each frame, so that no bone keeps its length and no joint sits where its parent's
/// rotation alone would put it.
fn jittered(motion: &Array3<f32>, seed: u32) -> Array3<f32> {
    let mut out = motion.clone();
    for ((t, j, c), v) in out.indexed_iter_mut() {
        let phase = (t * 31 + j * 7 + c * 3) as f32 + seed as f32;
        *v += 0.03 * (phase * 0.7).sin();
    }
    out
}

#[test]
fn a_written_file_reads_back_to_the_same_joints() {
    let dir = TempDir::new("round-trip");
    let sample = synthetic::handshake().unwrap();
    let leader = jittered(&sample.leader, 0);
    for (unit, up) in [(0.01, Axis::Y), (1.0, Axis::Z), (0.0254, Axis::X)] {
        let path = dir.0.join(format!("leader-{unit}-{up:?}.bvh"));
        let options = BvhWriteOptions {
            unit_to_metres: unit,
            up,
        };
        bvh_writer::write(
            &path,
            LayoutId::Kinect15,
            leader.view(),
            sample.fps,
            &options,
        )
        .unwrap();
        let read = bvh::read_people(
            &path,
            &BvhOptions {
                unit_to_metres: unit,
                up,
                ..BvhOptions::default()
            },
        )
        .unwrap();
        assert_eq!(read.people.len(), 1);
        assert!((read.fps - sample.fps).abs() < 1e-3, "{} fps", read.fps);
        let gap = rig::max_distance(read.people[0].view(), leader.view());
        assert!(gap < 2e-5, "unit {unit}, up {up:?}: joints {gap} m apart");
    }
}

#[test]
fn a_leader_and_follower_pair_reads_back_as_the_interaction() {
    let dir = TempDir::new("pair");
    let sample = synthetic::handshake().unwrap();
    let follower = jittered(&sample.follower, 5);
    let options = BvhWriteOptions::default();
    let (l, f) = (dir.0.join("leader.bvh"), dir.0.join("follower.bvh"));
    bvh_writer::write(
        &l,
        sample.layout,
        sample.leader.view(),
        sample.fps,
        &options,
    )
    .unwrap();
    bvh_writer::write(&f, sample.layout, follower.view(), sample.fps, &options).unwrap();
    let read = bvh::read_pair(&l, &f, &BvhOptions::default()).unwrap();
    assert_eq!(read.layout, LayoutId::Kinect15);
    assert!(rig::max_distance(read.leader.view(), sample.leader.view()) < 2e-5);
    assert!(rig::max_distance(read.follower.view(), follower.view()) < 2e-5);
}

#[test]
fn the_hierarchy_is_the_layouts_and_curves_do_not_wrap() {
    let sample = synthetic::handshake().unwrap();
    // A leader who wheels sideways through 170° (a cartwheel's first half) with a tremor:
    // the root's curve runs from 0° to about 170°; the reader sees the same joints.
    let frames = 96;
    let mut turning = Array3::<f32>::zeros((frames, 15, 3));
    for t in 0..frames {
        let angle = (t as f32 / frames as f32 * 170.0).to_radians();
        let (s, c) = angle.sin_cos();
        for j in 0..15usize {
            let [x, y, z] = [0, 1, 2].map(|k| sample.leader[[0, j, k]]);
            let tremor = 0.01 * ((t * 13 + j * 5) as f32).sin();
            turning[[t, j, 0]] = c * x - s * z;
            turning[[t, j, 1]] = y + tremor;
            turning[[t, j, 2]] = s * x + c * z;
        }
    }
    let text = bvh_writer::to_text(
        LayoutId::Kinect15,
        turning.view(),
        15.0,
        &BvhWriteOptions::default(),
    )
    .unwrap();
    let joints: Vec<&str> = text
        .lines()
        .filter_map(|l| {
            let l = l.trim();
            l.strip_prefix("ROOT ").or_else(|| l.strip_prefix("JOINT "))
        })
        .collect();
    let layout = LayoutId::Kinect15.layout();
    assert_eq!(joints.len(), layout.joint_count());
    assert_eq!(joints[0], layout.joints[layout.root]);
    assert!(joints.iter().all(|j| layout.joints.contains(j)));
    assert!(text.contains("Frames: 96\n") && text.contains("Frame Time: 0.06666667\n"));
    let motion: Vec<Vec<f64>> = text
        .lines()
        .skip_while(|l| !l.starts_with("Frame Time:"))
        .skip(1)
        .map(|l| l.split(' ').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(motion.len(), frames);
    assert!(motion.iter().all(|row| row.len() == 6 * 15));
    // Continuous curves: the body wheels by 1.8° a frame, and no rotation channel of any
    // joint steps by more than the tremor explains.
    let wheel = motion.iter().map(|row| row[3].abs()).fold(0.0, f64::max);
    assert!(wheel > 160.0, "the root's Z rotation reaches {wheel}°");
    for row in 0..frames - 1 {
        for (k, (a, b)) in motion[row].iter().zip(&motion[row + 1]).enumerate() {
            if k % 6 >= 3 {
                assert!((b - a).abs() < 30.0, "frame {row}, channel {k}: {a} -> {b}");
            }
        }
    }
    // The reader agrees with the frames.
    let dir = TempDir::new("turning");
    let path = dir.0.join("turning.bvh");
    std::fs::write(&path, &text).unwrap();
    let lying = BvhOptions {
        check_height: false,
        ..BvhOptions::default()
    };
    let read = bvh::read_people(&path, &lying).unwrap();
    assert!(rig::max_distance(read.people[0].view(), turning.view()) < 2e-5);
}

#[test]
fn bad_input_is_refused_and_leaves_no_file() {
    let dir = TempDir::new("bad");
    let sample = synthetic::handshake().unwrap();
    let path = dir.0.join("out.bvh");
    let bad_unit = BvhWriteOptions {
        unit_to_metres: 0.0,
        ..BvhWriteOptions::default()
    };
    let err =
        bvh_writer::write(&path, sample.layout, sample.leader.view(), 15.0, &bad_unit).unwrap_err();
    assert!(err.to_string().contains("unit"), "{err}");
    // A unit so small that the text would overflow to `inf`.
    let tiny = BvhWriteOptions {
        unit_to_metres: 1e-310,
        ..BvhWriteOptions::default()
    };
    assert!(bvh_writer::to_text(sample.layout, sample.leader.view(), 15.0, &tiny).is_err());
    let err = bvh_writer::write(
        &path,
        sample.layout,
        sample.leader.view(),
        0.0,
        &BvhWriteOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("frame rate"), "{err}");
    let mut broken = sample.leader.clone();
    broken[[3, 2, 1]] = f32::NAN;
    assert!(bvh_writer::write(
        &path,
        sample.layout,
        broken.view(),
        15.0,
        &BvhWriteOptions::default()
    )
    .is_err());
    let wrong_layout = bvh_writer::write(
        &path,
        LayoutId::Expi,
        sample.leader.view(),
        15.0,
        &BvhWriteOptions::default(),
    );
    assert!(wrong_layout.is_err());
    assert!(!path.exists());
    assert_eq!(std::fs::read_dir(&dir.0).unwrap().count(), 0);
}

#[test]
fn real_sbu_takes_read_back_to_the_same_joints() {
    let Some(root) = common::sbu_root() else {
        return;
    };
    let refs = datasets::enumerate(&root, datasets::Dataset::Sbu).unwrap();
    let dir = TempDir::new("sbu");
    for r in refs.iter().step_by(37) {
        let take = datasets::sbu::read(&r.path).unwrap();
        let path = dir.0.join("take.bvh");
        for motion in [&take.leader, &take.follower] {
            bvh_writer::write(
                &path,
                take.layout,
                motion.view(),
                take.fps,
                &BvhWriteOptions::default(),
            )
            .unwrap();
            let read = bvh::read_people(&path, &BvhOptions::default()).unwrap();
            let gap = rig::max_distance(read.people[0].view(), motion.view());
            assert!(gap < 2e-5, "{}: joints {gap} m apart", r.id);
        }
    }
}
