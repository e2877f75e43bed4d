//! What both binaries' command lines share beyond `--fleet`: whether to colour stderr.

use std::ffi::OsStr;
use std::io::IsTerminal;

/// Whether a binary may write ANSI colour to stderr (its logs, its progress bar): only to a
/// terminal, and not when `NO_COLOR` is set to anything but the empty string
/// (<https://no-color.org>). A run folder's log files and a pipe get plain text.
pub fn use_color() -> bool {
    color_for(
        std::io::stderr().is_terminal(),
        std::env::var_os("NO_COLOR").as_deref(),
    )
}

/// [`use_color`]'s rule: a terminal, and `NO_COLOR` unset or empty.
pub fn color_for(is_terminal: bool, no_color: Option<&OsStr>) -> bool {
    is_terminal && no_color.is_none_or(OsStr::is_empty)
}

#[cfg(test)]
mod tests {
    use super::color_for;
    use std::ffi::OsStr;

    #[test]
    fn colour_only_on_a_terminal_without_no_color() {
        assert!(color_for(true, None));
        assert!(
            color_for(true, Some(OsStr::new(""))),
            "an empty NO_COLOR is unset"
        );
        assert!(!color_for(true, Some(OsStr::new("1"))));
        assert!(
            !color_for(true, Some(OsStr::new("0"))),
            "any value turns colour off"
        );
        assert!(!color_for(false, None), "a pipe or a file gets no escapes");
        assert!(!color_for(false, Some(OsStr::new("1"))));
    }
}
