//! [`named_enum!`]: the one way a setting spelled as a word becomes a Rust enum.

/// An enum whose variants are spelled as words in flags, files and JSON: it gets `name()`,
/// `ALL` (every variant, in declaration order), `Display` (the name), `FromStr` (from the
/// name; anything else is the error `unknown WHAT 'x' (a, b or c)`), and serde as that word,
/// with the same error (so a `config.toml` names the line and key of a bad one).
///
/// ```
/// ganglion_common::named_enum! {
///     /// A colour.
///     #[derive(Clone, Copy, Debug, PartialEq, Eq)]
///     pub enum Colour("colour") {
///         Red = "red",
///         Green = "green",
///     }
/// }
/// assert_eq!("green".parse::<Colour>(), Ok(Colour::Green));
/// assert_eq!(Colour::Red.to_string(), "red");
/// assert_eq!(
///     "blue".parse::<Colour>(),
///     Err("unknown colour 'blue' (red or green)".to_string())
/// );
/// ```
#[macro_export]
macro_rules! named_enum {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident($what:literal) {
            $($(#[$vmeta:meta])* $variant:ident = $spelled:literal),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        $vis enum $name {
            $($(#[$vmeta])* $variant),+
        }

        impl $name {
            /// Every variant, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// The word that spells this variant.
            pub fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $spelled),+
                }
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl ::std::str::FromStr for $name {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                match s {
                    $($spelled => Ok($name::$variant),)+
                    other => Err(format!(
                        "unknown {} '{other}' ({})",
                        $what,
                        $crate::names::one_of(&[$($spelled),+])
                    )),
                }
            }
        }

        impl $crate::names::__serde::Serialize for $name {
            fn serialize<S: $crate::names::__serde::Serializer>(
                &self,
                s: S,
            ) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }

        impl<'de> $crate::names::__serde::Deserialize<'de> for $name {
            fn deserialize<D: $crate::names::__serde::Deserializer<'de>>(
                d: D,
            ) -> Result<Self, D::Error> {
                let s = <String as $crate::names::__serde::Deserialize>::deserialize(d)?;
                s.parse().map_err(<D::Error as $crate::names::__serde::de::Error>::custom)
            }
        }
    };
}

#[doc(hidden)]
pub use serde as __serde;

/// `a`, `a or b`, `a, b or c`: the choices an error offers.
pub fn one_of(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => (*one).to_string(),
        [rest @ .., last] => format!("{} or {last}", rest.join(", ")),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn choices_read_as_a_list() {
        assert_eq!(super::one_of(&["a"]), "a");
        assert_eq!(super::one_of(&["a", "b"]), "a or b");
        assert_eq!(super::one_of(&["a", "b", "c"]), "a, b or c");
    }
}
