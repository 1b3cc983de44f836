//! The physics soak, short: random actions and random resets in every scene, with every
//! per-step promise checked (finite observations, no object under the table or out of the
//! world, bounded speeds) and the first episodes replayed bit for bit. The long version
//! is `mamic bench soak` (10^5 steps per scene; docs/reliability.md).
use mamic_sim::soak::soak_all;

#[test]
fn every_scene_survives_random_actions_and_replays_identically() {
    for report in soak_all(2_000, 17).unwrap() {
        assert_eq!(report.violation, None, "{report:?}");
        assert!(
            report.replay_identical,
            "{}: the replay differs",
            report.scene
        );
        assert_eq!(report.steps, 2_000);
    }
}
