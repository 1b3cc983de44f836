//! Property tests of the URDF loader (issue 17's fuzzing): damage to the shipped arm's
//! URDF gives an arm or an error naming the file, never a panic.
use mamic_sim::arm_model::{ArmModel, DEFAULT_URDF};
use proptest::prelude::*;
use std::path::Path;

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
    fn a_damaged_urdf_loads_or_is_an_error_naming_the_file(
        edits in prop::collection::vec((any::<prop::sample::Index>(), prop::sample::select(vec!["", "<", ">", "\"", "-", "1e999", "nan", "0", " ", "</link>", "<joint"])), 1..6),
    ) {
        let mut text = DEFAULT_URDF.to_string();
        for (at, insert) in edits {
            // Replace a few characters at a char boundary.
            let mut i = at.index(text.len());
            while !text.is_char_boundary(i) {
                i -= 1;
            }
            let mut end = (i + 3).min(text.len());
            while !text.is_char_boundary(end) {
                end -= 1;
            }
            text.replace_range(i..end, insert);
        }
        let path = Path::new("fuzz/fetch_arm.urdf");
        if let Err(e) = ArmModel::from_urdf_str(&text, path) {
            prop_assert!(e.to_string().contains("fuzz/fetch_arm.urdf"), "{e}");
        }
    }
}
