//! GridMaps go out from a thread of their own: encoding and fragmenting a 5 MB message
//! takes tens of milliseconds, which must not hold up the next scan. The processing
//! loop hands over a copy and goes on; if the previous GridMap is still being sent,
//! the new one is skipped (and counted) — the next period brings a fresher one.

use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::Duration;

use rustdds::no_key::DataWriter;
use trav_gridmap::convert::GridMapMsgData;
use trav_rosbag::msg::{GridMapMsg, RosMessage};

use crate::raw::{RawCdr, RawCdrAdapter};

pub struct GridMapSender {
    tx: Option<SyncSender<GridMapMsgData>>,
    thread: Option<JoinHandle<u64>>,
    skipped: u64,
}

impl GridMapSender {
    pub fn start(writer: DataWriter<RawCdr, RawCdrAdapter>) -> std::io::Result<Self> {
        let (tx, rx) = sync_channel::<GridMapMsgData>(0);
        let thread = std::thread::Builder::new()
            .name("trav-grid-map-tx".into())
            .spawn(move || {
                let mut failures = 0;
                for msg in rx {
                    let bytes = GridMapMsg::from(&msg).encode();
                    if writer.write(RawCdr(bytes), None).is_err() {
                        failures += 1;
                    }
                }
                let _ = writer.wait_for_acknowledgments(Duration::from_secs(2));
                failures
            })?;
        Ok(GridMapSender {
            tx: Some(tx),
            thread: Some(thread),
            skipped: 0,
        })
    }

    /// Hands `msg` over if the sender is idle; `false` when it was skipped.
    pub fn offer(&mut self, msg: GridMapMsgData) -> bool {
        let Some(tx) = &self.tx else {
            return false;
        };
        match tx.try_send(msg) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.skipped += 1;
                false
            }
        }
    }

    /// Hands `msg` over, waiting for the sender (the last map before shutdown).
    pub fn send(&mut self, msg: GridMapMsgData) -> bool {
        self.tx.as_ref().is_some_and(|tx| tx.send(msg).is_ok())
    }

    /// GridMaps skipped because the previous one was still going out.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Waits for the last GridMap to go out; returns the writes that failed.
    pub fn finish(&mut self) -> u64 {
        self.tx = None;
        self.thread.take().map_or(0, |t| t.join().unwrap_or(1))
    }
}

impl Drop for GridMapSender {
    fn drop(&mut self) {
        self.finish();
    }
}
