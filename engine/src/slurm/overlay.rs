//! One merge for settings given in layers (flags over the pipeline file over defaults):
//! [`Overlay`], implemented once per kind of field, and [`overlay!`], which declares a
//! struct and derives its overlay from the same field list, so a new field is merged
//! without a line of its own.

use std::collections::BTreeMap;

/// A value given in layers: `top.over(base)` keeps what `top` sets and takes the rest from
/// `base`.
pub trait Overlay {
    /// `self` over `base`.
    fn over(self, base: Self) -> Self;
}

/// A setting: the top layer's if it has one.
impl<T> Overlay for Option<T> {
    fn over(self, base: Self) -> Self {
        self.or(base)
    }
}

/// A list (further `sbatch` arguments): the base's, then the top's.
impl<T> Overlay for Vec<T> {
    fn over(self, mut base: Self) -> Self {
        base.extend(self);
        base
    }
}

/// Settings by name (per stage): each name's layers overlaid.
impl<K: Ord, V: Overlay> Overlay for BTreeMap<K, V> {
    fn over(self, mut base: Self) -> Self {
        for (k, top) in self {
            let merged = match base.remove(&k) {
                Some(b) => top.over(b),
                None => top,
            };
            base.insert(k, merged);
        }
        base
    }
}

/// Declares a struct of layered settings and its [`Overlay`], field by field, from one
/// list: every field's type must itself be an [`Overlay`] (an `Option`, a `Vec`, a map of
/// overlays, or another such struct).
macro_rules! overlay {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* pub $field:ident: $ty:ty, )*
        }
    ) => {
        $(#[$meta])*
        pub struct $name {
            $( $(#[$fmeta])* pub $field: $ty, )*
        }

        impl $crate::slurm::overlay::Overlay for $name {
            fn over(self, base: Self) -> Self {
                $name {
                    $( $field: $crate::slurm::overlay::Overlay::over(self.$field, base.$field), )*
                }
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::Overlay;

    overlay! {
        #[derive(Debug, Clone, Default, PartialEq)]
        pub struct Layers {
            pub n: Option<u32>,
            pub args: Vec<&'static str>,
            pub per: std::collections::BTreeMap<&'static str, Option<u32>>,
        }
    }

    #[test]
    fn the_top_layer_wins_lists_add_up_and_maps_merge_per_name() {
        let base = Layers {
            n: Some(1),
            args: vec!["a"],
            per: [("x", Some(1)), ("y", Some(2))].into(),
        };
        let top = Layers {
            n: None,
            args: vec!["b"],
            per: [("y", None), ("z", Some(3))].into(),
        };
        assert_eq!(
            top.clone().over(base.clone()),
            Layers {
                n: Some(1),
                args: vec!["a", "b"],
                per: [("x", Some(1)), ("y", Some(2)), ("z", Some(3))].into(),
            }
        );
        let set = Layers {
            n: Some(7),
            ..Layers::default()
        };
        assert_eq!(set.over(base.clone()).n, Some(7));
        assert_eq!(Layers::default().over(base.clone()), base);
    }
}
