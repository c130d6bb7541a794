//! Does a person's Kinect body — the median length of each bone over a take — tell who the
//! person is? If it did, a model could recognise the follower's body from the people it has
//! seen; AME counts that body (docs/results.md, "What limits AME on SBU").
//!
//! `cargo run --release -p topoformer-core --example sbu_body_identity -- ../shared/data/sbu-kinect`
//!
//! Every take is read with its file's person 1 as "leader" (the order of the file's
//! columns, not the annotated actor), and each person's body is standardised per bone over
//! all of them. Then, nearest neighbour by body:
//! - among the other takes of the same subject pair: how often the nearest body is the one
//!   in the same file position (the same person, in the same recording set-up);
//! - among the takes of every *other* subject pair: how often the nearest body's subject is
//!   the person's own. The dataset does not say which of `sXXsYY`'s subjects is the file's
//!   person 1, so both readings are counted; a body that identifies people scores well
//!   above the most frequent subject's share under one of them;
//! - on InterFormer's test takes: how often the training take nearest by the leader's body
//!   is of the same two people (InterFormer's test pairs are its training pairs in the other
//!   order), against that share of the training takes.

use std::collections::BTreeMap;
use std::path::PathBuf;

use topoformer_core::body;
use topoformer_core::datasets::protocol::{enumerate, split_refs, Protocol, SequenceRef};
use topoformer_core::datasets::{sbu, Dataset};

/// Both people of one take: the subject pair (`s01s02`) and each file position's body.
struct Take {
    id: String,
    pair: String,
    bodies: [Vec<f32>; 2],
}

/// The pair's two subjects, in the order of its name (`s01s02` → `01`, `02`).
fn subjects(pair: &str) -> [&str; 2] {
    [&pair[1..3], &pair[4..6]]
}

/// The same two people in either order: `s02s06` and `s06s02` give one key.
fn people(pair: &str) -> [&str; 2] {
    let mut s = subjects(pair);
    s.sort();
    s
}

fn distance(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

fn read(r: &SequenceRef) -> Take {
    let (interaction, _) =
        sbu::read_with_actor(&r.path, Some(1), &r.action, &r.id).unwrap_or_else(|e| panic!("{e}"));
    let layout = interaction.layout.layout();
    let body_of = |m: &ndarray::Array3<f32>| {
        body::bone_lengths(layout, m.view()).unwrap_or_else(|e| panic!("{}: {e}", r.id))
    };
    Take {
        id: r.id.clone(),
        pair: r.group.clone(),
        bodies: [body_of(&interaction.leader), body_of(&interaction.follower)],
    }
}

/// Standardises every bone's length over all bodies (mean 0, deviation 1), so that each
/// bone weighs the same in the distance.
fn standardise(takes: &mut [Take]) {
    let all: Vec<&Vec<f32>> = takes.iter().flat_map(|t| t.bodies.iter()).collect();
    let n = all.len() as f32;
    let bones = all[0].len();
    let mean: Vec<f32> = (0..bones)
        .map(|b| all.iter().map(|v| v[b]).sum::<f32>() / n)
        .collect();
    let deviation: Vec<f32> = (0..bones)
        .map(|b| (all.iter().map(|v| (v[b] - mean[b]).powi(2)).sum::<f32>() / n).sqrt())
        .collect();
    for t in takes.iter_mut() {
        for v in t.bodies.iter_mut() {
            for (b, x) in v.iter_mut().enumerate() {
                *x = (*x - mean[b]) / deviation[b];
            }
        }
    }
}

/// The (take, position) of the body nearest to `body` among the takes `candidates` admits.
fn nearest<'a>(
    takes: &'a [Take],
    body: &[f32],
    candidates: impl Fn(&Take) -> bool,
) -> Option<(&'a Take, usize)> {
    takes
        .iter()
        .filter(|t| candidates(t))
        .flat_map(|t| (0..2).map(move |p| (t, p)))
        .min_by(|a, b| {
            distance(&a.0.bodies[a.1], body).total_cmp(&distance(&b.0.bodies[b.1], body))
        })
}

fn percent(hits: usize, of: usize) -> String {
    format!("{hits}/{of} = {:.0} %", 100.0 * hits as f64 / of as f64)
}

fn main() {
    let root = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or("../shared/data/sbu-kinect".into()),
    );
    let refs = enumerate(&root, Dataset::Sbu).unwrap_or_else(|e| panic!("{e}"));
    let mut takes: Vec<Take> = refs.iter().map(read).collect();
    standardise(&mut takes);
    let persons = 2 * takes.len();

    let mut same_position = 0;
    let mut hits = [0, 0];
    let mut subject_counts: BTreeMap<&str, [usize; 2]> = BTreeMap::new();
    for t in &takes {
        let names = subjects(&t.pair);
        for (p, body) in t.bodies.iter().enumerate() {
            if let Some((_, q)) = nearest(&takes, body, |u| u.pair == t.pair && u.id != t.id) {
                same_position += usize::from(q == p);
            }
            let (u, q) = nearest(&takes, body, |u| people(&u.pair) != people(&t.pair))
                .expect("more than one subject pair");
            let other = subjects(&u.pair);
            // Reading 0: the file's person 1 is the pair name's first subject; reading 1:
            // its second.
            for (reading, hit) in hits.iter_mut().enumerate() {
                let own = names[p ^ reading];
                *hit += usize::from(other[q ^ reading] == own);
                subject_counts.entry(own).or_default()[reading] += 1;
            }
        }
    }
    let most_frequent = |reading: usize| {
        subject_counts
            .values()
            .map(|c| c[reading])
            .max()
            .unwrap_or(0)
    };
    println!("{} takes, {persons} people-in-takes", takes.len());
    println!(
        "nearest body among the other takes of the same pair is the same file position: {}",
        percent(same_position, persons)
    );
    for (reading, &hit) in hits.iter().enumerate() {
        println!(
            "nearest body among the other pairs' takes is the same subject, person 1 = subject {}: {} (most frequent subject: {})",
            reading + 1,
            percent(hit, persons),
            percent(most_frequent(reading), persons)
        );
    }

    let (train, test) =
        split_refs(&root, Protocol::SbuInterformer).unwrap_or_else(|e| panic!("{e}"));
    let by_id: BTreeMap<&str, &Take> = takes.iter().map(|t| (t.id.as_str(), t)).collect();
    let train: Vec<&Take> = train.iter().map(|r| by_id[r.id.as_str()]).collect();
    let annotations =
        sbu::read_annotations(&root.join("annotations.csv")).unwrap_or_else(|e| panic!("{e}"));
    let mut same_people = 0;
    let mut chance = 0.0;
    for r in &test {
        let t = by_id[r.id.as_str()];
        let annotated = annotations
            .get(&r.id)
            .and_then(|a| a.actor)
            .expect("InterFormer's test takes have an annotated actor");
        let leader = &t.bodies[usize::from(annotated - 1)];
        let nearest_take = train
            .iter()
            .min_by(|a, b| {
                let d =
                    |u: &Take| distance(&u.bodies[0], leader).min(distance(&u.bodies[1], leader));
                d(a).total_cmp(&d(b))
            })
            .expect("training takes");
        same_people += usize::from(people(&nearest_take.pair) == people(&t.pair));
        chance += train
            .iter()
            .filter(|u| people(&u.pair) == people(&t.pair))
            .count() as f64
            / train.len() as f64;
    }
    println!(
        "InterFormer test: the training take nearest by the leader's body has the same two people: {} (expected by chance from their share of the training takes: {:.1})",
        percent(same_people, test.len()),
        chance
    );
}
