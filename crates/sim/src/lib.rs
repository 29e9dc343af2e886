//! Procedural outdoor worlds with perfect ground truth (issue #6, in progress).
//!
//! So far: the world description file ([`WorldSpec`], TOML, validated with errors that
//! name the field), its 2-D shapes ([`Area`]: polygons, bands along polylines, discs),
//! the relief ([`Terrain`]: noise, hills of given radius or steepest slope, ramps of
//! given inclination, flats, height rasters) and the ground surface ([`Ground`]:
//! materials painted by regions, material roughness and offsets, water bodies) with its
//! ground-truth class map; obstacles ([`Obstacle`]: trees, bushes, rocks, fallen trunks,
//! lamp posts, walls, buildings) of exact ray-traceable [`Primitive`]s, placed or
//! scattered by density, in the class map ([`Scene`]); ray casting against a sampled
//! surface with block skipping ([`SurfaceRaster`]) and a spinning LiDAR with labelled
//! returns ([`scan`], OS1-64 and VLP-16 presets); a pinhole camera rendered with
//! textures, sun shading and cast shadows ([`Renderer`]); the robot and its drive
//! ([`Trajectory`]: waypoints at a speed, teleoperation spans, poses that follow the
//! ground's slope). The bag recorder builds on these.

pub mod camera;
pub mod ground;
pub mod lidar;
pub mod obstacles;
pub mod preview;
pub mod raycast;
pub mod record;
pub mod rig;
pub mod scenarios;
pub mod scene;
pub mod shapes;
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
pub use scenarios::{scenario, SCENARIOS};
pub use scene::Scene;
pub use shapes::{Area, P2};
pub use terrain::Terrain;
pub use trajectory::{RobotSpec, Trajectory, TrajectorySpec};
pub use world::{WorldError, WorldSpec};
