//! A demonstration's rows and F's start state from plain vectors, and F's file: what it
//! saves loads back and predicts the same, and files or inputs that do not fit are
//! errors, not panics.
use mamic_nn::Checkpoint;
use mamic_subgoals::{
    extract, start_state, Demonstration, ExtractionConfig, ModelInfo, RegressorConfig,
    SubgoalModel, SubgoalRegressor, SubgoalSpace, MODEL_FORMAT,
};
use tch::Device;

/// Observations, achieved goals and desired goals, one row per state.
type Rows = (Vec<Vec<f64>>, Vec<[f64; 3]>, Vec<[f64; 3]>);

/// Four states of a 5-value observation whose columns 1..4 are the second space.
fn rows() -> Rows {
    let observations = (0..4)
        .map(|t| (0..5).map(|c| (10 * t + c) as f64).collect())
        .collect();
    let achieved = (0..4).map(|t| [t as f64, 0.0, 0.0]).collect();
    let desired = vec![[9.0, 9.0, 9.0]; 4];
    (observations, achieved, desired)
}

#[test]
fn a_demonstration_reads_its_second_space_from_the_named_columns() {
    let (observations, achieved, desired) = rows();
    let demo = Demonstration::from_rows(&observations, &achieved, &desired, Some(1..4)).unwrap();
    let t = demo.trajectory();
    assert_eq!(demo.states(), 4);
    assert_eq!(t.dim, 3);
    assert_eq!(t.achieved, achieved.as_flattened());
    assert_eq!(t.desired, &[9.0, 9.0, 9.0]);
    assert_eq!(&t.other.unwrap()[3..6], &[11.0, 12.0, 13.0]);
    // F's input: the first observation, then the desired goal.
    assert_eq!(
        demo.start_state(),
        &[0.0, 1.0, 2.0, 3.0, 4.0, 9.0, 9.0, 9.0]
    );
    assert_eq!(
        demo.start_state(),
        start_state(&observations[0], &desired[0])
    );
    let without = Demonstration::from_rows(&observations, &achieved, &desired, None).unwrap();
    assert!(without.trajectory().other.is_none());
}

#[test]
fn rows_that_do_not_fit_are_errors() {
    let (observations, achieved, desired) = rows();
    for columns in [3..6, 0..2] {
        let err =
            Demonstration::from_rows(&observations, &achieved, &desired, Some(columns.clone()))
                .unwrap_err();
        assert!(err.to_string().contains("columns"), "{columns:?}: {err}");
    }
    let err = Demonstration::from_rows(&observations, &achieved[..3], &desired, None).unwrap_err();
    assert!(err.to_string().contains("3 achieved"), "{err}");
    let mut ragged = observations.clone();
    ragged[2].pop();
    assert!(Demonstration::from_rows(&ragged, &achieved, &desired, None).is_err());
    let empty: Vec<Vec<f64>> = Vec::new();
    let none: Vec<[f64; 3]> = Vec::new();
    assert!(Demonstration::from_rows(&empty, &none, &none, None).is_err());
}

fn info(k: usize, observation_size: usize) -> ModelInfo {
    ModelInfo {
        format: MODEL_FORMAT.into(),
        scene: "push".into(),
        spaces: vec![SubgoalSpace::Other; k],
        space_names: vec!["gripper".into(); k],
        observation_size,
        extraction: ExtractionConfig {
            num_subgoals: k,
            ..ExtractionConfig::default()
        },
        demos: 8,
        complete_demos: 8,
        train_demos: 6,
        held_out_demos: 2,
        held_out_error: vec![0.01; k],
        source: serde_json::json!({"test": true}),
    }
}

/// F from 5-value observations (8 inputs) to 2 sub-goals, trained briefly on pairs
/// whose sub-goals follow the start.
fn trained() -> SubgoalRegressor {
    tch::set_num_threads(1);
    let config = RegressorConfig {
        iterations: 50,
        ..RegressorConfig::default()
    };
    let mut f = SubgoalRegressor::new(&config, 8, 2, 3, 5, Device::Cpu).unwrap();
    let starts: Vec<f32> = (0..16 * 8).map(|i| ((i * 7) % 13) as f32 / 13.0).collect();
    let targets: Vec<f32> = starts
        .chunks_exact(8)
        .flat_map(|s| [s[0], s[1], s[2], s[5], s[6], s[7]])
        .collect();
    f.train(&starts, &targets).unwrap();
    f
}

#[test]
fn a_saved_model_loads_back_and_predicts_the_same() {
    let dir = std::env::temp_dir().join(format!("mamic-subgoal-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("f.safetensors");
    let model = SubgoalModel::new(trained(), info(2, 5)).unwrap();
    model.save(&path).unwrap();
    let loaded = SubgoalModel::load(&path, Device::Cpu).unwrap();
    assert_eq!(loaded.info, model.info);
    let (observation, desired) = ([0.1, 0.2, 0.3, 0.4, 0.5], [0.6, 0.7, 0.8]);
    let a = model.subgoals(&observation, &desired).unwrap();
    assert_eq!(a.len(), 2);
    assert!(a.iter().all(|g| g.len() == 3));
    assert_eq!(a, loaded.subgoals(&observation, &desired).unwrap());
    // A start of the wrong size is an error.
    let err = loaded.subgoals(&observation[..4], &desired).unwrap_err();
    assert!(err.to_string().contains("observation of 5"), "{err}");

    // Info that does not fit F, another format, or a checkpoint without the info.
    assert!(SubgoalModel::new(trained(), info(3, 5)).is_err());
    assert!(SubgoalModel::new(trained(), info(2, 6)).is_err());
    let mut other = info(2, 5);
    other.format = "mamic-subgoals-0".into();
    SubgoalModel {
        regressor: trained(),
        info: other,
    }
    .save(&path)
    .unwrap();
    let err = SubgoalModel::load(&path, Device::Cpu).err().unwrap();
    assert!(err.to_string().contains("mamic-subgoals-0"), "{err}");
    Checkpoint::new().save(&path).unwrap();
    let err = SubgoalModel::load(&path, Device::Cpu).err().unwrap();
    assert!(err.to_string().contains("subgoals"), "{err}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn the_extraction_reads_a_demonstration_built_from_rows() {
    // The block (achieved) rests, then moves from state 2: the second space (columns
    // 0..3, the gripper) is the sub-goal at the vertex, state 1.
    let states = 12;
    let observations: Vec<Vec<f64>> = (0..states)
        .map(|t| vec![1.0 + 0.01 * t as f64, 0.5, 0.42, 0.0])
        .collect();
    let achieved: Vec<[f64; 3]> = (0..states)
        .map(|t| [1.1 + 0.01 * (t.max(1) - 1) as f64, 0.5, 0.42])
        .collect();
    let desired = vec![[1.5, 0.5, 0.42]; states];
    let demo = Demonstration::from_rows(&observations, &achieved, &desired, Some(0..3)).unwrap();
    let e = extract(&ExtractionConfig::default(), &demo.trajectory()).unwrap();
    assert_eq!(e.peak_steps(), [2]);
    assert_eq!(e.peaks[0].space, SubgoalSpace::Other);
    assert_eq!(e.peaks[0].subgoal, observations[1][0..3]);
}
