//! Test-only bridge to the Rust GLI for `tests/python/test_gli_topoly.py` (independent of the
//! Python module): reads `{"pairs": [[chain1, chain2], ...]}` from stdin, each chain a list of
//! `[x, y, z]` points, and prints `{"gli": [...], "gli_levitt": [...], "gli_f32": [...]}`:
//! the f64 GLI of every pair with the stable formula the library uses, the sum of the
//! paper's four-arcsine terms, and the f32 GLI.
//!
//! `cargo run -q -p topoformer-core --example gli_json < pairs.json`

use std::io::Read;

use topoformer_core::gli::{gli_polylines, segment_pair};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

type Chain = Vec<[f64; 3]>;

#[derive(serde::Deserialize)]
struct Input {
    pairs: Vec<(Chain, Chain)>,
}

fn levitt(p: &[[f64; 3]], q: &[[f64; 3]]) -> f64 {
    let mut total = 0.0;
    for s in p.windows(2) {
        for t in q.windows(2) {
            total += segment_pair(s[0], s[1], t[0], t[1]);
        }
    }
    total
}

fn main() -> Res<()> {
    let mut text = String::new();
    std::io::stdin().read_to_string(&mut text)?;
    let input: Input = serde_json::from_str(&text).map_err(|e| format!("stdin: {e}"))?;
    let mut gli = Vec::with_capacity(input.pairs.len());
    let mut gli_levitt = Vec::with_capacity(input.pairs.len());
    let mut gli_f32 = Vec::with_capacity(input.pairs.len());
    for (k, (p, q)) in input.pairs.iter().enumerate() {
        if p.iter().chain(q).flatten().any(|v| !v.is_finite()) {
            return Err(format!("pair {k}: non-finite coordinate").into());
        }
        gli.push(gli_polylines(p, q));
        gli_levitt.push(levitt(p, q));
        let p32: Vec<[f32; 3]> = p.iter().map(|v| v.map(|x| x as f32)).collect();
        let q32: Vec<[f32; 3]> = q.iter().map(|v| v.map(|x| x as f32)).collect();
        gli_f32.push(gli_polylines(&p32, &q32) as f64);
    }
    let out = serde_json::json!({ "gli": gli, "gli_levitt": gli_levitt, "gli_f32": gli_f32 });
    println!("{out}");
    Ok(())
}
