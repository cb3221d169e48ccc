//! One definition per named concept: [`named!`] turns a list of `Variant = "name"` pairs
//! into an enum with its names, parsing, `Display`, serde (as the name) and the list of
//! values, so a name is spelled once and every error lists the valid ones. A pair may end
//! with `if <cfg>` (`Dummy = "dummy" if test`): the value exists only in builds where
//! `#[cfg(<cfg>)]` holds.

/// A name that is not one of a concept's values.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} `{got}`, expected one of {}", expected.join(", "))]
pub struct UnknownName {
    /// The concept (`estimator`, `env`, ...).
    pub what: &'static str,
    /// What was written.
    pub got: String,
    /// The valid names.
    pub expected: &'static [&'static str],
}

/// Deserialises a value from its name through `FromStr`, inside the deserializer's own
/// call, so a YAML loader that locates errors by node places an unknown name at its value.
pub struct ParseVisitor<T>(std::marker::PhantomData<T>);

impl<T> ParseVisitor<T> {
    /// The visitor.
    pub fn new() -> Self {
        ParseVisitor(std::marker::PhantomData)
    }
}

impl<T> Default for ParseVisitor<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T> serde::de::Visitor<'_> for ParseVisitor<T>
where
    T: std::str::FromStr,
    T::Err: std::fmt::Display,
{
    type Value = T;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a name")
    }

    fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<T, E> {
        s.parse().map_err(E::custom)
    }
}

/// What every [`named!`] enum offers, for code generic over them (the CLI's parsers).
pub trait Named: Sized + Copy + 'static {
    /// Every name, in declaration order.
    const NAMES: &'static [&'static str];
    /// The value of a name, if it is one.
    fn from_name(s: &str) -> Option<Self>;
}

/// Declares a named enum. See the module doc.
macro_rules! named {
    (
        $(#[$meta:meta])*
        pub enum $ty:ident ($what:literal) {
            $( $(#[$vmeta:meta])* $variant:ident = $name:literal $(if $cfg:meta)? ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum $ty {
            $( $(#[cfg($cfg)])? $(#[$vmeta])* $variant ),*
        }

        impl $ty {
            /// Every value, in declaration order.
            pub const ALL: &'static [$ty] = &[$( $(#[cfg($cfg)])? $ty::$variant ),*];
            /// Every name, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$( $(#[cfg($cfg)])? $name ),*];

            /// The name users write.
            pub fn name(self) -> &'static str {
                match self { $( $(#[cfg($cfg)])? $ty::$variant => $name, )* }
            }

            /// The value of a name, if it is one.
            pub fn from_name(s: &str) -> Option<$ty> {
                match s { $( $(#[cfg($cfg)])? $name => Some($ty::$variant), )* _ => None }
            }
        }

        impl $crate::names::Named for $ty {
            const NAMES: &'static [&'static str] = $ty::NAMES;
            fn from_name(s: &str) -> Option<$ty> {
                $ty::from_name(s)
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl std::str::FromStr for $ty {
            type Err = $crate::names::UnknownName;
            fn from_str(s: &str) -> std::result::Result<$ty, Self::Err> {
                $ty::from_name(s).ok_or_else(|| $crate::names::UnknownName {
                    what: $what,
                    got: s.to_string(),
                    expected: $ty::NAMES,
                })
            }
        }

        impl serde::Serialize for $ty {
            fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }

        impl<'de> serde::Deserialize<'de> for $ty {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<$ty, D::Error> {
                d.deserialize_str($crate::names::ParseVisitor::<$ty>::new())
            }
        }
    };
}

#[cfg(test)]
mod tests {
    named! {
        /// A test concept.
        pub enum Colour ("colour") {
            /// Red.
            Red = "red",
            /// Dark blue.
            DarkBlue = "dark-blue",
            /// Only in builds with `cfg(any())`, i.e. none.
            Never = "never" if any(),
        }
    }

    #[test]
    fn names_parse_print_and_serialise_alike() {
        for &c in Colour::ALL {
            assert_eq!(c.name().parse::<Colour>().unwrap(), c);
            assert_eq!(serde_json::to_string(&c).unwrap(), format!("\"{c}\""));
            assert_eq!(
                serde_json::from_str::<Colour>(&format!("\"{c}\"")).unwrap(),
                c
            );
        }
        let e = "green".parse::<Colour>().unwrap_err().to_string();
        assert_eq!(e, "unknown colour `green`, expected one of red, dark-blue");
        assert!(
            "never".parse::<Colour>().is_err(),
            "a value its cfg leaves out"
        );
        assert!(serde_json::from_str::<Colour>("\"green\"").is_err());
    }
}
