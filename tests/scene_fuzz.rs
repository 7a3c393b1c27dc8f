//! Mutated scene files never panic the loader: they load (and build a simulation) or
//! are refused with an error. Property test over every shipped scene, each mutated
//! one to four times (numbers replaced by edge values, bytes deleted, inserted or
//! duplicated, lines swapped).
//!
//! CI runs 5 000 cases (about a second). The full check, 100 000 cases:
//! `SCOUR_FUZZ_CASES=100000 cargo test --release --test scene_fuzz -- --nocapture`.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use proptest::prelude::*;
use scour::prelude::*;

fn shipped_scenes() -> Vec<(PathBuf, String)> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut scenes = Vec::new();
    for dir in [root.clone(), root.join("stability")] {
        let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "ron"))
            .collect();
        paths.sort();
        for path in paths {
            let text = std::fs::read_to_string(&path).unwrap();
            scenes.push((path, text));
        }
    }
    scenes
}

/// One edit of a scene's text; positions are taken modulo the text's length.
#[derive(Clone, Debug)]
enum Mutation {
    /// Replaces the k-th number with `value`.
    Number(usize, &'static str),
    /// Deletes `len` bytes at a position.
    Delete(usize, usize),
    /// Inserts a string at a position.
    Insert(usize, &'static str),
    /// Duplicates `len` bytes at a position.
    Duplicate(usize, usize),
    /// Swaps two lines.
    SwapLines(usize, usize),
}

const VALUES: [&str; 16] = [
    "0",
    "-1",
    "1",
    "0.0",
    "1e-9",
    "1e9",
    "1e308",
    "-1e-300",
    "0.5",
    "3.1",
    "NaN",
    "inf",
    "-inf",
    "99999999999999999999",
    "2",
    "0.001",
];
const INSERTS: [&str; 10] = ["(", ")", "[", "]", ",", ":", "\"", "Some(", "x: 1,", "\n"];

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), 0..VALUES.len()).prop_map(|(k, v)| Mutation::Number(k, VALUES[v])),
        1 => (any::<usize>(), 1..40usize).prop_map(|(at, len)| Mutation::Delete(at, len)),
        1 => (any::<usize>(), 0..INSERTS.len()).prop_map(|(at, s)| Mutation::Insert(at, INSERTS[s])),
        1 => (any::<usize>(), 1..80usize).prop_map(|(at, len)| Mutation::Duplicate(at, len)),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
    ]
}

/// The byte position `at` modulo the length, moved back to a character boundary.
fn boundary(text: &str, at: usize) -> usize {
    let mut at = at % (text.len() + 1);
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    at
}

fn apply(text: &str, mutation: &Mutation) -> String {
    match *mutation {
        Mutation::Number(k, value) => {
            let numbers: Vec<(usize, usize)> = number_spans(text);
            if numbers.is_empty() {
                return text.to_owned();
            }
            let (start, end) = numbers[k % numbers.len()];
            format!("{}{value}{}", &text[..start], &text[end..])
        }
        Mutation::Delete(at, len) => {
            let start = boundary(text, at);
            let end = boundary(text, (start + len).min(text.len()));
            let end = end.max(start);
            format!("{}{}", &text[..start], &text[end..])
        }
        Mutation::Insert(at, insert) => {
            let at = boundary(text, at);
            format!("{}{insert}{}", &text[..at], &text[at..])
        }
        Mutation::Duplicate(at, len) => {
            let start = boundary(text, at);
            let end = boundary(text, (start + len).min(text.len())).max(start);
            format!("{}{}{}", &text[..end], &text[start..end], &text[end..])
        }
        Mutation::SwapLines(a, b) => {
            let mut lines: Vec<&str> = text.lines().collect();
            let (a, b) = (a % lines.len(), b % lines.len());
            lines.swap(a, b);
            lines.join("\n")
        }
    }
}

/// Byte spans of the numeric literals of `text`.
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut spans = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let starts = bytes[i].is_ascii_digit()
            && (i == 0 || !(bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_'));
        if starts {
            let start = if i > 0 && bytes[i - 1] == b'-' {
                i - 1
            } else {
                i
            };
            let mut end = i;
            while end < bytes.len()
                && (bytes[end].is_ascii_digit() || matches!(bytes[end], b'.' | b'e' | b'-'))
            {
                end += 1;
            }
            spans.push((start, end));
            i = end;
        } else {
            i += 1;
        }
    }
    spans
}

fn cases() -> u32 {
    std::env::var("SCOUR_FUZZ_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(5000)
}

#[test]
fn mutated_scenes_load_or_are_refused_without_panic() {
    use proptest::test_runner::{Config, TestRunner};
    let scenes = shipped_scenes();
    let registry = Registry::with_builtin_effects();
    let (loaded, refused) = (AtomicUsize::new(0), AtomicUsize::new(0));
    let mut runner = TestRunner::new(Config {
        cases: cases(),
        failure_persistence: None,
        ..Config::default()
    });
    let strategy = (any::<usize>(), prop::collection::vec(mutation(), 1..5));
    let outcome = runner.run(&strategy, |(scene, mutations)| {
        let (path, text) = &scenes[scene % scenes.len()];
        let mutated = mutations.iter().fold(text.clone(), |t, m| apply(&t, m));
        if let Ok(path) = std::env::var("SCOUR_FUZZ_CURRENT") {
            // Where a case that never returns can be found.
            std::fs::write(path, &mutated).unwrap();
        }
        // Small scenes only, so that 100 000 cases take seconds: the budget check
        // refuses the rest, which is what it is for.
        let result = SceneSource::parse(path, mutated)
            .map(|mut source| {
                source.scene.numerics.max_particles =
                    source.scene.numerics.max_particles.min(200_000.0);
                source
            })
            .map_err(BuildError::from)
            .and_then(|source| Simulation::new(source, &registry));
        match result {
            Ok(_) => loaded.fetch_add(1, Ordering::Relaxed),
            Err(error) => {
                prop_assert!(!error.to_string().is_empty());
                refused.fetch_add(1, Ordering::Relaxed)
            }
        };
        Ok(())
    });
    println!(
        "{} mutated scenes: {} loaded, {} refused with an error, none panicked",
        cases(),
        loaded.load(Ordering::Relaxed),
        refused.load(Ordering::Relaxed)
    );
    if let Err(failure) = outcome {
        panic!("{failure}");
    }
}

#[test]
fn number_spans_find_the_literals() {
    let text = "a: 1.5e-3, b: -2, name_2: \"x\", c: (0.0, 10)";
    let found: Vec<&str> = number_spans(text)
        .iter()
        .map(|&(s, e)| &text[s..e])
        .collect();
    assert_eq!(found, ["1.5e-3", "-2", "0.0", "10"]);
}
