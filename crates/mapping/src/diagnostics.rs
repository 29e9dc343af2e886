//! Counted, rate-limited warnings about input that was skipped: every problem is
//! counted, and a message for it is released at most once per `interval` of data time
//! per (source, reason), so a broken topic cannot flood the log. The core crates do not
//! print; adapters drain the messages and print them.

use std::collections::BTreeMap;

/// One kind of problem on one source.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Problem {
    /// The topic or frame the input came from.
    pub source: String,
    /// A short, fixed reason ("no transform", "unknown encoding", …).
    pub reason: &'static str,
}

#[derive(Clone, Debug, Default)]
struct Tally {
    count: u64,
    /// Data time (ns) of the last released message.
    released_ns: Option<u64>,
    /// Problems since the last released message.
    pending: u64,
}

/// The warnings of a run.
#[derive(Clone, Debug)]
pub struct Diagnostics {
    interval_ns: u64,
    tallies: BTreeMap<Problem, Tally>,
    messages: Vec<String>,
}

impl Default for Diagnostics {
    fn default() -> Self {
        Self::new(10_000_000_000)
    }
}

impl Diagnostics {
    /// At most one message per (source, reason) every `interval_ns` of data time.
    pub fn new(interval_ns: u64) -> Self {
        Diagnostics {
            interval_ns,
            tallies: BTreeMap::new(),
            messages: Vec::new(),
        }
    }

    /// Counts a problem at data time `stamp_ns`; `detail` is formatted only when a
    /// message is released.
    pub fn warn(
        &mut self,
        source: &str,
        reason: &'static str,
        stamp_ns: u64,
        detail: impl FnOnce() -> String,
    ) {
        let tally = self
            .tallies
            .entry(Problem {
                source: source.to_owned(),
                reason,
            })
            .or_default();
        tally.count += 1;
        tally.pending += 1;
        let due = tally
            .released_ns
            .is_none_or(|t| stamp_ns.saturating_sub(t) >= self.interval_ns || stamp_ns < t);
        if due {
            let again = if tally.pending > 1 {
                format!(" ({} times since the last message)", tally.pending)
            } else {
                String::new()
            };
            self.messages
                .push(format!("{source}: {reason}: {}{again}", detail()));
            tally.released_ns = Some(stamp_ns);
            tally.pending = 0;
        }
    }

    /// Messages released since the last call.
    pub fn drain_messages(&mut self) -> Vec<String> {
        std::mem::take(&mut self.messages)
    }

    /// How often each problem happened.
    pub fn counts(&self) -> impl Iterator<Item = (&Problem, u64)> {
        self.tallies.iter().map(|(p, t)| (p, t.count))
    }

    pub fn total(&self) -> u64 {
        self.tallies.values().map(|t| t.count).sum()
    }
}
