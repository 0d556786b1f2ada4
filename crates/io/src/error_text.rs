//! An error and its causes as one line, for the programs' last words.
//!
//! Most library errors print their source inside their own message (`x.toml: cannot read:
//! No such file…`) and name it as their `source()` too, so printing the chain (anyhow's
//! `{:#}`) says the reason twice. Here each cause is said once: one whose text an outer
//! message already holds is left out. Every program of the workspace ends with this.

use std::error::Error;

/// `top` and its causes, `: `-joined, each said once.
pub fn error_text(top: &(dyn Error + 'static)) -> String {
    let mut out = String::new();
    let mut cause = Some(top);
    while let Some(e) = cause {
        let text = e.to_string();
        if !text.is_empty() && !out.contains(&text) {
            if !out.is_empty() {
                out.push_str(": ");
            }
            out.push_str(&text);
        }
        cause = e.source();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct Outer(std::io::Error, bool);
    impl std::fmt::Display for Outer {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            if self.1 {
                write!(f, "x.toml: cannot read: {}", self.0)
            } else {
                write!(f, "x.toml: cannot read")
            }
        }
    }
    impl Error for Outer {
        fn source(&self) -> Option<&(dyn Error + 'static)> {
            Some(&self.0)
        }
    }

    #[test]
    fn a_cause_is_said_once_whether_or_not_the_outer_message_holds_it() {
        let gone = || std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        assert_eq!(
            error_text(&Outer(gone(), true)),
            "x.toml: cannot read: no such file"
        );
        assert_eq!(
            error_text(&Outer(gone(), false)),
            "x.toml: cannot read: no such file"
        );
    }
}
