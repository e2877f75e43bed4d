//! What both binaries' command lines share beyond `--fleet`: whether to colour stderr, and
//! the check that keeps every `--help` short.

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

/// What a person would trip over in `cmd`'s help (issue 36): a subcommand whose `--help` is
/// over 60 lines, differs from `-h` (some flag or value has a long help, which switches clap
/// to its paragraph layout), or gives a flag more than one line. Empty when all is well;
/// each binary's tests assert that.
pub fn help_problems(mut cmd: clap::Command) -> Vec<String> {
    cmd.build();
    let bin = cmd.get_name().to_string();
    let help_of = |args: &[&str]| -> Result<String, String> {
        let err = cmd
            .clone()
            .try_get_matches_from(std::iter::once(bin.as_str()).chain(args.iter().copied()))
            .err()
            .ok_or_else(|| format!("{bin} {args:?}: no help printed"))?;
        Ok(err.render().to_string())
    };
    let mut problems = Vec::new();
    match help_of(&["--help"]) {
        Ok(top) if top.lines().count() > 60 => {
            problems.push(format!("{bin} --help is over 60 lines"))
        }
        Ok(_) => {}
        Err(e) => problems.push(e),
    }
    for sub in cmd.get_subcommands().filter(|s| s.get_name() != "help") {
        let name = sub.get_name();
        let (long, short) = match (help_of(&[name, "--help"]), help_of(&[name, "-h"])) {
            (Ok(l), Ok(s)) => (l, s),
            (Err(e), _) | (_, Err(e)) => {
                problems.push(e);
                continue;
            }
        };
        let n = long.lines().count();
        if n > 60 {
            problems.push(format!("{bin} {name} --help is {n} lines:\n{long}"));
        }
        if long != short {
            problems.push(format!(
                "{bin} {name}: a long help somewhere (--help differs from -h)"
            ));
        }
        let flags = sub.get_arguments().filter(|a| !a.is_hide_set()).count();
        let flag_lines = long
            .lines()
            .filter(|l| l.trim_start().starts_with('-'))
            .count();
        if flag_lines != flags {
            problems.push(format!(
                "{bin} {name}: {flags} flags on {flag_lines} lines:\n{long}"
            ));
        }
    }
    problems
}

#[cfg(test)]
mod tests {
    use super::{color_for, help_problems};

    #[derive(Debug, clap::Parser)]
    #[command(name = "demo")]
    enum Demo {
        /// Short.
        Fine {
            /// One line.
            #[arg(long)]
            a: bool,
        },
        /// Long.
        Wordy {
            /// A flag whose help goes on.
            ///
            /// And on, in a second paragraph, which makes clap's long layout.
            #[arg(long)]
            b: bool,
        },
    }

    #[test]
    fn a_long_help_is_a_problem_and_a_short_one_is_not() {
        use clap::CommandFactory;
        let problems = help_problems(Demo::command());
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert!(problems[0].contains("demo wordy"), "{problems:?}");
    }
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
