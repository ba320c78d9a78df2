//! Serde helpers for [`Param`], which `model` keeps free of serde: a parameter is written as its SI name
//! (`initial_velocity_mps`) and read from the SI name or the seed's alias (`f3`), as `Param::from_str` accepts.

use model::Param;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serializer};

/// `#[serde(with = "param_serde::one")]` for a `Param` field.
pub mod one {
    use super::*;

    pub fn serialize<S: Serializer>(param: &Param, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(param.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Param, D::Error> {
        let name = String::deserialize(deserializer)?;
        name.parse().map_err(D::Error::custom)
    }
}

/// `#[serde(with = "param_serde::option")]` for an `Option<Param>` field.
pub mod option {
    use super::*;

    pub fn serialize<S: Serializer>(param: &Option<Param>, serializer: S) -> Result<S::Ok, S::Error> {
        match param {
            Some(p) => serializer.serialize_some(p.name()),
            None => serializer.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<Param>, D::Error> {
        match Option::<String>::deserialize(deserializer)? {
            Some(name) => name.parse().map(Some).map_err(D::Error::custom),
            None => Ok(None),
        }
    }
}

/// `#[serde(with = "param_serde::list")]` for a `Vec<Param>` field.
pub mod list {
    use super::*;
    use serde::ser::SerializeSeq;

    pub fn serialize<S: Serializer>(params: &[Param], serializer: S) -> Result<S::Ok, S::Error> {
        let mut seq = serializer.serialize_seq(Some(params.len()))?;
        for p in params {
            seq.serialize_element(p.name())?;
        }
        seq.end()
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<Param>, D::Error> {
        Vec::<String>::deserialize(deserializer)?.iter().map(|name| name.parse().map_err(D::Error::custom)).collect()
    }
}
