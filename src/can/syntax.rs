//! The syntax tree of DBC text, with the texts of the comment statements (`CM_`) set aside
//! while `can-dbc` parses the rest: its grammar reads a quoted string one character at a
//! time, and the comments are about half of a documented DBC's text (of the embedded one's
//! parse, about half the instructions). Each `CM_` line's text is replaced by `""` before the
//! parse and put back into the comment it produced after it, so the tree is the one the whole
//! text gives, by construction: the grammar sees the same tokens on the same lines. Text
//! where that cannot be guaranteed (a string over several lines, an escaped quote, a `CM_`
//! statement not at the start of its line) is parsed whole.

use can_dbc::{Comment, Dbc};

use super::dbc::DbcError;

/// The syntax tree of DBC text; `file` names it in the error.
pub(crate) fn syntax(text: &str, file: &str) -> Result<Dbc, DbcError> {
    if let Some((short, texts)) = without_comment_texts(text) {
        if let Ok(mut dbc) = Dbc::try_from(short.as_str()) {
            if restore(&mut dbc.comments, texts) {
                return Ok(dbc);
            }
        }
    }
    whole(text, file)
}

/// The syntax tree of the whole text, as `can-dbc` parses it (and its error).
pub(crate) fn whole(text: &str, file: &str) -> Result<Dbc, DbcError> {
    Dbc::try_from(text).map_err(|e| DbcError::Parse {
        file: file.to_string(),
        detail: e.to_string(),
    })
}

/// The text with every `CM_` line's quoted string emptied, and those strings in order;
/// `None` when the text has a string that is not on one line or a `CM_` statement that
/// does not start its line.
fn without_comment_texts(text: &str) -> Option<(String, Vec<&str>)> {
    if text.contains('\\') {
        return None;
    }
    let mut short = String::with_capacity(text.len());
    let mut texts = Vec::new();
    for line in text.split_inclusive('\n') {
        let quotes = line.bytes().filter(|&b| b == b'"').count();
        if quotes % 2 != 0 {
            return None;
        }
        let trimmed = line.trim_start();
        // A line of `CM_` alone is a symbol of the `NS_` list, never a statement.
        if !trimmed.starts_with("CM_") || trimmed.trim_end() == "CM_" {
            short.push_str(line);
            continue;
        }
        if trimmed.len() != line.len() || quotes != 2 {
            return None;
        }
        let open = line.find('"')?;
        let close = open + 1 + line[open + 1..].find('"')?;
        short.push_str(&line[..=open]);
        short.push_str(&line[close..]);
        texts.push(&line[open + 1..close]);
    }
    Some((short, texts))
}

/// Put the set-aside texts back into the comments, which must be one per `CM_` line, each
/// with an empty text; `false` when they are not.
fn restore(comments: &mut [Comment], texts: Vec<&str>) -> bool {
    if comments.len() != texts.len() {
        return false;
    }
    for (c, t) in comments.iter_mut().zip(texts) {
        let slot = match c {
            Comment::Node { comment, .. }
            | Comment::Message { comment, .. }
            | Comment::Signal { comment, .. }
            | Comment::EnvVar { comment, .. }
            | Comment::Plain { comment } => comment,
        };
        if !slot.is_empty() {
            return false;
        }
        t.clone_into(slot);
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The DBC files of the repository (compiled in: the core does no I/O).
    const FILES: [(&str, &str); 16] = [
        ("tvgw.dbc", include_str!("../../dbc/tvgw.dbc")),
        (
            "chassis.dbc",
            include_str!("../../dbc/examples/oem/chassis.dbc"),
        ),
        (
            "powertrain.dbc",
            include_str!("../../dbc/examples/oem/powertrain.dbc"),
        ),
        (
            "fd_long_names.dbc",
            include_str!("../../tests/fixtures/fd_long_names.dbc"),
        ),
        ("float.dbc", include_str!("../../tests/fixtures/float.dbc")),
        ("long.dbc", include_str!("../../tests/fixtures/long.dbc")),
        (
            "motorola_signed.dbc",
            include_str!("../../tests/fixtures/motorola_signed.dbc"),
        ),
        (
            "multiplexed.dbc",
            include_str!("../../tests/fixtures/multiplexed.dbc"),
        ),
        (
            "oem_style.dbc",
            include_str!("../../tests/fixtures/oem_style.dbc"),
        ),
        (
            "vector_style.dbc",
            include_str!("../../tests/fixtures/vector_style.dbc"),
        ),
        (
            "overlap.dbc",
            include_str!("../../tests/fixtures/invalid/overlap.dbc"),
        ),
        (
            "mux_overlap.dbc",
            include_str!("../../tests/fixtures/invalid/mux_overlap.dbc"),
        ),
        (
            "truncated.dbc",
            include_str!("../../fuzz/seeds/dbc_parse/truncated.dbc"),
        ),
        (
            "missing_colon.dbc",
            include_str!("../../fuzz/seeds/dbc_parse/missing_colon.dbc"),
        ),
        (
            "three_messages_every_section.dbc",
            include_str!("../../fuzz/seeds/dbc_parse/three_messages_every_section.dbc"),
        ),
        (
            "whole_network_short_comments.dbc",
            include_str!("../../fuzz/seeds/dbc_parse/whole_network_short_comments.dbc"),
        ),
    ];

    /// Every DBC of the repository: the tree with the comment texts set aside is the whole
    /// text's (or the error is the same), and the shortcut is taken where it should be.
    #[test]
    fn the_tree_is_the_whole_texts() {
        let mut shortcuts = 0;
        for (f, text) in FILES {
            shortcuts += usize::from(without_comment_texts(text).is_some());
            match (syntax(text, f), whole(text, f)) {
                (Ok(a), Ok(b)) => assert_eq!(a, b, "{f}"),
                (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string(), "{f}"),
                (a, b) => panic!("{f}: {:?} against {:?}", a.is_ok(), b.is_ok()),
            }
        }
        assert!(without_comment_texts(crate::can::dbc::EMBEDDED_DBC).is_some());
        assert!(shortcuts >= 8, "{shortcuts}");
    }

    #[test]
    fn texts_it_cannot_vouch_for_are_parsed_whole() {
        let many_lines = "VERSION \"\"\n\nCM_ \"one\ntwo\";\n";
        assert!(without_comment_texts(many_lines).is_none());
        let escaped = "VERSION \"\"\n\nCM_ \"a \\\" b\";\n";
        assert!(without_comment_texts(escaped).is_none());
        let indented = "VERSION \"\"\n\n  CM_ \"x\";\n";
        assert!(without_comment_texts(indented).is_none());
        for text in [many_lines, escaped, indented] {
            let a = syntax(text, "t.dbc").map_err(|e| e.to_string());
            let b = whole(text, "t.dbc").map_err(|e| e.to_string());
            assert_eq!(a, b, "{text}");
        }
        // Set aside and put back: a node, a message and a signal comment.
        let text = "VERSION \"\"\n\nBU_: A\nBO_ 1 M: 8 A\n SG_ S : 0|8@1+ (1,0) [0|255] \"\" A\n\n\
                    CM_ BU_ A \"node\";\nCM_ BO_ 1 \"msg\";\nCM_ SG_ 1 S \"sig\";\n";
        let (short, texts) = without_comment_texts(text).unwrap();
        assert_eq!(texts, ["node", "msg", "sig"]);
        assert!(short.contains("CM_ SG_ 1 S \"\";"));
        assert_eq!(
            syntax(text, "t.dbc").unwrap(),
            whole(text, "t.dbc").unwrap()
        );
    }

    proptest! {
        /// Whatever a one-line comment holds (any character but a quote, a backslash or a
        /// line break: those texts are parsed whole), setting it aside gives the whole
        /// text's tree, or the whole text's error: the shortcut is never more lenient.
        #[test]
        fn any_comment_text_gives_the_whole_texts_tree(
            m in "[^\"\\\\\n]{0,24}",
            sig in "[^\"\\\\\n]{0,24}",
        ) {
            let text = format!(
                "VERSION \"\"\n\nBU_: A\nBO_ 1 M: 8 A\n SG_ S : 0|8@1+ (1,0) [0|255] \"\" A\n\n\
                 CM_ BO_ 1 \"{m}\";\nCM_ SG_ 1 S \"{sig}\";\n"
            );
            let a = syntax(&text, "t.dbc").map_err(|e| e.to_string());
            let b = whole(&text, "t.dbc").map_err(|e| e.to_string());
            prop_assert_eq!(a, b);
        }
    }
}
