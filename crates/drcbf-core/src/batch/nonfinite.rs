//! Non-finite numbers in records, written so that every record reads back:
//! NaN is `null` (read back as NaN: the quantity is undefined for the episode,
//! e.g. no obstacle so no clearance, a failed set-up so no shift distance, no
//! step so no latency), `+∞`/`−∞` are the strings `"inf"`/`"-inf"`. Plain JSON
//! numbers are read as usual (serde_json alone writes every non-finite as `null`
//! and then refuses to read it into an `f64`).

use serde::{de, Deserializer, Serializer};

/// Writes finite numbers as numbers, NaN as `null`, ±∞ as `"inf"`/`"-inf"`.
pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_f64(*v)
    } else if v.is_nan() {
        s.serialize_none()
    } else if *v > 0.0 {
        s.serialize_str("inf")
    } else {
        s.serialize_str("-inf")
    }
}

struct V;
impl<'de> de::Visitor<'de> for V {
    type Value = f64;
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a number, null (NaN), \"inf\" or \"-inf\"")
    }
    fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
        Ok(v)
    }
    fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
        Ok(v as f64)
    }
    fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
        Ok(v as f64)
    }
    fn visit_unit<E: de::Error>(self) -> Result<f64, E> {
        Ok(f64::NAN)
    }
    fn visit_none<E: de::Error>(self) -> Result<f64, E> {
        Ok(f64::NAN)
    }
    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<f64, D::Error> {
        d.deserialize_any(V)
    }
    fn visit_str<E: de::Error>(self, v: &str) -> Result<f64, E> {
        match v {
            "inf" | "+inf" => Ok(f64::INFINITY),
            "-inf" => Ok(f64::NEG_INFINITY),
            "nan" | "NaN" => Ok(f64::NAN),
            _ => Err(E::invalid_value(de::Unexpected::Str(v), &self)),
        }
    }
}

/// Reads what [`serialize`] writes.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    d.deserialize_any(V)
}

/// A number written with [`serialize`] (for arrays of them).
#[derive(Debug, Clone, Copy)]
pub struct Num(pub f64);
impl serde::Serialize for Num {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        serialize(&self.0, s)
    }
}
impl<'de> serde::Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        deserialize(d).map(Num)
    }
}

/// An optional trajectory of `f32` points, each coordinate as in [`serialize`]
/// (a trajectory that ran into a non-finite state keeps its last points).
pub mod trajectory {
    use super::Num;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// Writes the points.
    pub fn serialize<S: Serializer>(v: &Option<Vec<[f32; 2]>>, s: S) -> Result<S::Ok, S::Error> {
        v.as_ref()
            .map(|t| {
                t.iter()
                    .map(|p| [Num(f64::from(p[0])), Num(f64::from(p[1]))])
                    .collect::<Vec<_>>()
            })
            .serialize(s)
    }

    /// Reads them.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Vec<[f32; 2]>>, D::Error> {
        let v: Option<Vec<[Num; 2]>> = Option::deserialize(d)?;
        Ok(v.map(|t| t.iter().map(|p| [p[0].0 as f32, p[1].0 as f32]).collect()))
    }
}
