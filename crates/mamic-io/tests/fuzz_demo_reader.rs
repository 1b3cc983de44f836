//! Property tests of the demonstrations' MCAP reader (issue 17's fuzzing): damage to a real
//! demo file is refused with an error naming the file, never a panic.
use mamic_io::demo_io::{read_demos, write_demos};
use mamic_sim::expert::{expert_for, run_episode};
use mamic_sim::{FetchEnv, SceneConfig, SceneKind};
use proptest::prelude::*;
use std::path::PathBuf;
use std::sync::OnceLock;

/// Two push demonstrations as written by `mamic demo`.
fn demo_bytes() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let mut env = FetchEnv::new(SceneConfig::new(SceneKind::Push));
        let mut expert = expert_for(SceneKind::Push);
        let demos: Vec<_> = (0..2)
            .map(|s| run_episode(&mut env, expert.as_mut(), s).unwrap())
            .collect();
        let path = scratch_file("source");
        write_demos(&path, &demos).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).ok();
        bytes
    })
}

fn scratch_file(case: &str) -> PathBuf {
    std::env::temp_dir().join(format!(
        "mamic-fuzz-demo-{}-{case}.mcap",
        std::process::id()
    ))
}

/// The cases are the same every run (CI repeatable); PROPTEST_RNG_SEED=N explores others.
fn seed() -> proptest::test_runner::RngSeed {
    let n = std::env::var("PROPTEST_RNG_SEED")
        .ok()
        .and_then(|s| s.parse().ok());
    proptest::test_runner::RngSeed::Fixed(n.unwrap_or(17))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1024, rng_seed: seed(), failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn a_damaged_demo_file_is_refused_naming_it_or_reads(
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
        cut in any::<prop::sample::Index>(),
        truncate in any::<bool>(),
    ) {
        let mut bytes = demo_bytes().to_vec();
        for (at, value) in edits {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        if truncate {
            bytes.truncate(cut.index(bytes.len()));
        }
        let path = scratch_file("damaged");
        std::fs::write(&path, &bytes).unwrap();
        // On a thread, so that a reader that never returns fails the case (and leaves the
        // file for a person) instead of hanging the suite.
        let reading = path.clone();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || tx.send(read_demos(&reading)).ok());
        let Ok(result) = rx.recv_timeout(std::time::Duration::from_secs(20)) else {
            let kept = std::env::temp_dir().join("mamic-fuzz-demo-hang.mcap");
            std::fs::copy(&path, &kept).ok();
            return Err(TestCaseError::fail(format!("read_demos did not return within 20 s; the file is {}", kept.display())));
        };
        std::fs::remove_file(&path).ok();
        if let Err(e) = result {
            prop_assert!(e.to_string().contains(&path.display().to_string()), "{e}");
        }
    }
}
