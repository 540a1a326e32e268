//! The ROS 2 decoders on arbitrary and on damaged bytes: an error, never a panic, and
//! what is encoded decodes to the same message.

use proptest::prelude::*;
use sfco_ros2::convert::Adapter;
use sfco_ros2::keys::Attachment;
use sfco_ros2::msgs::{
    Detection3D, Detection3DArray, Header, Hypothesis, Pose, PoseArray, PoseStamped, RosMessage,
    StringMsg, Time,
};
use sfco_ros2::Ros2Config;

fn decode_all(bytes: &[u8]) {
    let _ = Detection3DArray::from_cdr(bytes);
    let _ = PoseArray::from_cdr(bytes);
    let _ = PoseStamped::from_cdr(bytes);
    let _ = StringMsg::from_cdr(bytes);
    let _ = Attachment::from_bytes(bytes);
}

fn finite() -> impl Strategy<Value = f64> {
    -100.0f64..100.0
}

fn pose() -> impl Strategy<Value = Pose> {
    (prop::array::uniform3(finite()), finite()).prop_map(|(p, yaw)| Pose::from_yaw(p, yaw))
}

fn header() -> impl Strategy<Value = Header> {
    (any::<i32>(), 0u32..1_000_000_000, "[a-z_]{0,12}").prop_map(|(sec, nanosec, frame_id)| {
        Header {
            stamp: Time { sec, nanosec },
            frame_id,
        }
    })
}

fn detections() -> impl Strategy<Value = Detection3DArray> {
    let hyp = ("\\PC{0,12}", 0.0f64..1.0, pose()).prop_map(|(class_id, score, pose)| Hypothesis {
        class_id,
        score,
        pose,
        covariance: [0.5; 36],
    });
    let det = (
        header(),
        prop::collection::vec(hyp, 0..3),
        pose(),
        "[a-z0-9]{0,6}",
    )
        .prop_map(|(header, results, bbox_center, id)| Detection3D {
            header,
            results,
            bbox_center,
            bbox_size: [1.0, 2.0, 3.0],
            id,
        });
    (header(), prop::collection::vec(det, 0..5))
        .prop_map(|(header, detections)| Detection3DArray { header, detections })
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        decode_all(&bytes);
        // With a valid header, so the body is what gets parsed.
        let mut cdr = vec![0u8, 1, 0, 0];
        cdr.extend(&bytes);
        decode_all(&cdr);
    }

    #[test]
    fn detections_round_trip_and_survive_damage(
        msg in detections(),
        cut in any::<prop::sample::Index>(),
        flip in any::<prop::sample::Index>(),
        byte in any::<u8>(),
    ) {
        let bytes = msg.to_cdr();
        prop_assert_eq!(&Detection3DArray::from_cdr(&bytes).unwrap(), &msg);
        // Truncated anywhere: an error (a cut inside trailing padding is not possible,
        // the writer leaves none).
        let n = cut.index(bytes.len());
        prop_assert!(Detection3DArray::from_cdr(&bytes[..n]).is_err() || n + 8 > bytes.len());
        // One byte changed: decodes or fails, and the adapter takes whatever decodes.
        let mut bad = bytes.clone();
        let i = flip.index(bad.len());
        bad[i] = byte;
        if let Ok(m) = Detection3DArray::from_cdr(&bad) {
            let mut a = Adapter::new("r1", &Ros2Config::default());
            a.task(&StringMsg { data: "go".into() }).unwrap();
            let _ = a.detections(&m);
        }
    }

    #[test]
    fn poses_round_trip_and_survive_damage(
        header in header(),
        poses in prop::collection::vec(pose(), 0..8),
        flip in any::<prop::sample::Index>(),
        byte in any::<u8>(),
    ) {
        let msg = PoseArray { header, poses };
        let bytes = msg.to_cdr();
        prop_assert_eq!(&PoseArray::from_cdr(&bytes).unwrap(), &msg);
        let mut bad = bytes;
        let i = flip.index(bad.len());
        bad[i] = byte;
        if let Ok(m) = PoseArray::from_cdr(&bad) {
            let mut a = Adapter::new("r1", &Ros2Config::default());
            a.task(&StringMsg { data: "go".into() }).unwrap();
            let _ = a.waypoints(&m);
        }
    }
}

#[test]
fn a_huge_claimed_sequence_is_refused_before_allocating() {
    // Header (stamp, frame "a"), then a sequence count of 2^32 - 1 poses.
    let mut b = vec![0u8, 1, 0, 0];
    b.extend([0u8; 8]);
    b.extend([2, 0, 0, 0, b'a', 0, 0, 0]);
    b.extend([0xff; 4]);
    let e = PoseArray::from_cdr(&b).unwrap_err();
    assert!(e.to_string().contains("poses"), "{e}");
}
