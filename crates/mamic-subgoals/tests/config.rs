//! The settings: the paper's defaults, serde round trips, and validation errors that
//! name the field and its value.
use mamic_subgoals::{
    ExtractionConfig, ReadAt, RegressorConfig, SpaceRule, SubgoalError, SubgoalRegressor,
};
use tch::Device;

fn field_of(result: Result<(), SubgoalError>) -> (String, String) {
    match result {
        Err(SubgoalError::Config { field, message }) => (field, message),
        other => panic!("expected a config error, got {other:?}"),
    }
}

#[test]
fn the_defaults_are_the_paper_s() {
    let r = RegressorConfig::default();
    assert_eq!((r.hidden_layers, r.hidden_units), (2, 16));
    assert_eq!(
        (r.learning_rate, r.batch_size, r.iterations),
        (1e-3, 64, 1000)
    );
    r.validate().unwrap();
    let e = ExtractionConfig::default();
    assert_eq!(e.num_subgoals, 1);
    assert_eq!(e.space_rule, SpaceRule::OtherUntilAchievedMoves);
    assert_eq!(e.read_at, ReadAt::Vertex);
    e.validate().unwrap();
}

#[test]
fn configs_round_trip_through_serde_and_refuse_unknown_fields() {
    let e = ExtractionConfig {
        num_subgoals: 3,
        space_rule: SpaceRule::Achieved,
        read_at: ReadAt::Spike,
        ..ExtractionConfig::default()
    };
    let text = serde_json::to_string(&e).unwrap();
    assert!(text.contains("\"space_rule\":\"achieved\"") && text.contains("\"spike\""));
    assert_eq!(serde_json::from_str::<ExtractionConfig>(&text).unwrap(), e);
    let r = RegressorConfig {
        iterations: 10,
        ..RegressorConfig::default()
    };
    let text = serde_json::to_string(&r).unwrap();
    assert_eq!(serde_json::from_str::<RegressorConfig>(&text).unwrap(), r);
    // Missing fields take their defaults; unknown ones are refused.
    let partial: ExtractionConfig = serde_json::from_str(r#"{"num_subgoals": 2}"#).unwrap();
    assert_eq!(partial.num_subgoals, 2);
    assert_eq!(
        partial.min_separation,
        ExtractionConfig::default().min_separation
    );
    let err = serde_json::from_str::<RegressorConfig>(r#"{"hiden_units": 8}"#).unwrap_err();
    assert!(err.to_string().contains("hiden_units"), "{err}");
    let err = serde_json::from_str::<ExtractionConfig>(r#"{"space_rule": "gripper"}"#).unwrap_err();
    assert!(err.to_string().contains("gripper"), "{err}");
}

#[test]
fn extraction_config_errors_name_the_field_and_value() {
    let base = ExtractionConfig::default();
    let cases: Vec<(&str, ExtractionConfig, &str)> = vec![
        (
            "num_subgoals",
            ExtractionConfig {
                num_subgoals: 0,
                ..base.clone()
            },
            "0",
        ),
        (
            "min_separation",
            ExtractionConfig {
                min_separation: 0,
                ..base.clone()
            },
            "0",
        ),
        (
            "epsilon",
            ExtractionConfig {
                epsilon: 0.0,
                ..base.clone()
            },
            "0",
        ),
        (
            "epsilon",
            ExtractionConfig {
                epsilon: f64::NAN,
                ..base.clone()
            },
            "NaN",
        ),
        (
            "noise_floor",
            ExtractionConfig {
                noise_floor: -1.0,
                ..base.clone()
            },
            "-1",
        ),
        (
            "min_ratio",
            ExtractionConfig {
                min_ratio: f64::INFINITY,
                ..base.clone()
            },
            "inf",
        ),
        (
            "move_threshold",
            ExtractionConfig {
                move_threshold: -0.1,
                ..base.clone()
            },
            "-0.1",
        ),
    ];
    for (field, config, value) in cases {
        let (got, message) = field_of(config.validate());
        assert_eq!(got, field);
        assert!(message.contains(value), "{field}: {message}");
        let shown = config.validate().unwrap_err().to_string();
        assert!(shown.contains(&format!("`{field}`")), "{shown}");
    }
    // 0 is allowed where it means "no guard".
    ExtractionConfig {
        noise_floor: 0.0,
        min_ratio: 0.0,
        move_threshold: 0.0,
        ..base
    }
    .validate()
    .unwrap();
}

#[test]
fn regressor_config_errors_name_the_field_and_value() {
    let base = RegressorConfig::default();
    let cases: Vec<(&str, RegressorConfig, &str)> = vec![
        (
            "hidden_layers",
            RegressorConfig {
                hidden_layers: 0,
                ..base.clone()
            },
            "0",
        ),
        (
            "hidden_units",
            RegressorConfig {
                hidden_units: 0,
                ..base.clone()
            },
            "0",
        ),
        (
            "learning_rate",
            RegressorConfig {
                learning_rate: -1e-3,
                ..base.clone()
            },
            "-0.001",
        ),
        (
            "batch_size",
            RegressorConfig {
                batch_size: 0,
                ..base.clone()
            },
            "0",
        ),
        (
            "iterations",
            RegressorConfig {
                iterations: 0,
                ..base.clone()
            },
            "0",
        ),
        (
            "min_std",
            RegressorConfig {
                min_std: 0.0,
                ..base.clone()
            },
            "0",
        ),
    ];
    for (field, config, value) in cases {
        let (got, message) = field_of(config.validate());
        assert_eq!(got, field);
        assert!(message.contains(value), "{field}: {message}");
        // The constructor refuses it the same way.
        match SubgoalRegressor::new(&config, 3, 1, 3, 0, Device::Cpu) {
            Err(SubgoalError::Config { field: f, .. }) => assert_eq!(f, field),
            Err(e) => panic!("{field}: {e}"),
            Ok(_) => panic!("{field}: accepted"),
        }
    }
    for (field, sizes) in [
        ("input_dim", (0, 1, 3)),
        ("num_subgoals", (3, 0, 3)),
        ("goal_dim", (3, 1, 0)),
    ] {
        match SubgoalRegressor::new(&base, sizes.0, sizes.1, sizes.2, 0, Device::Cpu) {
            Err(SubgoalError::Config { field: f, message }) => {
                assert_eq!(f, field);
                assert!(message.contains('0'), "{message}");
            }
            Err(e) => panic!("{field}: {e}"),
            Ok(_) => panic!("{field}: accepted"),
        }
    }
}
