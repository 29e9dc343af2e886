//! Between reception and processing: a bounded queue in arrival order in which the
//! newest sensor message wins. Reception never waits for processing; when processing
//! falls behind, an older cloud or image still waiting is dropped for the newer one of
//! the same topic, and past the message or byte bound the oldest messages go. Every
//! drop is counted per topic.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// What happens to a topic's waiting message when a newer one arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keep {
    /// Only the newest waits (clouds, images: a stale scan is worth nothing).
    Latest,
    /// Every message waits, in order (transforms, flags, commands: each one counts).
    All,
}

/// One received message.
#[derive(Debug, Clone)]
pub struct Incoming {
    /// Index of the subscription it came from.
    pub topic: usize,
    pub bytes: Vec<u8>,
    pub received: Instant,
}

/// Bounds of the queue.
#[derive(Debug, Clone, Copy)]
pub struct Bounds {
    pub max_messages: usize,
    pub max_bytes: usize,
}

struct State {
    queue: VecDeque<Incoming>,
    bytes: usize,
    dropped: Vec<u64>,
    received: Vec<u64>,
    closed: bool,
}

/// The queue, shared by the reception thread and the processing loop.
pub struct Inbox {
    keep: Vec<Keep>,
    bounds: Bounds,
    state: Mutex<State>,
    ready: Condvar,
}

impl Inbox {
    /// `keep[i]` is the policy of subscription `i`.
    pub fn new(keep: Vec<Keep>, bounds: Bounds) -> Self {
        let n = keep.len();
        Inbox {
            keep,
            bounds: Bounds {
                max_messages: bounds.max_messages.max(1),
                max_bytes: bounds.max_bytes.max(1),
            },
            state: Mutex::new(State {
                queue: VecDeque::new(),
                bytes: 0,
                dropped: vec![0; n],
                received: vec![0; n],
                closed: false,
            }),
            ready: Condvar::new(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic elsewhere while holding the lock leaves consistent counters: go on.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queues a message (unknown subscriptions are ignored).
    pub fn push(&self, message: Incoming) {
        let Some(&keep) = self.keep.get(message.topic) else {
            return;
        };
        let mut s = self.lock();
        s.received[message.topic] += 1;
        if keep == Keep::Latest {
            if let Some(pos) = s.queue.iter().position(|m| m.topic == message.topic) {
                if let Some(old) = s.queue.remove(pos) {
                    s.bytes -= old.bytes.len();
                    s.dropped[old.topic] += 1;
                }
            }
        }
        s.bytes += message.bytes.len();
        s.queue.push_back(message);
        while s.queue.len() > self.bounds.max_messages
            || (s.bytes > self.bounds.max_bytes && s.queue.len() > 1)
        {
            let Some(old) = s.queue.pop_front() else {
                break;
            };
            s.bytes -= old.bytes.len();
            s.dropped[old.topic] += 1;
        }
        drop(s);
        self.ready.notify_one();
    }

    /// Everything waiting, in arrival order; waits up to `timeout` for the first
    /// message. Empty once closed and drained.
    pub fn take(&self, timeout: Duration) -> Vec<Incoming> {
        let deadline = Instant::now() + timeout;
        let mut s = self.lock();
        while s.queue.is_empty() && !s.closed {
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            s = match self.ready.wait_timeout(s, deadline - now) {
                Ok((guard, _)) => guard,
                Err(e) => e.into_inner().0,
            };
        }
        s.bytes = 0;
        s.queue.drain(..).collect()
    }

    /// No more messages will come: [`take`](Self::take) stops waiting.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }

    /// Messages received per subscription.
    pub fn received(&self) -> Vec<u64> {
        self.lock().received.clone()
    }

    /// Messages dropped per subscription.
    pub fn dropped(&self) -> Vec<u64> {
        self.lock().dropped.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(topic: usize, tag: u8, len: usize) -> Incoming {
        Incoming {
            topic,
            bytes: vec![tag; len],
            received: Instant::now(),
        }
    }

    /// The first byte of each waiting message, in order.
    fn tags(inbox: &Inbox) -> Vec<u8> {
        inbox
            .take(Duration::ZERO)
            .iter()
            .map(|m| m.bytes[0])
            .collect()
    }

    fn bounds(max_messages: usize, max_bytes: usize) -> Bounds {
        Bounds {
            max_messages,
            max_bytes,
        }
    }

    #[test]
    fn the_newest_cloud_wins_and_transforms_all_stay_in_order() {
        let inbox = Inbox::new(vec![Keep::All, Keep::Latest], bounds(100, 1 << 20));
        inbox.push(msg(1, 1, 10)); // cloud 1
        inbox.push(msg(0, 2, 1)); // tf
        inbox.push(msg(1, 3, 10)); // cloud 2 replaces cloud 1
        inbox.push(msg(0, 4, 1)); // tf
        let got = tags(&inbox);
        assert_eq!(got, vec![2, 3, 4]);
        assert_eq!(inbox.dropped(), vec![0, 1]);
        assert_eq!(inbox.received(), vec![2, 2]);
        assert!(inbox.take(Duration::ZERO).is_empty());
    }

    #[test]
    fn bounds_drop_the_oldest_and_count_it() {
        let inbox = Inbox::new(vec![Keep::All], bounds(3, 1 << 20));
        for i in 0..5 {
            inbox.push(msg(0, i, 1));
        }
        let got = tags(&inbox);
        assert_eq!(got, vec![2, 3, 4]);
        assert_eq!(inbox.dropped(), vec![2]);

        let inbox = Inbox::new(vec![Keep::All], bounds(100, 25));
        for i in 0..5 {
            inbox.push(msg(0, i, 10));
        }
        assert_eq!(inbox.take(Duration::ZERO).len(), 2);
        assert_eq!(inbox.dropped(), vec![3]);
    }

    #[test]
    fn take_waits_for_a_message_and_close_ends_the_wait() {
        let inbox = std::sync::Arc::new(Inbox::new(vec![Keep::All], bounds(10, 1000)));
        let sender = inbox.clone();
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(50));
            sender.push(msg(0, 7, 1));
        });
        let got = inbox.take(Duration::from_secs(10));
        assert_eq!(got.len(), 1);
        t.join().unwrap();
        inbox.close();
        let start = Instant::now();
        assert!(inbox.take(Duration::from_secs(10)).is_empty());
        assert!(start.elapsed() < Duration::from_secs(5));
        inbox.push(msg(5, 0, 1)); // no such subscription: ignored
        assert_eq!(inbox.received(), vec![1]);
    }
}
