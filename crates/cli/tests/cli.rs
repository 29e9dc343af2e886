use std::process::Command;

mod bad_input;
#[path = "nav2/rules.rs"]
mod nav2_rules;
mod node_e2e;

use nav2_rules::{MapYaml, StaticLayer, INSCRIBED, LETHAL_OBSTACLE, NO_INFORMATION};

fn trav(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_trav"))
        .args(args)
        .output()
        .expect("run trav")
}

/// `seconds` of a built-in scenario recorded into the bag folder `bag` (the test fails
/// unless the recording succeeds).
fn record(scenario: &str, seconds: &str, bag: &std::path::Path) {
    trav_ok(&[
        "sim",
        "--scenario",
        scenario,
        "--duration",
        seconds,
        "--out",
        bag.to_str().unwrap(),
    ]);
}

/// Runs trav and fails the test, with its stderr, unless it succeeds.
fn trav_ok(args: &[&str]) -> std::process::Output {
    let out = trav(args);
    assert!(
        out.status.success(),
        "trav {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn help_lists_every_subcommand() {
    let out = trav(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for cmd in [
        "demo",
        "sim",
        "run",
        "eval",
        "train-encoder",
        "bench",
        "config",
        "node",
        "play",
    ] {
        assert!(text.contains(cmd), "--help misses {cmd}:\n{text}");
        let sub = trav(&[cmd, "--help"]);
        assert!(sub.status.success(), "{cmd} --help failed");
    }
}

#[test]
fn printed_defaults_pass_the_checker() {
    let out = trav(&["config", "--print-defaults"]);
    assert!(out.status.success());
    let dir = std::env::temp_dir().join(format!("trav-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("defaults.toml");
    std::fs::write(&path, &out.stdout).unwrap();
    trav_ok(&["config", "--check", path.to_str().unwrap()]);

    std::fs::write(&path, "[map]\nresolution = 0.0\n").unwrap();
    let bad = trav(&["config", "--check", path.to_str().unwrap()]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("defaults.toml") && err.contains("resolution"),
        "{err}"
    );

    let missing = trav(&["config", "--check", dir.join("nope.toml").to_str().unwrap()]);
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nope.toml"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn eval_and_demo_refuse_bad_input_naming_it() {
    let out = trav(&["eval", "no-such-bag", "--maps", "no-such-maps"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no-such-maps"), "{err}");
    let out = trav(&["demo", "--scenario", "moon", "--out", "/nonexistent-demo"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("moon") && err.contains("park"), "{err}");
    // A world of the user's that names a missing texture or an impossible value is
    // refused with the file and the field named, before anything is simulated.
    let dir = std::env::temp_dir().join(format!("trav-cli-worlds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let worlds = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/worlds");
    let park = std::fs::read_to_string(worlds.join("park.toml")).unwrap();
    let park = park.replace(
        "../textures",
        &worlds.join("../textures").display().to_string(),
    );
    for (name, from, to, needle) in [
        (
            "texture.toml",
            "grass--temp_grass_mod_04.jpg",
            "no-such.jpg",
            "material `lawn`: texture",
        ),
        (
            "tile.toml",
            "tile_size = 3.0",
            "tile_size = -3.0",
            "material `lawn`",
        ),
        (
            "speed.toml",
            "speed = 1.0",
            "speed = 0.0",
            "trajectory: speed",
        ),
    ] {
        let file = dir.join(name);
        std::fs::write(&file, park.replace(from, to)).unwrap();
        let out = trav(&[
            "demo",
            "--world",
            file.to_str().unwrap(),
            "--out",
            dir.join("out").to_str().unwrap(),
        ]);
        assert!(!out.status.success(), "{name}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(name) && err.contains(needle), "{name}: {err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn train_encoder_trains_checkpoints_resumes_and_plots() {
    let dir = std::env::temp_dir().join(format!("trav-cli-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("images/striped")).unwrap();
    let img = image_bytes();
    std::fs::write(dir.join("images/striped/a.png"), img).unwrap();
    let out = dir.join("m.safetensors");
    let out_s = out.to_str().unwrap();
    let data = dir.to_str().unwrap();
    let small = [
        "--batch",
        "8",
        "--channels",
        "4,8,8",
        "--latent",
        "4",
        "--checkpoint-every",
        "2",
    ];
    let mut args = vec![
        "train-encoder",
        data,
        "--out",
        out_s,
        "--steps",
        "3",
        "--json",
    ];
    args.extend(small);
    let run = trav(&args);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(v["steps"], 3);
    for f in [
        "m.safetensors",
        "m.ckpt.safetensors",
        "m.loss.csv",
        "m.loss.png",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let ckpt = dir.join("m.ckpt.safetensors");
    let resumed = trav_ok(&[
        "train-encoder",
        data,
        "--out",
        out_s,
        "--steps",
        "5",
        "--json",
        "--resume",
        ckpt.to_str().unwrap(),
    ]);
    let v: serde_json::Value = serde_json::from_slice(&resumed.stdout).unwrap();
    assert_eq!(v["steps"], 5);
    assert_eq!(
        v["config"]["arch"]["latent"], 4,
        "the checkpoint's architecture wins"
    );

    let missing = trav(&["train-encoder", "/nonexistent/textures"]);
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/textures"));
    // A batch no machine here can hold is refused with its estimate, before training.
    let huge = trav(&[
        "train-encoder",
        data,
        "--out",
        out_s,
        "--batch",
        "100000000",
    ]);
    assert_eq!(huge.status.code(), Some(1));
    let err = String::from_utf8_lossy(&huge.stderr);
    assert!(
        err.contains("100000000 patches") && err.contains("MiB") && err.contains("--batch"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A small striped PNG.
fn image_bytes() -> Vec<u8> {
    let img = image::RgbImage::from_fn(32, 32, |x, y| {
        let v = if (x / 4 + y / 4) % 2 == 0 { 200 } else { 40 };
        image::Rgb([v, 255 - v, 90])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

#[test]
fn bench_times_the_encoders() {
    let out = trav_ok(&["bench", "--json", "--only", "encoder", "--repeats", "1"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["name"].as_str().unwrap())
        .collect();
    assert!(
        names[0].starts_with("encoder.vae_32_64_128_z32"),
        "{names:?}"
    );
    assert!(names[1].starts_with("encoder.vae_int8_"), "{names:?}");
    assert!(names[2].starts_with("encoder.handcrafted"), "{names:?}");
}

#[test]
fn bench_prints_json_figures() {
    let out = trav_ok(&[
        "bench",
        "--json",
        "--only",
        "gridmap",
        "--cells",
        "64",
        "--repeats",
        "1",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let items = v.as_array().unwrap();
    assert_eq!(items.len(), 3);
    for item in items {
        assert!(item["per_s"].as_f64().unwrap() > 0.0);
        assert!(item["name"].as_str().unwrap().starts_with("gridmap."));
    }
    assert!(!trav(&["bench", "--cells", "4"]).status.success());
    let out = trav_ok(&["bench", "--json", "--only", "mapping", "--repeats", "1"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "mapping.fuse_os1_64_cloud_500x500",
            "mapping.fuse_os1_64_cloud_one_camera_500x500"
        ]
    );
}

#[test]
fn bag_info_counts_topics() {
    use trav_rosbag::mcap_bag::BagWriter;
    use trav_rosbag::msg::Bool;
    let dir = std::env::temp_dir().join(format!("trav-cli-bag-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut w = BagWriter::create(&dir).unwrap();
    for i in 0..3u64 {
        w.write("/teleop", 1_000 + i, &Bool { data: i % 2 == 0 })
            .unwrap();
    }
    w.write("/other", 5_000, &Bool { data: true }).unwrap();
    w.finish().unwrap();
    let out = trav_ok(&["bag", "info", "--json", dir.to_str().unwrap()]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["messages"], 4);
    assert_eq!(v["start_ns"], 1000);
    assert_eq!(v["end_ns"], 5000);
    let topics = v["topics"].as_array().unwrap();
    assert_eq!(topics.len(), 2);
    assert_eq!(topics[1]["name"], "/teleop");
    assert_eq!(topics[1]["count"], 3);
    assert_eq!(topics[1]["type"], "std_msgs/msg/Bool");
    let missing = trav(&["bag", "info", dir.join("nope").to_str().unwrap()]);
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nope"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sim_records_a_scenario_that_independent_readers_decode() {
    let dir = std::env::temp_dir().join(format!("trav-cli-sim-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let bag = dir.join("crossing");
    let out = trav_ok(&[
        "sim",
        "--scenario",
        "campus-crossing",
        "--duration",
        "0.2",
        "--out",
        bag.to_str().unwrap(),
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["scans"], 3);
    assert_eq!(summary["images"], 3);

    // rosbags and Foxglove's mcap-ros2 decode every message, the same ones.
    let python = std::env::var("TRAV_PYTHON").unwrap_or_else(|_| "python3".into());
    let peer = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scripts/peers/ros_bag_peer.py"
    );
    let read = Command::new(python)
        .args([peer, "read", bag.to_str().unwrap()])
        .output()
        .expect("run the Python peer");
    assert!(
        read.status.success(),
        "{}",
        String::from_utf8_lossy(&read.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();
    for reader in ["rosbags", "mcap_ros2"] {
        let msgs = v[reader].as_array().unwrap();
        let count = |topic: &str| msgs.iter().filter(|m| m["topic"] == topic).count();
        assert_eq!(count("/lidar/points"), 3, "{reader}");
        assert_eq!(count("/camera/image_raw"), 3, "{reader}");
        assert_eq!(count("/tf"), 11, "{reader}");
        assert_eq!(count("/sim/ground_truth"), 1, "{reader}");
        let legend = msgs
            .iter()
            .find(|m| m["topic"] == "/sim/class_legend")
            .unwrap();
        assert!(
            legend["value"]["data"]
                .as_str()
                .unwrap()
                .contains("crosswalk"),
            "{reader}"
        );
        let cloud = msgs.iter().find(|m| m["topic"] == "/lidar/points").unwrap();
        let fields: Vec<&str> = cloud["value"]["fields"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["name"].as_str().unwrap())
            .collect();
        assert_eq!(
            fields,
            [
                "x",
                "y",
                "z",
                "intensity",
                "ring",
                "label",
                "instance",
                "time"
            ],
            "{reader}"
        );
    }

    let list = trav(&["sim", "--list"]);
    let text = String::from_utf8_lossy(&list.stdout);
    for name in [
        "park",
        "hill",
        "hill-steep",
        "forest",
        "lake",
        "campus-grass",
        "campus-crossing",
    ] {
        assert!(
            text.lines().any(|l| l.starts_with(name)),
            "{name} not listed"
        );
    }
    let unknown = trav(&["sim", "--scenario", "moon", "--out", "x"]);
    assert!(!unknown.status.success());
    let err = String::from_utf8_lossy(&unknown.stderr);
    assert!(err.contains("moon") && err.contains("park"), "{err}");
    let again = trav(&["sim", "--scenario", "park", "--out", bag.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&again.stderr).contains("already exists"));

    let png = dir.join("park.png");
    trav_ok(&[
        "sim",
        "--scenario",
        "park",
        "--preview",
        png.to_str().unwrap(),
    ]);
    let picture = image::open(&png).unwrap();
    assert_eq!(picture.height(), 360);
    std::fs::remove_dir_all(&dir).ok();
}

/// Copies an MCAP bag into rosbag2's sqlite3 layout (`topics`, `messages`), as
/// `ros2 bag convert` would.
fn mcap_to_db3(mcap: &std::path::Path, out: &std::path::Path) {
    use trav_rosbag::mcap_bag::BagReader;
    std::fs::create_dir_all(out).unwrap();
    let db = rusqlite::Connection::open(out.join("bag_0.db3")).unwrap();
    db.execute_batch(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
           serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
           timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         BEGIN;",
    )
    .unwrap();
    let mut ids: Vec<String> = Vec::new();
    BagReader::open(mcap)
        .unwrap()
        .for_each(None, None, |m| {
            let id = match ids.iter().position(|t| *t == m.topic) {
                Some(i) => i,
                None => {
                    ids.push(m.topic.clone());
                    db.execute(
                        "INSERT INTO topics VALUES (?1, ?2, ?3, 'cdr', '')",
                        rusqlite::params![ids.len() as i64, m.topic, m.type_name],
                    )
                    .unwrap();
                    ids.len() - 1
                }
            };
            db.execute(
                "INSERT INTO messages (topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
                rusqlite::params![id as i64 + 1, m.log_time_ns as i64, m.data],
            )
            .unwrap();
            Ok(())
        })
        .unwrap();
    db.execute_batch("COMMIT;").unwrap();
}

#[test]
fn run_turns_a_recording_into_maps_and_experience() {
    let dir = std::env::temp_dir().join(format!("trav-cli-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let bag = dir.join("bag");
    record("campus-grass", "8", &bag);
    let out = dir.join("out");
    let run = trav_ok(&[
        "run",
        bag.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    // (A VLP-16 sees the ground from 3 m ahead on: the first metres are not learned.)
    assert_eq!(summary["clouds"], 81);
    assert!(
        summary["windows_learned"].as_u64().unwrap() > 5,
        "{summary}"
    );
    assert!(summary["subclusters"].as_u64().unwrap() > 0);
    assert!(summary["known_cells"].as_u64().unwrap() > 1000, "{summary}");
    for f in [
        "traversability.png",
        "colour.png",
        "map.pgm",
        "map.yaml",
        "experience.birch",
        "summary.json",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // The Nav2 map: a P5 PGM of the map's size and a YAML that says how to read it.
    let pgm = std::fs::read(out.join("map.pgm")).unwrap();
    assert!(pgm.starts_with(b"P5\n400 400\n255\n"), "{:?}", &pgm[..16]);
    assert_eq!(pgm.len(), "P5\n400 400\n255\n".len() + 400 * 400);
    assert!(pgm.iter().skip(15).all(|&v| v == 0 || v == 205 || v == 254));
    let yaml = std::fs::read_to_string(out.join("map.yaml")).unwrap();
    assert!(
        yaml.contains("image: map.pgm")
            && yaml.contains("resolution: 0.1")
            && yaml.contains("mode: trinary")
    );
    // The output bag: an OccupancyGrid per layer update, GridMaps at most once a second
    // and always the final map.
    let info = trav(&["bag", "info", "--json", out.join("maps").to_str().unwrap()]);
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    let topics = v["topics"].as_array().unwrap();
    let count = |name: &str| {
        topics
            .iter()
            .find(|t| t["name"] == name)
            .map(|t| t["count"].as_u64().unwrap())
    };
    // 81 clouds: updates after clouds 10, 20, …, 80 (a second apart) and a last one for
    // cloud 81, 0.1 s after the eighth: written too, as the final map.
    assert_eq!(count("/traversability/occupancy"), Some(9), "{v}");
    assert_eq!(count("/traversability/cost"), Some(9), "{v}");
    assert_eq!(count("/traversability/grid_map"), Some(9), "{v}");
    nav2_reads_the_decision(&out);

    // The same recording in rosbag2's sqlite3 storage (the default before Iron) gives
    // the same maps and the same summary.
    let db3 = dir.join("bag-db3");
    mcap_to_db3(&bag, &db3);
    let out_db3 = dir.join("out-db3");
    let run_db3 = trav_ok(&[
        "run",
        db3.to_str().unwrap(),
        "--out",
        out_db3.to_str().unwrap(),
        "--json",
    ]);
    let summary_db3: serde_json::Value = serde_json::from_slice(&run_db3.stdout).unwrap();
    for key in [
        "clouds",
        "windows_learned",
        "subclusters",
        "traversable_cells",
        "known_cells",
    ] {
        assert_eq!(
            summary_db3[key], summary[key],
            "{key}: {summary_db3} vs {summary}"
        );
    }
    for f in ["map.pgm", "traversability.png"] {
        assert_eq!(
            std::fs::read(out_db3.join(f)).unwrap(),
            std::fs::read(out.join(f)).unwrap(),
            "{f} from the sqlite3 bag"
        );
    }

    // Learning continues from a saved experience.
    let more = dir.join("more");
    let again = trav_ok(&[
        "run",
        bag.to_str().unwrap(),
        "--out",
        more.to_str().unwrap(),
        "--json",
        "--experience-in",
        out.join("experience.birch").to_str().unwrap(),
    ]);
    let s2: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert!(s2["subclusters"].as_u64() >= summary["subclusters"].as_u64());

    // Bad input: a corrupt experience file, a bag without clouds, a bad config.
    let corrupt = dir.join("corrupt.birch");
    std::fs::write(&corrupt, b"not an experience").unwrap();
    let e = trav(&[
        "run",
        bag.to_str().unwrap(),
        "--out",
        dir.join("x").to_str().unwrap(),
        "--experience-in",
        corrupt.to_str().unwrap(),
    ]);
    assert!(!e.status.success());
    assert!(
        String::from_utf8_lossy(&e.stderr).contains("corrupt.birch"),
        "{}",
        String::from_utf8_lossy(&e.stderr)
    );
    let e = trav(&[
        "run",
        out.join("maps").to_str().unwrap(),
        "--out",
        dir.join("y").to_str().unwrap(),
    ]);
    assert!(!e.status.success());
    assert!(
        String::from_utf8_lossy(&e.stderr).contains("no PointCloud2"),
        "{}",
        String::from_utf8_lossy(&e.stderr)
    );
    // A bag cut short before its first cloud: the error names the damage first.
    let cut = dir.join("cut-bag");
    std::fs::create_dir_all(&cut).unwrap();
    for entry in std::fs::read_dir(&bag).unwrap() {
        let path = entry.unwrap().path();
        let to = cut.join(path.file_name().unwrap());
        std::fs::copy(&path, &to).unwrap();
        if path.extension().is_some_and(|e| e == "mcap") {
            let bytes = std::fs::read(&to).unwrap();
            std::fs::write(&to, &bytes[..2000]).unwrap();
        }
    }
    let e = trav(&[
        "run",
        cut.to_str().unwrap(),
        "--out",
        dir.join("cut-out").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(!e.status.success(), "{err}");
    let (damage, missing) = (err.find("damaged"), err.find("PointCloud2"));
    assert!(
        damage.is_some() && missing.is_some() && damage < missing,
        "{err}"
    );
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, "[traversability]\nstep = 20\n").unwrap();
    let e = trav(&[
        "run",
        bag.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert!(!e.status.success());
    assert!(
        String::from_utf8_lossy(&e.stderr).contains("step"),
        "{}",
        String::from_utf8_lossy(&e.stderr)
    );
    // Maps of another drive are refused, not scored as if every answer were wrong.
    let other = dir.join("other-bag");
    record("park", "3", &other);
    let e = trav(&[
        "eval",
        other.to_str().unwrap(),
        "--maps",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(
        !e.status.success() && err.contains("do not belong"),
        "{err}"
    );
    // Maps cut short before their first map: the damage is named, not a missing map.
    let cut = dir.join("cut-maps");
    std::fs::create_dir_all(&cut).unwrap();
    for entry in std::fs::read_dir(out.join("maps")).unwrap() {
        let path = entry.unwrap().path();
        let mut bytes = std::fs::read(&path).unwrap();
        if path.extension().is_some_and(|x| x == "mcap") {
            bytes.truncate(300);
        }
        std::fs::write(cut.join(path.file_name().unwrap()), bytes).unwrap();
    }
    let e = trav(&[
        "eval",
        bag.to_str().unwrap(),
        "--maps",
        cut.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(
        !e.status.success() && err.contains("damaged before its first readable"),
        "{err}"
    );
    // A camera the bag does not have would colour nothing: refused, naming it; the
    // failed run leaves the earlier output in its folder as it was.
    std::fs::write(&cfg, "[fusion]\ncameras = [{ name = \"/front/image\" }]\n").unwrap();
    let before = std::fs::read(out.join("summary.json")).unwrap();
    let maps_before = std::fs::read_dir(out.join("maps")).unwrap().count();
    let e = trav(&[
        "run",
        bag.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(
        !e.status.success() && err.contains("`/front/image`"),
        "{err}"
    );
    assert_eq!(std::fs::read(out.join("summary.json")).unwrap(), before);
    assert_eq!(
        std::fs::read_dir(out.join("maps")).unwrap().count(),
        maps_before
    );
    let staged = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .contains(".partial-")
        })
        .count();
    assert_eq!(staged, 0, "no staging folder is left behind");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn demo_scores_every_method_and_eval_of_trav_run_agrees() {
    let dir = std::env::temp_dir().join(format!("trav-cli-demo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let demo = trav_ok(&[
        "demo",
        "--scenario",
        "campus-grass",
        "--duration",
        "6",
        "--seeds",
        "2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        md.contains("## campus-grass") && md.contains("| pathway |"),
        "{md}"
    );
    assert!(String::from_utf8_lossy(&demo.stdout).contains("## campus-grass"));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap();
    // Two seeds: both runs kept, and per checkpoint and method their mean and range.
    let runs = report[0]["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert_ne!(runs[0]["seed"], runs[1]["seed"]);
    let summary = report[0]["summary"].as_array().unwrap();
    assert!(!summary.is_empty(), "{}", report[0]["summary"]);
    for cp in summary {
        for m in cp["methods"].as_array().unwrap() {
            let f = &m["f05_observed"];
            assert!(
                f["min"].as_f64() <= f["mean"].as_f64() && f["mean"].as_f64() <= f["max"].as_f64(),
                "{m}"
            );
            assert_eq!(f["n"], 2, "{m}");
        }
    }
    let results = runs[0]["results"].as_array().unwrap();
    // The honest scores beside the judged ones and the trivial predictor, per
    // checkpoint, with the names report.json promises.
    for r in results {
        for cp in r["checkpoints"].as_array().unwrap() {
            for key in [
                "f05_observed",
                "f05_judged",
                "coverage",
                "negatives_share",
                "f05_trivial",
            ] {
                assert!(cp.get(key).is_some(), "{key} missing in {cp}");
            }
            assert!(cp["coverage"].as_f64().unwrap() <= 1.0);
        }
        for a in r["adaptation"].as_array().unwrap() {
            assert!(a.get("time_to_adapt_s").is_some(), "{a}");
        }
    }
    let methods: Vec<&str> = results
        .iter()
        .map(|r| r["method"].as_str().unwrap())
        .collect();
    assert_eq!(
        methods,
        [
            "geometric",
            "hand-crafted",
            "VAE",
            "invariant VAE",
            "invariant VAE + veto"
        ]
    );
    for r in results {
        let cells = r["last"]["scores"]["cells"].as_u64().unwrap();
        assert!(cells > 1000, "{r}");
    }
    for f in ["maps.png", "f05.png", "bag.key.json"] {
        assert!(dir.join("campus-grass").join(f).exists(), "{f} missing");
    }

    // `trav run` + `trav eval` on the same bag and map geometry score the same final
    // map as the demo's run of the default method (the invariant VAE).
    let bag = dir.join("campus-grass").join("bag");
    let config = dir.join("fixed.toml");
    std::fs::write(
        &config,
        "[map]\nfollow_robot = false\ncenter = [35.0, 25.0]\nlength = [70.0, 50.0]\n",
    )
    .unwrap();
    let out = dir.join("run");
    trav_ok(&[
        "run",
        bag.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let eval = trav_ok(&[
        "eval",
        bag.to_str().unwrap(),
        "--maps",
        out.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--json",
    ]);
    let scored: serde_json::Value = serde_json::from_slice(&eval.stdout).unwrap();
    let experience = &scored["results"][0];
    assert_eq!(experience["method"], "experience");
    assert_eq!(
        experience["last"]["scores"]["confusion"], results[3]["last"]["scores"]["confusion"],
        "eval of trav run's last map vs the demo's invariant VAE"
    );
    // Where the errors lie: the same places in both, adding up to the confusion.
    let (demo_places, eval_places) = (&runs[0]["error_places"][3], &scored["error_places"][0]);
    assert_eq!(demo_places[0], "invariant VAE");
    assert_eq!(eval_places["method"], "experience");
    let confusion = &results[3]["last"]["scores"]["confusion"];
    let field = |c: &serde_json::Value, k: &str| c[k].as_u64().unwrap();
    let mut sums = [0u64; 4];
    for place in ["near_edge", "near_boundary", "elsewhere"] {
        assert_eq!(demo_places[1][place], eval_places[place], "{place}");
        for (sum, k) in sums.iter_mut().zip([
            "positives",
            "false_negatives",
            "negatives",
            "false_positives",
        ]) {
            *sum += field(&eval_places[place], k);
        }
    }
    assert_eq!(
        sums,
        [
            field(confusion, "tp") + field(confusion, "fn"),
            field(confusion, "fn"),
            field(confusion, "tn") + field(confusion, "fp"),
            field(confusion, "fp")
        ]
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The last map of `trav run`'s output bag, its decision and cost grids, and its
/// map_server files, read the way Nav2 reads them in every configuration the docs
/// give: non-traversable cells lethal, traversable ones below lethal, unknown unknown.
fn nav2_reads_the_decision(out: &std::path::Path) {
    use trav_gridmap::convert::GridMapMsgData;
    use trav_rosbag::mcap_bag::{BagReader, ReadOrder};
    use trav_rosbag::msg::{GridMapMsg, OccupancyGrid};
    let reader = BagReader::open(out.join("maps"))
        .unwrap()
        .order(ReadOrder::File);
    let (mut layer, mut decision, mut cost) = (None, None, None);
    reader
        .try_for_each::<trav_rosbag::BagError>(None, None, |m| {
            match m.topic.as_str() {
                "/traversability/grid_map" => {
                    let msg = m.decode::<GridMapMsg>()?;
                    let map = trav_gridmap::GridMap::from_grid_map_msg(&GridMapMsgData::from(&msg))
                        .unwrap();
                    layer = Some(map.layer("traversability").unwrap().data().to_vec());
                }
                "/traversability/occupancy" => decision = Some(m.decode::<OccupancyGrid>()?.data),
                "/traversability/cost" => cost = Some(m.decode::<OccupancyGrid>()?.data),
                _ => {}
            }
            Ok(std::ops::ControlFlow::Continue(()))
        })
        .unwrap();
    let (layer, decision, cost) = (layer.unwrap(), decision.unwrap(), cost.unwrap());
    let tau = 0.5;
    assert!(layer.iter().any(|t| *t >= tau) && layer.iter().any(|t| *t < tau));
    // The static layers of the README snippets, and the non-trinary reading of the
    // decision grid.
    let snippet = StaticLayer {
        track_unknown_space: true,
        ..StaticLayer::default()
    };
    let graded = StaticLayer {
        trinary_costmap: false,
        ..snippet
    };
    for (name, grid, nav2) in [
        ("decision, defaults", &decision, snippet),
        ("decision, trinary_costmap false", &decision, graded),
        ("cost, trinary_costmap false", &cost, graded),
    ] {
        for (i, (&t, &v)) in layer.iter().zip(grid.iter()).enumerate() {
            let c = nav2.cost(v);
            let ok = if t.is_nan() {
                c == NO_INFORMATION
            } else if t < tau {
                c == LETHAL_OBSTACLE
            } else {
                c < INSCRIBED
            };
            assert!(
                ok,
                "{name}: cell {i}, traversability {t}, value {v}, cost {c}"
            );
        }
    }
    // map_server loads the saved map as the same decision (PGM rows top = max y).
    let yaml = MapYaml::parse(&std::fs::read_to_string(out.join("map.yaml")).unwrap());
    let pgm = std::fs::read(out.join("map.pgm")).unwrap();
    let pixels = &pgm[pgm.len() - layer.len()..];
    let (nx, ny) = (400usize, 400usize);
    for iy in 0..ny {
        for ix in 0..nx {
            let loaded = yaml.load(pixels[(ny - 1 - iy) * nx + ix]);
            assert_eq!(
                loaded,
                decision[iy * nx + ix],
                "map_server cell ({ix}, {iy})"
            );
        }
    }
}

/// The costmap snippets of the READMEs set what the Nav2 test reads with: the
/// decision topic, `track_unknown_space: true` (Nav2's default reads unknown as free),
/// and the cost topic only with `trinary_costmap: false`.
#[test]
fn readme_costmap_snippets_read_the_decision() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    for readme in ["README.md", "crates/node/README.md"] {
        let text = std::fs::read_to_string(root.join(readme)).unwrap();
        let blocks: Vec<&str> = text
            .split("```yaml")
            .skip(1)
            .filter_map(|b| b.split("```").next())
            .filter(|b| b.contains("StaticLayer"))
            .collect();
        assert!(!blocks.is_empty(), "{readme}: no costmap snippet");
        for b in blocks {
            assert!(b.contains("track_unknown_space: true"), "{readme}: {b}");
            assert!(b.contains("InflationLayer"), "{readme}: {b}");
            for layer in b.split("plugin: \"nav2_costmap_2d::StaticLayer\"").skip(1) {
                let layer = layer.split("plugin:").next().unwrap();
                if layer.contains("/traversability/cost") {
                    assert!(
                        layer.contains("trinary_costmap: false"),
                        "{readme}: {layer}"
                    );
                } else {
                    assert!(
                        layer.contains("/traversability/occupancy"),
                        "{readme}: {layer}"
                    );
                    assert!(
                        !layer.contains("trinary_costmap: false"),
                        "{readme}: {layer}"
                    );
                }
                assert!(
                    layer.contains("map_subscribe_transient_local: true"),
                    "{readme}: {layer}"
                );
            }
        }
    }
}

/// A world too big for this machine's memory is refused with its estimate, before the
/// simulator allocates anything (`trav sim` and `trav demo --world` alike).
#[test]
fn a_world_too_big_to_simulate_is_refused_with_its_estimate() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let park = std::fs::read_to_string(root.join("data/worlds/park.toml")).unwrap();
    let textures = root.join("data/textures");
    let big = park
        .replace(
            "extent = { min = [0.0, 0.0], max = [80.0, 70.0] }",
            "extent = { min = [0.0, 0.0], max = [2000.0, 2000.0] }",
        )
        .replace("\"../textures", &format!("\"{}", textures.display()));
    assert_ne!(big, park);
    let dir = std::env::temp_dir().join(format!("trav-cli-bigworld-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let world = dir.join("big.toml");
    std::fs::write(&world, big).unwrap();
    for args in [
        // 2 km at 1 cm: ≈ 1 TB, whatever the machine.
        vec![
            "sim",
            "--world",
            world.to_str().unwrap(),
            "--surface-resolution",
            "0.01",
            "--out",
            dir.join("bag").to_str().unwrap(),
        ],
        // 2 km at the default 5 cm: ≈ 44 GB, over half of the 24 GB machines here.
        vec![
            "demo",
            "--world",
            world.to_str().unwrap(),
            "--seeds",
            "1",
            "--out",
            dir.join("demo").to_str().unwrap(),
        ],
    ] {
        let out = trav(&args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("2000 × 2000 m") && err.contains("MiB"),
            "{args:?}: {err}"
        );
    }
    assert!(!dir.join("bag").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// SIGTERM (as systemd or a launch file sends it) ends `trav run` within a second,
/// keeping the maps and the experience learned so far beside the untouched output.
#[test]
fn an_interrupted_run_ends_at_once_and_keeps_what_it_learned() {
    let dir = std::env::temp_dir().join(format!("trav-cli-sigterm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let bag = dir.join("bag");
    record("park", "20", &bag);
    let out = dir.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_trav"))
        .args(["run", bag.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before the signal: make the recording longer"
    );
    let sent = std::time::Instant::now();
    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = child.wait().unwrap();
    let took = sent.elapsed();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert!(took.as_secs_f64() < 1.0, "ended {took:?} after SIGTERM");
    assert!(!status.success() && err.contains("interrupted"), "{err}");
    let kept = dir.join("out.stopped");
    assert!(kept.join("experience.birch").is_file(), "{err}");
    assert!(!out.exists(), "the output is left as it was (absent)");
    std::fs::remove_dir_all(&dir).ok();
}
