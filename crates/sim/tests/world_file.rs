//! World files parse, and impossible ones are refused with a message naming the field.

use trav_sim::{Area, WorldError, WorldSpec};

const PARK: &str = r#"
name = "tiny-park"
extent = { min = [0.0, 0.0], max = [40.0, 30.0] }

[[classes]]
name = "grass"
[[classes]]
name = "path"
[[classes]]
name = "tree"
obstacle = true
[[classes]]
name = "water"
obstacle = true

[[materials]]
name = "lawn"
texture = "../../data/textures/sim/grass--steppe__grass_01.jpg"
tile_size = 3.0
class = "grass"

[[materials]]
name = "gravel-path"
texture = "gravel.jpg"
class = "path"
roughness = 0.01

[[regions]]
material = "lawn"
everywhere = true

[[regions]]
material = "gravel-path"
polyline = [[2.0, 15.0], [38.0, 15.0]]
width = 2.5

[[water]]
level = -0.2
class = "water"
center = [30.0, 5.0]
radius = 4.0

[[scatter]]
kind = "tree"
density = 0.5
polygon = [[0.0, 18.0], [40.0, 18.0], [40.0, 30.0], [0.0, 30.0]]

[trajectory]
waypoints = [[2.0, 15.0], [38.0, 15.0]]
speed = 1.5
teleop = [[0.0, 10.0]]

[terrain]
base_height = 10.0
noise = [{ amplitude = 0.3, wavelength = 12.0 }]
hills = [{ center = [10.0, 25.0], radius = 8.0, height = 2.0 }]
"#;

#[test]
fn a_park_parses_with_defaults_filled_in() {
    let w = WorldSpec::from_toml(PARK, "park").unwrap();
    assert_eq!(w.seed, 1);
    assert_eq!(w.class_id("tree"), Some(2));
    assert_eq!(w.materials[0].tile_size, 3.0);
    assert_eq!(w.materials[1].tile_size, 4.0);
    assert!(matches!(w.regions[1].area, Area::Band { width, .. } if width == 2.5));
    assert!(matches!(w.water[0].area, Area::Disc { radius, .. } if radius == 4.0));
    assert_eq!(w.sun.elevation, 45.0);
    assert_eq!(w.robot.length, 0.99, "a Husky by default");
    assert_eq!(w.trajectory.as_ref().unwrap().speed, 1.5);
    // Round trip through TOML keeps everything.
    let again = WorldSpec::from_toml(&toml::to_string(&w).unwrap(), "again").unwrap();
    assert_eq!(again, w);
}

#[test]
fn texture_paths_resolve_against_the_world_files_folder() {
    // Two levels down, so that the lawn's `../../data/…` stays inside the scratch folder.
    let root = std::env::temp_dir().join(format!("trav-world-{}", std::process::id()));
    let dir = root.join("worlds/park");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("park.toml");
    std::fs::write(&path, PARK).unwrap();
    // Loading checks that each texture exists: a missing one is named with its material.
    let missing = WorldSpec::load(&path).unwrap_err().to_string();
    assert!(missing.contains("material `lawn`: texture"), "{missing}");
    let lawn = dir.join("../../data/textures/sim/grass--steppe__grass_01.jpg");
    std::fs::create_dir_all(lawn.parent().unwrap()).unwrap();
    std::fs::write(&lawn, b"").unwrap();
    std::fs::write(dir.join("gravel.jpg"), b"").unwrap();
    let w = WorldSpec::load(&path).unwrap();
    assert_eq!(w.materials[1].texture, dir.join("gravel.jpg"));
    assert_eq!(w.materials[0].texture, lawn);
    std::fs::remove_dir_all(&root).unwrap();
    assert!(matches!(
        WorldSpec::load(&dir.join("missing.toml")),
        Err(WorldError::Io { .. })
    ));
}

#[test]
fn impossible_worlds_name_what_is_wrong() {
    let cases = [
        (
            PARK.replace("max = [40.0, 30.0]", "max = [-1.0, 30.0]"),
            "extent",
        ),
        (
            PARK.replace("class = \"path\"", "class = \"road\""),
            "unknown class `road`",
        ),
        (
            PARK.replace("material = \"gravel-path\"", "material = \"tarmac\""),
            "unknown material `tarmac`",
        ),
        (
            PARK.replace("width = 2.5", "width = -1.0"),
            "positive width",
        ),
        // A misspelt shape key matches no shape: still an error, never ignored.
        (
            PARK.replace("width = 2.5", "widht = 2.5"),
            "did not match any variant",
        ),
        (PARK.replace("density = 0.5", "density = -3.0"), "density"),
        (PARK.replace("speed = 1.5", "speed = 0.0"), "speed"),
        (
            PARK.replace("[38.0, 15.0]", "[38.0, 150.0]"),
            "waypoint 1 [38.0, 150.0] lies outside the extent",
        ),
        (
            PARK.replace("name = \"tiny-park\"", "name = \"x\"\ncolour = 3"),
            "unknown field",
        ),
        (
            PARK.replace(
                "[[classes]]\nname = \"path\"",
                "[[classes]]\nname = \"grass\"",
            ),
            "listed twice",
        ),
    ];
    for (text, needle) in cases {
        let err = WorldSpec::from_toml(&text, "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(needle) && err.starts_with("bad.toml"),
            "expected `{needle}` in: {err}"
        );
    }
}
