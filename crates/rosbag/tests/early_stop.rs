//! `BagReader::try_for_each`: a visitor stops the read early or ends it with an error of
//! its own, which comes back unchanged.

use std::ops::ControlFlow;

use trav_rosbag::mcap_bag::{BagReader, BagWriter, Durability};
use trav_rosbag::msg::Bool;
use trav_rosbag::BagError;

#[derive(Debug)]
enum Mine {
    Bag(BagError),
    Refused(u64),
}

impl From<BagError> for Mine {
    fn from(e: BagError) -> Self {
        Mine::Bag(e)
    }
}

#[test]
fn a_visitor_stops_early_or_ends_the_read_with_its_own_error() {
    let dir = std::env::temp_dir().join(format!("trav-rosbag-stop-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut bag = BagWriter::create(&dir).unwrap();
    bag.add_topic::<Bool>("/flag", Durability::Volatile)
        .unwrap();
    for t in 1..=5 {
        bag.write("/flag", t, &Bool { data: t % 2 == 0 }).unwrap();
    }
    bag.finish().unwrap();
    let reader = BagReader::open(&dir).unwrap();

    let mut seen = Vec::new();
    reader
        .try_for_each::<Mine>(None, None, |m| {
            seen.push(m.log_time_ns);
            Ok(if m.log_time_ns == 2 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            })
        })
        .unwrap();
    assert_eq!(seen, [1, 2]);

    let err = reader
        .try_for_each(None, None, |m| {
            if m.log_time_ns == 3 {
                Err(Mine::Refused(3))
            } else {
                Ok(ControlFlow::Continue(()))
            }
        })
        .unwrap_err();
    assert!(matches!(err, Mine::Refused(3)), "{err:?}");

    let mut all = 0;
    reader
        .try_for_each::<Mine>(None, None, |_| {
            all += 1;
            Ok(ControlFlow::Continue(()))
        })
        .unwrap();
    assert_eq!(all, 5);

    // Damage the bag reading reports comes back converted.
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"not an MCAP file at all, no magic").unwrap();
    let err = BagReader::open(&junk)
        .unwrap()
        .try_for_each::<Mine>(None, None, |_| Ok(ControlFlow::Continue(())))
        .unwrap_err();
    let Mine::Bag(inner) = err else {
        panic!("{err:?}");
    };
    assert!(inner.to_string().contains("junk.mcap"), "{inner}");
    std::fs::remove_dir_all(&dir).ok();
}
