//! A recording through a [`Pipeline`]: the message loop that decodes each message
//! into frames, reading the bag on a thread of its own. `trav run` writes maps from
//! it, `trav demo` scores them as they come.

use std::ops::ControlFlow;

use anyhow::{bail, Result};
use trav_rosbag::mcap_bag::{BagMessage, BagReader};
use trav_traversability::Pipeline;

use crate::build::Inputs;
use crate::route::Message;

/// What a replay tells its caller as it goes, and asks it.
pub struct ReplayHooks<'a> {
    /// Progress in thousandths of the bag's messages.
    pub progress: &'a dyn Fn(u64),
    /// A warning line (skipped input, a damaged recording).
    pub warn: &'a dyn Fn(&str),
    /// Whether to stop now (a signal arrived); checked before every message.
    pub stop: &'a dyn Fn() -> bool,
}

impl Default for ReplayHooks<'_> {
    /// Silent, never stopping: warnings go to stderr.
    fn default() -> Self {
        ReplayHooks {
            progress: &|_| {},
            warn: &|line| eprintln!("warning: {line}"),
            stop: &|| false,
        }
    }
}

/// How a replay ended.
pub struct ReplayEnd {
    /// Log time of the first and last message.
    pub span: Option<(u64, u64)>,
    /// Why it stopped early, if it did: what was learned is still in the pipeline.
    pub failure: Option<anyhow::Error>,
    /// What the bag reader found wrong with the recording (a damaged chunk, a file cut
    /// short): the messages after it may be missing, so the maps may be incomplete.
    pub bag_warnings: Vec<String>,
}

/// Messages read ahead of processing (a cloud or an image is ≈ 1 MB).
const READ_AHEAD: usize = 16;

/// Plays the bag through `pipeline`, calling `on_update(pipeline, log_time)` after every
/// message that led to a layer update, and once more if the end of the recording
/// (clouds still waiting for images, the last clouds) did.
pub fn replay(
    reader: &BagReader,
    inputs: &Inputs,
    pipeline: &mut Pipeline,
    hooks: &ReplayHooks<'_>,
    on_update: &mut dyn FnMut(&Pipeline, u64) -> Result<()>,
) -> Result<ReplayEnd> {
    let mut seen = 0u64;
    let mut span: Option<(u64, u64)> = None;
    let mut failure: Option<anyhow::Error> = None;
    // A thread of its own reads and decompresses the bag a few messages ahead, while
    // this one fuses and updates: the same messages in the same order, on both cores.
    let (tx, rx) = std::sync::mpsc::sync_channel::<BagMessage>(READ_AHEAD);
    let read = std::thread::scope(|scope| {
        let reading = scope.spawn(move || {
            reader.try_for_each::<trav_rosbag::BagError>(None, None, |m| {
                // A closed channel: processing stopped (an error); stop reading too.
                Ok(match tx.send(m) {
                    Ok(()) => ControlFlow::Continue(()),
                    Err(_) => ControlFlow::Break(()),
                })
            })
        });
        for m in rx.iter() {
            if (hooks.stop)() {
                failure = Some(anyhow::anyhow!(
                    "interrupted (SIGINT or SIGTERM) at {} ns",
                    m.log_time_ns
                ));
                break;
            }
            seen += 1;
            if seen.is_multiple_of(64) {
                (hooks.progress)(seen * 1000 / inputs.messages.max(1));
            }
            span = Some(span.map_or((m.log_time_ns, m.log_time_ns), |(a, _)| (a, m.log_time_ns)));
            let step = (|| -> Result<()> {
                let updated = inputs.routes.push(
                    Message {
                        topic: &m.topic,
                        type_name: &m.type_name,
                        bytes: &m.data,
                        time_ns: Some(m.log_time_ns),
                    },
                    pipeline,
                )?;
                if updated {
                    on_update(pipeline, m.log_time_ns)?;
                }
                for line in pipeline.diagnostics_mut().drain_messages() {
                    (hooks.warn)(&line);
                }
                Ok(())
            })();
            if let Err(e) = step {
                // Keep what was learned: stop reading and let the caller save it.
                failure = Some(e.context(format!("at {} on {}", m.log_time_ns, m.topic)));
                break;
            }
        }
        drop(rx);
        reading.join()
    });
    let bag_warnings = match read {
        Ok(result) => result?.warnings,
        Err(_) => bail!("the bag reader thread panicked"),
    };
    for w in &bag_warnings {
        (hooks.warn)(&format!("the recording is damaged: {w}"));
    }
    if failure.is_none() {
        // The recording has ended: clouds still waiting for images are fused, and the
        // layer catches up with the last clouds.
        match pipeline.finish() {
            Ok(Some(_)) => {
                if let Err(e) = on_update(pipeline, span.map_or(0, |s| s.1)) {
                    failure = Some(e.context("at the end of the recording"));
                }
            }
            Ok(None) => {}
            Err(e) => failure = Some(anyhow::Error::from(e).context("at the end of the recording")),
        }
    }
    Ok(ReplayEnd {
        span,
        failure,
        bag_warnings,
    })
}
