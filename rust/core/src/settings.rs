//! The build settings of a model: the one place where each setting's name, type, default, range
//! and documentation are written. The Python layer (`vdtex.Settings`), the command line's options,
//! `vdtex info` and the bindings all read [`FIELDS`] and convert through [`Value`]; nothing outside
//! this file lists the settings one by one, except the `.vdt` encoding (`model/saved.rs`) and
//! the code that uses each one.

use crate::directions::hemisphere;
use crate::directions::partition::Rule;
use crate::error::{Error, Result};
use crate::exposure::Exposure;
use crate::gpu::raster::SUPERSAMPLE_RANGE;
use crate::names::Named;
use crate::outliers::Outliers;
use crate::pyramid::fill::Weighting;
use crate::pyramid::splat::Strength;
use std::fmt;

/// n of the n×n hemisphere arrays, or "auto".
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HemisphereSize {
    /// n from the views' spacing at each build ([`crate::model::Model::hemisphere`]).
    Auto,
    Fixed(u32),
}

/// The default level-of-detail bias (see `benches/README.md`, "Held-out scores").
pub const DEFAULT_LOD_BIAS: f32 = 1.75;

/// A setting's value as Python and the command line give it.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    None,
    Bool(bool),
    Int(i128),
    Float(f64),
    Name(String),
    List(Vec<f64>),
}

impl fmt::Display for Value {
    /// As Python would print it (errors quote what the user wrote).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::None => write!(f, "None"),
            Value::Bool(b) => write!(f, "{}", if *b { "True" } else { "False" }),
            Value::Int(i) => write!(f, "{i}"),
            Value::Float(x) => write!(f, "{x}"),
            Value::Name(s) => write!(f, "{s:?}"),
            Value::List(v) => {
                let items: Vec<String> = v.iter().map(|x| x.to_string()).collect();
                write!(f, "({})", items.join(", "))
            }
        }
    }
}

/// The values a setting's range allows, beyond its type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Range {
    /// Whatever the type allows.
    Any,
    /// Integers in lo..=hi.
    Int(i128, i128),
    /// Finite numbers in lo..=hi.
    Float(f64, f64),
    /// Finite numbers only.
    Finite,
}

/// One setting, as the other layers see it.
#[derive(Clone, Copy, Debug)]
pub struct Field {
    pub name: &'static str,
    /// What it is, in one line.
    pub doc: &'static str,
    /// The rest of its documentation (may be empty): how it is used and what chose its default.
    pub more: &'static [&'static str],
    /// Its unit, where it has one ("bytes", "layers").
    pub unit: Option<&'static str>,
    pub range: Range,
    /// The type, for errors: "an integer", "\"normalised\" or \"report\"".
    pub expected: &'static str,
    /// Whether it may be None.
    pub optional: bool,
    /// The names of an enum's values (empty for other types); "auto" for [`HemisphereSize`].
    pub names: fn() -> Vec<&'static str>,
}

impl Field {
    /// `memory_limit (bytes)`.
    fn label(&self) -> String {
        self.unit.map_or_else(|| self.name.to_string(), |u| format!("{} ({u})", self.name))
    }

    /// Whether `v` is within the range (its type is checked on conversion).
    pub fn check(&self, v: &Value) -> Result<()> {
        let out = |shown: &dyn fmt::Display, lo: &dyn fmt::Display, hi: &dyn fmt::Display| {
            Err(Error::Value(format!("{} must be in {lo}..={hi}, got {shown}", self.label())))
        };
        match (self.range, v) {
            (Range::Int(lo, hi), Value::Int(x)) if !(lo..=hi).contains(x) => out(x, &lo, &hi),
            (Range::Float(lo, hi), Value::Float(x)) if !(x.is_finite() && (lo..=hi).contains(x)) => out(x, &lo, &hi),
            (Range::Float(lo, hi), Value::Int(x)) if !(lo..=hi).contains(&(*x as f64)) => out(x, &lo, &hi),
            (Range::Finite, Value::Float(x)) if !x.is_finite() => {
                Err(Error::Value(format!("{} must be finite, got {x}", self.label())))
            }
            (Range::Finite, Value::List(xs)) if xs.iter().any(|x| !x.is_finite()) => {
                Err(Error::Value(format!("{} must be finite, got {v}", self.label())))
            }
            _ => Ok(()),
        }
    }
}

/// A Rust type a setting can have, and its conversion from and to [`Value`].
pub trait SettingValue: Sized {
    const EXPECTED: &'static str;
    const OPTIONAL: bool = false;
    fn names() -> Vec<&'static str> {
        Vec::new()
    }
    fn to_value(&self) -> Value;
    /// `None` where `v` is not of this type.
    fn from_value(v: &Value) -> Option<Self>;
}

/// Integer settings: any integer the type holds (the range says which are allowed).
macro_rules! integer_setting {
    ($($t:ty),+) => {$(
        impl SettingValue for $t {
            const EXPECTED: &'static str = "an integer";
            fn to_value(&self) -> Value {
                Value::Int(*self as i128)
            }
            fn from_value(v: &Value) -> Option<$t> {
                match v {
                    Value::Int(i) => <$t>::try_from(*i).ok(),
                    _ => None,
                }
            }
        }
    )+};
}
integer_setting!(u32, u64);

impl SettingValue for f32 {
    const EXPECTED: &'static str = "a number";
    fn to_value(&self) -> Value {
        Value::Float(*self as f64)
    }
    fn from_value(v: &Value) -> Option<f32> {
        match v {
            Value::Float(x) => Some(*x as f32),
            Value::Int(i) => Some(*i as f32),
            _ => None,
        }
    }
}

impl SettingValue for [f32; 3] {
    const EXPECTED: &'static str = "(r, g, b)";
    fn to_value(&self) -> Value {
        Value::List(self.iter().map(|&x| x as f64).collect())
    }
    fn from_value(v: &Value) -> Option<[f32; 3]> {
        match v {
            Value::List(x) if x.len() == 3 => Some([x[0] as f32, x[1] as f32, x[2] as f32]),
            _ => None,
        }
    }
}

impl<T: SettingValue> SettingValue for Option<T> {
    const EXPECTED: &'static str = T::EXPECTED;
    const OPTIONAL: bool = true;
    fn names() -> Vec<&'static str> {
        T::names()
    }
    fn to_value(&self) -> Value {
        self.as_ref().map_or(Value::None, T::to_value)
    }
    fn from_value(v: &Value) -> Option<Option<T>> {
        match v {
            Value::None => Some(None),
            v => T::from_value(v).map(Some),
        }
    }
}

impl SettingValue for HemisphereSize {
    const EXPECTED: &'static str = "an integer or \"auto\"";
    fn names() -> Vec<&'static str> {
        vec!["auto"]
    }
    fn to_value(&self) -> Value {
        match self {
            HemisphereSize::Auto => Value::Name("auto".into()),
            HemisphereSize::Fixed(n) => Value::Int(*n as i128),
        }
    }
    fn from_value(v: &Value) -> Option<HemisphereSize> {
        match v {
            Value::Name(s) if s == "auto" => Some(HemisphereSize::Auto),
            v => u32::from_value(v).map(HemisphereSize::Fixed),
        }
    }
}

/// An enum setting: its names are its type.
macro_rules! named_setting {
    ($($t:ty: $expected:literal),+ $(,)?) => {$(
        impl SettingValue for $t {
            const EXPECTED: &'static str = $expected;
            fn names() -> Vec<&'static str> {
                <$t as Named>::NAMES.iter().map(|(n, _)| *n).collect()
            }
            fn to_value(&self) -> Value {
                Value::Name(self.as_str().into())
            }
            fn from_value(v: &Value) -> Option<$t> {
                match v {
                    Value::Name(s) => <$t as Named>::parse(s).ok(),
                    _ => None,
                }
            }
        }
    )+};
}
named_setting!(
    Strength: "\"normalised\" or \"report\"",
    Weighting: "\"footprint\" or \"uniform\"",
    Rule: "\"nearest\", \"ulr\", \"delaunay\" or \"fit\"",
    Exposure: "\"off\" or \"auto\"",
    Outliers: "\"keep\" or \"reject\"",
);

/// Declares the settings: each one's doc (first line: the one-line doc), name, type, default,
/// unit and range, once.
macro_rules! settings {
    ($(
        #[doc = $doc:literal]
        $(#[doc = $more:literal])*
        $name:ident: $ty:ty = $default:expr, unit $unit:expr, range $range:expr;
    )+) => {
        /// The build settings of a model (DESIGN.md §4). `Settings::default()` is the library's;
        /// [`Settings::report`] the report's rules throughout.
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct Settings {
            $( #[doc = $doc] $(#[doc = $more])* pub $name: $ty, )+
        }

        impl Default for Settings {
            fn default() -> Settings {
                Settings { $( $name: $default, )+ }
            }
        }

        /// Every setting, in declaration order.
        pub const FIELDS: &[Field] = &[$(
            Field {
                name: stringify!($name),
                doc: $doc,
                more: &[$($more),*],
                unit: $unit,
                range: $range,
                expected: <$ty as SettingValue>::EXPECTED,
                optional: <$ty as SettingValue>::OPTIONAL,
                names: <$ty as SettingValue>::names,
            },
        )+];

        impl Settings {
            /// The value of the setting `name`.
            pub fn get(&self, name: &str) -> Option<Value> {
                match name {
                    $( stringify!($name) => Some(self.$name.to_value()), )+
                    _ => None,
                }
            }

            /// Sets `name` to `value`, checking its type and range.
            pub fn set(&mut self, name: &str, value: &Value) -> Result<()> {
                let field = field(name)?;
                field.check(value)?;
                match name {
                    $( stringify!($name) => {
                        self.$name = <$ty as SettingValue>::from_value(value).ok_or_else(|| type_error(field, value))?
                    } )+
                    _ => unreachable!("field() knows every name"),
                }
                Ok(())
            }
        }
    };
}

settings! {
    /// n of the n×n hemisphere arrays, or "auto": from the views' angular spacing at each build.
    /// "auto" takes the views with `extreme_points="auto"`: about five elements per radian of the
    /// typical angle between neighbouring views, 4–32; 8 without such views.
    hemisphere: HemisphereSize = HemisphereSize::Fixed(hemisphere::DEFAULT_SIZE),
        unit None, range Range::Int(*hemisphere::SIZE_RANGE.start() as i128, *hemisphere::SIZE_RANGE.end() as i128);
    /// Id pixels per image pixel along each axis for the views.
    supersample: u32 = 2,
        unit None, range Range::Int(*SUPERSAMPLE_RANGE.start() as i128, *SUPERSAMPLE_RANGE.end() as i128);
    /// Colour of cells no view reached.
    unseen_color: [f32; 3] = [0.5; 3],
        unit None, range Range::Finite;
    /// Side T of each layer-0 cell's tile in the texture atlas (plus a 1-texel border); None: 2^L, capped near 4 M atlas texels.
    texels_per_cell: Option<u32> = None,
        unit None, range Range::Int(1, 1 << 16);
    /// Level-of-detail bias of the independent pyramid: views fill, and cameras read, its layers this much finer than their depth.
    /// Cells finer than a pixel, each the average of many views, keep the photos' detail through
    /// the resampling. The default was chosen by held-out scores (benches/README.md); 0 is the
    /// report's rule. Renders read no finer than the atlas holds (log2 `texels_per_cell`, or the
    /// depth itself where that is finer): finer cells would alias. Dependent data always sits at
    /// the layers of the depth itself.
    lod_bias: f32 = DEFAULT_LOD_BIAS,
        unit Some("layers"), range Range::Float(-4.0, 4.0);
    /// α of §6.1, the weight of a dependent view's colour over the independent one.
    /// "normalised": masks × fades, the depth shares normalised across the two bracketing layers,
    /// so a dependent view shows at full strength from its own camera at any depth. "report":
    /// Σ depth share × mask × fade, so a view halfway between two layers shows at half strength
    /// on each (add it at two distances for full strength).
    dependent_strength: Strength = Strength::Normalised,
        unit None, range Range::Any;
    /// How a view's cells count against other views' in the independent pyramid.
    /// "footprint": by its pixels per unit of surface there (cos θ · r / z³: sharper, more frontal
    /// views count more, as in ULR and mvs-texturing); "uniform": by depth share × mask alone (the
    /// report).
    weighting: Weighting = Weighting::Footprint,
        unit None, range Range::Any;
    /// The highest layer that holds hemisphere arrays; None: L (the report).
    /// Views at finer layers put their dependent colours there, and cameras at finer layers see
    /// its dependent offset on their own layers' independent colours. Lower saves memory, 4× per
    /// layer.
    dependent_layers: Option<u32> = None,
        unit None, range Range::Int(0, crate::geometry::cells::MAX_LAYERS as i128);
    /// Largest peak memory a build may take; None: the memory the system has available.
    /// A build that would need more is refused before it allocates, with the settings that lower
    /// it.
    memory_limit: Option<u64> = None,
        unit Some("bytes"), range Range::Int(1, u64::MAX as i128);
    /// How the views with `extreme_points="auto"` share each direction of a cell's hemisphere.
    /// Each rule's weights sum to 1 within their directions' hull, fading out one view spacing
    /// beyond. "nearest": the three nearest views with Unstructured Lumigraph Rendering's
    /// weights 1 − d/d₄ made epipole consistent, so a view owns its own direction; "ulr": those
    /// weights as Buehler et al. give them; "delaunay": the hat functions of the directions'
    /// Delaunay triangulation, exact at each view; "fit" (the capture default, the best held-out
    /// scores of photos): a local least-squares fit of the views' colours in degree-2 spherical
    /// harmonics of the direction, which averages the photos' noise between views.
    partition: Rule = Rule::Nearest,
        unit None, range Range::Any;
    /// Whether the photos' exposure and white balance are corrected before they are splatted.
    /// "auto": a gain per photo and channel from the photos' overlaps on the surface, estimated
    /// robustly (highlights and occluders do not move it) and anchored to the median photo
    /// ([`crate::exposure`]); "off": the photos as they are (painted views keep their colours).
    exposure: Exposure = Exposure::Off,
        unit None, range Range::Any;
    /// Whether photos' colours that no photo near in direction supports are rejected.
    /// "reject": a photo's colour of a cell that none of its neighbouring photos comes near
    /// (an occluder: a person, a shadow, clutter) counts less, its pixels down-weighted; a
    /// highlight that neighbouring photos see too stays ([`crate::outliers`]); "keep": every
    /// colour as it is (painted views keep their strokes).
    outliers: Outliers = Outliers::Keep,
        unit None, range Range::Any;
}

fn field(name: &str) -> Result<&'static Field> {
    FIELDS.iter().find(|f| f.name == name).ok_or_else(|| {
        let names: Vec<&str> = FIELDS.iter().map(|f| f.name).collect();
        Error::Value(format!("there is no setting {name:?}; the settings are {}", names.join(", ")))
    })
}

fn type_error(field: &Field, v: &Value) -> Error {
    let none = if field.optional { " or None" } else { "" };
    let msg = format!("{} must be {}{none}, got {v}", field.name, field.expected);
    match v {
        // A name of an enum that is not one of its names is a wrong value, not a wrong type.
        Value::Name(_) if !(field.names)().is_empty() => Error::Value(msg),
        _ => Error::Type(msg),
    }
}

impl Settings {
    /// The report's rules throughout: no level-of-detail bias, α = Σ depth share × mask × fade,
    /// every view weighted alike.
    pub fn report() -> Settings {
        Settings {
            lod_bias: 0.0,
            dependent_strength: Strength::Report,
            weighting: Weighting::Uniform,
            ..Settings::default()
        }
    }

    /// The defaults with `values` set over them, in order.
    pub fn from_values<'a>(values: impl IntoIterator<Item = (&'a str, Value)>) -> Result<Settings> {
        let mut s = Settings::default();
        for (name, v) in values {
            s.set(name, &v)?;
        }
        s.check()?;
        Ok(s)
    }

    /// Every setting's name and value, in declaration order.
    pub fn values(&self) -> Vec<(&'static str, Value)> {
        FIELDS.iter().map(|f| (f.name, self.get(f.name).unwrap_or(Value::None))).collect()
    }

    /// Whether every setting is within its range (settings made in Rust or read from a file).
    pub fn check(&self) -> Result<()> {
        for f in FIELDS {
            f.check(&self.get(f.name).unwrap_or(Value::None))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_field_round_trips_through_its_value() {
        let s = Settings {
            hemisphere: HemisphereSize::Auto,
            supersample: 3,
            unseen_color: [0.25, 0.5, 1.0],
            texels_per_cell: Some(7),
            lod_bias: -1.5,
            dependent_strength: Strength::Report,
            weighting: Weighting::Uniform,
            dependent_layers: Some(2),
            memory_limit: Some(1 << 40),
            partition: Rule::Delaunay,
            exposure: Exposure::Auto,
            outliers: Outliers::Reject,
        };
        let back = Settings::from_values(s.values().iter().map(|(n, v)| (*n, v.clone()))).unwrap();
        assert_eq!(back, s);
        assert_eq!(FIELDS.len(), s.values().len());
    }

    #[test]
    fn out_of_range_and_wrong_types_name_the_setting() {
        let err = |n: &str, v: Value| Settings::from_values([(n, v)]).unwrap_err().to_string();
        assert_eq!(err("hemisphere", Value::Int(40)), "hemisphere must be in 2..=32, got 40");
        assert_eq!(
            err("hemisphere", Value::Name("big".into())),
            "hemisphere must be an integer or \"auto\", got \"big\""
        );
        assert_eq!(err("supersample", Value::Bool(true)), "supersample must be an integer, got True");
        assert_eq!(
            err("memory_limit", Value::Int(0)),
            format!("memory_limit (bytes) must be in 1..={}, got 0", u64::MAX)
        );
        assert_eq!(err("lod_bias", Value::Float(f64::NAN)), "lod_bias (layers) must be in -4..=4, got NaN");
        assert_eq!(
            err("partition", Value::Name("closest".into())),
            "partition must be \"nearest\", \"ulr\", \"delaunay\" or \"fit\", got \"closest\""
        );
        assert_eq!(err("unseen_color", Value::List(vec![1.0, 2.0])), "unseen_color must be (r, g, b), got (1, 2)");
        assert_eq!(
            err("unseen_color", Value::List(vec![1.0, 1e39, 0.0])),
            "unseen_color must be finite, got (1, inf, 0)"
        );
        assert!(err("colour", Value::None).starts_with("there is no setting \"colour\""));
        assert!(matches!(Settings::from_values([("supersample", Value::Float(1.5))]), Err(Error::Type(_))));
    }

    #[test]
    fn the_report_differs_from_the_defaults_in_three_rules() {
        let (d, r) = (Settings::default().values(), Settings::report().values());
        let differ: Vec<&str> = d.iter().zip(&r).filter(|(a, b)| a.1 != b.1).map(|(a, _)| a.0).collect();
        assert_eq!(differ, ["lod_bias", "dependent_strength", "weighting"]);
    }
}
