//! Inference of the three exported networks in candle as the runtime runs them: the KINN MLP
//! behind its card's encoding and output head (`KinnNet::predict`), the vision network on
//! rendered RGB-D frames encoded by the card's normalisation, and the force LSTM on simulated
//! exploration traces (`Perception::see` / `feel` for one, `forward` over encoded batches),
//! each at batch 1 and at a batch of 1024 (KINN, force) or 64 (vision):
//!
//! ```sh
//! cargo bench --workspace --bench inference
//! ```
//!
//! By default the networks are built in the bench: the architectures of
//! `experiments/kinn/sau-wbc.toml`, `experiments/predicates/vision.toml` and `force.toml`
//! (the ones the cell's models have), their weights initialised by candle (the cost does not
//! depend on the values); nothing is read from disk. With `UNBOLT_BENCH_MODELS=<model
//! store>` the trained models are loaded instead: `vision` and `force` at their `current`
//! version, and the KINN model `UNBOLT_BENCH_KINN` names (`family` or `family/version`,
//! default `kinn-sau-wbc`; a family without `current` gives its latest version).
//!
//! Like the `unbolt` binary, the bench pins `RAYON_NUM_THREADS` (when unset) to candle's own
//! thread count before any thread starts.

use std::hint::black_box;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use criterion::Criterion;
use rand::SeedableRng;
use unbolt_cards::kinn::{
    AngleHead, ArchitectureCard, Encoder, FrameKind, Head, InputCard, KinnCard, MlpSpec,
    Normalisation, OrientationInput, OutputCard, PackScene, Scenario, TargetFrame,
    input_definition, output_definition,
};
use unbolt_cards::{
    Card, ClassSpec, DepthNormalisation, FORCE_POSE_NAMES, Familiarity, ForceArch, ForceCard,
    ForceNormalisation, MOBILENET_V3_SMALL, PredicateHeads, ResidualCovariance, TensorLayout,
    VisionArch, VisionCard, VisionNormalisation,
};
use unbolt_datasets::Distribution;
use unbolt_kinematics::{Pose, Robot};
use unbolt_runtime::{ForceNet, KinnNet, Perception, VisionNet};
use unbolt_store::ModelStore;

/// The networks under test.
struct Networks {
    kinn: KinnNet,
    perception: Perception,
    /// Where they came from, for the report's first line.
    source: String,
}

fn layout() -> TensorLayout {
    TensorLayout {
        convention: "pytorch".into(),
        batch_norm: "running statistics".into(),
        notes: Vec::new(),
        dtype: "f32".into(),
    }
}

/// Thresholds and a covariance in the cards' shape (the inference never reads their values).
fn predicate_heads(names: &[&str], components: &[&str]) -> PredicateHeads {
    let n = components.len();
    PredicateHeads {
        thresholds: names.iter().map(|p| (p.to_string(), 0.5)).collect(),
        calibration: Default::default(),
        residual_covariance: ResidualCovariance {
            components: components.iter().map(|c| c.to_string()).collect(),
            matrix: (0..n)
                .map(|i| (0..n).map(|j| if i == j { 1e-6 } else { 0.0 }).collect())
                .collect(),
            samples: 0,
        },
        pose_measurement: None,
    }
}

fn card<B: unbolt_cards::CardBody>(family: &str, body: B) -> Card<B> {
    Card::new(
        family,
        body,
        serde_json::json!({"bench": "weights initialised by candle"}),
        serde_json::Value::Null,
        None,
    )
}

/// The SAU's KINN network of `experiments/kinn/sau-wbc.toml`: 6d orientation, the
/// equivariant frame, the wrist centre; 13 inputs, 3 × 256 ReLU, 12 outputs.
fn kinn_card() -> Card<KinnCard> {
    let scenario = Scenario::SauWbc;
    let robot = Robot::sau();
    let scene = PackScene::default();
    let head = Head::for_scenario(scenario, &robot, AngleHead::Sincos, None);
    let mut encoder = Encoder {
        orientation: OrientationInput::SixD,
        flag: scenario.flag(),
        frame: TargetFrame::new(FrameKind::Equivariant, &robot),
        wrist_centre: true,
        normalisation: Normalisation {
            offset: Vec::new(),
            scale: Vec::new(),
        },
    };
    let width = encoder.width();
    encoder.normalisation = Normalisation {
        offset: vec![0.0; width],
        scale: vec![1.0; width],
    };
    let spec = MlpSpec {
        inputs: width,
        hidden: vec![256, 256, 256],
        outputs: head.outputs,
        activation: unbolt_cards::kinn::Activation::Relu,
    };
    let body = KinnCard {
        scenario,
        paper_label: scenario.paper_label().into(),
        architecture: ArchitectureCard {
            kind: "mlp".into(),
            parameters: spec.parameter_count(),
            spec,
            layers: String::new(),
        },
        input: InputCard {
            orientation: encoder.orientation,
            frame: FrameKind::Equivariant,
            wrist_centre: true,
            features: encoder.feature_names(),
            flag: encoder.flag,
            normalisation: encoder.normalisation.clone(),
            definition: input_definition(),
        },
        output: OutputCard {
            head,
            produces: "the full configuration in the robot's configuration order".into(),
            definition: output_definition(),
        },
        robot: robot.description(),
        scene: Some(scene.clone()),
        work_cell: Some(scene.work_cell()),
    };
    card(&scenario.family(), body)
}

/// The vision network of `experiments/predicates/vision.toml` on 64 px RGB-D frames.
fn vision_card() -> Card<VisionCard> {
    let arch = VisionArch::new(64, 0.5, &MOBILENET_V3_SMALL, 128, 6, true)
        .expect("a valid architecture")
        .with_depth(true);
    let features = arch.last_channels;
    let body = VisionCard {
        normalisation: VisionNormalisation {
            image_px: 64,
            input_size: 64,
            channel_mean: [0.48; 3],
            channel_std: [0.08; 3],
            depth: Some(DepthNormalisation {
                unit_m: unbolt_datasets::DEPTH_UNIT_M,
                mean_m: 0.09,
                std_m: 0.012,
            }),
            position_mean_m: [0.0, 0.0, 0.09],
            position_std_m: [0.007, 0.007, 0.0115],
            tilt_std_rad: 0.08,
        },
        classes: (0..arch.classes)
            .map(|i| ClassSpec {
                name: format!("class_{i}"),
                sleeve: format!("sleeve_{i}"),
                yaw_period_rad: std::f64::consts::TAU / 6.0,
            })
            .collect(),
        tensors: layout(),
        predicates: predicate_heads(
            &["pattern", "target_aim", "target_clear", "target_rust"],
            &["x", "y", "z", "tilt_x", "tilt_y", "yaw"],
        ),
        familiarity: Familiarity {
            mean: vec![0.0; features],
            var: vec![1.0; features],
            distance_quantiles: (0..=100).map(|q| f64::from(q) / 25.0).collect(),
        },
        architecture: arch,
    };
    card("vision", body)
}

/// The force network of `experiments/predicates/force.toml`: 150 raw steps pooled by 3,
/// LSTM 64, hidden 64.
fn force_card() -> Card<ForceCard> {
    let arch = ForceArch::new(50, 3, 64, 64, FORCE_POSE_NAMES.map(String::from).to_vec())
        .expect("a valid architecture");
    let body = ForceCard {
        architecture: arch,
        normalisation: ForceNormalisation {
            raw_steps: 150,
            pool: 3,
            baseline_steps: 5,
            channel_mean: [0.0, 0.0, -7.0, 0.0, 0.0, 0.0],
            channel_std: [5.0, 4.5, 5.5, 1.0, 1.0, 1.1],
            pose_std: [0.0014, 0.0014, 0.0009, 0.025, 0.025],
        },
        tensors: layout(),
        predicates: predicate_heads(
            &["clamped", "disassembled"],
            &["x", "y", "tilt_x", "tilt_y"],
        ),
    };
    card("force", body)
}

/// Built in memory from the cards above, over builders that initialise every tensor.
fn built_networks() -> Networks {
    let vb = |map: &VarMap| VarBuilder::from_varmap(map, DType::F32, &Device::Cpu);
    let (k, v, f) = (VarMap::new(), VarMap::new(), VarMap::new());
    let kinn = KinnNet::new(kinn_card(), &vb(&k)).expect("the KINN network");
    let vision = VisionNet::new(vision_card(), &vb(&v)).expect("the vision network");
    let force = ForceNet::new(force_card(), &vb(&f)).expect("the force network");
    Networks {
        kinn,
        perception: Perception {
            vision,
            force,
            dirs: (PathBuf::new(), PathBuf::new()),
        },
        source: "architectures of the experiments' configs, weights initialised in the bench"
            .into(),
    }
}

/// The version directory of `family` (`family` or `family/version`) in `store`.
fn model_dir(store: &ModelStore, name: &str) -> PathBuf {
    let (family, version) = match name.split_once('/') {
        Some((family, version)) => (family, Some(version.to_string())),
        None => (name, None),
    };
    let version = version
        .or_else(|| store.current(family).ok().flatten())
        .or_else(|| store.versions(family).ok().and_then(|v| v.last().cloned()))
        .unwrap_or_else(|| {
            panic!(
                "UNBOLT_BENCH_MODELS={}: no version of `{family}`",
                store.root().display()
            )
        });
    store.version_dir(family, &version)
}

/// Loaded from the model store `root`, as the runtime loads them.
fn stored_networks(root: &Path) -> Networks {
    let store = ModelStore::new(root);
    let kinn_name = std::env::var("UNBOLT_BENCH_KINN").unwrap_or_else(|_| "kinn-sau-wbc".into());
    let dirs = [
        model_dir(&store, &kinn_name),
        model_dir(&store, "vision"),
        model_dir(&store, "force"),
    ];
    let fail = |dir: &Path, e: unbolt_runtime::Error| -> ! {
        panic!("UNBOLT_BENCH_MODELS: {}: {e}", dir.display())
    };
    let kinn = KinnNet::load(&dirs[0]).unwrap_or_else(|e| fail(&dirs[0], e));
    let perception = Perception::load(&dirs[1], &dirs[2]).unwrap_or_else(|e| fail(&dirs[1], e));
    Networks {
        kinn,
        perception,
        source: dirs
            .iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
    }
}

/// `n` reachable tool poses of the SAU (the forward kinematics of random configurations).
fn poses(n: usize) -> Vec<Pose> {
    let robot = Robot::sau();
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    (0..n)
        .map(|_| robot.fk_unchecked(&robot.random_config(&mut rng)))
        .collect()
}

fn kinn(c: &mut Criterion, nets: &Networks) {
    let all = poses(1024);
    for batch in [1usize, 1024] {
        let targets = &all[..batch];
        c.bench_function(&format!("runtime kinn predict, batch {batch}"), |b| {
            b.iter(|| black_box(nets.kinn.predict(targets).expect("an answer")))
        });
    }
}

/// `n` rendered frames at the network's resolution: RGB bytes and depth units.
fn frames(nets: &Networks, n: u64) -> Vec<(Vec<u8>, Option<Vec<u16>>)> {
    let norm = &nets.perception.vision.card().body.normalisation;
    (0..n)
        .map(|i| {
            let mut scene =
                unbolt_sim::sample_vision_params(Distribution::Lab, 5, i, norm.image_px as u32);
            if norm.depth.is_none() {
                scene.depth = None;
            }
            let (rgb, depth, _) = unbolt_sim::render_vision(&scene).expect("a frame");
            (rgb.pixels, depth.map(|d| d.pixels))
        })
        .collect()
}

fn vision(c: &mut Criterion, nets: &Networks) {
    let p = &nets.perception;
    let frames = frames(nets, 64);
    let (rgb, depth) = &frames[0];
    c.bench_function(
        "runtime vision see (encode, forward, decode), batch 1",
        |b| b.iter(|| black_box(p.see(rgb, depth.as_deref()).expect("a reading"))),
    );
    let batch = frames.len();
    c.bench_function(
        &format!("runtime vision encode + forward, batch {batch}"),
        |b| {
            b.iter(|| {
                let mut input = Vec::with_capacity(batch * p.vision.input_len());
                for (rgb, depth) in &frames {
                    input.extend(p.vision.encode(rgb, depth.as_deref()).expect("encoded"));
                }
                black_box(p.vision.forward(&input, batch).expect("heads"))
            })
        },
    );
}

fn force(c: &mut Criterion, nets: &Networks) {
    let p = &nets.perception;
    let norm = &p.force.card().body.normalisation;
    let trace = |i: u64| {
        let params = unbolt_sim::sample_force_params(Distribution::Lab, 5, i, norm.raw_steps);
        unbolt_sim::simulate_force(&params).expect("a trace").0
    };
    let one = trace(0);
    c.bench_function(
        "runtime force feel (encode, forward, decode), batch 1",
        |b| b.iter(|| black_box(p.feel(&one).expect("a reading"))),
    );
    let batch = 1024;
    // 64 distinct traces, repeated: the network's cost does not depend on the values.
    let traces: Vec<Vec<[f32; 6]>> = (0..64).map(trace).collect();
    c.bench_function(
        &format!("runtime force encode + forward, batch {batch}"),
        |b| {
            b.iter(|| {
                let mut input = Vec::with_capacity(batch * p.force.input_len());
                for k in 0..batch {
                    input.extend(norm.normalise(&traces[k % traces.len()][..norm.raw_steps]));
                }
                black_box(p.force.forward(&input, batch).expect("outputs"))
            })
        },
    );
}

/// Pins `RAYON_NUM_THREADS` (when unset) to candle's own choice, as the `unbolt` binary does.
#[allow(unsafe_code)]
fn pin_inference_threads() {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        let threads = unbolt_runtime::inference_threads();
        // SAFETY: the first thing main does, before any other thread exists.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", threads.to_string()) };
    }
}

fn main() {
    pin_inference_threads();
    let nets = match std::env::var_os("UNBOLT_BENCH_MODELS") {
        Some(root) => stored_networks(Path::new(&root)),
        None => built_networks(),
    };
    eprintln!(
        "networks: {}; {} inference thread(s)",
        nets.source,
        unbolt_runtime::inference_threads()
    );
    let mut c = Criterion::default().configure_from_args();
    kinn(&mut c, &nets);
    vision(&mut c, &nets);
    force(&mut c, &nets);
    c.final_summary();
}
