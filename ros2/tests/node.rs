//! A node's subscription on real Zenoh sessions (loopback, a free port, multicast
//! scouting off): what arrives with rmw_zenoh's attachment, with none and with one of
//! another layout is taken and counted; a payload that is not CDR is dropped.

use sfco_ros2::keys::{self, Attachment};
use sfco_ros2::msgs::{RosMessage, StringMsg};
use sfco_ros2::node::{decode_sample, RmwNode, SampleAttachment};
use sfco_ros2::{Distro, Ros2Error, Ros2Stats};
use std::time::Duration;
use zenoh::sample::Sample;

const WAIT: Duration = Duration::from_secs(10);

/// The labelled attachment of rmw_zenoh Jazzy 0.2.0-0.2.3: each value after its name.
fn legacy_attachment(seq: i64, gid: [u8; 16]) -> Vec<u8> {
    let mut out = Vec::new();
    let label = |out: &mut Vec<u8>, text: &str| {
        out.push(text.len() as u8);
        out.extend_from_slice(text.as_bytes());
    };
    label(&mut out, "sequence_number");
    out.extend_from_slice(&seq.to_le_bytes());
    label(&mut out, "source_timestamp");
    out.extend_from_slice(&1_765_650_000_000_000_000i64.to_le_bytes());
    label(&mut out, "source_gid");
    out.push(16);
    out.extend_from_slice(&gid);
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_attachment_of_another_layout_is_counted_and_the_message_kept() {
    let port = sfco_net::free_port().unwrap();
    let edge_s = zenoh::open(sfco_net::loopback(Some(port), &[]).unwrap())
        .await
        .unwrap();
    let robot_s = zenoh::open(sfco_net::loopback(None, &[port]).unwrap())
        .await
        .unwrap();
    let mut node = tokio::time::timeout(
        WAIT,
        RmwNode::new(&edge_s, 0, "", "sfco_edge", Distro::Jazzy),
    )
    .await
    .unwrap()
    .unwrap();
    let sub = tokio::time::timeout(WAIT, node.subscriber::<StringMsg>("/sfco/task"))
        .await
        .unwrap()
        .unwrap();
    let key = keys::topic(0, "/sfco/task", StringMsg::TYPE, Distro::Jazzy).unwrap();
    let publisher = tokio::time::timeout(WAIT, robot_s.declare_publisher(key))
        .await
        .unwrap()
        .unwrap();
    let good = Attachment {
        sequence: 4,
        stamp_ns: 5,
        gid: [9; 16],
    };
    let msg = |data: &str| StringMsg { data: data.into() }.to_cdr();
    // Put probes until the subscription sees one (the link takes a moment), then the
    // rest once each; probes still on the way are skipped below.
    let first = loop {
        publisher
            .put(msg("probe"))
            .attachment(good.to_bytes().to_vec())
            .await
            .unwrap();
        if let Ok(s) = tokio::time::timeout(Duration::from_millis(200), sub.recv_async()).await {
            break s.unwrap();
        }
    };
    publisher
        .put(msg("legacy"))
        .attachment(legacy_attachment(1, [3; 16]))
        .await
        .unwrap();
    publisher
        .put(msg("garbage"))
        .attachment(vec![0xff; 5])
        .await
        .unwrap();
    publisher.put(msg("plain")).await.unwrap();
    publisher
        .put(vec![0, 1, 0, 0, 0xff, 0xff, 0xff, 0x7f])
        .attachment(good.to_bytes().to_vec())
        .await
        .unwrap();
    let mut got: Vec<Sample> = Vec::new();
    while got.len() < 4 {
        let s = tokio::time::timeout(WAIT, sub.recv_async())
            .await
            .expect("a sample in time")
            .unwrap();
        if !decode_sample::<StringMsg>(&s).is_ok_and(|(m, _)| m.data == "probe") {
            got.push(s);
        }
    }

    let (m, att) = decode_sample::<StringMsg>(&first).unwrap();
    assert_eq!(
        (m.data.as_str(), att),
        ("probe", SampleAttachment::Parsed(good))
    );
    let (m, att) = decode_sample::<StringMsg>(&got[0]).unwrap();
    assert_eq!(m.data, "legacy");
    assert_eq!(att, SampleAttachment::Unparsed(Ros2Error::Attachment(77)));

    let mut stats = Ros2Stats::default();
    let taken: Vec<Option<String>> = got
        .iter()
        .map(|s| stats.take::<StringMsg>(s, "task").map(|m| m.data))
        .collect();
    assert_eq!(
        taken,
        [
            Some("legacy".to_owned()),
            Some("garbage".to_owned()),
            Some("plain".to_owned()),
            None
        ]
    );
    assert_eq!(
        stats,
        Ros2Stats {
            received: 4,
            bad_messages: 1,
            no_attachment: 1,
            bad_attachments: 2,
            ..Ros2Stats::default()
        }
    );

    drop(node);
    for s in [edge_s, robot_s] {
        tokio::time::timeout(WAIT, s.close())
            .await
            .unwrap()
            .unwrap();
    }
}
