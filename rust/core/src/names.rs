//! Enums whose values have one name each, as Python, the command line and error messages spell
//! them: the one place those names are written ([`Named::NAMES`]); `as_str` and `parse` read it.

use crate::error::{Error, Result};

/// A fieldless enum with a name per value.
pub trait Named: Copy + PartialEq + 'static {
    /// The parameter its values are given as, for errors ("partition").
    const PARAMETER: &'static str;
    /// Every value with its name, in the order errors and help list them.
    const NAMES: &'static [(&'static str, Self)];
    /// Other spellings accepted when parsing (never produced).
    const ALIASES: &'static [(&'static str, Self)] = &[];

    fn as_str(self) -> &'static str {
        Self::NAMES.iter().find(|(_, v)| *v == self).map_or("?", |(n, _)| n)
    }

    /// The value named `s`; an error naming the parameter and every name otherwise.
    fn parse(s: &str) -> Result<Self> {
        Self::NAMES
            .iter()
            .chain(Self::ALIASES)
            .find(|(n, _)| *n == s)
            .map(|(_, v)| *v)
            .ok_or_else(|| Error::Value(format!("{} must be {}, got {s:?}", Self::PARAMETER, Self::listed())))
    }

    /// `"a", "b" or "c"`.
    fn listed() -> String {
        let names: Vec<String> = Self::NAMES.iter().map(|(n, _)| format!("\"{n}\"")).collect();
        match names.split_last() {
            Some((last, [])) => last.clone(),
            Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
            None => String::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Colour {
        Red,
        Green,
        Blue,
    }
    impl Named for Colour {
        const PARAMETER: &'static str = "colour";
        const NAMES: &'static [(&'static str, Colour)] =
            &[("red", Colour::Red), ("green", Colour::Green), ("blue", Colour::Blue)];
        const ALIASES: &'static [(&'static str, Colour)] = &[("crimson", Colour::Red)];
    }

    #[test]
    fn names_round_trip_and_errors_list_them() {
        for (n, v) in Colour::NAMES {
            assert_eq!(v.as_str(), *n);
            assert_eq!(Colour::parse(n).unwrap(), *v);
        }
        assert_eq!(Colour::parse("crimson").unwrap(), Colour::Red);
        let e = Colour::parse("teal").unwrap_err().to_string();
        assert_eq!(e, "colour must be \"red\", \"green\" or \"blue\", got \"teal\"");
    }
}
