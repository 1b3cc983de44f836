//! Property tests of the checkpoint reader (issue 17's fuzzing): random bytes and random
//! damage to a real checkpoint are refused with an error naming the file, never a panic.
use mamic_nn::checkpoint::{Array, Checkpoint};
use proptest::prelude::*;
use std::path::PathBuf;

fn sample_bytes() -> Vec<u8> {
    let mut ck = Checkpoint::new();
    ck.put(
        "net.0.weight",
        &[3, 4],
        Array::F32((0..12).map(|i| i as f32 * 0.5).collect()),
    );
    ck.put_flat("stats.sum", Array::F64(vec![1.0, -2.0, 1e300]));
    ck.put("flags", &[2], Array::Bool(vec![true, false]));
    ck.put_meta(
        "trainer",
        serde_json::json!({"kind": "latest", "epochs": 3}),
    );
    ck.to_bytes()
}

fn scratch_file(case: &str) -> PathBuf {
    std::env::temp_dir().join(format!(
        "mamic-fuzz-ck-{}-{case}.safetensors",
        std::process::id()
    ))
}

fn check(bytes: &[u8], case: &str) -> Result<(), TestCaseError> {
    let path = scratch_file(case);
    std::fs::write(&path, bytes).unwrap();
    let result = Checkpoint::load(&path);
    std::fs::remove_file(&path).ok();
    if let Err(e) = result {
        prop_assert!(e.to_string().contains(&path.display().to_string()), "{e}");
    }
    Ok(())
}

/// The cases are the same every run (CI repeatable); PROPTEST_RNG_SEED=N explores others.
fn seed() -> proptest::test_runner::RngSeed {
    let n = std::env::var("PROPTEST_RNG_SEED")
        .ok()
        .and_then(|s| s.parse().ok());
    proptest::test_runner::RngSeed::Fixed(n.unwrap_or(17))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, rng_seed: seed(), failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_are_refused_naming_the_file(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        check(&bytes, "random")?;
    }

    #[test]
    fn a_damaged_checkpoint_is_refused_or_whole(
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in any::<prop::sample::Index>(),
        truncate in any::<bool>(),
    ) {
        let mut bytes = sample_bytes();
        for (at, value) in edits {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        if truncate {
            bytes.truncate(cut.index(bytes.len()));
        }
        check(&bytes, "damaged")?;
    }
}
