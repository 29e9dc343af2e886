//! The built-in scenarios: world files under `data/worlds/` of the source tree, in the
//! spirit of the paper's NEGS-UGV scenes and its two campus scenes.

use std::path::PathBuf;

use crate::world::{WorldError, WorldSpec};

/// Name and one-line description of every built-in scenario.
pub const SCENARIOS: [(&str, &str); 7] = [
    (
        "park",
        "lawn, gravel path, trees, bushes, lamp posts, pond; path then lawn",
    ),
    (
        "hill",
        "dirt track between steep hillsides (30°, 32°); stays on the track",
    ),
    (
        "hill-steep",
        "the hill world, driving up a hillside and back",
    ),
    (
        "forest",
        "trail under dense trees with shadows; fallen trunks, rocks",
    ),
    (
        "lake",
        "sandy shore along a lake, grass behind; sand then grass",
    ),
    (
        "campus-grass",
        "paved pathway between lawns and buildings, then onto grass",
    ),
    (
        "campus-crossing",
        "sidewalks both sides of a road; one sidewalk, the crosswalk, the other",
    ),
];

/// Folder of the built-in world files (`TRAV_WORLDS` overrides it).
pub fn worlds_dir() -> PathBuf {
    std::env::var_os("TRAV_WORLDS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/worlds")))
}

/// The world file of a built-in scenario, loaded.
pub fn scenario(name: &str) -> Result<WorldSpec, WorldError> {
    if !SCENARIOS.iter().any(|(n, _)| *n == name) {
        let names: Vec<&str> = SCENARIOS.iter().map(|(n, _)| *n).collect();
        return Err(WorldError::Invalid {
            path: name.to_owned(),
            message: format!("no such scenario (built in: {})", names.join(", ")),
        });
    }
    WorldSpec::load(&worlds_dir().join(format!("{name}.toml")))
}
