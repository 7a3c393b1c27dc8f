//! The repository as a user's fresh clone sees it: nothing reads outside it, every
//! link of the README and of `docs/` resolves, every scene and study the docs name
//! loads, the architecture page's schedule is the one `scour check` prints, and the
//! engine's modules import one another in layers, without circles.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use common::repo_path;

/// Every file below `dir` (relative to the repository) whose name ends in `suffix`,
/// sorted; build outputs and hidden folders left out.
fn files_under(dir: &str, suffix: &str) -> Vec<PathBuf> {
    fn walk(dir: &Path, suffix: &str, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') || name == "target" {
                continue;
            }
            if path.is_dir() {
                walk(&path, suffix, out);
            } else if name.ends_with(suffix) {
                out.push(path);
            }
        }
    }
    let mut out = Vec::new();
    walk(&repo_path(dir), suffix, &mut out);
    out.sort();
    out
}

/// The Markdown pages a user reads: the README, the changelog and every page of
/// `docs/`, `scenes/` and `data/`.
fn pages() -> Vec<PathBuf> {
    let mut pages = vec![repo_path("README.md"), repo_path("CHANGELOG.md")];
    for dir in ["docs", "scenes", "data"] {
        pages.extend(files_under(dir, ".md"));
    }
    pages
}

/// The text of a Markdown page without its fenced code blocks and inline code spans:
/// what a renderer turns into links.
fn prose(markdown: &str) -> String {
    let mut out = String::new();
    let mut fenced = false;
    for line in markdown.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            out.push('\n');
            continue;
        }
        if !fenced {
            // Inline code spans: drop what lies between pairs of backticks.
            for (k, part) in line.split('`').enumerate() {
                if k % 2 == 0 {
                    out.push_str(part);
                }
            }
        }
        out.push('\n');
    }
    out
}

/// The relative link and image targets of a Markdown page (`[..](target)`,
/// `![..](target)`, `<img src="target">`), with the line they are on; web links and
/// in-page anchors left out, fragments and titles cut off.
fn relative_targets(markdown: &str) -> Vec<(usize, String)> {
    let mut targets = Vec::new();
    for (n, line) in prose(markdown).lines().enumerate() {
        let mut push = |raw: &str| {
            let target = raw.split_whitespace().next().unwrap_or_default();
            let target = target.split('#').next().unwrap_or_default();
            let web = ["http:", "https:", "mailto:"]
                .iter()
                .any(|scheme| target.starts_with(scheme));
            if !target.is_empty() && !web {
                targets.push((n + 1, target.to_owned()));
            }
        };
        let mut rest = line;
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            let end = after.find(')').unwrap_or(after.len());
            push(&after[..end]);
            rest = &after[end..];
        }
        let mut rest = line;
        while let Some(at) = rest.find("src=\"") {
            let after = &rest[at + 5..];
            let end = after.find('"').unwrap_or(after.len());
            push(&after[..end]);
            rest = &after[end..];
        }
    }
    targets
}

/// `file:line: target` for every relative target of `page` that names no file or
/// folder.
fn broken_links(page: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(page).unwrap_or_else(|e| panic!("{}: {e}", page.display()));
    let dir = page.parent().unwrap();
    relative_targets(&text)
        .into_iter()
        .filter(|(_, target)| !dir.join(target).exists())
        .map(|(line, target)| format!("{}:{line}: {target}", page.display()))
        .collect()
}

#[test]
fn every_relative_link_and_image_of_the_readme_and_docs_resolves() {
    let pages = pages();
    assert!(pages.len() >= 8, "pages found: {pages:?}");
    let broken: Vec<String> = pages.iter().flat_map(|page| broken_links(page)).collect();
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

/// The check above can fail: a page with one good and two broken links is reported
/// with exactly the broken ones, by line.
#[test]
fn the_link_check_reports_a_deliberately_broken_link() {
    let dir = common::scratch_dir("repository_links");
    std::fs::write(dir.join("present.md"), "here\n").unwrap();
    let page = dir.join("page.md");
    std::fs::write(
        &page,
        "A [good link](present.md#section) and [a web one](https://example.org).\n\
         `[not a link](in_code.md)`\n\
         ```text\n[in a block](block.md)\n```\n\
         A [broken one](missing.md) and ![a figure](figures/missing.svg \"title\").\n\
         <img src=\"also_missing.png\" width=\"50%\">\n",
    )
    .unwrap();
    let broken = broken_links(&page);
    let expected = [
        format!("{}:6: missing.md", page.display()),
        format!("{}:6: figures/missing.svg", page.display()),
        format!("{}:7: also_missing.png", page.display()),
    ];
    assert_eq!(broken, expected);
}

/// The part of the tree that a clone's code lives in: the engine, the models, the
/// tools, the tests and CI.
fn code_files() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for dir in ["src", "systems", "tools", "tests", ".ci"] {
        for suffix in [".rs", ".py", ".sh", ".ron", ".toml", "run"] {
            files.extend(files_under(dir, suffix));
        }
    }
    files.extend(files_under(".ci", ""));
    files.sort();
    files.dedup();
    files
}

/// Regression: `tests/dam_break.rs` read the reference data from a folder beside the
/// repository that only this project's CI has, and a user's clone failed there.
#[test]
fn no_code_reads_a_path_outside_the_repository() {
    // Spelt in pieces, so that this file does not find itself.
    let outside = [
        concat!("..", "/shared"),
        concat!("..", "\\shared"),
        concat!("/work", "/"),
        concat!("/root", "/"),
    ];
    let mut found = Vec::new();
    for file in code_files() {
        let Ok(text) = std::fs::read_to_string(&file) else {
            continue;
        };
        for (n, line) in text.lines().enumerate() {
            if let Some(pattern) = outside.iter().find(|p| line.contains(*p)) {
                found.push(format!(
                    "{}:{}: {pattern}: {}",
                    file.display(),
                    n + 1,
                    line.trim()
                ));
            }
        }
    }
    assert!(
        found.is_empty(),
        "code reads outside the repository (copy the data into data/, naming its source):\n{}",
        found.join("\n")
    );
}

/// Every `scenes/….ron` and `tools/studies/….ron` that the README or a docs page
/// names, as a set of paths relative to the repository.
fn named_in_docs(prefix: &str) -> BTreeSet<String> {
    let mut named = BTreeSet::new();
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        let mut rest = text.as_str();
        while let Some(at) = rest.find(prefix) {
            let tail = &rest[at..];
            let end = tail
                .find(|c: char| !(c.is_ascii_alphanumeric() || "_/.-".contains(c)))
                .unwrap_or(tail.len());
            let name = tail[..end].trim_end_matches('.');
            if name.ends_with(".ron") {
                named.insert(name.to_owned());
            }
            rest = &tail[end..];
        }
    }
    named
}

#[test]
fn every_scene_the_docs_name_passes_scour_check() {
    let scenes = named_in_docs("scenes/");
    assert!(scenes.len() >= 10, "scenes named: {scenes:?}");
    for scene in &scenes {
        let output = Command::new(env!("CARGO_BIN_EXE_scour"))
            .args(["check", scene])
            .current_dir(repo_path(""))
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "scour check {scene}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
}

#[test]
fn every_study_the_docs_name_and_every_shipped_study_loads_and_its_points_build() {
    let studies = named_in_docs("tools/studies/");
    assert!(studies.len() >= 5, "studies named: {studies:?}");
    let root = repo_path("");
    let shipped: BTreeSet<String> = files_under("tools/studies", ".ron")
        .iter()
        .map(|f| {
            f.strip_prefix(&root)
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    let unnamed: Vec<&String> = shipped.difference(&studies).collect();
    assert!(
        unnamed.is_empty(),
        "shipped studies no page names: {unnamed:?}"
    );
    // Every point of every study builds: a parameter path, an enum variant or an
    // added effect that a change of the scenes broke is found here, not on a cluster.
    let registry = scour::plugin::Registry::with_builtin_effects();
    for study in &studies {
        scour::study::check(&repo_path(study), &registry)
            .unwrap_or_else(|e| panic!("{study}: {e:#}"));
    }
}

/// The lines between `<!-- begin: NAME -->` and `<!-- end: NAME -->` of a page, inside
/// its fenced block.
fn marked_block(page: &str, name: &str) -> Vec<String> {
    let text = std::fs::read_to_string(repo_path(page)).unwrap();
    let begin = format!("<!-- begin: {name} -->");
    let end = format!("<!-- end: {name} -->");
    let start = text
        .find(&begin)
        .unwrap_or_else(|| panic!("{page} has no `{begin}`"));
    let stop = text[start..]
        .find(&end)
        .unwrap_or_else(|| panic!("{page} has no `{end}`"));
    text[start + begin.len()..start + stop]
        .lines()
        .filter(|l| !l.trim_start().starts_with("```") && !l.trim().is_empty())
        .map(str::to_owned)
        .collect()
}

#[test]
fn the_architecture_pages_schedule_is_what_scour_check_prints_for_weir_case_2() {
    let output = Command::new(env!("CARGO_BIN_EXE_scour"))
        .args(["check", "scenes/weir_case2.ron"])
        .current_dir(repo_path(""))
        .output()
        .unwrap();
    assert!(output.status.success());
    let printed = String::from_utf8(output.stdout).unwrap();
    let systems: Vec<String> = printed
        .lines()
        .skip_while(|l| *l != "systems:")
        .skip(1)
        .map(str::to_owned)
        .collect();
    assert!(systems.len() > 20, "{printed}");
    assert_eq!(
        marked_block("docs/architecture.md", "weir_case2 schedule"),
        systems,
        "docs/architecture.md's schedule differs from `scour check scenes/weir_case2.ron`"
    );
}

/// The top-level modules of `src/` that each module names through `crate::…`
/// (comments and doc comments left out; `use crate::{a, b}` counted too).
fn module_imports() -> BTreeMap<String, BTreeSet<String>> {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let root = repo_path("src");
    for file in files_under("src", ".rs") {
        let relative = file.strip_prefix(&root).unwrap();
        let module = relative
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy()
            .trim_end_matches(".rs")
            .to_owned();
        if module == "lib" || module == "main" {
            continue;
        }
        let text = std::fs::read_to_string(&file).unwrap();
        let code: String = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .collect::<Vec<_>>()
            .join("\n");
        let edges = graph.entry(module.clone()).or_default();
        let mut rest = code.as_str();
        while let Some(at) = rest.find("crate::") {
            let tail = &rest[at + "crate::".len()..];
            let names: Vec<&str> = if let Some(group) = tail.strip_prefix('{') {
                let end = group.find('}').unwrap_or(group.len());
                group[..end]
                    .split(',')
                    .map(|item| item.trim().split("::").next().unwrap_or_default())
                    .collect()
            } else {
                let end = tail
                    .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                    .unwrap_or(tail.len());
                vec![&tail[..end]]
            };
            for name in names {
                let is_module = name.chars().next().is_some_and(|c| c.is_ascii_lowercase());
                if is_module && name != module && name != "prelude" {
                    edges.insert(name.to_owned());
                }
            }
            rest = tail;
        }
    }
    graph
}

/// A circle of imports in `graph`, if it has one.
fn find_circle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|n| n == node) {
            let mut circle = path[at..].to_vec();
            circle.push(node.to_owned());
            return Some(circle);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_owned());
        for next in graph.get(node).into_iter().flatten() {
            if let Some(circle) = visit(next, graph, path, done) {
                return Some(circle);
            }
        }
        path.pop();
        done.insert(node.to_owned());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|node| visit(node, graph, &mut Vec::new(), &mut done))
}

#[test]
fn the_engines_modules_import_one_another_in_layers() {
    let graph = module_imports();
    assert!(
        graph["simulation"].contains("run_info") && graph["recorder"].contains("run_info"),
        "the import scan found too little: {graph:?}"
    );
    if let Some(circle) = find_circle(&graph) {
        panic!("src/ imports in a circle: {}", circle.join(" → "));
    }
}

/// The circle finder can fail: it finds a circle of three.
#[test]
fn the_circle_finder_finds_a_circle() {
    let graph: BTreeMap<String, BTreeSet<String>> =
        [("a", "b"), ("b", "c"), ("c", "a"), ("d", "a")]
            .into_iter()
            .map(|(from, to)| (from.to_owned(), BTreeSet::from([to.to_owned()])))
            .collect();
    assert_eq!(
        find_circle(&graph),
        Some(vec!["a".into(), "b".into(), "c".into(), "a".into()])
    );
}
