//! Loading a dataset protocol into prepared training / evaluation items.

use std::path::Path;

use topoformer_core::datasets::{self, group_of, LoadOptions, Protocol, Sequence};
use topoformer_core::{Interaction, LayoutId};

use crate::config::TopoFormerConfig;
use crate::error::{ModelError, Result};
use crate::prep::prepare;
use crate::train::{Item, SplitMix};

/// A protocol's sequences, loaded with the paper's preprocessing.
#[derive(Debug, Clone)]
pub struct ProtocolData {
    /// Skeleton layout.
    pub layout: LayoutId,
    /// Class labels (one-hot order).
    pub labels: Vec<String>,
    /// Frame rate.
    pub fps: f32,
    /// Training sequences.
    pub train: Vec<Sequence>,
    /// Test sequences.
    pub test: Vec<Sequence>,
}

/// Loads `protocol` from `root` (`LoadOptions::paper`: CHI3D resampled and scaled).
pub fn load_protocol(root: &Path, protocol: Protocol) -> Result<ProtocolData> {
    let dataset = protocol.dataset();
    let split = datasets::protocol::load_split_with(root, protocol, &LoadOptions::paper(protocol))?;
    let first = split.train.first().or(split.test.first()).ok_or_else(|| {
        ModelError::Input(format!(
            "{}: protocol {protocol:?} found no sequences",
            root.display()
        ))
    })?;
    let fps = first.interaction.fps;
    // A takes folder's layout is its files' (the core checked that they agree).
    let layout = dataset.layout().unwrap_or(first.interaction.layout);
    let labels = datasets::labels_of(dataset, split.train.iter().chain(&split.test));
    Ok(ProtocolData {
        layout,
        labels,
        fps,
        train: split.train,
        test: split.test,
    })
}

/// The class index of `action` in `labels`.
pub fn class_index(labels: &[String], action: &str) -> Result<usize> {
    labels
        .iter()
        .position(|l| l == action)
        .ok_or_else(|| ModelError::UnknownAction {
            action: action.to_string(),
            known: labels.to_vec(),
        })
}

/// Prepares one interaction (leader + follower) for the network.
pub fn item(
    id: &str,
    interaction: &Interaction,
    labels: &[String],
    config: &TopoFormerConfig,
) -> Result<Item> {
    let layout = interaction.layout.layout();
    let prepared = prepare(
        layout,
        interaction.leader.view(),
        Some(interaction.follower.view()),
        config,
    )
    .map_err(|e| ModelError::Input(format!("{id}: {e}")))?;
    Ok(Item {
        id: id.to_string(),
        prepared,
        class: class_index(labels, &interaction.action)?,
    })
}

/// Prepares every sequence.
pub fn items(seqs: &[Sequence], labels: &[String], config: &TopoFormerConfig) -> Result<Vec<Item>> {
    seqs.iter()
        .map(|s| item(&s.id, &s.interaction, labels, config))
        .collect()
}

/// Mirrored copies ([`Interaction::mirrored`]) of the sequences behind `train`, to augment
/// the training set; ids get a ` (mirrored)` suffix. Validation items are not mirrored.
pub fn mirrored_items(
    seqs: &[Sequence],
    train: &[Item],
    labels: &[String],
    config: &TopoFormerConfig,
) -> Result<Vec<Item>> {
    seqs.iter()
        .filter(|s| train.iter().any(|i| i.id == s.id))
        .map(|s| {
            item(
                &format!("{} (mirrored)", s.id),
                &s.interaction.mirrored(),
                labels,
                config,
            )
        })
        .collect()
}

/// Copies of the sequences behind `train` whose class is one of `classes`, with leader and
/// follower exchanged ([`Interaction::role_swapped`]), to augment the training set where
/// who acts is close to arbitrary (shaking hands); ids get a ` (roles swapped)` suffix.
/// Validation items are not swapped. Errors with the known labels when a class is not one.
pub fn role_swapped_sequences(
    seqs: &[Sequence],
    train: &[Item],
    labels: &[String],
    classes: &[String],
) -> Result<Vec<Sequence>> {
    for class in classes {
        class_index(labels, class)?;
    }
    Ok(seqs
        .iter()
        .filter(|s| classes.contains(&s.interaction.action))
        .filter(|s| train.iter().any(|i| i.id == s.id))
        .map(|s| Sequence {
            id: format!("{} (roles swapped)", s.id),
            interaction: s.interaction.role_swapped(),
        })
        .collect())
}

/// Splits `items` into (train, validation) with `fraction` of them (at least one when
/// `fraction > 0` and there are two or more) held out, chosen by `seed`. A class whose
/// every item the draw held out keeps its first-drawn one for training when it has two or
/// more (the model would learn nothing of it otherwise); a class of one item can still lose
/// it. Where no class lost all its items, the split is the draw's exactly (that of runs
/// before this rule, the shipped model's among them: docs/training.md, "Validation").
pub fn hold_out(mut items: Vec<Item>, fraction: f64, seed: u64) -> (Vec<Item>, Vec<Item>) {
    if fraction <= 0.0 || items.len() < 2 {
        return (items, Vec::new());
    }
    let mut val = draw_share(&mut items, fraction, seed);
    let mut emptied: Vec<usize> = val
        .iter()
        .map(|v| v.class)
        .filter(|&class| !items.iter().any(|i| i.class == class))
        .collect();
    emptied.sort_unstable();
    emptied.dedup();
    for class in emptied {
        let held: Vec<usize> = (0..val.len()).filter(|&k| val[k].class == class).collect();
        if held.len() >= 2 {
            items.push(val.remove(held[0]));
        }
    }
    items.sort_by(|a, b| a.id.cmp(&b.id));
    (items, val)
}

/// Moves `fraction` of `items` (two or more; at least one, never all), chosen by `seed`,
/// out of `items`.
fn draw_share<T>(items: &mut Vec<T>, fraction: f64, seed: u64) -> Vec<T> {
    let mut rng = SplitMix(seed ^ 0x005e_ed0f_da7a);
    rng.shuffle(items);
    let n = ((items.len() as f64 * fraction).round() as usize).clamp(1, items.len() - 1);
    items.split_off(items.len() - n)
}

/// The groups to hold out for validation by whole groups: `fraction` of the distinct
/// groups (`group_of` the `ids`: SBU's subject pairs, ExPI's couples, CHI3D's subjects, a
/// takes folder's first folders), at least one and never all, chosen by `seed`; sorted.
/// Empty for `fraction <= 0`. Fails when there are fewer than two groups.
pub fn validation_groups<'a>(
    ids: impl IntoIterator<Item = &'a str>,
    fraction: f64,
    seed: u64,
) -> Result<Vec<String>> {
    let mut groups: Vec<String> = ids.into_iter().map(|id| group_of(id).to_string()).collect();
    groups.sort();
    groups.dedup();
    if fraction <= 0.0 {
        return Ok(Vec::new());
    }
    if groups.len() < 2 {
        return Err(ModelError::Input(format!(
            "validation by groups needs training sequences of two or more groups (the first \
             folder of their ids), and there is only {groups:?}"
        )));
    }
    let mut held = draw_share(&mut groups, fraction, seed);
    held.sort();
    Ok(held)
}

/// Splits `items` into (train, validation) by whole groups, holding out every sequence of
/// the [`validation_groups`] (so that validation, like the protocols' tests, is on people or
/// recordings the training has not seen), and returns those groups too.
pub fn hold_out_groups(
    items: Vec<Item>,
    fraction: f64,
    seed: u64,
) -> Result<(Vec<Item>, Vec<Item>, Vec<String>)> {
    let held = validation_groups(items.iter().map(|i| i.id.as_str()), fraction, seed)?;
    let (val, train): (Vec<Item>, Vec<Item>) = items
        .into_iter()
        .partition(|i| held.iter().any(|g| g == group_of(&i.id)));
    Ok((train, val, held))
}

/// Splits `items` into (train, validation) with exactly the sequences `validation_ids`
/// held out, in that order (a run started from another run's weights keeps the validation
/// sequences of that run, which its weights have not seen). Errors with the first id that
/// is not among `items`.
pub fn hold_out_ids(
    items: Vec<Item>,
    validation_ids: &[String],
) -> std::result::Result<(Vec<Item>, Vec<Item>), String> {
    let (mut val, mut train): (Vec<Item>, Vec<Item>) = items
        .into_iter()
        .partition(|it| validation_ids.contains(&it.id));
    if let Some(missing) = validation_ids
        .iter()
        .find(|id| !val.iter().any(|it| &it.id == *id))
    {
        return Err(missing.clone());
    }
    val.sort_by_key(|it| validation_ids.iter().position(|id| *id == it.id));
    train.sort_by(|a, b| a.id.cmp(&b.id));
    Ok((train, val))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Items `t00`, `t01`, … of the classes `classes`, all of one prepared take (the
    /// hold-out looks at ids and classes only).
    fn items_of_classes(classes: &[usize]) -> Vec<Item> {
        let take = topoformer_core::datasets::synthetic::handshake().unwrap();
        let labels = vec![take.action.clone()];
        let config = TopoFormerConfig::paper(take.layout.layout().joint_count(), 1);
        let prepared = item("take", &take, &labels, &config).unwrap();
        classes
            .iter()
            .enumerate()
            .map(|(k, &class)| Item {
                id: format!("t{k:02}"),
                class,
                ..prepared.clone()
            })
            .collect()
    }

    /// QA s25 finding 5: the draw may hold out every take of a class; one of a class of two
    /// or more goes back to training, and a split that emptied no class is left as drawn.
    #[test]
    fn the_hold_out_keeps_a_training_take_of_every_class_of_two_or_more() {
        // Two of class 0, two of class 1, one of class 2, five of class 3.
        let classes = [0, 0, 1, 1, 2, 3, 3, 3, 3, 3];
        let all = items_of_classes(&classes);
        let mut emptied_some = false;
        for seed in 0..200 {
            for fraction in [0.3, 0.6, 0.9] {
                let ids = |v: &[Item]| v.iter().map(|i| i.id.clone()).collect::<Vec<_>>();
                let mut drawn = all.clone();
                let drawn_val = draw_share(&mut drawn, fraction, seed);
                let (train, val) = hold_out(all.clone(), fraction, seed);
                assert_eq!(train.len() + val.len(), classes.len());
                for class in [0, 1, 3] {
                    assert!(
                        train.iter().any(|i| i.class == class),
                        "seed {seed}, {fraction}: class {class} lost: {:?}",
                        ids(&val)
                    );
                }
                let no_class_emptied = [0, 1, 2, 3]
                    .iter()
                    .all(|&c| drawn.iter().any(|i| i.class == c));
                if no_class_emptied {
                    assert_eq!(ids(&val), ids(&drawn_val), "seed {seed}: left as drawn");
                } else {
                    emptied_some = true;
                    assert!(!val.is_empty());
                }
            }
        }
        assert!(
            emptied_some,
            "the draws tried include ones that empty a class"
        );
    }

    #[test]
    fn validation_by_groups_holds_out_a_share_of_the_groups_never_all() {
        let ids = [
            "a/1", "a/2", "b/1", "c/1", "c/2", "c/3", "d/1", "e/1", "f/1", "g/1",
        ];
        let held = validation_groups(ids, 0.3, 7).unwrap();
        assert_eq!(held.len(), 2, "30 % of 7 groups, rounded: {held:?}");
        assert!(held
            .iter()
            .all(|g| ["a", "b", "c", "d", "e", "f", "g"].contains(&g.as_str())));
        assert_eq!(
            held,
            validation_groups(ids, 0.3, 7).unwrap(),
            "the seed decides"
        );
        let seeds: std::collections::BTreeSet<Vec<String>> = (0..20)
            .map(|seed| validation_groups(ids, 0.3, seed).unwrap())
            .collect();
        assert!(seeds.len() > 1, "other seeds hold out other groups");
        assert_eq!(
            validation_groups(ids, 0.01, 1).unwrap().len(),
            1,
            "at least one"
        );
        assert_eq!(
            validation_groups(ids, 0.99, 1).unwrap().len(),
            6,
            "never all"
        );
        assert!(validation_groups(ids, 0.0, 1).unwrap().is_empty());
        let one = validation_groups(["a/1", "a/2"], 0.5, 1).unwrap_err();
        assert!(one.to_string().contains("two or more groups"), "{one}");
    }
}
