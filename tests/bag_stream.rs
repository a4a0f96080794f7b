//! The bag reader streams: reading a bag of more than a gigabyte keeps the
//! reader's memory flat (a buffer and one record at a time), where a
//! reader that loads the file would grow by the file's size. Made and
//! read in the test's temporary directory; no DDS, no peers.

use flexcrank::bag::{BagReader, BagWriter, Qos, TopicInfo};

/// Resident memory of this process, kB.
fn rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

#[test]
#[ignore = "writes and reads a 1.1 GiB bag: run through tests/run"]
fn reading_a_gigabyte_bag_keeps_memory_flat() {
    const MESSAGES: u64 = 1100;
    const SIZE: usize = 1 << 20;
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("big");
    let mut w = BagWriter::create(&bag, false, false, "dt: 1.0e-5\n").unwrap();
    let topic = w
        .add_topic(TopicInfo {
            name: "/blob".into(),
            ty: "std_msgs/msg/String".into(),
            definition: "string data\n".into(),
            type_hash: None,
            qos: Qos {
                reliable: true,
                transient_local: false,
                depth: 10,
            },
        })
        .unwrap();
    let mut payload = vec![0u8; SIZE];
    let mut sum_written = 0u64;
    for i in 0..MESSAGES {
        // Distinct bytes per message, so that a mix-up shows in the sum.
        payload[..8].copy_from_slice(&i.to_le_bytes());
        payload[SIZE - 1] = (i % 251) as u8;
        sum_written += i + u64::from(payload[SIZE - 1]);
        w.write(topic, i * 1_000_000, i * 1_000_000, &payload)
            .unwrap();
    }
    w.finish().unwrap();
    drop(payload);
    let file = dir.path().join("big").join("big_0.mcap");
    let size = std::fs::metadata(&file).unwrap().len();
    assert!(size > 1 << 30, "the bag holds {size} bytes");

    let before = rss_kb();
    let mut peak = before;
    let mut reader = BagReader::open(&bag, false).unwrap();
    assert_eq!(reader.config_yaml(), Some("dt: 1.0e-5\n"));
    let (mut count, mut sum_read) = (0u64, 0u64);
    for m in reader.by_ref() {
        let m = m.unwrap();
        assert_eq!(m.data.len(), SIZE);
        let i = u64::from_le_bytes(m.data[..8].try_into().unwrap());
        assert_eq!(i, count, "file order");
        assert_eq!(m.log_ns, i * 1_000_000);
        sum_read += i + u64::from(m.data[SIZE - 1]);
        count += 1;
        if count.is_multiple_of(50) {
            peak = peak.max(rss_kb());
        }
    }
    assert_eq!((count, sum_read), (MESSAGES, sum_written));
    assert!(!reader.truncated());
    // One 1 MiB record, its copy and the read buffer: a few MiB. 64 MiB
    // is far below the 1.1 GiB a loading reader would take.
    let grew = peak.saturating_sub(before);
    eprintln!("read {size} bytes; RSS {before} kB before, peak {peak} kB (+{grew} kB)");
    assert!(grew < 64 * 1024, "memory grew by {grew} kB while reading");
}
