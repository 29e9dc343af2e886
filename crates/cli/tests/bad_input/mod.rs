//! The bad-input matrix: what a field engineer's real files throw at trav — bags
//! damaged at many offsets, malformed messages, poisoned experience files, nonsense
//! configurations and worlds. Every case must end in a clear error or in a warning
//! that summary.json counts; none may exit 0 with a wrong result and nothing said.
//! Each test gathers every case that breaks the rule and fails listing them all.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;

use trav_rosbag::mcap_bag::{BagMessage, BagReader};
use trav_rosbag::msg::{CameraInfo, Image, Odometry, PointCloud2, TfMessage};
use trav_rosbag::RosMessage;

use super::trav;

/// A test's working folder, removed when the test passes (kept when it fails, to look at).
struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

fn scratch(tag: &str) -> Scratch {
    let dir = std::env::temp_dir().join(format!("trav-bad-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    Scratch(dir)
}

fn text(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A short simulated recording (every topic `trav run` reads), recorded once per test.
fn recording(dir: &Path, seconds: &str) -> PathBuf {
    let bag = dir.join("bag");
    super::record("campus-grass", seconds, &bag);
    bag
}

/// The figures of a run that say what it produced.
#[derive(Debug, PartialEq)]
struct Produced {
    clouds: u64,
    points_fused: u64,
    windows_learned: u64,
    known_cells: u64,
    traversable_cells: u64,
}

/// `trav run` of `bag` (with `extra` arguments): the run's summary, or its error text.
fn run(bag: &Path, out: &Path, extra: &[&str]) -> Result<serde_json::Value, String> {
    let _ = std::fs::remove_dir_all(out);
    let mut args = vec![
        "run",
        bag.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    args.extend_from_slice(extra);
    let o = trav(&args);
    if !o.status.success() {
        return Err(text(&o));
    }
    Ok(serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("summary: {e}")))
}

fn produced(s: &serde_json::Value) -> Produced {
    let n = |k: &str| s[k].as_u64().unwrap_or(u64::MAX);
    Produced {
        clouds: n("clouds"),
        points_fused: n("points_fused"),
        windows_learned: n("windows_learned"),
        known_cells: n("known_cells"),
        traversable_cells: n("traversable_cells"),
    }
}

/// The rule for a run on damaged input: an error that says what is wrong (one of
/// `names`), or a warning counted in the summary, or output equal to the clean run's.
fn judge(
    case: &str,
    result: Result<serde_json::Value, String>,
    clean: &Produced,
    names: &[&str],
    broken: &mut Vec<String>,
) {
    match result {
        Err(e) => {
            if !names.iter().any(|n| e.contains(n)) || e.contains("panicked") {
                broken.push(format!("{case}: unclear error: {e}"));
            }
        }
        Ok(s) => {
            let warned = s["warnings"].as_u64().unwrap_or(0) > 0;
            if !warned && produced(&s) != *clean {
                broken.push(format!(
                    "{case}: exit 0, no warning, and output differs: {:?} vs {clean:?}",
                    produced(&s)
                ));
            }
        }
    }
}

fn report(kind: &str, cases: usize, least: usize, broken: &[String]) {
    assert!(cases >= least, "{kind}: only {cases} cases");
    assert!(
        broken.is_empty(),
        "{kind}: {} of {cases} cases break the rule:\n{}",
        broken.len(),
        broken.join("\n")
    );
}

/// Copies the bag's .mcap file with `edit` applied: it returns a message's new bytes,
/// or `None` to keep it. Written with the mcap crate directly, so that trav's own
/// writer is not what makes the bytes.
fn tampered(bag: &Path, to: &Path, edit: &dyn Fn(&BagMessage, usize) -> Option<Vec<u8>>) {
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(std::fs::File::create(to).unwrap()))
        .unwrap();
    let mut channels: BTreeMap<String, u16> = BTreeMap::new();
    let mut nth: BTreeMap<String, usize> = BTreeMap::new();
    BagReader::open(bag)
        .unwrap()
        .for_each(None, None, |m| {
            let id = match channels.get(&m.topic) {
                Some(&id) => id,
                None => {
                    let schema = writer.add_schema(&m.type_name, "ros2msg", b"").unwrap();
                    let id = writer
                        .add_channel(schema, &m.topic, "cdr", &BTreeMap::new())
                        .unwrap();
                    channels.insert(m.topic.clone(), id);
                    id
                }
            };
            let k = nth.entry(m.topic.clone()).or_default();
            let data = edit(&m, *k).unwrap_or_else(|| m.data.clone());
            *k += 1;
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: 0,
                log_time: m.log_time_ns,
                publish_time: m.log_time_ns,
            };
            writer.write_to_known_channel(&header, &data).unwrap();
            Ok(())
        })
        .unwrap();
    writer.finish().unwrap();
}

fn mcap_of(bag: &Path) -> PathBuf {
    std::fs::read_dir(bag)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap()
}

#[test]
fn damaged_bags_are_read_past_and_said() {
    let dir = scratch("bags");
    let bag = recording(&dir, "5");
    let out = dir.join("out");
    let clean = produced(&run(&bag, &out, &[]).expect("the clean run"));
    let bytes = std::fs::read(mcap_of(&bag)).unwrap();
    let mut broken = Vec::new();
    let mut cases = 0;
    let names = ["damaged", "cut off", ".mcap"];
    // One flipped byte at 36 offsets through the file.
    for k in 0..36 {
        let at = 8 + (bytes.len() - 16) * k / 36 + k * 97 % 1000;
        let file = dir.join("flipped.mcap");
        let mut damaged = bytes.clone();
        damaged[at] ^= 0xA5;
        std::fs::write(&file, &damaged).unwrap();
        let result = run(&file, &out, &[]);
        judge(
            &format!("byte {at} flipped"),
            result,
            &clean,
            &names,
            &mut broken,
        );
        cases += 1;
    }
    // Cut short at 10 points (a copy interrupted, a disk that filled up).
    for share in [0.02, 0.1, 0.25, 0.4, 0.5, 0.6, 0.75, 0.9, 0.97, 0.999] {
        let file = dir.join("cut.mcap");
        std::fs::write(&file, &bytes[..(bytes.len() as f64 * share) as usize]).unwrap();
        let result = run(&file, &out, &[]);
        judge(
            &format!("cut at {share}"),
            result,
            &clean,
            &names,
            &mut broken,
        );
        cases += 1;
    }
    // A strict run refuses a damaged file, naming the damage.
    let file = dir.join("strict.mcap");
    let mut damaged = bytes.clone();
    damaged[bytes.len() / 2] ^= 0xA5;
    std::fs::write(&file, &damaged).unwrap();
    match run(&file, &out, &["--strict"]) {
        Err(e) if e.contains("damaged") && e.contains("strict") => {}
        other => broken.push(format!("--strict on a damaged bag: {other:?}")),
    }
    cases += 1;
    // A bag folder with a stray file metadata.yaml does not list, and one listing a
    // file that is not there.
    let stray = dir.join("stray");
    std::fs::create_dir_all(&stray).unwrap();
    for e in std::fs::read_dir(&bag).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, stray.join(p.file_name().unwrap())).unwrap();
    }
    std::fs::write(stray.join("old_0.mcap"), &bytes[..bytes.len() / 3]).unwrap();
    judge(
        "a stray .mcap",
        run(&stray, &out, &[]),
        &clean,
        &["old_0.mcap"],
        &mut broken,
    );
    match run(&stray, &out, &[]) {
        Ok(s) if s["bag_damage"].to_string().contains("old_0.mcap") => {}
        other => broken.push(format!("the stray file is not named: {other:?}")),
    }
    let yaml = std::fs::read_to_string(stray.join("metadata.yaml")).unwrap();
    let name = mcap_of(&bag)
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    std::fs::remove_file(stray.join(&name)).unwrap();
    assert!(yaml.contains(&name));
    match run(&stray, &out, &[]) {
        Err(e) if e.contains(&name) => {}
        other => broken.push(format!("a listed file missing: {other:?}")),
    }
    cases += 3;
    report("damaged bags", cases, 50, &broken);
}

/// Each way a message can be malformed, applied to some messages of its topic.
type Edit = Box<dyn Fn(&BagMessage, usize) -> Option<Vec<u8>>>;

/// Message `k` of the topics `wanted` selects, for `k % every == at`, decoded as `M`,
/// edited by `f` and encoded again.
fn edit<M: RosMessage + 'static>(
    wanted: fn(&BagMessage) -> bool,
    (every, at): (usize, usize),
    f: impl Fn(&mut M) + 'static,
) -> Edit {
    Box::new(move |m, k| {
        (wanted(m) && k % every == at).then(|| {
            let mut msg = M::decode(&m.data).unwrap();
            f(&mut msg);
            msg.encode()
        })
    })
}

fn tf_edit(f: fn(&mut trav_rosbag::msg::TransformStamped)) -> Edit {
    edit::<TfMessage>(
        |m| m.topic == "/tf",
        (3, 1),
        move |tf| tf.transforms.iter_mut().for_each(f),
    )
}

fn cloud_edit(f: fn(&mut PointCloud2)) -> Edit {
    edit(|m| m.type_name.ends_with("PointCloud2"), (4, 2), f)
}

fn field_mut<'a>(c: &'a mut PointCloud2, name: &str) -> &'a mut trav_rosbag::msg::PointField {
    c.fields.iter_mut().find(|f| f.name == name).unwrap()
}

fn malformed_messages() -> Vec<(&'static str, Edit)> {
    let odom = |f: fn(&mut Odometry)| edit(|m| m.topic == "/odom", (3, 1), f);
    let info = |f: fn(&mut CameraInfo)| edit(|m| m.topic.ends_with("camera_info"), (3, 1), f);
    let image = |f: fn(&mut Image)| edit(|m| m.topic.ends_with("image_raw"), (3, 1), f);
    let garbage = |topic: &'static str| -> Edit {
        Box::new(move |m, k| {
            (m.topic == topic && k % 3 == 1).then(|| vec![0, 1, 0, 0, 0xFF, 0xFF, 0xFF, 0x7F, 1])
        })
    };
    vec![
        (
            "tf: NaN quaternion",
            tf_edit(|t| t.transform.rotation.x = f64::NAN),
        ),
        (
            "tf: zero quaternion",
            tf_edit(|t| {
                let r = &mut t.transform.rotation;
                (r.x, r.y, r.z, r.w) = (0.0, 0.0, 0.0, 0.0);
            }),
        ),
        (
            "tf: quaternion of norm 1e-9",
            tf_edit(|t| {
                let r = &mut t.transform.rotation;
                (r.x, r.y, r.z, r.w) = (0.0, 0.0, 0.0, 1e-9);
            }),
        ),
        (
            "tf: infinite translation",
            tf_edit(|t| t.transform.translation.x = f64::INFINITY),
        ),
        (
            "tf: 1e12 m translation",
            tf_edit(|t| t.transform.translation.y = 1e12),
        ),
        (
            "tf: NaN translation",
            tf_edit(|t| t.transform.translation.z = f64::NAN),
        ),
        (
            "odom: NaN position",
            odom(|o| o.pose.pose.position.x = f64::NAN),
        ),
        (
            "odom: infinite orientation",
            odom(|o| o.pose.pose.orientation.w = f64::INFINITY),
        ),
        (
            "cloud: y as FLOAT64 over z",
            cloud_edit(|c| field_mut(c, "y").datatype = 8),
        ),
        (
            "cloud: field past point_step",
            cloud_edit(|c| {
                let step = c.point_step;
                field_mut(c, "z").offset = step;
            }),
        ),
        (
            "cloud: data shorter than its points",
            cloud_edit(|c| {
                let half = c.data.len() / 2;
                c.data.truncate(half);
            }),
        ),
        ("cloud: point_step 0", cloud_edit(|c| c.point_step = 0)),
        (
            "cloud: no x field",
            cloud_edit(|c| c.fields.retain(|f| f.name != "x")),
        ),
        (
            "cloud: unknown datatype",
            cloud_edit(|c| field_mut(c, "x").datatype = 42),
        ),
        ("cloud: garbage bytes", garbage("/lidar/points")),
        ("tf: garbage bytes", garbage("/tf")),
        ("odom: garbage bytes", garbage("/odom")),
        ("camera_info: garbage bytes", garbage("/camera/camera_info")),
        ("image: garbage bytes", garbage("/camera/image_raw")),
        ("camera_info: fx 0", info(|c| c.k[0] = 0.0)),
        ("camera_info: NaN K", info(|c| c.k[2] = f64::NAN)),
        (
            "image: data shorter than step × height",
            image(|i| {
                let half = i.data.len() / 2;
                i.data.truncate(half);
            }),
        ),
        (
            "image: unknown encoding",
            image(|i| i.encoding = "yuv9000".into()),
        ),
        ("image: width 0", image(|i| i.width = 0)),
    ]
}

#[test]
fn malformed_messages_are_counted_never_fused() {
    let dir = scratch("messages");
    let bag = recording(&dir, "3");
    let out = dir.join("out");
    let clean = produced(&run(&bag, &out, &[]).expect("the clean run"));
    let mut broken = Vec::new();
    let cases = malformed_messages();
    for (case, edit) in &cases {
        let file = dir.join("tampered.mcap");
        tampered(&bag, &file, edit.as_ref());
        match run(&file, &out, &[]) {
            // A message that cannot be used is a counted skip, not a failed run …
            Ok(s) => {
                let warned = s["warnings"].as_u64().unwrap_or(0) > 0;
                let odom = case.starts_with("odom");
                // … except odometry, which a run reads only where no /tf gives the pose.
                let unread = odom && produced(&s) == clean;
                if !(warned || unread) {
                    broken.push(format!("{case}: exit 0 and nothing said: {s}"));
                }
            }
            Err(e) => broken.push(format!("{case}: the run failed: {e}")),
        }
    }
    report("malformed messages", cases.len(), 20, &broken);
}

#[test]
fn poisoned_experience_is_refused() {
    let dir = scratch("models");
    let bag = recording(&dir, "8");
    let out = dir.join("out");
    let clean = run(&bag, &out, &[]).expect("the clean run");
    assert!(clean["subclusters"].as_u64() > Some(0), "{clean}");
    let good = std::fs::read(out.join("experience.birch")).unwrap();
    let model = dir.join("model.birch");
    let mut broken = Vec::new();
    let mut cases = 0;
    let check = |case: String, bytes: &[u8], broken: &mut Vec<String>| {
        std::fs::write(&model, bytes).unwrap();
        match run(
            &bag,
            &dir.join("o2"),
            &["--experience-in", model.to_str().unwrap()],
        ) {
            Err(e) if e.contains("model.birch") => {}
            other => broken.push(format!("{case}: {other:?}")),
        }
    };
    // A flipped byte anywhere: the checksum refuses it.
    for k in 0..10 {
        let at = 24 + (good.len() - 25) * k / 10;
        let mut b = good.clone();
        b[at] ^= 0x10;
        check(format!("byte {at} flipped"), &b, &mut broken);
        cases += 1;
    }
    // A value made NaN or infinite, with the checksum made right: the contents refuse it.
    let plausible: Vec<usize> = (24..good.len() - 8)
        .filter(|&i| {
            let v = f64::from_le_bytes(good[i..i + 8].try_into().unwrap());
            v.is_finite() && v.abs() > 1e-3 && v.abs() < 1e4 && v.fract() != 0.0
        })
        .collect();
    assert!(plausible.len() > 20, "{} values", plausible.len());
    for k in 0..12 {
        let at = plausible[plausible.len() * k / 12];
        let mut b = good.clone();
        let to = if k % 2 == 0 { f64::NAN } else { f64::INFINITY };
        b[at..at + 8].copy_from_slice(&to.to_le_bytes());
        let crc = crc32fast::hash(&b[24..]);
        b[20..24].copy_from_slice(&crc.to_le_bytes());
        check(format!("value at {at} set to {to}"), &b, &mut broken);
        cases += 1;
    }
    check("truncated".into(), &good[..good.len() / 2], &mut broken);
    check("empty".into(), &[], &mut broken);
    cases += 2;
    report("poisoned experience", cases, 20, &broken);
}

/// Each configuration must be refused by `trav config --check`, naming its key.
const NONSENSE_CONFIGS: &[(&str, &str)] = &[
    ("[map]\nresolution = 0.0", "resolution"),
    ("[map]\nresolution = -0.1", "resolution"),
    ("[map]\nresolution = nan", "resolution"),
    ("[map]\nlength = [1000.0, 1000.0]", "length"),
    ("[map]\nlength = [0.0, 20.0]", "length"),
    ("[map]\ncenter = [1e300, 0.0]", "center"),
    ("[traversability]\nstep = 0", "step"),
    ("[traversability]\nstep = 20", "step"),
    ("[traversability]\ntau = 2.0", "tau"),
    ("[traversability]\nepsilon = -1.0", "epsilon"),
    ("[traversability]\nkernel_sigma = 0.0", "kernel_sigma"),
    ("[traversability]\nfill_reach = 1000", "fill_reach"),
    ("[traversability]\nmin_observed = 1.5", "min_observed"),
    ("[traversability]\nmax_unknown = 1.0", "max_unknown"),
    ("[traversability]\nwindow = 8", "window"),
    ("[traversability]\nno_such_key = 1", "no_such_key"),
    ("[fusion]\nmin_range = 10.0\nmax_range = 5.0", "range"),
    (
        "[footprint]\npolygon = [[-1.0, -1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, 1.0]]",
        "footprint",
    ),
    (
        "[footprint]\npolygon = [[0.0, 0.0], [1.0, 0.0]]",
        "footprint",
    ),
    ("[map]\nresolution = \"fine\"", "resolution"),
    ("[nosuchtable]\nx = 1", "nosuchtable"),
];

#[test]
fn nonsense_configurations_are_refused_naming_the_key() {
    let dir = scratch("configs");
    let file = dir.join("c.toml");
    let mut broken = Vec::new();
    for (toml, key) in NONSENSE_CONFIGS {
        std::fs::write(&file, toml).unwrap();
        let o = trav(&["config", "--check", file.to_str().unwrap()]);
        let e = text(&o);
        if o.status.success() || !e.contains(key) {
            broken.push(format!("{toml:?}: {}", e.trim()));
        }
    }
    // What a configuration will meet: a camera topic or a weights file that is not there.
    let bag = recording(&dir, "3");
    for (toml, name) in [
        (
            "[fusion]\ncameras = [{ name = \"/front/image\" }]",
            "/front/image",
        ),
        (
            "[topics]\nclouds = [\"/velodyne_points\"]",
            "/velodyne_points",
        ),
        (
            "[experience]\nweights = \"/nonexistent/vae.safetensors\"",
            "vae.safetensors",
        ),
    ] {
        std::fs::write(&file, toml).unwrap();
        match run(
            &bag,
            &dir.join("out"),
            &["--config", file.to_str().unwrap()],
        ) {
            Err(e) if e.contains(name) => {}
            other => broken.push(format!("{toml:?}: {other:?}")),
        }
    }
    report(
        "nonsense configurations",
        NONSENSE_CONFIGS.len() + 3,
        20,
        &broken,
    );
}

/// Each world must be refused by `trav sim`, naming the field at fault.
fn nonsense_worlds(textures: &Path) -> Vec<(String, String, &'static str)> {
    let meadow = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/worlds/tuning/meadow.toml"),
    )
    .unwrap()
    .replace("../../textures/", &format!("{}/", textures.display()));
    let with = |from: &str, to: &str| -> String {
        assert!(meadow.contains(from), "{from}");
        meadow.replacen(from, to, 1)
    };
    vec![
        (
            "missing texture".into(),
            with("grass--new_alpine_grass_b.jpg", "no_such.jpg"),
            "no_such.jpg",
        ),
        (
            "waypoint outside".into(),
            with("[36.0, 5.0]]", "[36.0, 500.0]]"),
            "waypoint",
        ),
        (
            "empty extent".into(),
            with("max = [60.0, 40.0]", "max = [0.0, 40.0]"),
            "extent",
        ),
        (
            "huge extent".into(),
            with("max = [60.0, 40.0]", "max = [3000.0, 3000.0]"),
            "extent",
        ),
        (
            "speed 0".into(),
            with("speed = 1.0", "speed = 0.0"),
            "speed",
        ),
        (
            "unknown class".into(),
            with("class = \"road\"", "class = \"lava\""),
            "lava",
        ),
        (
            "unknown material".into(),
            with("material = \"mud\"", "material = \"tar\""),
            "tar",
        ),
        (
            "tile_size 0".into(),
            with("tile_size = 2.5", "tile_size = 0.0"),
            "tile_size",
        ),
        (
            "unknown lidar".into(),
            with("lidar = \"os1_64\"", "lidar = \"hdl_9000\""),
            "hdl_9000",
        ),
        (
            "camera hfov 200°".into(),
            with("hfov = 70.0", "hfov = 200.0"),
            "hfov",
        ),
        (
            "negative density".into(),
            with("density = 0.3", "density = -1.0"),
            "density",
        ),
        (
            "wavelength 0".into(),
            with("wavelength = 25.0", "wavelength = 0.0"),
            "wavelength",
        ),
        (
            "unknown key".into(),
            with("speed = 1.0", "speed = 1.0\nwarp = 9"),
            "warp",
        ),
    ]
}

#[test]
fn nonsense_worlds_are_refused_naming_the_field() {
    let dir = scratch("worlds");
    let textures = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/textures")
        .canonicalize()
        .unwrap();
    let file = dir.join("world.toml");
    let mut broken = Vec::new();
    let worlds = nonsense_worlds(&textures);
    for (case, toml, name) in &worlds {
        std::fs::write(&file, toml).unwrap();
        let out = dir.join("bag");
        let _ = std::fs::remove_dir_all(&out);
        let o = trav(&[
            "sim",
            "--world",
            file.to_str().unwrap(),
            "--duration",
            "0.5",
            "--out",
            out.to_str().unwrap(),
        ]);
        let e = text(&o);
        if o.status.success() || !e.contains(name) {
            broken.push(format!("{case}: {}", e.trim()));
        }
    }
    report("nonsense worlds", worlds.len(), 10, &broken);
}
