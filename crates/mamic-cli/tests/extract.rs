//! `mamic extract` through the real binary (every file written, F loads back and
//! predicts, the CSVs and the picture are what they say; bad input is a clear error that
//! changes nothing) and the cache of F (`prepare_subgoal_model`: made once, then reused
//! without work).
use mamic_cli::extract::{
    prepare_subgoal_model, prepare_subgoal_model_with, Prepared, SubgoalSpec, ERROR_FILE,
    FIGURE_FILE, MODEL_FILE, SIGNALS_FILE, STATS_FILE,
};
use mamic_nn::Checkpoint;
use mamic_sim::SceneConfig;
use mamic_subgoals::{SubgoalModel, SubgoalSpace};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use tch::Device;

mod common;
use common::*;

fn scratch(name: &str) -> PathBuf {
    common::scratch("mamic-extract", name)
}

/// 24 receptor demonstrations (seeds 0..24), written once per test process.
fn receptor_demos() -> &'static Path {
    static DEMOS: OnceLock<PathBuf> = OnceLock::new();
    DEMOS.get_or_init(|| {
        let path = scratch("demos").join("receptor.mcap");
        let out = mamic(&[
            "demo",
            "receptor",
            "--episodes",
            "24",
            "-o",
            path.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        path
    })
}

/// `mamic extract` of the receptor demonstrations with two sub-goals into `dir`; its
/// standard output.
fn extract_receptor_k2(dir: &Path) -> String {
    ok(&mamic(&[
        "extract",
        receptor_demos().to_str().unwrap(),
        "--subgoals",
        "2",
        "-o",
        dir.to_str().unwrap(),
    ]))
}

/// A CSV's header and rows, each cell as text.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text
        .lines()
        .map(|l| l.split(',').map(String::from).collect());
    let header: Vec<String> = lines.next().unwrap();
    let rows: Vec<Vec<String>> = lines.collect();
    for row in &rows {
        assert_eq!(row.len(), header.len(), "{}: {row:?}", path.display());
    }
    (header, rows)
}

fn number(cell: &str) -> f64 {
    cell.parse()
        .unwrap_or_else(|_| panic!("`{cell}` is not a number"))
}

#[test]
fn extract_writes_f_the_tables_and_the_figure() {
    let dir = scratch("full").join("out");
    let stdout = extract_receptor_k2(&dir);
    assert!(stdout.contains("receptor"), "{stdout}");

    // F loads back, says what its outputs are, and predicts sub-goals over the table.
    let model = SubgoalModel::load(&dir.join(MODEL_FILE), Device::Cpu).unwrap();
    assert_eq!(model.info.scene, "receptor");
    assert_eq!(model.num_subgoals(), 2);
    assert_eq!(model.info.demos, 24);
    assert_eq!(
        model.info.train_demos + model.info.held_out_demos,
        model.info.complete_demos
    );
    // The first peak is the lift (the gripper holds the block, which has not moved yet),
    // the second the block at the receptor.
    assert_eq!(
        model.info.spaces,
        [SubgoalSpace::Other, SubgoalSpace::Achieved]
    );
    assert_eq!(model.info.space_names, ["gripper", "object"]);
    let demos = mamic_io::read_demos(receptor_demos()).unwrap();
    let first = &demos[0];
    let subgoals = model
        .subgoals(&first.observations[0], &first.desired_goals[0])
        .unwrap();
    assert_eq!(subgoals.len(), 2);
    for g in &subgoals {
        assert!(
            (1.0..1.7).contains(&g[0]) && (0.3..1.2).contains(&g[1]) && (0.3..1.0).contains(&g[2]),
            "{g:?}"
        );
    }
    assert!(model
        .subgoals(&first.observations[0][..10], &[0.0; 3])
        .is_err());

    // The statistics: one row per sub-goal, then `any`; the receptor column.
    let (header, rows) = csv(&dir.join(STATS_FILE));
    assert_eq!(
        header,
        [
            "subgoal",
            "f_space",
            "found_share",
            "gripper_share",
            "object_share",
            "mean_step",
            "mean_x",
            "mean_y",
            "mean_z",
            "std_x",
            "std_y",
            "std_z",
            "receptor_5cm_share"
        ]
    );
    assert_eq!(rows.len(), 3);
    assert_eq!(
        (
            rows[0][0].as_str(),
            rows[1][0].as_str(),
            rows[2][0].as_str()
        ),
        ("1", "2", "any")
    );
    assert_eq!(
        (rows[0][1].as_str(), rows[1][1].as_str()),
        ("gripper", "object")
    );
    for row in &rows[..2] {
        let shares = [2, 3, 4, 12].map(|c| number(&row[c]));
        assert!(shares.iter().all(|s| (0.0..=1.0).contains(s)), "{row:?}");
        assert!((shares[1] + shares[2] - 1.0).abs() < 1e-3, "{row:?}");
        assert!((1.0..50.0).contains(&number(&row[5])), "{row:?}");
    }
    // The second sub-goal lies at the receptor in most demonstrations.
    assert!(number(&rows[1][12]) >= 0.8, "{rows:?}");
    assert!(number(&rows[2][12]) >= number(&rows[1][12]));

    // F's error against the training-set size: the same held-out set, ending with all
    // training demonstrations, whose error is the one F's file records.
    let (header, rows) = csv(&dir.join(ERROR_FILE));
    assert_eq!(
        header,
        [
            "train_demos",
            "held_out_demos",
            "mean_error_m",
            "subgoal_1_error_m",
            "subgoal_2_error_m"
        ]
    );
    let sizes: Vec<usize> = rows.iter().map(|r| r[0].parse().unwrap()).collect();
    assert_eq!(sizes, [10, model.info.train_demos]);
    assert!(rows
        .iter()
        .all(|r| r[1] == model.info.held_out_demos.to_string()));
    let last = rows.last().unwrap();
    for (cell, recorded) in last[3..].iter().zip(&model.info.held_out_error) {
        assert!(
            (number(cell) - recorded).abs() < 1e-5,
            "{cell} vs {recorded}"
        );
    }

    // Fig. 4: a 3 x 3 grid of plots, one column per demonstration.
    let decoder = png::Decoder::new(std::fs::File::open(dir.join(FIGURE_FILE)).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut pixels = vec![0; reader.output_buffer_size()];
    let frame = reader.next_frame(&mut pixels).unwrap();
    assert_eq!((frame.width, frame.height), (1200, 900));
    // The peaks are marked in red.
    let red = mamic_io::signal_plot::MARK_COLOR;
    assert!(pixels[..frame.buffer_size()]
        .chunks_exact(3)
        .any(|p| p == red));

    // Its numbers: three demonstrations' states in order, at most K = 2 chosen peaks in
    // each (and some in the file), the ratio in [0, 1], the dense reward at most 0.
    let (header, rows) = csv(&dir.join(SIGNALS_FILE));
    assert_eq!(
        header,
        ["demo_seed", "state", "dense_reward", "reward_gradient", "gradient_ratio", "chosen_peak"]
    );
    let mut seeds: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
    seeds.dedup();
    assert_eq!(seeds.len(), 3, "{seeds:?}");
    assert!(rows.iter().any(|r| r[5] == "1"), "no chosen peak");
    for seed in seeds {
        let demo: Vec<&Vec<String>> = rows.iter().filter(|r| r[0] == seed).collect();
        let states: Vec<usize> = demo.iter().map(|r| r[1].parse().unwrap()).collect();
        assert_eq!(states, (0..demo.len()).collect::<Vec<_>>());
        let peaks = demo.iter().filter(|r| r[5] == "1").count();
        assert!(peaks <= 2, "demonstration {seed}: {peaks} peaks");
        assert!(demo.iter().all(|r| (0.0..=1.0).contains(&number(&r[4])) && number(&r[2]) <= 0.0));
    }
    std::fs::remove_dir_all(dir.parent().unwrap()).ok();
}

#[test]
fn extract_is_deterministic() {
    let root = scratch("twice");
    let mut models = Vec::new();
    for name in ["a", "b"] {
        let dir = root.join(name);
        extract_receptor_k2(&dir);
        let files =
            [STATS_FILE, ERROR_FILE, FIGURE_FILE, SIGNALS_FILE].map(|f| std::fs::read(dir.join(f)).unwrap());
        // The same tensors and metadata (the file's header lists its metadata in no
        // fixed order).
        models.push((files, Checkpoint::load(&dir.join(MODEL_FILE)).unwrap()));
    }
    assert!(models[0] == models[1]);
    std::fs::remove_dir_all(root).ok();
}

#[test]
fn bad_input_is_an_error_naming_it_and_changes_nothing() {
    let root = scratch("bad");
    let demos = receptor_demos().to_str().unwrap().to_string();
    let out = root.join("out");
    let out_s = out.to_str().unwrap().to_string();
    let run = |args: &[&str]| mamic(&[&["extract"], args].concat());

    let missing = root.join("missing.mcap");
    let err = refused(&run(&[missing.to_str().unwrap(), "-o", &out_s]));
    assert!(err.contains("missing.mcap"), "{err}");

    let text = root.join("notes.mcap");
    std::fs::write(&text, "not a recording").unwrap();
    let err = refused(&run(&[text.to_str().unwrap(), "-o", &out_s]));
    assert!(err.contains("notes.mcap"), "{err}");

    let err = refused(&run(&[&demos, "--subgoals", "0", "-o", &out_s]));
    assert!(err.contains("--subgoals 0"), "{err}");
    let err = refused(&run(&[&demos, "--subgoals", "40", "-o", &out_s]));
    assert!(err.contains("--subgoals 40"), "{err}");
    let err = refused(&run(&[&demos, "--subgoals=-1", "-o", &out_s]));
    assert!(err.contains("--subgoals"), "{err}");
    assert!(!out.exists(), "nothing is written for bad input");

    let file = root.join("a_file");
    std::fs::write(&file, "keep me").unwrap();
    let err = refused(&run(&[&demos, "-o", file.to_str().unwrap()]));
    assert!(
        err.contains("a_file") && err.contains("not a directory"),
        "{err}"
    );
    assert_eq!(std::fs::read(&file).unwrap(), b"keep me");

    // An extraction already there is kept unless --force.
    ok(&run(&[&demos, "-o", &out_s]));
    let before = std::fs::read(out.join(MODEL_FILE)).unwrap();
    let stats_before = std::fs::read(out.join(STATS_FILE)).unwrap();
    let err = refused(&run(&[&demos, "--subgoals", "2", "-o", &out_s]));
    assert!(err.contains("--force") && err.contains(&out_s), "{err}");
    assert!(std::fs::read(out.join(MODEL_FILE)).unwrap() == before);
    assert!(std::fs::read(out.join(STATS_FILE)).unwrap() == stats_before);
    ok(&run(&[&demos, "--subgoals", "2", "-o", &out_s, "--force"]));
    let model = SubgoalModel::load(&out.join(MODEL_FILE), Device::Cpu).unwrap();
    assert_eq!(model.num_subgoals(), 2);
    std::fs::remove_dir_all(root).ok();
}

#[test]
fn the_cache_makes_f_once_and_then_only_returns_its_path() {
    let root = scratch("cache");
    let spec = SubgoalSpec::new(SceneConfig::from_name("push").unwrap(), 1, 20, 3);
    let first = prepare_subgoal_model_with(&spec, &root, false).unwrap();
    let dir = root.join(spec.dir_name());
    assert!(spec.dir_name().starts_with("push-k1-n20-seed3-"));
    assert_eq!(
        first,
        Prepared {
            model: dir.join(MODEL_FILE),
            generated_demos: true,
            trained: true
        }
    );
    let demos = mamic_io::read_demos(&dir.join("demos.mcap")).unwrap();
    assert_eq!(demos.len(), 20);
    assert_eq!(demos[0].seed, 3);
    let made = Checkpoint::load(&first.model).unwrap();

    // Second call: the same path, no work, nothing rewritten.
    let modified = std::fs::metadata(&first.model).unwrap().modified().unwrap();
    let second = prepare_subgoal_model_with(&spec, &root, false).unwrap();
    assert_eq!(
        second,
        Prepared {
            model: first.model.clone(),
            generated_demos: false,
            trained: false
        }
    );
    assert_eq!(
        std::fs::metadata(&first.model).unwrap().modified().unwrap(),
        modified
    );
    let path = prepare_subgoal_model(&spec.scene, 1, &root, 20, 3, false).unwrap();
    assert_eq!(path, first.model);

    // Other settings are another cache entry.
    let other = SubgoalSpec::new(spec.scene.clone(), 1, 20, 4);
    assert_ne!(other.dir_name(), spec.dir_name());
    let mut tuned = spec.clone();
    tuned.extraction.min_ratio = 3.0;
    assert_ne!(tuned.dir_name(), spec.dir_name());

    // A lost (or corrupt) F is made again from the cached demonstrations, bit for bit.
    std::fs::write(&first.model, b"truncated").unwrap();
    let third = prepare_subgoal_model_with(&spec, &root, false).unwrap();
    assert_eq!((third.generated_demos, third.trained), (false, true));
    assert!(Checkpoint::load(&first.model).unwrap() == made);
    std::fs::remove_dir_all(root).ok();
}
