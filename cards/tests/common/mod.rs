//! A valid KINN card built in code, shared by the card tests.

use unbolt_cards::kinn::{
    AngleHead, ArchitectureCard, Encoder, FrameKind, Head, InputCard, KinnCard, MlpSpec,
    Normalisation, OrientationInput, OutputCard, PackScene, Scenario, TargetFrame,
};
use unbolt_kinematics::Robot;

/// A card for `scenario` in `scene` with a 4-unit hidden layer (its network is never run).
pub fn card(scenario: Scenario, scene: &PackScene, robot: &Robot) -> KinnCard {
    let head = Head::for_scenario(scenario, robot, AngleHead::Sincos, None);
    let frame = TargetFrame::new(FrameKind::World, robot);
    let mut encoder = Encoder {
        orientation: OrientationInput::SixD,
        flag: scenario.flag(),
        frame,
        wrist_centre: false,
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
        hidden: vec![4],
        outputs: head.outputs,
        activation: unbolt_cards::kinn::Activation::Relu,
    };
    KinnCard {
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
            frame: FrameKind::World,
            wrist_centre: false,
            features: encoder.feature_names(),
            flag: encoder.flag,
            normalisation: encoder.normalisation.clone(),
            definition: String::new(),
        },
        output: OutputCard {
            head,
            produces: String::new(),
            definition: String::new(),
        },
        robot: robot.description(),
        scene: Some(scene.clone()),
        work_cell: Some(scene.work_cell()),
    }
}
