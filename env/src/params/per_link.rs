//! One section per link, held as an array (`[ValveParams; 3]`, boom, arm, bucket) and
//! written in documents as an object keyed by link name:
//! `"valves": {"boom": {...}, "arm": {...}, "bucket": {...}}`, so that a scenario or a
//! parameter file names one link's field by its path (`hydraulics.valves.boom.overlap`),
//! as the validation messages and the `Spec`'s ranges do. Reading it, each link and each
//! of its fields is optional: what is given is written over that link's default
//! ([`LinkDefaults`]). An unknown link is refused as an unknown field; an array (the form
//! before protocol version 6) is refused with a message that gives the keyed form.
//!
//! Used as `#[serde(with = "super::per_link")]`.

use super::constants::LINK_NAMES;
use serde::de::{self, DeserializeOwned, MapAccess, SeqAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserializer, Serialize, Serializer};
use serde_json::Value;
use std::fmt;
use std::marker::PhantomData;

/// The link names a keyed section takes, for serde's messages.
const LINKS: &[&str] = &LINK_NAMES;

/// A section with one value per link, whose defaults differ by link.
pub(crate) trait LinkDefaults: Sized {
    /// The section's key in its parent (`valves`), for the messages.
    const KEY: &'static str;
    /// The defaults of boom, arm and bucket.
    fn link_defaults() -> [Self; 3];
}

/// Writes the three links as an object keyed by link name.
pub(crate) fn serialize<T: Serialize, S: Serializer>(v: &[T; 3], s: S) -> Result<S::Ok, S::Error> {
    let mut m = s.serialize_map(Some(3))?;
    for (name, x) in LINK_NAMES.iter().zip(v) {
        m.serialize_entry(name, x)?;
    }
    m.end()
}

/// Reads an object keyed by link name, each link and field optional (the link's
/// default for what is left out).
pub(crate) fn deserialize<'de, T, D>(d: D) -> Result<[T; 3], D::Error>
where
    T: LinkDefaults + Serialize + DeserializeOwned,
    D: Deserializer<'de>,
{
    d.deserialize_any(Keyed(PhantomData))
}

struct Keyed<T>(PhantomData<T>);

/// The message of a refused array: the keyed form instead.
fn not_an_array(key: &str) -> String {
    format!(
        "`{key}` is an object keyed by link, {{\"boom\": {{...}}, \"arm\": {{...}}, \"bucket\": {{...}}}} \
         (each link and each of its fields optional, the others keep their defaults: \
         {{\"{key}\": {{\"boom\": {{\"overlap\": 0.25}}}}}}), not an array (the form before protocol version 6)"
    )
}

impl<'de, T> Visitor<'de> for Keyed<T>
where
    T: LinkDefaults + Serialize + DeserializeOwned,
{
    type Value = [T; 3];

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(
            f,
            "`{}` as an object keyed by link (`boom`, `arm`, `bucket`)",
            T::KEY
        )
    }

    fn visit_seq<A: SeqAccess<'de>>(self, _: A) -> Result<Self::Value, A::Error> {
        Err(de::Error::custom(not_an_array(T::KEY)))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Self::Value, A::Error> {
        let mut given: [Option<Value>; 3] = [None, None, None];
        while let Some(key) = m.next_key::<String>()? {
            let Some(i) = LINK_NAMES.iter().position(|l| *l == key) else {
                return Err(de::Error::unknown_field(&key, LINKS));
            };
            if given[i].is_some() {
                return Err(de::Error::duplicate_field(LINKS[i]));
            }
            given[i] = Some(m.next_value::<Value>()?);
        }
        let defaults = T::link_defaults();
        let mut out = Vec::with_capacity(3);
        for (default, over) in defaults.into_iter().zip(given) {
            let link = match over {
                None => default,
                // A link's fields written over its default (one level: a link's section
                // holds numbers and switches).
                Some(Value::Object(fields)) => {
                    let mut doc = serde_json::to_value(&default).map_err(de::Error::custom)?;
                    if let Value::Object(d) = &mut doc {
                        d.extend(fields);
                    }
                    T::deserialize(doc).map_err(de::Error::custom)?
                }
                // Not an object: the section's own message (`invalid type: ...`).
                Some(other) => T::deserialize(other).map_err(de::Error::custom)?,
            };
            out.push(link);
        }
        out.try_into().map_err(|_| de::Error::custom("three links"))
    }
}
