//! Which classes of the data a protocol's test part scores, and from which horizon a class
//! drops out of the means across actions. Both change what the per-class figures average,
//! and the tables show neither by name: a class without a test take is simply absent, and
//! one whose test takes are short only lowers a count row.

use std::collections::BTreeMap;

use topoformer_core::datasets::protocol::action_counts;
use topoformer_core::datasets::{Protocol, Sequence};
use topoformer_core::metrics::{horizon_frames, horizon_label};

use crate::commands::metrics::clip_length;

/// A class with training takes and no test take: `eval` scores nothing of it, so it is in
/// no `per_class` report and the means across actions average the other classes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct UntestedClass {
    pub label: String,
    /// Its takes, every one of them in the training part.
    pub train_takes: usize,
    /// Why the protocol tests none of them.
    pub why: String,
}

impl UntestedClass {
    /// Its entry in `empty_classes` of the JSON report.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "class": self.label,
            "train_takes": self.train_takes,
            "why": self.why,
        })
    }
}

/// The classes of `train` that have no take in `test` under `protocol`, by label.
pub(crate) fn untested_classes(
    train: &[Sequence],
    test: &[Sequence],
    protocol: Protocol,
) -> Vec<UntestedClass> {
    let tested = action_counts(test);
    action_counts(train)
        .into_iter()
        .filter(|(label, _)| !tested.contains_key(label))
        .map(|(label, n)| UntestedClass {
            why: why_untested(protocol, n),
            label,
            train_takes: n,
        })
        .collect()
}

fn why_untested(protocol: Protocol, takes: usize) -> String {
    let its = if takes == 1 {
        "its 1 take".to_string()
    } else {
        format!("its {takes} takes")
    };
    match protocol {
        Protocol::TakesCrossTrial => format!(
            "{protocol} trains on {its} (the 7:3 rule tests a class's later takes, from 2 takes \
             of the class on)"
        ),
        Protocol::TakesSplit => format!("split.csv lists {its} for training only"),
        _ => format!("{protocol} puts {its} in training, none in testing"),
    }
}

/// `eval`'s note on `class`, where `tested` of the data's `classes` have test takes.
pub(crate) fn untested_note(
    class: &UntestedClass,
    protocol: Protocol,
    tested: usize,
    classes: usize,
) -> String {
    format!(
        "class '{}' has no test take under {protocol}: {}; eval scores nothing of it, and the \
         means across actions average {tested} of the {classes} classes",
        class.label, class.why
    )
}

/// The note on the tested classes that drop out of the means across actions at a horizon
/// that another class still reaches (each from the first horizon none of its test takes
/// reaches), or `None` when every class reaches every horizon some class does. Horizons no
/// class reaches have their own note.
pub(crate) fn dropping_out_note(test: &[Sequence], horizons: &[f32]) -> Option<String> {
    // Each class's longest test take, by duration: (frames, fps).
    let mut longest: BTreeMap<&str, (usize, f32)> = BTreeMap::new();
    for s in test {
        let take = (s.interaction.frames(), s.interaction.fps);
        longest
            .entry(s.interaction.action.as_str())
            .and_modify(|l| {
                if take.0 as f32 / take.1 > l.0 as f32 / l.1 {
                    *l = take;
                }
            })
            .or_insert(take);
    }
    let reaches =
        |&(frames, fps): &(usize, f32), h: f32| horizon_frames(h, fps).is_ok_and(|n| frames >= n);
    let dropping: Vec<String> = longest
        .iter()
        .filter_map(|(label, clip)| {
            let first = horizons.iter().copied().find(|&h| !reaches(clip, h))?;
            let others_reach = longest.values().any(|other| reaches(other, first));
            others_reach.then(|| {
                format!(
                    "'{label}' from {} s, its longest test take being {}",
                    horizon_label(first),
                    clip_length(clip.0, clip.1)
                )
            })
        })
        .collect();
    (!dropping.is_empty()).then(|| {
        format!(
            "the means across actions average fewer classes at the later horizons, a class \
             dropping out at the first its test takes do not reach: {}",
            dropping.join("; ")
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use topoformer_core::datasets::synthetic;

    /// The first `frames` frames of the synthetic handshake (15 fps), of class `action`.
    fn take(id: &str, action: &str, frames: usize) -> Sequence {
        let full = synthetic::handshake().unwrap();
        let cut = |a: &ndarray::Array3<f32>| a.slice(ndarray::s![..frames, .., ..]).to_owned();
        let interaction = topoformer_core::Interaction::new(
            full.layout,
            full.fps,
            action,
            "cut",
            cut(&full.leader),
            cut(&full.follower),
        )
        .unwrap();
        Sequence {
            id: id.to_string(),
            interaction,
        }
    }

    #[test]
    fn a_class_with_training_takes_only_is_untested_with_the_protocols_reason() {
        let train = [take("a", "greet", 10), take("b", "shove", 10)];
        let test = [take("c", "greet", 10)];
        let untested = untested_classes(&train, &test, Protocol::TakesSplit);
        assert_eq!(
            untested,
            [UntestedClass {
                label: "shove".into(),
                train_takes: 1,
                why: "split.csv lists its 1 take for training only".into(),
            }]
        );
        let note = untested_note(&untested[0], Protocol::TakesSplit, 1, 2);
        assert!(
            note.contains("class 'shove' has no test take under takes-split")
                && note.contains("average 1 of the 2 classes"),
            "{note}"
        );
        assert!(untested_classes(&train, &train, Protocol::TakesSplit).is_empty());
    }

    #[test]
    fn a_class_whose_test_takes_are_short_drops_out_where_others_go_on() {
        // 15 fps: 0.2 s is frame 3, 1.0 s frame 15, 2.0 s frame 30.
        let test = [take("a", "greet", 20), take("b", "shove", 40)];
        let note = dropping_out_note(&test, &[0.2, 1.0, 2.0]).unwrap();
        assert!(
            note.contains("'greet' from 2.0 s, its longest test take being 20 frames"),
            "{note}"
        );
        assert!(!note.contains("'shove'"), "{note}");
        // Where no class reaches a horizon, none drops out there (another note says so).
        assert_eq!(dropping_out_note(&test, &[0.2, 1.0, 4.0]), None);
    }
}
