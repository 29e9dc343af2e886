//! `trav node` end to end over DDS on this machine's loopback: `trav play` publishes a
//! simulated bag at real time, the node runs, and an independent subscriber on Eclipse
//! Cyclone DDS (Python, `scripts/peers/occupancy_listener.py`) receives the Nav2
//! OccupancyGrid. Its content must equal what `trav run` computes from the same bag:
//! the node is set to process every scan (`sensor_queue = "all"`, as when replaying a
//! recording) and a cloud may wait up to 1 s for its image and transform
//! (`image_tolerance`; the same file configures `trav run`, whose result it does not
//! change), so equality does not depend on how fast this machine delivers; the
//! default newest-wins dropping is unit-tested in `trav-node`'s inbox and measured by
//! `scripts/node-soak.sh`.
//!
//! Ignored by plain `cargo test`: RustDDS's socket receive buffers are capped by
//! `net.core.rmem_max`, and a 10 Hz LiDAR + camera needs ≥ 4 MiB (a stock kernel's
//! 208 KB lost 106 of 121 clouds); scripts/test.sh raises it when it runs as root and
//! then runs these tests with `--ignored`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use trav_rosbag::mcap_bag::BagReader;
use trav_rosbag::msg::OccupancyGrid;

const TRAV: &str = env!("CARGO_BIN_EXE_trav");
const SENSOR_TOPICS: &str = "/tf,/tf_static,/lidar/points,/camera/image_raw,/camera/camera_info";

fn peer(script: &str) -> String {
    format!(
        "{}/../../scripts/peers/{script}",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn python() -> String {
    std::env::var("TRAV_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// A child process killed if the test ends early.
struct Running(Option<Child>);

impl Running {
    fn spawn(cmd: &mut Command) -> Self {
        Running(Some(cmd.spawn().expect("start a process")))
    }

    fn pid(&self) -> u32 {
        self.0.as_ref().map_or(0, Child::id)
    }

    /// SIGINT, then its output (fails the test after `limit`).
    fn interrupt_and_wait(mut self, limit: Duration) -> Output {
        let kill = Command::new("kill")
            .args(["-INT", &self.pid().to_string()])
            .status()
            .expect("kill -INT");
        assert!(kill.success());
        self.wait(limit)
    }

    fn wait(&mut self, limit: Duration) -> Output {
        let mut child = self.0.take().expect("a running child");
        let start = Instant::now();
        while child.try_wait().expect("poll a child").is_none() {
            if start.elapsed() > limit {
                let _ = child.kill();
                panic!("a process did not end within {limit:?}");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        child.wait_with_output().expect("collect output")
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn trav_ok(args: &[&str]) -> Output {
    let out = Command::new(TRAV).args(args).output().expect("run trav");
    assert!(
        out.status.success(),
        "trav {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A DDS domain of its own per test run, so parallel runs do not hear each other.
fn domain(offset: u32) -> String {
    (100 + (std::process::id() * 2 + offset) % 130).to_string()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("trav-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `seconds` of the simulated park drive, recorded in `dir/bag`.
fn park_drive(dir: &Path, seconds: &str) -> PathBuf {
    let bag = dir.join("bag");
    trav_ok(&[
        "sim",
        "--scenario",
        "park",
        "--duration",
        seconds,
        "--out",
        bag.to_str().unwrap(),
    ]);
    bag
}

fn write_config(dir: &Path, name: &str, node: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(
        &path,
        format!(
            "[topics]\nclouds = [\"/lidar/points\"]\n[fusion]\ncameras = [{{ name = \"/camera/image_raw\" }}]\nimage_tolerance = 1.0\n[node]\ninput_reliability = \"reliable\"\nsensor_queue = \"all\"\nautosave_period = 0.0\n{node}"
        ),
    )
    .unwrap();
    path
}

fn last_occupancy(maps: &Path) -> OccupancyGrid {
    last_grid(maps, "/traversability/occupancy")
}

fn last_grid(maps: &Path, topic: &str) -> OccupancyGrid {
    let reader = BagReader::open(maps).unwrap();
    let mut last = None;
    reader
        .for_each(Some(&[topic]), None, |m| {
            last = Some(m.decode::<OccupancyGrid>()?);
            Ok(())
        })
        .unwrap();
    last.expect("trav run wrote an OccupancyGrid")
}

fn node_cmd(config: &Path, domain: &str, experience: &Path) -> Command {
    let mut cmd = Command::new(TRAV);
    cmd.args([
        "node",
        "--config",
        config.to_str().unwrap(),
        "--domain",
        domain,
    ])
    .args(["--experience", experience.to_str().unwrap(), "--json"])
    .stdout(Stdio::piped())
    .stderr(Stdio::piped());
    cmd
}

fn play(bag: &Path, domain: &str) {
    trav_ok(&[
        "play",
        bag.to_str().unwrap(),
        "--domain",
        domain,
        "--topics",
        SENSOR_TOPICS,
        "--wait",
        "15",
    ]);
}

/// Stops a Cyclone DDS listener (`occupancy_listener.py`) and reads the newest grid it
/// wrote to `file`; `node_log` goes with a failure.
fn newest_heard(listener: &mut Running, file: &Path, node_log: &str) -> serde_json::Value {
    let mut stop = file.as_os_str().to_owned();
    stop.push(".stop");
    std::fs::write(stop, "").unwrap();
    let heard = listener.wait(Duration::from_secs(30));
    assert!(
        heard.status.success(),
        "the Cyclone DDS listener of {} failed: {}",
        file.display(),
        String::from_utf8_lossy(&heard.stderr)
    );
    let got = std::fs::read(file).unwrap_or_else(|e| {
        panic!(
            "the listener got no grid ({e}); it said:\n{}\nthe node:\n{node_log}",
            String::from_utf8_lossy(&heard.stderr)
        )
    });
    serde_json::from_slice(&got).unwrap()
}

/// A grid's cells as the listener wrote them.
fn heard_cells(grid: &serde_json::Value) -> Vec<i64> {
    grid["data"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_i64().unwrap())
        .collect()
}

fn cells(grid: &OccupancyGrid) -> Vec<i64> {
    grid.data.iter().map(|&v| i64::from(v)).collect()
}

fn summary(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "trav node failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "node summary: {e}: {}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

fn topic<'a>(summary: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    summary["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["topic"] == name)
        .unwrap_or_else(|| panic!("no {name} in {summary}"))
}

#[test]
#[ignore = "needs net.core.rmem_max ≥ 4 MiB: scripts/test.sh runs it"]
fn node_over_dds_publishes_what_trav_run_computes() {
    let dir = scratch("node-e2e");
    let bag = park_drive(&dir, "12");
    let config = write_config(&dir, "live.toml", "");
    let run = trav_ok(&[
        "run",
        bag.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--out",
        dir.join("run").to_str().unwrap(),
        "--json",
    ]);
    let run: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let expected = last_occupancy(&dir.join("run/maps"));

    let expected_cost = last_grid(&dir.join("run/maps"), "/traversability/cost");

    let d = domain(0);
    let grid_file = dir.join("occupancy.json");
    let cost_file = dir.join("cost.json");
    let listen = |topic: &str, file: &Path| {
        Running::spawn(
            Command::new(python())
                .args([
                    &peer("occupancy_listener.py"),
                    &d,
                    topic,
                    file.to_str().unwrap(),
                    "180",
                ])
                .stderr(Stdio::piped()),
        )
    };
    let mut listener = listen("/traversability/occupancy", &grid_file);
    let mut cost_listener = listen("/traversability/cost", &cost_file);
    let experience = dir.join("experience.birch");
    let node = Running::spawn(&mut node_cmd(&config, &d, &experience));
    play(&bag, &d);
    std::thread::sleep(Duration::from_secs(1));
    let out = node.interrupt_and_wait(Duration::from_secs(60));
    let s = summary(&out);

    // Everything arrived and was processed: no drop, no broken message.
    for t in s["topics"].as_array().unwrap() {
        assert_eq!(t["dropped"], 0, "{t}");
        assert_eq!(t["errors"], 0, "{t}");
    }
    // The node's last 40 lines of warnings go with a failure: they say why a cloud was
    // not fused.
    let stderr = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = stderr.lines().collect();
    let warnings = lines[lines.len().saturating_sub(40)..].join("\n");
    assert_eq!(
        topic(&s, "/lidar/points")["received"],
        run["clouds"],
        "{s}\n{warnings}"
    );
    assert_eq!(s["clouds_fused"], run["clouds"], "{s}\n{warnings}");
    assert_eq!(s["subclusters"], run["subclusters"], "{s}");
    assert!(s["latency"]["count"].as_u64().unwrap() >= 1, "{s}");
    assert_eq!(s["publish_failures"], 0, "{s}");
    assert!(s["saves"].as_u64().unwrap() >= 1, "{s}");
    let saved = trav_birch::Birch::load(&experience).unwrap();
    assert_eq!(saved.len() as u64, s["subclusters"].as_u64().unwrap());

    // The independent subscriber's newest map is trav run's last one, cell for cell.
    let got = newest_heard(&mut listener, &grid_file, &warnings);
    assert_eq!(got["width"], expected.info.width);
    assert_eq!(got["height"], expected.info.height);
    assert_eq!(got["stamp"][0], expected.header.stamp.sec);
    assert_eq!(got["stamp"][1], expected.header.stamp.nanosec);
    assert_eq!(got["frame_id"], expected.header.frame_id.as_str());
    let origin = &expected.info.origin.position;
    assert_eq!(got["origin"][0].as_f64().unwrap(), origin.x);
    assert_eq!(got["origin"][1].as_f64().unwrap(), origin.y);
    let (data, want) = (heard_cells(&got), cells(&expected));
    let differ = data.iter().zip(&want).filter(|(a, b)| a != b).count();
    assert_eq!(data.len(), want.len());
    assert_eq!(differ, 0, "{differ} cells differ from trav run's map");
    // …and a map worth comparing, holding trav's decision only: free, lethal, unknown.
    assert!(want.contains(&0) && want.contains(&100));
    assert!(want.iter().all(|v| [0, 100, -1].contains(v)));

    // The graded cost grid arrives as trav run wrote it too.
    let got = newest_heard(&mut cost_listener, &cost_file, &warnings);
    assert_eq!(
        heard_cells(&got),
        cells(&expected_cost),
        "the cost grid differs from trav run's"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[ignore = "needs net.core.rmem_max ≥ 4 MiB: scripts/test.sh runs it"]
fn one_robots_drive_teaches_the_fleet_and_control_topics_work() {
    let dir = scratch("node-fleet");
    let bag = park_drive(&dir, "8");
    // Robot a learns from the drive; robot b hears the same sensors but never learns
    // itself (a learning span that never comes): all it knows comes from a.
    let fleet = "fleet_topic = \"/fleet/experience\"\nfleet_period = 1.0\n";
    let a = write_config(
        &dir,
        "a.toml",
        &format!("{fleet}robot_id = \"a\"\ncontrol_prefix = \"/a\"\n"),
    );
    let b_config = format!(
        "{fleet}robot_id = \"b\"\ncontrol_prefix = \"/b\"\noccupancy_topic = \"/b/occupancy\"\ngrid_map_topic = \"/b/grid_map\"\n"
    );
    let b = write_config(&dir, "b.toml", &b_config);
    let b_text = std::fs::read_to_string(&b).unwrap().replace(
        "[topics]\n",
        "[topics]\nlearning = \"spans\"\nspans = [[1000.0, 1001.0]]\n",
    );
    std::fs::write(&b, b_text).unwrap();

    let d = domain(1);
    let node_a = Running::spawn(&mut node_cmd(&a, &d, &dir.join("a.birch")));
    let node_b = Running::spawn(&mut node_cmd(&b, &d, &dir.join("b.birch")));
    play(&bag, &d);
    std::thread::sleep(Duration::from_secs(3)); // a's last fleet message
                                                // b saves on request, to a file of the requester's choosing.
    let requested = dir.join("b-requested.birch");
    let publish = Command::new(python())
        .args([
            &peer("ros_publish.py"),
            &d,
            "/b/save",
            "string",
            requested.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        publish.status.success(),
        "{}",
        String::from_utf8_lossy(&publish.stderr)
    );
    let sa = summary(&node_a.interrupt_and_wait(Duration::from_secs(60)));
    let sb = summary(&node_b.interrupt_and_wait(Duration::from_secs(60)));
    assert!(sa["samples"].as_u64().unwrap() > 0, "{sa}");
    assert!(sa["fleet_sent"].as_u64().unwrap() >= 1, "{sa}");
    assert_eq!(sb["fleet_missed"], 0, "{sb}");
    assert_eq!(sb["fleet_merged"], sa["fleet_sent"], "{sa}\n{sb}");
    // CF additivity: b holds every sample a learned, and learned none itself.
    assert_eq!(sb["samples"], sa["samples"], "{sa}\n{sb}");
    let from_request = trav_birch::Birch::load(&requested).expect("b saved on request");
    assert!(from_request.samples_seen() > 0);
    let on_shutdown = trav_birch::Birch::load(dir.join("b.birch")).unwrap();
    assert_eq!(on_shutdown.samples_seen(), sb["samples"].as_u64().unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A replay slowed to a crawl still ends within a second of SIGTERM (it used to sleep
/// until the next message was due).
#[test]
#[ignore = "needs net.core.rmem_max ≥ 4 MiB: scripts/test.sh runs it"]
fn play_ends_within_a_second_of_sigterm() {
    let dir = scratch("play-term");
    let bag = park_drive(&dir, "1");
    let domain = domain(1);
    let mut play = Running::spawn(
        Command::new(TRAV)
            .args(["play", bag.to_str().unwrap(), "--domain", &domain])
            .args(["--rate", "1e-9", "--wait", "0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
    );
    std::thread::sleep(Duration::from_secs(2));
    let term = Command::new("kill")
        .args(["-TERM", &play.pid().to_string()])
        .status()
        .expect("kill -TERM");
    assert!(term.success());
    let asked = Instant::now();
    play.wait(Duration::from_secs(5));
    assert!(
        asked.elapsed() < Duration::from_secs(1),
        "ended {:?} after SIGTERM",
        asked.elapsed()
    );
    std::fs::remove_dir_all(&dir).ok();
}
