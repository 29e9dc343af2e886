//! Procedural outdoor worlds with perfect ground truth, recorded as rosbag2 bags.
//!
//! A world description file ([`WorldSpec`], TOML, validated with errors that name the
//! field) gives the relief ([`Terrain`]), materials painted by regions over it
//! ([`Ground`], real textures, water bodies), obstacles of exact ray-traceable
//! [`Primitive`]s ([`Scene`]), the robot, its drive ([`Trajectory`]) and its sensors
//! ([`SensorsSpec`]). Rays are cast against a sampled surface with max-height levels
//! ([`SurfaceRaster`]); a spinning LiDAR returns labelled points ([`scan`]) and a
//! pinhole camera renders textures with sun shading and cast shadows ([`Renderer`]).
//! [`record()`] drives the robot and writes the bag (`trav sim`); [`scenario()`] loads the
//! built-in worlds; [`preview()`] draws their pictures.
#![forbid(unsafe_code)]

pub mod camera;
pub mod ground;
pub mod horizon;
pub mod lidar;
pub mod obstacles;
pub mod preview;
pub mod raycast;
pub mod record;
pub mod rig;
pub mod scenarios;
pub mod scene;
pub mod shapes;
pub mod sunlight;
pub mod terrain;
pub mod trajectory;
pub mod world;

pub use camera::{CameraSpec, Renderer};
pub use ground::{Ground, Surface};
pub use lidar::{scan, LidarPoint, LidarSpec, Pose};
pub use obstacles::{Obstacle, Primitive, Ray};
pub use preview::preview;
pub use raycast::{Hit, SurfaceRaster};
pub use record::{record, RecordError, RecordOptions, RecordSummary};
pub use rig::{LidarChoice, OdometrySpec, SensorsSpec};
pub use scenarios::{scenario, worlds_dir, SCENARIOS};
pub use scene::Scene;
pub use shapes::{Area, P2};
pub use terrain::Terrain;
pub use trajectory::{RobotSpec, Trajectory, TrajectorySpec};
pub use world::{WorldError, WorldSpec};
