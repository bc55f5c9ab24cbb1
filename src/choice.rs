//! Enums chosen by name, on the command line and in files: the methods, the back ends, the
//! light-tree builders.
//!
//! Each such enum writes its names once, in `fn name(self) -> &'static str`, with a line of help
//! per value (`fn help`), any other names it accepts (`fn aliases`) and `const ALL`;
//! [`named_choice!`](crate::choice::named_choice) derives the rest from them: `Display`,
//! `FromStr`, serde as its name, and clap's `ValueEnum`, from which `--help` lists the values.

/// Implement `Display`, `FromStr`, `Serialize`, `Deserialize` and `clap::ValueEnum` for `$t`
/// from its `name`, `help`, `aliases` and `ALL`; `$what` names the kind of choice in errors.
macro_rules! named_choice {
    ($t:ty, $what:literal) => {
        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl clap::ValueEnum for $t {
            fn value_variants<'a>() -> &'a [Self] {
                &Self::ALL
            }

            fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
                Some(
                    clap::builder::PossibleValue::new(self.name())
                        .help(self.help())
                        .aliases(self.aliases().iter().copied()),
                )
            }
        }

        impl std::str::FromStr for $t {
            type Err = String;
            fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
                <Self as clap::ValueEnum>::from_str(s, false).map_err(|_| {
                    let names: Vec<&str> = Self::ALL.iter().map(|v| v.name()).collect();
                    format!(
                        "unknown {} '{s}' (expected one of: {})",
                        $what,
                        names.join(", ")
                    )
                })
            }
        }

        impl serde::Serialize for $t {
            fn serialize<S: serde::Serializer>(
                &self,
                s: S,
            ) -> std::result::Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }

        impl<'de> serde::Deserialize<'de> for $t {
            fn deserialize<D: serde::Deserializer<'de>>(
                d: D,
            ) -> std::result::Result<Self, D::Error> {
                let s = String::deserialize(d)?;
                s.parse().map_err(serde::de::Error::custom)
            }
        }
    };
}

pub(crate) use named_choice;
