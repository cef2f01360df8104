//! The example of `docs/observation-format.md` parses, validates, and localises.

use opg_core::observation::{Observation, ObservationError};
use opg_retrieve::{Descriptor, DescriptorConfig, IndexConfig, Localizer, RetrieveError};

fn doc_example() -> String {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/observation-format.md"
    );
    let doc = std::fs::read_to_string(path).unwrap();
    let start = doc.find("```json\n").expect("the doc has a json block") + "```json\n".len();
    let len = doc[start..].find("```").expect("the json block ends");
    doc[start..start + len].to_string()
}

#[test]
fn doc_example_parses_and_localises() {
    let obs: Observation = serde_json::from_str(&doc_example()).unwrap();
    assert_eq!(obs.keypoints.len(), 3);
    assert_eq!(obs.keypoints[1].range_m, None);
    assert_eq!(obs.keypoints[2].confidence, 1.0);
    assert_eq!(obs.validate(4), Ok(()));

    let cfg = DescriptorConfig {
        dim: 4,
        ..DescriptorConfig::default()
    };
    let mut loc = Localizer::new(4, cfg, IndexConfig::default()).unwrap();
    // Two nodes: one sees the same objects from world yaw 0.5 rad, the other only the lamp.
    let mut here = obs.keypoints.clone();
    for k in &mut here {
        k.bearing_rad = opg_core::geometry::wrap_angle(k.bearing_rad + 0.5);
    }
    loc.add_node(&obs.keypoints[1..2]).unwrap();
    loc.add_node(&here).unwrap();
    let top = loc.localize(&obs, 2).unwrap();
    assert_eq!(top[0].node, 1);
    // The same from stored descriptors (what a graph file gives).
    let stored: Vec<Descriptor> = (0..2)
        .map(|i| {
            let raw = loc.index().descriptor(i).unwrap().to_vec();
            Descriptor::from_raw(loc.config().bins, loc.config().dim, raw).unwrap()
        })
        .collect();
    let again =
        Localizer::from_descriptors(4, loc.config().clone(), IndexConfig::default(), &stored)
            .unwrap();
    assert_eq!(again.localize(&obs, 2).unwrap(), top);
    assert!(
        (top[0].heading_rad - 0.5).abs() < 5f64.to_radians(),
        "{top:?}"
    );

    // The wrong dimension is a clear error.
    let loc8 = Localizer::new(8, loc.config().clone(), IndexConfig::default()).unwrap();
    let e = loc8.localize(&obs, 1).unwrap_err();
    assert!(matches!(
        e,
        RetrieveError::Observation(ObservationError::FeatureDim {
            index: 0,
            len: 4,
            expected: 8,
            ..
        })
    ));
    assert!(e.to_string().contains("keypoint 0 (\"sofa\")"), "{e}");
    let empty = Observation {
        fov_rad: obs.fov_rad,
        keypoints: vec![],
    };
    assert_eq!(
        loc.localize(&empty, 1),
        Err(RetrieveError::Observation(ObservationError::Empty))
    );
}
