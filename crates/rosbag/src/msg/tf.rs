use super::geometry::TRANSFORM_STAMPED;
use super::{RosMessage, TransformStamped, TypeDef};
use crate::cdr::{CdrReader, CdrWriter};
use crate::error::CdrError;

pub static TF_MESSAGE: TypeDef = TypeDef {
    name: "tf2_msgs/TFMessage",
    fields: "geometry_msgs/TransformStamped[] transforms\n",
    deps: &[&TRANSFORM_STAMPED],
};

/// `tf2_msgs/TFMessage`, the type of `/tf` and `/tf_static`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl RosMessage for TfMessage {
    const DEF: &'static TypeDef = &TF_MESSAGE;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            transforms: r.seq(64, TransformStamped::read)?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        w.seq_len(self.transforms.len());
        for t in &self.transforms {
            t.write(w);
        }
    }
}
