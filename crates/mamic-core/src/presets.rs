//! Per-scene training presets (`assets/presets/`): what `mamic train <scene>` runs when no
//! `--config` is given. A scene's preset is the built-in defaults, overlaid by
//! `recipe.toml` (the recipe all scenes share), overlaid by `<scene>.toml`; both files
//! use the schema of a run's `config.toml`. They are compiled into the binary, so a run
//! does not depend on the directory it is started from.
use crate::config::TrainConfig;
use crate::error::{CoreError, Result};

/// The recipe every scene's preset starts from.
const RECIPE: (&str, &str) = (
    "assets/presets/recipe.toml",
    include_str!("../../../assets/presets/recipe.toml"),
);

/// One file per scene, named after it (a test holds that every scene has one).
const SCENE_PRESETS: [(&str, &str); 9] = [
    ("reach", include_str!("../../../assets/presets/reach.toml")),
    ("push", include_str!("../../../assets/presets/push.toml")),
    ("slide", include_str!("../../../assets/presets/slide.toml")),
    (
        "pick_and_place",
        include_str!("../../../assets/presets/pick_and_place.toml"),
    ),
    (
        "push_hard",
        include_str!("../../../assets/presets/push_hard.toml"),
    ),
    (
        "slide_hard",
        include_str!("../../../assets/presets/slide_hard.toml"),
    ),
    (
        "push_far",
        include_str!("../../../assets/presets/push_far.toml"),
    ),
    (
        "slide_far",
        include_str!("../../../assets/presets/slide_far.toml"),
    ),
    (
        "receptor",
        include_str!("../../../assets/presets/receptor.toml"),
    ),
];

/// The names of the scenes that have a preset.
pub fn scenes_with_presets() -> impl Iterator<Item = &'static str> {
    SCENE_PRESETS.iter().map(|(name, _)| *name)
}

/// The preset of a scene (see the module doc).
pub fn preset(scene: &str) -> Result<TrainConfig> {
    let Some((_, text)) = SCENE_PRESETS.iter().find(|(name, _)| *name == scene) else {
        return Err(CoreError::Config {
            origin: "command line".into(),
            message: format!(
                "field `scene.name`: unknown scene {scene:?} (`mamic scenes` lists them)"
            ),
        });
    };
    let origin = format!("assets/presets/{scene}.toml");
    let mut tree = parse_table(RECIPE.1, RECIPE.0)?;
    overlay(&mut tree, parse_table(text, &origin)?);
    let config = TrainConfig::from_toml(
        &toml::to_string(&tree).expect("a table serialises"),
        &origin,
    )?;
    if config.scene.name != scene {
        return Err(CoreError::Config {
            origin,
            message: format!(
                "field `scene.name`: {:?}, but the file is the preset of {scene:?}",
                config.scene.name
            ),
        });
    }
    Ok(config)
}

fn parse_table(text: &str, origin: &str) -> Result<toml::Table> {
    toml::from_str(text).map_err(|e| CoreError::Config {
        origin: origin.into(),
        message: e
            .to_string()
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" "),
    })
}

/// Writes `top` over `base`, section by section (a field of `top` replaces the same field
/// of `base`; the fields `top` does not name are kept).
fn overlay(base: &mut toml::Table, top: toml::Table) {
    for (key, value) in top {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(t)) => overlay(b, t),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_scene_has_a_preset_that_names_it() {
        let names: Vec<&str> = scenes_with_presets().collect();
        for kind in mamic_sim::SceneKind::ALL {
            assert!(
                names.contains(&kind.name()),
                "{} has no preset",
                kind.name()
            );
            assert_eq!(preset(kind.name()).unwrap().scene.name, kind.name());
        }
        assert_eq!(names.len(), mamic_sim::SceneKind::ALL.len());
    }

    #[test]
    fn a_preset_is_the_recipe_over_the_defaults() {
        let push = preset("push").unwrap();
        let defaults = TrainConfig::default();
        assert_eq!(
            (
                push.run.workers,
                push.ddpg.batch_size,
                push.run.torch_threads
            ),
            (8, 2048, 2)
        );
        // What neither file names keeps its default.
        assert_eq!(push.ddpg.gamma, defaults.ddpg.gamma);
        assert_eq!(push.replay, defaults.replay);
        assert_eq!(
            push.schedule.cycles_per_epoch,
            defaults.schedule.cycles_per_epoch
        );
    }

    #[test]
    fn an_unknown_scene_has_no_preset() {
        let err = preset("pusj").unwrap_err().to_string();
        assert!(err.contains("scene.name") && err.contains("pusj"), "{err}");
    }

    #[test]
    fn overlay_replaces_fields_and_keeps_the_rest() {
        let mut base: toml::Table = toml::from_str("[a]\nx = 1\ny = 2\n[b]\nz = 3").unwrap();
        overlay(&mut base, toml::from_str("[a]\ny = 5\n[c]\nw = 6").unwrap());
        let expected: toml::Table =
            toml::from_str("[a]\nx = 1\ny = 5\n[b]\nz = 3\n[c]\nw = 6").unwrap();
        assert_eq!(base, expected);
    }
}
