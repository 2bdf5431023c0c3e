//! docs/adding-a-backend.md shows this crate's code: each `<!-- template: FILE REGION -->`
//! marker in the page is followed by a code block equal to the lines between
//! `// doc:begin REGION` and `// doc:end REGION` in FILE, and every region of the crate is
//! shown. Fails, naming the region, when either side changes alone.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeSet;
use std::path::Path;

const CRATE: &str = env!("CARGO_MANIFEST_DIR");

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// The lines between the markers of `region` in `file`.
fn region(file: &str, region: &str) -> String {
    let text = read(&Path::new(CRATE).join(file));
    let begin = format!("// doc:begin {region}\n");
    let end = format!("// doc:end {region}\n");
    let start = text
        .find(&begin)
        .unwrap_or_else(|| panic!("{file} has no `{}`", begin.trim()))
        + begin.len();
    let stop = text[start..]
        .find(&end)
        .unwrap_or_else(|| panic!("{file} has no `{}`", end.trim()));
    text[start..start + stop].to_string()
}

/// Every (file, region) the crate marks.
fn marked_regions() -> BTreeSet<(String, String)> {
    let mut out = BTreeSet::new();
    for dir in ["src", "tests"] {
        let entries = std::fs::read_dir(Path::new(CRATE).join(dir)).unwrap();
        for entry in entries {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let file = format!("{dir}/{}", path.file_name().unwrap().to_string_lossy());
            for line in read(&path).lines() {
                if let Some(name) = line.strip_prefix("// doc:begin ") {
                    out.insert((file.clone(), name.trim().to_string()));
                }
            }
        }
    }
    out
}

#[test]
fn every_code_block_of_the_walk_through_is_the_template_s_code() {
    let doc_path = Path::new(CRATE).join("../../docs/adding-a-backend.md");
    let doc = read(&doc_path);
    let mut shown = BTreeSet::new();
    let mut rest = doc.as_str();
    while let Some(at) = rest.find("<!-- template: ") {
        let after = &rest[at + "<!-- template: ".len()..];
        let close = after.find(" -->").expect("an unclosed template marker");
        let mut words = after[..close].split_whitespace();
        let (file, name) = (words.next().unwrap(), words.next().unwrap());
        let block = after[close..]
            .strip_prefix(" -->\n```rust\n")
            .unwrap_or_else(|| panic!("marker {file} {name} is not followed by a rust block"));
        let end = block.find("```").expect("an unclosed code block");
        let want = region(file, name);
        assert!(
            block[..end] == want,
            "docs/adding-a-backend.md's block for {file} `{name}` differs from the code; \
             copy the region between the doc:begin/doc:end markers into the page"
        );
        shown.insert((file.to_string(), name.to_string()));
        rest = &block[end..];
    }
    let missing: Vec<_> = marked_regions().difference(&shown).cloned().collect();
    assert!(
        missing.is_empty(),
        "regions the page does not show: {missing:?}"
    );
    assert!(shown.len() >= 7, "only {} regions shown", shown.len());
}
