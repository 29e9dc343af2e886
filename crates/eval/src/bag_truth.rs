//! The ground truth of a recording that carries it (`trav sim` bags): the class legend,
//! the class map, labelled LiDAR points (a `label` field) and the robot's poses.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use trav_gridmap::convert::GridMapMsgData;
use trav_gridmap::GridMap;
use trav_mapping::transform::TfBuffer;
use trav_rosbag::mcap_bag::BagReader;
use trav_rosbag::msg::{Bool, GridMapMsg, Joy, PointCloud2, StringMsg, TfMessage};
use trav_runtime::frames::insert_tf;

use crate::truth::{
    geometry_like, DrivenTracker, GroundTruth, Legend, PillarMap, CLASS_LAYER, ELEVATION_LAYER,
};
use crate::EvalError;

/// The simulator's topics.
pub const TOPIC_GROUND_TRUTH: &str = "/sim/ground_truth";
pub const TOPIC_LEGEND: &str = "/sim/class_legend";

/// How to build the ground truth.
#[derive(Clone, Debug)]
pub struct TruthOptions {
    /// Cell size of the pillar map: that of the maps to score (m).
    pub resolution: f64,
    /// Points higher than this above the ground are left out of pillars (m).
    pub clearance: f64,
    /// Area of a class the footprint must cover before it counts as driven (m²).
    pub min_driven_area: f64,
    /// The footprint polygon in the base frame.
    pub footprint: Vec<[f64; 2]>,
    pub map_frame: String,
    pub base_frame: String,
    /// Which driving counts: the same signal the run's learning follows.
    pub gate: DrivenGate,
    /// Refuse a damaged recording instead of building the truth from what can be read.
    pub strict: bool,
}

/// When the robot's driving counts as experience (as the learning gate of the run).
#[derive(Clone, Debug, PartialEq)]
pub enum DrivenGate {
    Always,
    /// While the last `std_msgs/Bool` on this topic was true.
    Flag(String),
    /// While this button of the `sensor_msgs/Joy` on this topic is held.
    Joy {
        topic: String,
        button: usize,
    },
    /// Within `[start, end)` seconds after the recording's first message.
    Spans(Vec<[f64; 2]>),
}

impl Default for TruthOptions {
    fn default() -> Self {
        TruthOptions {
            resolution: 0.1,
            clearance: 2.0,
            min_driven_area: 0.5,
            footprint: trav_mapping::FootprintConfig::default().polygon,
            map_frame: "map".into(),
            base_frame: "base_link".into(),
            gate: DrivenGate::Always,
            strict: false,
        }
    }
}

/// Reads the ground truth of `bag`: fails, naming what is missing, on a recording
/// without the simulator's ground truth.
pub fn ground_truth_from_bag(bag: &Path, options: &TruthOptions) -> Result<GroundTruth, EvalError> {
    if !(options.resolution > 0.0 && options.resolution.is_finite()) {
        return Err(EvalError::Truth(format!(
            "cell size {} m: must be positive",
            options.resolution
        )));
    }
    let reader = BagReader::open(bag)?.strict(options.strict);
    let mut state = State {
        bag: bag.to_path_buf(),
        options: options.clone(),
        tf: TfBuffer::new(60_000_000_000),
        legend: None,
        class_map: None,
        pillars: None,
        driven: None,
        gate_on: matches!(options.gate, DrivenGate::Always),
        span: None,
        labelled_points: 0,
    };
    let report = reader.try_for_each(None, None, |m| {
        state.span = Some(
            state
                .span
                .map_or((m.log_time_ns, m.log_time_ns), |(a, _)| (a, m.log_time_ns)),
        );
        let step = match m.topic.as_str() {
            TOPIC_LEGEND => m
                .decode::<StringMsg>()
                .map_err(EvalError::from)
                .and_then(|s| state.set_legend(&s.data)),
            TOPIC_GROUND_TRUTH => m
                .decode::<GridMapMsg>()
                .map_err(EvalError::from)
                .and_then(|g| state.set_class_map(&g)),
            "/tf" | "/tf_static" => m.decode::<TfMessage>().map_err(EvalError::from).map(|tf| {
                insert_tf(&mut state.tf, &tf, m.topic == "/tf_static");
                state.pose_at(m.log_time_ns, &tf);
            }),
            t if matches!(&state.options.gate, DrivenGate::Flag(f) if f == t) => m
                .decode::<Bool>()
                .map_err(EvalError::from)
                .map(|b| state.gate_on = b.data),
            t if matches!(&state.options.gate, DrivenGate::Joy { topic, .. } if topic == t) => {
                m.decode::<Joy>().map_err(EvalError::from).map(|joy| {
                    if let DrivenGate::Joy { button, .. } = &state.options.gate {
                        state.gate_on = joy.button_held(*button);
                    }
                })
            }
            _ if m.type_name == "sensor_msgs/msg/PointCloud2" => m
                .decode::<PointCloud2>()
                .map_err(EvalError::from)
                .and_then(|c| state.add_cloud(&c)),
            _ => Ok(()),
        };
        step.map(|()| ControlFlow::Continue(()))
    })?;
    let mut truth = state.finish()?;
    truth.bag_damage = report.warnings;
    Ok(truth)
}

struct State {
    bag: PathBuf,
    options: TruthOptions,
    tf: TfBuffer,
    legend: Option<Legend>,
    class_map: Option<GridMap>,
    pillars: Option<PillarMap>,
    driven: Option<DrivenTracker>,
    gate_on: bool,
    span: Option<(u64, u64)>,
    labelled_points: u64,
}

impl State {
    fn set_legend(&mut self, json: &str) -> Result<(), EvalError> {
        if self.legend.is_none() {
            self.legend = Some(Legend::from_json(json)?);
            self.prepare()?;
        }
        Ok(())
    }

    fn set_class_map(&mut self, msg: &GridMapMsg) -> Result<(), EvalError> {
        if self.class_map.is_none() {
            let map = GridMap::from_grid_map_msg(&GridMapMsgData::from(msg))
                .map_err(|e| EvalError::Truth(format!("{TOPIC_GROUND_TRUTH}: {e}")))?;
            for layer in [CLASS_LAYER, ELEVATION_LAYER] {
                if !map.has_layer(layer) {
                    return Err(EvalError::Truth(format!(
                        "{TOPIC_GROUND_TRUTH}: no `{layer}` layer"
                    )));
                }
            }
            self.class_map = Some(map);
            self.prepare()?;
        }
        Ok(())
    }

    /// Once both the legend and the class map are known.
    fn prepare(&mut self) -> Result<(), EvalError> {
        let (Some(legend), Some(map)) = (&self.legend, &self.class_map) else {
            return Ok(());
        };
        let geometry = geometry_like(map.geometry(), self.options.resolution)?;
        self.pillars = Some(PillarMap::new(geometry, legend));
        self.driven = Some(DrivenTracker::new(
            map.clone(),
            legend,
            self.options.min_driven_area,
        )?);
        Ok(())
    }

    fn pose_at(&mut self, stamp_ns: u64, tf: &TfMessage) {
        let moved = tf
            .transforms
            .iter()
            .any(|t| t.child_frame_id == self.options.base_frame);
        if let (DrivenGate::Spans(spans), Some((first, _))) = (&self.options.gate, self.span) {
            let t = stamp_ns.saturating_sub(first) as f64 * 1e-9;
            self.gate_on = spans.iter().any(|[a, b]| (*a..*b).contains(&t));
        }
        if !moved || !self.gate_on {
            return;
        }
        let Some(driven) = &mut self.driven else {
            return;
        };
        if let Ok(pose) =
            self.tf
                .lookup(&self.options.map_frame, &self.options.base_frame, stamp_ns)
        {
            driven.update(stamp_ns, &pose, &self.options.footprint);
        }
    }

    fn add_cloud(&mut self, cloud: &PointCloud2) -> Result<(), EvalError> {
        let (Some(pillars), Some(map)) = (&mut self.pillars, &self.class_map) else {
            return Ok(());
        };
        let Ok(view) = cloud.view() else {
            return Ok(());
        };
        if !view.has_field("label") {
            return Ok(());
        }
        let stamp = cloud.header.stamp.to_nanos();
        let Ok(to_map) = self
            .tf
            .lookup(&self.options.map_frame, &cloud.header.frame_id, stamp)
        else {
            return Ok(());
        };
        let fields = (
            view.field("x"),
            view.field("y"),
            view.field("z"),
            view.field("label"),
        );
        let (Ok(x), Ok(y), Ok(z), Ok(label)) = fields else {
            return Err(EvalError::Truth(format!(
                "{}: a labelled cloud without x, y, z",
                self.bag.display()
            )));
        };
        let ground = map
            .layer(ELEVATION_LAYER)
            .map_err(|e| EvalError::Truth(e.to_string()))?;
        let geometry = map.geometry();
        let clearance = self.options.clearance;
        for p in view.points() {
            let local = [view.value(p, x), view.value(p, y), view.value(p, z)];
            if !local.iter().all(|v| v.is_finite()) {
                continue;
            }
            let q = to_map.apply(local);
            let floor = geometry
                .index_of([q[0], q[1]])
                .and_then(|i| ground.get(i))
                .unwrap_or(f32::NAN) as f64;
            if floor.is_finite() && q[2] > floor + clearance {
                continue;
            }
            pillars.add([q[0], q[1]], view.value(p, label) as u16);
            self.labelled_points += 1;
        }
        Ok(())
    }

    fn finish(self) -> Result<GroundTruth, EvalError> {
        let bag = self.bag.display();
        for (needed, seen) in [
            (TOPIC_GROUND_TRUTH, self.class_map.is_some()),
            (TOPIC_LEGEND, self.legend.is_some()),
        ] {
            if !seen {
                return Err(EvalError::Truth(format!(
                    "{bag}: no `{needed}` topic: only recordings with ground truth (from `trav sim`) can be scored"
                )));
            }
        }
        let (Some(legend), Some(pillars), Some(driven)) = (self.legend, self.pillars, self.driven)
        else {
            return Err(EvalError::Truth(format!(
                "{bag}: the ground-truth map or the class legend could not be read"
            )));
        };
        if self.labelled_points == 0 {
            return Err(EvalError::Truth(format!(
                "{bag}: no PointCloud2 with a `label` field and a TF to `{}`: nothing to build pillars from",
                self.options.map_frame
            )));
        }
        Ok(GroundTruth {
            legend,
            pillars,
            timeline: driven.into_timeline(),
            span_ns: self.span.unwrap_or((0, 0)),
            bag_damage: Vec::new(),
        })
    }
}
