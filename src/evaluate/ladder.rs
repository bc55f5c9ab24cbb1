//! A method's quality ladder: each rung is a table of parameters laid over the method's
//! parameter struct (missing fields keep their defaults), plus `spp`, which every method
//! takes (it is the path tracer's quality knob).
//!
//! A new method joins the evaluation with one arm in [`apply`] that names its parameter
//! struct in [`RenderSettings`] (the match is exhaustive, so the compiler asks for it).

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::config::{CutParams, LightSliceParams, MrcsParams, RecoveryParams, RenderSettings};
use crate::methods::MethodKind;

/// One rung of a ladder.
#[derive(Clone, Debug, PartialEq)]
pub struct Rung {
    /// Position in the suite file's ladder (0-based).
    pub index: usize,
    /// `key=value` pairs in key order, or `defaults`: the rung's name in the CSV, tables and
    /// charts (and, with the scene and method, its key when an evaluation resumes).
    pub label: String,
    /// The parameters as written.
    pub table: toml::Table,
    /// Whether the rung is the method's default setting (every value its default, no `spp`):
    /// the stability verdict is read there.
    pub is_default: bool,
}

fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Float(f) => format!("{f}"),
        toml::Value::Integer(i) => format!("{i}"),
        toml::Value::Boolean(b) => format!("{b}"),
        other => other.to_string(),
    }
}

/// The label of a rung's table.
pub fn label(table: &toml::Table) -> String {
    if table.is_empty() {
        return "defaults".into();
    }
    let mut keys: Vec<&String> = table.keys().collect();
    keys.sort();
    keys.iter()
        .map(|k| format!("{k}={}", value_text(&table[k.as_str()])))
        .collect::<Vec<_>>()
        .join(" ")
}

/// `T::default()` with the fields of `table` replaced; a key `T` does not have is an error
/// naming the keys it has.
fn overlay<T: Serialize + DeserializeOwned + Default>(
    method: MethodKind,
    table: &toml::Table,
) -> Result<T, String> {
    let base = toml::Value::try_from(T::default()).map_err(|e| format!("internal: {e}"))?;
    let toml::Value::Table(mut base) = base else {
        return Err("internal: parameters are not a table".into());
    };
    for (k, v) in table {
        if !base.contains_key(k) {
            let mut known: Vec<&String> = base.keys().collect();
            known.sort();
            let known: Vec<&str> = known.iter().map(|s| s.as_str()).collect();
            return Err(format!(
                "'{k}' is not a parameter of {method} (it has: spp, {})",
                known.join(", ")
            ));
        }
        base.insert(k.clone(), v.clone());
    }
    toml::Value::Table(base)
        .try_into::<T>()
        .map_err(|e| format!("{method}: {}", e.to_string().trim()))
}

/// Lay `table` (without `spp`) over the parameters of `method` in `settings`; returns whether
/// they are then the defaults.
fn apply(
    method: MethodKind,
    table: &toml::Table,
    settings: &mut RenderSettings,
) -> Result<bool, String> {
    // Each method's parameter struct; a new method's struct gets an arm here.
    match method {
        MethodKind::Lightcuts | MethodKind::MdLightcuts => {
            settings.cuts = overlay(method, table)?;
            Ok(settings.cuts == CutParams::default())
        }
        MethodKind::SamplingRecovery => {
            settings.recovery = overlay(method, table)?;
            Ok(settings.recovery == RecoveryParams::default())
        }
        MethodKind::LightSlice => {
            settings.lightslice = overlay(method, table)?;
            Ok(settings.lightslice == LightSliceParams::default())
        }
        MethodKind::Mrcs => {
            settings.mrcs = overlay(method, table)?;
            Ok(settings.mrcs == MrcsParams::default())
        }
        MethodKind::Brute | MethodKind::Path => match table.keys().next() {
            None => Ok(true),
            Some(k) => Err(format!(
                "'{k}' is not a parameter of {method} (it has only spp)"
            )),
        },
    }
}

impl Rung {
    /// Rung `index` of `method`'s ladder; checks that `table` gives valid parameters.
    pub fn new(method: MethodKind, index: usize, table: toml::Table) -> Result<Rung, String> {
        let mut settings = RenderSettings::default();
        let mut params = table.clone();
        let spp = params.remove("spp");
        let defaults = apply(method, &params, &mut settings)?;
        if let Some(spp) = &spp {
            spp_of(spp)?;
        }
        settings.check().map_err(|e| e.to_string())?;
        Ok(Rung {
            index,
            label: label(&table),
            table,
            is_default: defaults && spp.is_none(),
        })
    }
}

fn spp_of(v: &toml::Value) -> Result<u32, String> {
    match v {
        toml::Value::Integer(i) if (1..=1024).contains(i) => Ok(*i as u32),
        other => Err(format!(
            "spp must be an integer in 1..=1024, got {}",
            value_text(other)
        )),
    }
}

/// The settings of a run of `method` at `rung` on a scene of `scene_spp` samples per pixel
/// (a rung's own `spp` replaces the scene's). Progress bars are off.
pub fn settings(method: MethodKind, rung: &Rung, scene_spp: u32) -> Result<RenderSettings, String> {
    let mut settings = RenderSettings {
        method,
        spp: scene_spp,
        progress: false,
        ..RenderSettings::default()
    };
    let mut params = rung.table.clone();
    if let Some(spp) = params.remove("spp") {
        settings.spp = spp_of(&spp)?;
    }
    apply(method, &params, &mut settings)?;
    settings.check().map_err(|e| e.to_string())?;
    Ok(settings)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> toml::Table {
        text.parse().unwrap()
    }

    #[test]
    fn rungs_lay_their_values_over_the_defaults() {
        let r = Rung::new(
            MethodKind::SamplingRecovery,
            0,
            table("alpha = 0.003\nsample_rate = 0.04"),
        )
        .unwrap();
        assert_eq!(r.label, "alpha=0.003 sample_rate=0.04");
        assert!(!r.is_default);
        let s = settings(MethodKind::SamplingRecovery, &r, 2).unwrap();
        assert_eq!(s.recovery.alpha, 0.003);
        assert_eq!(s.recovery.sample_rate, 0.04);
        assert_eq!(s.recovery.slice_size, RecoveryParams::default().slice_size);
        assert_eq!(s.spp, 2);
        // Integers are accepted for floats; a rung equal to the defaults is the default rung.
        let d = Rung::new(MethodKind::Lightcuts, 1, table("epsilon = 0.02")).unwrap();
        assert!(d.is_default);
        let t = Rung::new(
            MethodKind::Lightcuts,
            2,
            table("tree = \"top-down\"\nspp = 4"),
        )
        .unwrap();
        assert_eq!(t.label, "spp=4 tree=top-down");
        assert!(!t.is_default);
        assert_eq!(settings(MethodKind::Lightcuts, &t, 1).unwrap().spp, 4);
        let e = Rung::new(MethodKind::Brute, 0, table("epsilon = 0.1")).unwrap_err();
        assert!(e.contains("brute"), "{e}");
        let e = Rung::new(MethodKind::Lightcuts, 0, table("spp = 0")).unwrap_err();
        assert!(e.contains("spp"), "{e}");
        let e = Rung::new(MethodKind::Lightcuts, 0, table("epsilon = \"big\"")).unwrap_err();
        assert!(e.contains("lightcuts"), "{e}");
    }
}
