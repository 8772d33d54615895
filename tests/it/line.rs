//! `unbolt run --scenario line`: the perceiving cell with smoke-trained vision and force models
//! — what its logs hold is checked in image and signal space, and the same seed and models
//! give the same bytes.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use base64::Engine as _;
use unbolt_datasets::{Distribution, GenKinds, GenSpec, RgbImage};
use unbolt_predicates::{
    DataConfig, Device as BurnDevice, ExperimentConfig, Force, ForceConfig, TrainOptions, Vision,
    VisionConfig, load, train_and_publish,
};
use unbolt_runtime::Perception;
use unbolt_runtime::episode::{EpisodeMessages, EpisodeRecord, encode_episode, read_episode};

use crate::common::{ok, path, unbolt};

/// A model store with a smoke-trained, published and promoted `vision` and `force` model,
/// trained once per test binary.
pub fn perception_models() -> &'static Path {
    static STORE: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, models) = STORE.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let data = tmp.path().join("data");
        let spec = GenSpec {
            distribution: Distribution::Lab,
            kinds: GenKinds::Both,
            samples: 48,
            seed: 11,
            image_px: 64,
            force_steps: 90,
            ..GenSpec::default()
        };
        unbolt_sim::write_dataset(&data, &spec, &|_| {}).unwrap();
        let models = tmp.path().join("models");
        let data_cfg = DataConfig {
            dataset: data.clone(),
            ..DataConfig::default()
        };
        let mut vision = VisionConfig::parse(
            "[model]\nwidth = 0.35\nhidden = 32\n[train]\nepochs = 2\nbatch_size = 8\n",
            Path::new("line-vision.toml"),
        )
        .unwrap();
        vision.data = data_cfg.clone();
        vision.export.models = models.clone();
        let mut force = ForceConfig::parse(
            "[model]\npool = 3\nlstm_hidden = 16\nhidden = 16\n[train]\nepochs = 2\n\
             batch_size = 8\n",
            Path::new("line-force.toml"),
        )
        .unwrap();
        force.data = data_cfg;
        force.export.models = models.clone();
        let device = BurnDevice::flex();
        let options = TrainOptions::default();
        train_and_publish::<Vision>(&vision, &tmp.path().join("rv"), &device, &options).unwrap();
        train_and_publish::<Force>(&force, &tmp.path().join("rf"), &device, &options).unwrap();
        (tmp, models)
    });
    models
}

fn run_line(out: &Path, seed: &str) -> String {
    run_line_episodes(out, seed, "3")
}

fn run_line_episodes(out: &Path, seed: &str, episodes: &str) -> String {
    ok(&unbolt(&[
        "run",
        "--scenario",
        "line",
        "--models",
        path(perception_models()),
        "--episodes",
        episodes,
        "--seed",
        seed,
        "--out",
        path(out),
    ]))
}

fn records(out: &Path, n: usize) -> Vec<EpisodeRecord> {
    (0..n)
        .map(|i| read_episode(&out.join(format!("episode-{i:04}.mcap"))).unwrap())
        .collect()
}

#[test]
fn line_episodes_log_frames_traces_and_readings_that_agree_with_what_was_simulated() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("line");
    let stdout = run_line(&out, "4");
    assert!(stdout.contains("3 episodes: goal reached in"), "{stdout}");
    assert!(stdout.contains("perception:"), "{stdout}");
    let b64 = base64::engine::general_purpose::STANDARD;
    let models = perception_models();
    let vision_dir = models.join("vision").join("v1");
    let force_dir = models.join("force").join("v1");
    let perception = Perception::load(&vision_dir, &force_dir).unwrap();
    let vision_card = perception.vision.card().clone();
    let (_, burn) = load::<Vision>(&vision_dir, &BurnDevice::flex()).unwrap();
    let mut frames = 0;
    let mut explorations = 0;
    for record in records(&out, 3) {
        let truth: Vec<_> = record.topic("/sim/truth").collect();
        // Every frame decodes to the card's image size; the reading logged beside it is what
        // the network gives on the decoded frame, and burn's decoding of the same frame agrees.
        for v in record.topic("/perception/vision") {
            let seq = v.data["color_sequence"].as_u64().unwrap() as u32;
            let color = record
                .topic("/camera/color")
                .find(|m| m.sequence == seq)
                .expect("the frame the reading names");
            let png = b64.decode(color.data["data"].as_str().unwrap()).unwrap();
            let rgb = RgbImage::from_png(&png).unwrap();
            assert_eq!((rgb.width, rgb.height), (64, 64));
            let depth = v.data["depth_sequence"].as_u64().map(|d| {
                let m = record
                    .topic("/camera/depth")
                    .find(|m| m.sequence == d as u32)
                    .unwrap();
                let png = b64.decode(m.data["data"].as_str().unwrap()).unwrap();
                unbolt_datasets::DepthImage::from_png(&png, unbolt_datasets::DEPTH_UNIT_M).unwrap()
            });
            let again = perception
                .see(&rgb.pixels, depth.as_ref().map(|d| d.pixels.as_slice()))
                .unwrap();
            assert_eq!(
                serde_json::to_value(again.pose).unwrap(),
                v.data["pose"],
                "the logged reading is the network's on the logged frame"
            );
            let theirs = burn
                .predict_rgbd(&rgb.pixels, depth.as_ref().map(|d| d.pixels.as_slice()))
                .unwrap();
            assert!((theirs.pose.x_m - again.pose.x).abs() < 1e-5);
            assert!((theirs.p_pattern - again.phi["pattern"]).abs() < 1e-5);
            // The frame's truth is on record, and a head was rendered where it says: the
            // frame is not uniform.
            assert!(truth.iter().any(|t| t.data["of"] == "/camera/color"
                && t.data["sequence"].as_u64() == Some(u64::from(seq))));
            let (lo, hi) = rgb
                .pixels
                .iter()
                .fold((255u8, 0u8), |(lo, hi), &p| (lo.min(p), hi.max(p)));
            assert!(hi - lo > 40, "a flat frame ({lo}..{hi})");
            frames += 1;
        }
        // What the filter fuses is the reading inverted through the card's measurement model
        // (reading − offset) / gain, plus the tool's own offset: a vision reading used by the
        // filter is followed by its fusion step with that measurement.
        let m = vision_card
            .body
            .predicates
            .pose_measurement
            .as_ref()
            .unwrap();
        let pick = |name: &str| m.components.iter().position(|c| c == name).unwrap();
        let comps = ["x", "y", "tilt_x", "tilt_y"].map(pick);
        let readings: Vec<_> = record
            .topic("/perception/vision")
            .filter(|v| v.data["used"] == true)
            .collect();
        let fusions: Vec<_> = record
            .topic("/perception/fusion")
            .filter(|f| f.data["sensor"] == "vision")
            .collect();
        assert_eq!(readings.len(), fusions.len());
        for (v, f) in readings.iter().zip(&fusions) {
            let pose = &v.data["pose"];
            for (k, (name, &c)) in ["x", "y", "tilt_x", "tilt_y"]
                .iter()
                .zip(&comps)
                .enumerate()
            {
                let reading = pose[name].as_f64().unwrap();
                let tool = v.data["tool_offset"][k].as_f64().unwrap();
                let gain = m.gain[c].max(unbolt_cards::PoseMeasurement::MIN_GAIN);
                let expected = (reading - m.offset[c]) / gain + tool;
                let measured = f.data["measured"][k].as_f64().unwrap();
                assert!(
                    (measured - expected).abs() < 1e-9,
                    "{name}: {measured} vs {expected}"
                );
            }
        }
        // Each exploration's trace is on /force/wrench, as long as the reading says, and the
        // wrench is not constant: the sleeve touched something.
        for f in record.topic("/perception/force") {
            let first = f.data["first_wrench_sequence"].as_u64().unwrap() as u32;
            let n = f.data["samples"].as_u64().unwrap() as u32;
            let trace: Vec<f64> = record
                .topic("/force/wrench")
                .filter(|m| m.sequence >= first && m.sequence < first + n)
                .map(|m| m.data["wrench"]["force"]["z"].as_f64().unwrap())
                .collect();
            assert_eq!(trace.len() as u32, n);
            let spread = trace.iter().cloned().fold(f64::MIN, f64::max)
                - trace.iter().cloned().fold(f64::MAX, f64::min);
            assert!(spread > 0.5, "axial force spread {spread} N");
            explorations += 1;
        }
        // An insertion captures the head exactly when the offset is within the sleeve's
        // tolerance; a missed one is followed by a replan.
        for ins in record.topic("/cell/insertion") {
            let lateral = ins.data["lateral_m"].as_f64().unwrap();
            let tilt = ins.data["tilt_rad"].as_f64().unwrap();
            let within = lateral <= unbolt_datasets::ALIGNED_LATERAL_M
                && tilt <= unbolt_datasets::ALIGNED_TILT_RAD;
            assert_eq!(ins.data["captured"].as_bool().unwrap(), within);
        }
        let outcome = record.topic("/episode/outcome").next().unwrap();
        let missed = record
            .topic("/cell/insertion")
            .filter(|m| m.data["captured"] == false)
            .count();
        if missed > 0 {
            assert!(outcome.data["replans"].as_u64().unwrap() >= 1);
        }
        if outcome.data["success"] == true {
            let last = record.topic("/cell/insertion").last().unwrap();
            assert_eq!(last.data["captured"], true);
        }
        assert!(record.metadata["models"].contains("weights_sha256"));
        // Encoded again from the messages as the runtime holds them (typed on the busy
        // channels), the log reads back the same: every message, value for value.
        let path = out.join("again.mcap");
        let messages = EpisodeMessages::of_record(&record, &path).unwrap();
        let typed = [
            "/force/wrench",
            "/tf",
            "/cell/motion",
            "/world/symbols",
            "/world/rule_checks",
        ];
        for topic in typed {
            assert!(
                messages
                    .messages
                    .iter()
                    .filter(|(t, ..)| t.name == topic)
                    .all(|(.., m)| m.is_typed()),
                "{topic} has untyped messages"
            );
        }
        std::fs::write(&path, encode_episode(&messages, &path).unwrap()).unwrap();
        assert!(
            read_episode(&path).unwrap() == record,
            "re-encoded log differs"
        );
    }
    assert!(frames >= 3, "{frames} frames");
    let _ = explorations;
}

#[test]
fn line_episodes_are_the_same_bytes_for_the_same_seed_and_models() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run_line(&a, "9");
    run_line(&b, "9");
    for i in 0..3 {
        let name = format!("episode-{i:04}.mcap");
        assert!(
            std::fs::read(a.join(&name)).unwrap() == std::fs::read(b.join(&name)).unwrap(),
            "{name} differs"
        );
    }
}

#[test]
fn a_store_without_the_models_is_refused_with_the_family_named() {
    let dir = tempfile::tempdir().unwrap();
    let out = unbolt(&[
        "run",
        "--scenario",
        "line",
        "--models",
        path(dir.path()),
        "--out",
        path(&dir.path().join("run")),
    ]);
    assert!(!out.status.success());
    let err = crate::common::text(&out.stderr);
    assert!(
        err.contains("vision") && err.contains("no current version"),
        "{err}"
    );
}

#[test]
fn eval_fusion_writes_the_three_rows_beside_the_papers() {
    let dir = tempfile::tempdir().unwrap();
    let stdout = ok(&unbolt(&[
        "eval",
        "fusion",
        "--models",
        path(perception_models()),
        "--episodes",
        "2",
        "--seed",
        "5",
        "--work",
        path(&dir.path().join("runs")),
        "--out",
        path(dir.path()),
    ]));
    assert!(stdout.contains("| vision | 72.39 %"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("c4.json")).unwrap())
            .unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for (row, mode) in rows.iter().zip(["vision", "force", "fused"]) {
        assert_eq!(row["mode"], mode);
        assert_eq!(row["episodes"], 2);
        // Each row logged its own episodes, with its own readings.
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("runs").join(mode).join("summary.json"))
                .unwrap(),
        )
        .unwrap();
        assert_eq!(summary["settings"]["settings"]["cell"]["fusion"], mode);
    }
    // Vision only never explores by force: after a missed insertion the camera looks again
    // (an aim_f it cannot run is never planned).
    let vision_logs = dir.path().join("runs/vision");
    let mut looked_again = 0;
    for i in 0..2 {
        let record = read_episode(&vision_logs.join(format!("episode-{i:04}.mcap"))).unwrap();
        assert_eq!(record.topic("/perception/force").count(), 0);
        let failed = record
            .topic("/world/decisions")
            .filter(|d| d.data["decision"] == "primitive_failed")
            .count();
        assert_eq!(failed, 0, "episode {i}");
        let m = &record.messages;
        for (k, miss) in m
            .iter()
            .enumerate()
            .filter(|(_, m)| m.topic == "/cell/insertion" && m.data["captured"] == false)
        {
            let next = m[k + 1..]
                .iter()
                .find(|n| n.topic == "/cell/insertion" || n.topic == "/perception/vision");
            if let Some(next) = next {
                assert_eq!(
                    next.topic, "/perception/vision",
                    "episode {i}: {}",
                    miss.data
                );
                looked_again += 1;
            }
        }
    }
    assert!(
        looked_again >= 1,
        "no vision-only insertion was missed and retried"
    );
    // Force only explores before its first insertion (its frames give no fine pose), and
    // every row's insertions go down (none is refused for want of a fine pose).
    for i in 0..2 {
        let record = read_episode(
            &dir.path()
                .join("runs/force")
                .join(format!("episode-{i:04}.mcap")),
        )
        .unwrap();
        let m = &record.messages;
        let first_insert = m.iter().position(|m| m.topic == "/cell/insertion");
        let first_force = m.iter().position(|m| m.topic == "/perception/force");
        if let Some(insert) = first_insert {
            assert!(first_force.is_some_and(|f| f < insert), "episode {i}");
        }
        let blocked_for_rule_15 = record
            .topic("/world/decisions")
            .filter(|d| d.data["decision"] == "blocked" && d.data["rule"] == 15)
            .count();
        assert_eq!(blocked_for_rule_15, 0, "episode {i}");
    }
    for row in rows {
        assert!(row["insertions"].as_u64().unwrap() >= 1, "{row}");
    }
    assert!(json["producer"].is_object());
}

/// Copies a model store (the perception models) so that a test can add families to it.
fn copy_store(from: &Path, to: &Path) {
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            std::fs::create_dir_all(&target).unwrap();
            copy_store(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Every configuration a line episode sent is checked here, outside the runtime: its joint
/// values are within the robot's limits and its forward kinematics reaches the logged target;
/// the runtime's checks of rules 15, 16 and 24 ran and none found a breach.
fn check_motions(out: &Path, episodes: usize, solver: &str) {
    let sau = unbolt_kinematics::Robot::sau();
    let mau = unbolt_kinematics::Robot::mau();
    let mut executed = 0;
    let mut checked = [0u64; 3];
    for record in records(out, episodes) {
        for m in record.topic("/cell/motion") {
            let d = &m.data;
            let config: Vec<f64> = d["config"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            if d["executed"] == false {
                assert_eq!(d["verified"], false, "{d}");
                continue;
            }
            assert_eq!(d["verified"], true, "{d}");
            assert_eq!(
                d["solver"].as_str().unwrap().split('+').next(),
                Some(solver)
            );
            let robot = if d["robot"] == "sau" { &sau } else { &mau };
            for (q, lim) in config.iter().zip(robot.limits()) {
                assert!(lim.contains(*q), "{d}");
            }
            let t: Vec<f64> = d["target"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let target = unbolt_kinematics::pose_from_xyz_rpy([t[0], t[1], t[2], t[3], t[4], t[5]]);
            let reached = robot.fk(&config).unwrap();
            let (dp, da) = unbolt_kinematics::pose_error(&reached, &target);
            assert!(dp < 2e-4 && da < 2e-3, "{dp} m {da} rad: {d}");
            executed += 1;
        }
        // The runtime's rules were checked (the messages count the checks since the last
        // one), and none was breached.
        for (i, rule) in [15u64, 16, 24].into_iter().enumerate() {
            for m in record.topic("/world/rule_checks") {
                for r in m.data["rules"].as_array().unwrap() {
                    if r["rule"].as_u64() == Some(rule) {
                        checked[i] += r["checked"].as_u64().unwrap();
                        assert_eq!(r["violated"].as_u64(), Some(0), "rule {rule}: {r}");
                    }
                }
            }
        }
    }
    assert!(
        checked.iter().all(|&c| c >= 1),
        "checks of rules 15, 16, 24: {checked:?}"
    );
    assert!(executed >= episodes, "{executed} configurations executed");
    for i in 0..episodes {
        let text = std::fs::read_to_string(out.join(format!("episode-{i:04}.json"))).unwrap();
        let outcome: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(outcome["reach"]["executed_unverified"], 0, "{outcome}");
        assert!(
            outcome["reach"]["executed"].as_u64().unwrap() >= 1,
            "{outcome}"
        );
    }
}

#[test]
fn every_configuration_a_line_episode_sends_reaches_its_target_within_the_limits() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("line");
    run_line(&out, "5");
    check_motions(&out, 3, "closed_form");
}

#[test]
fn line_episodes_move_both_robots_with_their_kinn_models() {
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().join("models");
    std::fs::create_dir_all(&models).unwrap();
    copy_store(perception_models(), &models);
    for scenario in ["sau-wbc", "mau-dc"] {
        ok(&unbolt(&[
            "train",
            "kinn",
            "--config",
            &format!("experiments/kinn/{scenario}.smoke.toml"),
            "--run-dir",
            path(&dir.path().join(format!("run-{scenario}"))),
            "--models",
            path(&models),
        ]));
    }
    let config = dir.path().join("line.toml");
    std::fs::write(
        &config,
        "screws = [2, 2]\n[reach]\nsau_kinn = \"kinn-sau-wbc/v1\"\nmau_kinn = \"kinn-mau-dc/v1\"\n",
    )
    .unwrap();
    let out = dir.path().join("line");
    ok(&unbolt(&[
        "run",
        "--scenario",
        "line",
        "--config",
        path(&config),
        "--models",
        path(&models),
        "--episodes",
        "2",
        "--out",
        path(&out),
    ]));
    check_motions(&out, 2, "kinn");
    let record = read_episode(&out.join("episode-0000.mcap")).unwrap();
    assert!(record.metadata["models"].contains("kinn-sau-wbc"));
    assert!(record.metadata["models"].contains("kinn-mau-dc"));
}

#[test]
fn disturbances_show_in_what_the_cell_renders_and_logs_and_repeat_with_the_seed() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("disturbed.toml");
    std::fs::write(
        &config,
        "screws = [3, 3]\n[cell]\ncapture_lateral_m = 0.012\ncapture_tilt_rad = 0.2\n\
         [cell.disturbances]\nillumination = 0.3\nreflection = 0.3\nobstacle = 0.5\n\
         slip = 0.3\ndropout = 0.3\n",
    )
    .unwrap();
    let run = |out: &Path| {
        ok(&unbolt(&[
            "run",
            "--scenario",
            "line",
            "--config",
            path(&config),
            "--models",
            path(perception_models()),
            "--episodes",
            "4",
            "--seed",
            "2",
            "--out",
            path(out),
        ]))
    };
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run(&a);
    run(&b);
    let mut kinds = std::collections::BTreeSet::new();
    let mut obstructed_frames = 0;
    for i in 0..4 {
        let name = format!("episode-{i:04}.mcap");
        assert_eq!(
            std::fs::read(a.join(&name)).unwrap(),
            std::fs::read(b.join(&name)).unwrap(),
            "{name}: the same seed gives the same disturbances"
        );
        let record = read_episode(&a.join(&name)).unwrap();
        let disturbances: Vec<_> = record.topic("/sim/disturbance").collect();
        for d in &disturbances {
            kinds.insert(d.data["kind"].as_str().unwrap().to_string());
        }
        // A frame taken while an obstacle that appeared is there shows it blocking the
        // sleeve (the renderer's own label), until clean_obs removes it.
        let m = &record.messages;
        for (at, d) in m.iter().enumerate() {
            if !(d.topic == "/sim/disturbance" && d.data["kind"] == "obstacle") {
                continue;
            }
            let (robot, screw) = (&d.data["robot"], &d.data["screw"]);
            let cleaned = (at..m.len())
                .find(|&k| {
                    let step = m[k].data["step"]["step"].to_string();
                    m[k].topic == "/world/commands"
                        && step.contains("clean_obs")
                        && step.contains(screw.as_str().unwrap())
                })
                .unwrap_or(m.len());
            for t in &m[at..cleaned] {
                if t.topic == "/sim/truth"
                    && t.data["of"] == "/camera/color"
                    && t.data["robot"] == *robot
                    && t.data["screw"] == *screw
                {
                    assert_eq!(t.data["labels"]["obstructed"], true, "{}", t.data);
                    obstructed_frames += 1;
                }
            }
        }
        // A dropped frame is not logged: frames = visual aims run - camera dropouts.
        let aims = record
            .topic("/world/commands")
            .filter(|c| c.data["step"]["step"].to_string().contains("aim_v"))
            .count();
        let dropped = disturbances
            .iter()
            .filter(|d| {
                d.data["kind"] == "dropout" && d.data["detail"]["sensor"] == "/camera/color"
            })
            .count();
        let frames = record.topic("/camera/color").count();
        assert_eq!(frames + dropped, aims, "{name}");
        assert!(aims >= 1, "{name}");
    }
    assert!(
        obstructed_frames >= 1,
        "no frame taken while an obstacle was there"
    );
    for kind in ["illumination", "reflection", "obstacle", "slip", "dropout"] {
        assert!(kinds.contains(kind), "{kind} never happened: {kinds:?}");
    }
}

#[test]
fn eval_deployment_writes_both_groups_beside_the_papers_and_sends_nothing_unverified() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("reports");
    let stdout = ok(&unbolt(&[
        "eval",
        "deployment",
        "--models",
        path(perception_models()),
        "--episodes",
        "1",
        "--families",
        "obstacles,rusted",
        "--work",
        path(&dir.path().join("work")),
        "--out",
        path(&out),
    ]));
    assert!(stdout.contains("obstacles (networks)"), "{stdout}");
    let md = std::fs::read_to_string(out.join("deployment.md")).unwrap();
    assert!(md.contains("| single-robot | networks | 98.75 % |"), "{md}");
    assert!(
        md.contains("| multi-robot | paper_precision | 98.50 % |"),
        "{md}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("deployment.json")).unwrap())
            .unwrap();
    let rows = json["rows"].as_array().unwrap();
    // Two families × the networks, the constant baseline and the ablation.
    assert_eq!(rows.len(), 6);
    assert!(md.contains("| single-robot | constant | 98.75 % |"), "{md}");
    for r in rows {
        assert_eq!(r["executed_unverified"], 0, "{r}");
        assert!(r["executed"].as_u64().unwrap() >= 1, "{r}");
    }
    assert!(json["producer"]["version"].is_string(), "{json}");
    // The rows' episodes are on disk, one directory per readings and family.
    for readings in ["networks", "constant", "paper_precision"] {
        for family in ["obstacles", "rusted"] {
            let run = dir.path().join("work").join(readings).join(family);
            assert!(run.join("episode-0000.mcap").exists(), "{}", run.display());
        }
    }
}

#[test]
fn a_family_settings_file_overrides_the_preset_and_a_typo_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let typo = dir.path().join("typo.toml");
    std::fs::write(&typo, "[cell.disturbances]\ndropuot = 0.1\n").unwrap();
    let out = unbolt(&[
        "run",
        "--scenario",
        "obstacles",
        "--config",
        path(&typo),
        "--models",
        path(perception_models()),
        "--out",
        path(&dir.path().join("never")),
    ]);
    assert!(!out.status.success());
    let err = crate::common::text(&out.stderr);
    assert!(
        err.contains("typo.toml") && err.contains("dropuot"),
        "{err}"
    );
    assert!(err.contains("line 2"), "{err}");
    assert!(!dir.path().join("never").join("episode-0000.mcap").exists());
    // A key the file sets replaces the family's; the rest of the preset stays.
    let over = dir.path().join("over.toml");
    std::fs::write(
        &over,
        "screws = [2, 2]\n[cell.disturbances]\ndropout = 0.0\n",
    )
    .unwrap();
    let run = dir.path().join("run");
    ok(&unbolt(&[
        "run",
        "--scenario",
        "obstacles",
        "--config",
        path(&over),
        "--models",
        path(perception_models()),
        "--episodes",
        "1",
        "--out",
        path(&run),
    ]));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let s = &summary["settings"]["settings"];
    assert_eq!(summary["scenario"], "obstacles");
    assert_eq!(s["screws"], serde_json::json!([2, 2]));
    assert_eq!(s["cell"]["disturbances"]["dropout"], 0.0);
    assert_eq!(s["cell"]["disturbances"]["slip"], 0.05);
    assert_eq!(s["troubles"]["obstacles"], 0.3);
    assert_eq!(s["unavailable"], serde_json::json!(["sau"]));
}

#[test]
fn a_retreat_of_the_multi_robot_family_moves_the_arm_and_eq_14_measures_what_was_sent() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("rusted.toml");
    // Every screw rusted: the SAU cuts each, retreats, and the MAU removes it.
    std::fs::write(
        &config,
        "screws = [2, 2]\n[troubles]\nrusted = 1.0\n[cell]\nreadings = \"paper_precision\"\n",
    )
    .unwrap();
    let out = dir.path().join("rusted");
    ok(&unbolt(&[
        "run",
        "--scenario",
        "rusted",
        "--config",
        path(&config),
        "--models",
        path(perception_models()),
        "--episodes",
        "2",
        "--out",
        path(&out),
    ]));
    check_motions(&out, 2, "closed_form");
    let mut retreats = 0;
    for record in records(&out, 2) {
        let m = &record.messages;
        for (k, c) in m
            .iter()
            .enumerate()
            .filter(|(_, c)| c.topic == "/world/commands" && c.data["action"]["kind"] == "retreat")
        {
            let robot = c.data["action"]["robot"].as_str().unwrap();
            // The retreat's configuration was sent (verified) before the next command, and
            // the robot's tool on /tf is where that configuration's FK puts it.
            let rest = &m[k + 1..];
            let next = rest
                .iter()
                .position(|n| n.topic == "/world/commands")
                .unwrap_or(rest.len());
            let motion = rest[..next]
                .iter()
                .find(|n| n.topic == "/cell/motion" && n.data["robot"] == robot);
            let Some(motion) = motion else {
                // Already far enough: nothing to send.
                continue;
            };
            assert_eq!(motion.data["executed"], true, "{}", motion.data);
            retreats += 1;
        }
        // The monitor's eq. 14 checks (rule 18) ran on those positions and none failed.
        let mut checked = 0;
        for r in record.topic("/world/rule_checks") {
            for rule in r.data["rules"].as_array().unwrap() {
                if rule["rule"] == 18 {
                    checked += rule["checked"].as_u64().unwrap();
                    assert_eq!(rule["violated"], 0, "{rule}");
                }
            }
        }
        assert!(checked >= 1);
    }
    assert!(retreats >= 2, "{retreats} retreats sent");
    // Points a retreat tried and gave up are not targets of the task: with the exact solver
    // every target of these packs verifies, whatever the retreats turned down.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for e in summary["episodes"].as_array().unwrap() {
        assert_eq!(e["reach"]["refused"], 0, "{}", e["reach"]);
        assert!(
            e["reach"]["retreat_points_refused"].is_u64(),
            "{}",
            e["reach"]
        );
    }
}

#[test]
fn a_pinned_model_version_runs_without_a_current_one_and_a_missing_one_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("models");
    for family in ["vision", "force"] {
        let (from, to) = (perception_models().join(family), store.join(family));
        std::fs::create_dir_all(to.join("v1")).unwrap();
        for file in ["card.json", "model.safetensors"] {
            std::fs::copy(from.join("v1").join(file), to.join("v1").join(file)).unwrap();
        }
    }
    // No `current` in either family: only the pins can name what runs.
    let fusion = |vision: &str, out: &str| {
        unbolt(&[
            "eval",
            "fusion",
            "--models",
            path(&store),
            "--vision",
            vision,
            "--force",
            "force/v1",
            "--episodes",
            "1",
            "--work",
            path(&dir.path().join(out).join("runs")),
            "--out",
            path(&dir.path().join(out)),
        ])
    };
    let stdout = ok(&fusion("vision/v1", "pinned"));
    assert!(
        stdout.contains("--vision vision/v1 --force force/v1"),
        "{stdout}"
    );
    let missing = fusion("vision/v7", "missing");
    assert!(!missing.status.success());
    let err = crate::common::text(&missing.stderr);
    assert!(
        err.contains("vision/v7") && err.contains("versions of `vision`: v1"),
        "{err}"
    );
    assert!(!dir.path().join("missing/c4.md").exists());
}

/// Twelve `line` episodes of seed 3, run once per test binary.
fn twelve_line_episodes() -> &'static Path {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, out) = RUN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("line");
        run_line_episodes(&out, "3", "12");
        (dir, out)
    });
    out
}

#[test]
fn a_frame_after_the_head_was_not_found_is_taken_at_the_next_exposure_of_the_bracket() {
    let out = twelve_line_episodes();
    let b64 = base64::engine::general_purpose::STANDARD;
    let mean = |record: &EpisodeRecord, seq: u64| -> f64 {
        let color = record
            .topic("/camera/color")
            .find(|m| u64::from(m.sequence) == seq)
            .unwrap();
        let png = b64.decode(color.data["data"].as_str().unwrap()).unwrap();
        let rgb = RgbImage::from_png(&png).unwrap();
        rgb.pixels.iter().map(|&v| f64::from(v)).sum::<f64>() / rgb.pixels.len() as f64
    };
    let mut pairs = 0;
    for record in records(out, 12) {
        let frames: Vec<_> = record.topic("/perception/vision").collect();
        for (k, miss) in frames.iter().enumerate() {
            let found = miss.data["symbols"]
                .as_array()
                .unwrap()
                .iter()
                .any(|s| s == "pattern");
            // The first miss of an engagement: its next frame is at 2.5 × the exposure, the
            // tool where it was (nothing was fused), so the image is brighter.
            let engagement = &miss.data["engagement"];
            let earlier_misses = frames[..k].iter().any(|f| {
                f.data["engagement"] == *engagement
                    && !f.data["symbols"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .any(|s| s == "pattern")
            });
            if found || earlier_misses {
                continue;
            }
            let Some(next) = frames[k + 1..]
                .iter()
                .find(|f| f.data["engagement"] == *engagement)
            else {
                continue;
            };
            let (before, after) = (
                mean(&record, miss.data["color_sequence"].as_u64().unwrap()),
                mean(&record, next.data["color_sequence"].as_u64().unwrap()),
            );
            assert!(after > 1.4 * before, "{before} → {after}");
            pairs += 1;
        }
    }
    assert!(pairs >= 1, "no engagement missed the head and looked again");
}

#[test]
fn clutter_that_blocks_the_sleeve_is_cleaned_away_before_the_insertion() {
    let out = twelve_line_episodes();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let mut blocked = 0;
    for (record, e) in records(out, 12)
        .iter()
        .zip(summary["episodes"].as_array().unwrap())
    {
        let m = &record.messages;
        let is = |x: &unbolt_runtime::episode::LoggedMessage, action: &str| {
            x.topic == "/world/commands" && x.data["step"]["step"]["action"] == action
        };
        // No disturbance is on in this scenario: a frame that shows clutter over the head (the
        // renderer's label) shows the scene the robot arrived at, and clean_obs runs before
        // the next insertion.
        for (k, t) in m.iter().enumerate() {
            if t.topic != "/sim/truth"
                || t.data["of"] != "/camera/color"
                || t.data["labels"]["obstructed"] != true
            {
                continue;
            }
            let clean = m[k..].iter().position(|x| is(x, "clean_obs"));
            let insertion = m[k..].iter().position(|x| x.topic == "/cell/insertion");
            assert!(
                clean.is_some() && (insertion.is_none() || clean < insertion),
                "an insertion went down into the clutter of {}",
                t.data
            );
        }
        if e["perception"]["scene_obstructed"].as_u64().unwrap() > 0 {
            blocked += 1;
            let clean = m.iter().position(|x| is(x, "clean_obs"));
            let insertion = m.iter().position(|x| x.topic == "/cell/insertion");
            assert!(clean.is_some() && (insertion.is_none() || clean < insertion));
        }
    }
    assert!(
        blocked >= 1,
        "no episode of seed 3 met clutter over the head"
    );
}
